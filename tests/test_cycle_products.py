"""benchmarks/cycle_products.py runs, and each of sessions 23-27's rewrites gives what it replaced bit for bit:
LevelFK's two layouts pytorch-kinematics' poses, the coupling's column picks its product, the collision Jacobian's
masked picks its two products, the arena's chains the allocated ones', the eight recordings of each cycle the same
outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "cycle_products.py"


def test_cycle_products_runs_and_each_rewrite_is_exact(tmp_path):
    out = tmp_path / "products.json"
    subprocess.run([sys.executable, str(SCRIPT), "--runs", "1", "--batches", "8", "120", "--json", str(out)],
                   capture_output=True, text=True, check=True)
    res = json.loads(out.read_text())
    assert [(r["robot"], r["batch"]) for r in res["fk"]] == [("lwa3_sdh", 8), ("lwa3_sdh", 120), ("panda", 8),
                                                              ("panda", 120)]
    for r in res["fk"]:
        assert r["same_bits"], r
        assert all(r[k] > 0 for k in ("eager_first_s", "eager_last_s", "traced_first_s", "traced_last_s")), r
    assert len(res["coupling"]) == 8 and all(r["same_bits"] and r["picks_s"] > 0 for r in res["coupling"]), res
    cases = {c["case"]: c for c in res["cycle"]}
    assert set(cases) == {"learned, 15 scenes", "learned, 1 scene", "teacher, 1 scene"}
    for c in cases.values():
        assert c["same_bits"] and all(t > 0 for t in c["seconds"].values()), c
    assert len(res["masked"]) == 8 and all(r["same_bits"] and r["picks_s"] > 0 for r in res["masked"]), res
    assert [r["bytes"] for r in res["arena"]] == [72, 2400, 24000, 240000], res["arena"]
    assert all(r["same_bits"] and min(r["allocated_s"], r["arena_s"], r["distinct_s"]) > 0 for r in res["arena"])
    ops = cases["learned, 15 scenes"]["operators"]  # the first seven recordings took different paths
    assert len(set(ops.values())) == 7, ops
    for case in ("learned, 1 scene", "teacher, 1 scene"):
        o = cases[case]["operators"]
        assert o["session 23"] == o["session 24"], o  # below BATCH_LAST_MIN: no batch-last poses for KeptFeatures
        assert o["guards"] < o["session 24"], o  # the capsule normal's fallback is no longer recorded
        assert o["guards"] == o["session 25"], o  # 185 pairs of one scene: below MASKED_PICKS_MIN_ROWS
    for case in cases.values():  # session 26: the kept Jacobian rows (learned), the cylinder tasks left out (teacher)
        assert case["operators"]["session 25"] != case["operators"]["session 26"], case
        # session 27: the same operators (an allocation becomes its buffer), many of them writing into the arena
        assert case["operators"]["now"] <= case["operators"]["session 26"] <= case["operators"]["now"] + 5, case
        assert case["buffered"]["now"] >= 100 and case["buffered"]["session 26"] == 0, case
    assert cases["teacher, 1 scene"]["operators"]["session 26"] < cases["teacher, 1 scene"]["operators"]["session 25"]
    assert cases["learned, 1 scene"]["operators"]["session 22"] == cases["learned, 1 scene"]["operators"]["FK layout"]
