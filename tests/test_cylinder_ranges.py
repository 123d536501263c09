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


def test_an_evaluate_run_reads_its_checkpoint_runs_config_and_sets_are_keyed_by_content(tmp_path):
    """An ``evaluate.py checkpoint=RUN scene=S planner=ompl`` folder takes its training set, K and seed
    from RUN; two scene configs with one name but another ``draw`` keep their own rotations."""
    names = [s.name for s in load_scene_set("cylinder_test")]
    _job(tmp_path / "sweep", 0, 0, 30, [True] * 10)  # the uniform draw (20.2-87.6 deg)
    strat = tmp_path / "sweep" / "1_K=0,seed=0"
    (strat / ".hydra").mkdir(parents=True)
    scene = yaml.safe_load((SCENE_CONF_DIR / "cylinder_train_uniform.yaml").read_text())
    OmegaConf.save(OmegaConf.create({"scene": {**scene, "draw": "stratified"}, "eval": {"scenes": "cylinder_test"},
                                     "model": {"K": 0}, "seed": 0}), strat / ".hydra" / "config.yaml")
    (strat / ".hydra" / "overrides.yaml").write_text("- model.K=0\n- seed=0\n")
    (strat / "results.json").write_text(json.dumps({"scenes": [
        {"name": n, "grasp_error": 0.06, "success": True} for n in names]}))
    run = tmp_path / "sweep" / "0_K=30,seed=0"
    ev = tmp_path / "plan"
    (ev / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create({"checkpoint": str(run), "scene": {"name": "cylinder_test"} | yaml.safe_load(
        (SCENE_CONF_DIR / "cylinder_test.yaml").read_text()), "eval": {"scenes": "validation"},
        "planner": {"name": "ompl"}, "model": {"K": 99}, "seed": 7}), ev / ".hydra" / "config.yaml")
    (ev / ".hydra" / "overrides.yaml").write_text(f"- checkpoint={run}\n- planner=ompl\n- scene=cylinder_test\n")
    (ev / "results.json").write_text(json.dumps({"scenes": [
        {"name": n, "grasp_error": 0.9 if i == 0 else 0.06, "success": i != 0} for i, n in enumerate(names)]}))
    out = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "sweep"), str(ev)], capture_output=True,
                         text=True, check=True).stdout
    rows = [ln for ln in out.splitlines() if ln.startswith("| `cylinder_train_uniform`")]
    assert len(rows) == 3
    assert "(20.2-87.6) | `cylinder_test` | 30 |" in rows[0]
    assert "(8.5-83.0) | `cylinder_test` | 0 |" in rows[1]  # the stratified draw's own range (cylinder_train's)
    assert "(20.2-87.6) | `cylinder_test`, `planner=ompl` | 30 | 9 (0) | 9/10 |" in rows[2]
