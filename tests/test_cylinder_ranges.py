"""benchmarks/cylinder_ranges.py: a cylinder sweep's failures sorted against the training set's rotations."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import yaml
from omegaconf import OmegaConf

from tric.core.scenes import SCENE_CONF_DIR, load_scene_set

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "cylinder_ranges.py"


def _job(sweep: Path, num: int, seed: int, K: int, success: list[bool]):
    """A job folder as ``train.py -m`` writes it: its config, overrides and a results.json with one entry per scene."""
    job = sweep / f"{num}_K={K},seed={seed}"
    (job / ".hydra").mkdir(parents=True)
    scene = yaml.safe_load((SCENE_CONF_DIR / "cylinder_train_uniform.yaml").read_text())
    OmegaConf.save(OmegaConf.create({"scene": scene, "eval": {"scenes": "cylinder_test"}, "model": {"K": K},
                                     "seed": seed}), job / ".hydra" / "config.yaml")
    (job / ".hydra" / "overrides.yaml").write_text(f"- model.K={K}\n- seed={seed}\n")
    names = [s.name for s in load_scene_set("cylinder_test")]
    (job / "results.json").write_text(json.dumps({"scenes": [
        {"name": n, "grasp_error": 0.06 if ok else 0.9, "success": ok} for n, ok in zip(names, success)]}))


def test_failures_are_sorted_below_inside_and_above_the_training_range(tmp_path):
    test = {s.name: math.degrees(s.target.rpy[1]) for s in load_scene_set("cylinder_test")}
    train = [math.degrees(s.target.rpy[1]) for s in load_scene_set("cylinder_train_uniform")]
    lo, hi = min(train), max(train)
    order = sorted(test, key=test.get)  # cylinder_test's rotations, lowest first: 14.4 (below), ..., 89.4 (above)
    assert test[order[0]] < lo and test[order[-1]] > hi and lo <= test[order[1]] <= hi
    names = list(test)
    fail0 = {order[0], order[-1]}
    _job(tmp_path, 0, 0, 30, [n not in fail0 for n in names])
    _job(tmp_path, 1, 1, 30, [n != order[1] for n in names])
    _job(tmp_path, 2, 0, 0, [False] * 10)
    out = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True, text=True,
                         check=True).stdout
    rows = [ln for ln in out.splitlines() if ln.startswith("| `cylinder_train_uniform`")]
    assert len(rows) == 2
    k30 = next(r for r in rows if "| 30 |" in r)
    assert "| 8, 9 (0, 1) | 17/20 |" in k30
    assert f"| 1 / 1 / 1 (below: {round(test[order[0]], 1)}; inside: {round(test[order[1]], 1)}; " \
           f"above: {round(test[order[-1]], 1)}) |" in k30
    assert "| 0.186 |" in k30  # (17 x 0.06 + 3 x 0.9) / 20
    assert "| 0 (0) | 0/10 |" in next(r for r in rows if "| 0 |" in r)
