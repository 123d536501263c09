"""The one evaluator: every method is run and scored by the same code on the same scenes.

A *method* is anything with ``name`` and ``tasks_for(scene_batch, world) -> tasks_fn`` (the
teacher, TRIC's learned cost, a DPL policy). :func:`run_method` drives it from the home posture
through :func:`tric.control.rollout`; :func:`score` turns the motion into the per-scene results:

* ``grasp_error`` of the final posture (:mod:`tric.metrics`);
* ``min_clearance``: the smallest signed distance over the whole motion, robot vs. table,
  obstacles and itself, palm and arm vs. the target, and finger capsules vs. the target less
  the pad allowance (:class:`tric.world.World`: pads touching the target are contact, a
  finger pushed into it is a collision);
* ``within_limits``: every joint inside its limits at every cycle;
* ``success``: grasp error below 0.25, collision-free (``min_clearance >= 0``) and within limits.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import torch

from tric.control import ControllerConfig, rollout
from tric.fileio import atomic_write
from tric.metrics import SUCCESS_THRESHOLD, grasp_error
from tric.scenes import batch
from tric.teacher import home_posture


def run_method(method, scenes, world, ctrl: ControllerConfig, dtype=torch.float64, home=None):
    """Roll a method out on scenes (one batch).

    Parameters
    ----------
    method : object with ``tasks_for(sb, world)``
    scenes : list of Scene
    world : tric.world.World
    ctrl : ControllerConfig
    home : (14,) tensor, optional
        Start posture (default :func:`tric.teacher.home_posture`).

    Returns
    -------
    Rollout, SceneBatch
    """
    sb = batch(scenes, dtype=dtype)
    q0 = (home_posture(dtype) if home is None else home.to(dtype)).expand(len(sb), -1).clone()
    merit = method.merit_for(sb, world) if hasattr(method, "merit_for") else None
    ro = rollout(method.tasks_for(sb, world), q0, world.robot, world.clearance_fn(sb), ctrl, merit)
    return ro, sb


def score(ro, sb, world) -> list[dict]:
    """Per-scene results of a rollout (see the module docstring)."""
    robot = world.robot
    g = grasp_error(robot, ro.q[:, -1], world.target_sdf(sb))
    lo, hi = robot.lower.to(ro.q), robot.upper.to(ro.q)
    within = ((ro.q >= lo - 1e-9) & (ro.q <= hi + 1e-9)).all(-1).all(-1)
    min_clear = ro.min_clearance.min(-1).values
    out = []
    for i, name in enumerate(sb.names):
        err = float(g["grasp_error"][i])
        clear = float(min_clear[i])
        ok_lim = bool(within[i])
        out.append({
            "name": name,
            "grasp_error": err,
            "success": bool(err < SUCCESS_THRESHOLD and clear >= 0.0 and ok_lim),
            "min_clearance": clear,
            "within_limits": ok_lim,
            "tip_distance_mm": [float(v) * 1000.0 for v in g["tip_sdf"][i]],
            "terms": {k: float(g[k][i]) for k in ("surface", "alignment", "opposition")},
        })
    return out


def summarize(method_name: str, rows: list[dict]) -> dict:
    """The ``summary`` block of ``results.json``."""
    errs = torch.tensor([r["grasp_error"] for r in rows], dtype=torch.float64)
    n = len(rows)
    return {
        "method": method_name,
        "scenes": n,
        "grasp_error_mean": float(errs.mean()) if n else math.nan,
        "grasp_error_std": float(errs.std(unbiased=False)) if n else math.nan,
        "success_rate": sum(r["success"] for r in rows) / n if n else math.nan,
        "collision_free_rate": sum(r["min_clearance"] >= 0.0 for r in rows) / n if n else math.nan,
        "within_limits_rate": sum(r["within_limits"] for r in rows) / n if n else math.nan,
    }


def evaluate(method, scenes, world, ctrl: ControllerConfig) -> tuple[dict, object, object]:
    """Run and score a method.

    Returns
    -------
    results : dict
        ``{"summary": {...}, "scenes": [...]}`` as written to ``results.json``.
    rollout : Rollout
    scene_batch : SceneBatch
    """
    ro, sb = run_method(method, scenes, world, ctrl)
    rows = score(ro, sb, world)
    return {"summary": summarize(method.name, rows), "scenes": rows}, ro, sb


def format_table(results: dict) -> str:
    """A plain-text result table: one row per scene and the summary."""
    rows = results["scenes"]
    s = results["summary"]
    lines = [f"{'scene':<16}{'grasp error':>12}{'success':>9}{'min clear (mm)':>16}{'in limits':>11}"]
    for r in rows:
        lines.append(f"{r['name']:<16}{r['grasp_error']:>12.3f}{str(r['success']):>9}"
                     f"{1000 * r['min_clearance']:>16.1f}{str(r['within_limits']):>11}")
    lines.append(f"{s['method']}: {s['scenes']} scenes, grasp error {s['grasp_error_mean']:.3f} +- "
                 f"{s['grasp_error_std']:.3f}, success {s['success_rate']:.2f}, "
                 f"collision-free {s['collision_free_rate']:.2f}")
    return "\n".join(lines)


def write_json(obj, path) -> None:
    """Write JSON atomically (:func:`tric.fileio.atomic_write`)."""
    text = json.dumps(obj, indent=2)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
