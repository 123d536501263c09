"""benchmarks/run_pictures.py runs, and a run whose pictures are drawn in forked child processes writes the files
of one that draws them itself: every PNG, the .glb, rollout.npz and results.json (but its timings), for
``python train.py`` and ``python evaluate.py``; one without pictures (eval.pictures=false) writes no PNG and the
same rollout.npz and results.json."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "run_pictures.py"


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a child is forked on Linux only")
def test_run_pictures_runs_and_forked_runs_write_the_same_files():
    out = subprocess.run([sys.executable, str(SCRIPT), "--runs", "1"], capture_output=True, text=True,
                         check=True).stdout
    assert "same files (PNGs, .glb, rollout.npz, results.json but its timings): train.py True, evaluate.py True" \
        in out, out
    assert ("no pictures: no PNG, the same rollout.npz and results.json but its timings: train.py True, "
            "evaluate.py True") in out, out
    rows = [line for line in out.splitlines() if line.startswith(("train.py", "evaluate.py", "400 ", "20 "))]
    assert len(rows) == 5, out
    for line in rows:
        assert all(float(v) > 0 for v in line.split()[-3:]), line
