"""benchmarks/run_gc.py runs: a job with the start-up's objects frozen out of the garbage collector writes the files
of one with the collector as before (TRIC_GC=0), every PNG, the .glb, rollout.npz and results.json (but its
timings), for ``python train.py`` and ``python evaluate.py``; and only the frozen runs' processes froze objects (so
the entry point's pause and the job's setup took effect in the real scripts); grasp pictures drawn in forked
children are the same bytes with and without the child's freeze."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "run_gc.py"


@pytest.mark.slow
def test_run_gc_frozen_runs_write_the_same_files():
    small = ["data.N=3", "data.M=10", "train.restarts=2", "train.iterations=20"]
    out = subprocess.run([sys.executable, str(SCRIPT), "--runs", "1", "--train-overrides", *small],
                         capture_output=True, text=True, check=True).stdout
    assert "same files (PNGs, .glb, rollout.npz, results.json but its timings): train.py True, evaluate.py True" \
        in out, out
    frozen = dict(re.findall(r"(\w+ \w+) (\d+)", out.split("objects frozen at the end of each process: ")[1]
                             .splitlines()[0]))
    assert frozen["train off"] == "0" and frozen["eval off"] == "0", out
    assert int(frozen["train frozen"]) > 100_000 and int(frozen["eval frozen"]) > 100_000, out
    assert "the same pictures (PNG and .glb bytes) in every child: True" in out, out
