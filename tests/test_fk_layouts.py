"""benchmarks/fk_layouts.py runs, and both of LevelFK's layouts give pytorch-kinematics' poses and the same cycle."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "fk_layouts.py"


def test_fk_layouts_runs_and_both_layouts_are_exact(tmp_path):
    out = tmp_path / "fk.json"
    subprocess.run([sys.executable, str(SCRIPT), "--runs", "1", "--batches", "8", "120", "--json", str(out)],
                   capture_output=True, text=True, check=True)
    res = json.loads(out.read_text())
    assert [(r["robot"], r["batch"]) for r in res["fk"]] == [("lwa3_sdh", 8), ("lwa3_sdh", 120), ("panda", 8),
                                                              ("panda", 120)]
    for r in res["fk"]:
        assert r["same_bits"], r
        assert all(r[k] > 0 for k in ("eager_first_s", "eager_last_s", "traced_first_s", "traced_last_s")), r
    cyc = res["cycle"]
    assert cyc["same_bits"] and cyc["scenes"] == 15, cyc
    assert cyc["operators_first"] != cyc["operators_last"], cyc  # the two recordings took different paths
