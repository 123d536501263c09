"""The one evaluator: every method is run and scored by the same code on the same scenes.

A *method* is anything with ``name`` and ``tasks_for(scene_batch, world) -> tasks_fn`` (the
teacher, TRIC's learned cost, a DPL policy). :func:`run_method` drives it from the home posture
through :func:`tric.core.control.rollout`; :func:`score` turns the motion into the per-scene results:

* ``grasp_error`` of the final posture (:mod:`tric.core.metrics`);
* ``clearance_with_pad_allowance_m`` (``min_clearance`` before): the smallest signed distance
  over the whole motion, robot vs. table, obstacles and itself, palm and arm vs. the target,
  and finger capsules vs. the target *plus* the pad allowance (:class:`tric.core.world.World`: up to
  3 cm of finger indentation counts as contact). The controller's safety layer keeps it >= 0,
  so it is no evidence of anything (summary ``collision_free_with_pad_allowance_rate``);
* ``max_penetration_m``: the honest figure, the deepest penetration over the whole motion of
  any robot capsule into the target or the obstacles, no allowance (the capsules reach 6-7 mm
  past the pads, so a pad resting on the surface reads about that much); split in
  ``penetration_m`` (target, obstacles, table);
* ``safety_interventions``: how many control cycles the safety layer clamped, cut or replaced
  (:attr:`tric.core.control.Rollout.safety`);
* ``within_limits``: every joint inside its limits at every cycle (guaranteed by the clamp);
* ``epsilon``: the Ferrari-Canny quality of the final posture (:mod:`tric.core.grasp_quality`);
* with ``physics``: ``physics_success`` and ``physics_drift_m``, the MuJoCo hold test
  (:mod:`tric.core.physics`);
* ``geometric_success``: grasp error below 0.25, collision-free with the pad allowance and
  within limits; ``success`` is ``geometric_success``, or with ``success_criterion="physics"``
  the physics hold (and within limits), or with ``"both"`` both.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import torch

from tric.core.control import ControllerConfig, rollout
from tric.core.fileio import atomic_write
from tric.core.metrics import SUCCESS_THRESHOLD, grasp_error
from tric.core.scenes import batch
from tric.methods.base import method_control, traceable
from tric.methods.teacher.controller import home_posture


def run_method(method, scenes, world, ctrl: ControllerConfig, dtype=torch.float64, home=None):
    """Roll a method out on scenes (one batch).

    Parameters
    ----------
    method : object with ``tasks_for(sb, world)``
    scenes : list of Scene
    world : tric.core.world.World
    ctrl : ControllerConfig
        The run's controller settings; a method with its own (``control_for``, e.g. a learned
        controller's finger prior, ``model.contact_margin``) runs with those instead
        (:func:`tric.methods.base.method_control`).
    home : (dof,) or (len(scenes), dof) tensor, optional
        Start posture, one for all scenes or one per scene (default
        :func:`tric.methods.teacher.controller.home_posture`).

    Returns
    -------
    Rollout, SceneBatch
    """
    sb = batch(scenes, dtype=dtype)
    q0 = (home_posture(dtype, robot=world.robot) if home is None else home.to(dtype)).expand(len(sb), -1).clone()
    merit = method.merit_for(sb, world) if hasattr(method, "merit_for") else None
    ctrl = method_control(method, ctrl)
    ro = rollout(method.tasks_for(sb, world), q0, world.robot, world.clearance_fn(sb), ctrl, merit,
                 trace=traceable(method))
    return ro, sb


SUCCESS_CRITERIA = ("geometric", "physics", "both")


def motion_penetration(q: torch.Tensor, sb, world, chunk: int = 2048) -> dict:
    """(B,) deepest capsule penetrations over every cycle of motions ``q`` (B, T, n): :meth:`tric.core.world.World.penetration`."""
    B, T, n = q.shape
    flat = q.reshape(B * T, n)
    index = torch.arange(B, device=q.device).repeat_interleave(T)
    parts = [world.penetration(flat[a:a + chunk], sb, index[a:a + chunk]) for a in range(0, B * T, chunk)]
    return {k: torch.cat([p[k] for p in parts]).reshape(B, T).amax(1) for k in parts[0]}


def score(ro, sb, world, physics=None, success_criterion: str = "geometric", on_labels=None) -> list[dict]:
    """Per-scene results of a rollout (see the module docstring).

    Parameters
    ----------
    physics : tric.core.physics.PhysicsConfig or None
        Run the MuJoCo hold test (None: only the epsilon quality).
    success_criterion : ``"geometric"``, ``"physics"`` or ``"both"``
    on_labels : callable, optional
        Called with the rows' ``name``, ``grasp_error`` and ``success`` (dicts of the three keys, the values the
        results get) as soon as they are known, before the motion's penetration is computed: the run starts its
        grasp pictures there (:meth:`tric.runs.tblog.RunLogger.start_grasp_pictures`).
    """
    from tric.core import physics as ph

    if success_criterion not in SUCCESS_CRITERIA:
        raise ValueError(f"success_criterion must be one of {SUCCESS_CRITERIA}, got {success_criterion!r}")
    if success_criterion != "geometric" and physics is None:
        raise ValueError(f"success_criterion={success_criterion!r} needs the physics hold test (physics=true)")
    robot = world.robot
    g = grasp_error(robot, ro.q[:, -1], world.target_sdf(sb))
    lo, hi = robot.lower.to(ro.q), robot.upper.to(ro.q)
    within = ((ro.q >= lo - 1e-9) & (ro.q <= hi + 1e-9)).all(-1).all(-1)
    min_clear = ro.min_clearance.min(-1).values
    # clamp the final posture into the limits for the physics (the safety clamp keeps it there; 1e-9 tolerance)
    qf = torch.minimum(torch.maximum(ro.q[:, -1], lo), hi)
    phys = ph.assess(robot, qf, sb, physics or ph.PhysicsConfig(), physics=physics is not None)
    geometric, success = [], []
    for i in range(len(sb.names)):
        geometric.append(bool(float(g["grasp_error"][i]) < SUCCESS_THRESHOLD and float(min_clear[i]) >= 0.0
                              and bool(within[i])))
        if success_criterion == "physics":
            success.append(bool(phys[i]["physics_success"] and bool(within[i])))
        elif success_criterion == "both":
            success.append(bool(phys[i]["physics_success"] and geometric[i]))
        else:
            success.append(geometric[i])
    if on_labels is not None:
        on_labels([{"name": name, "grasp_error": float(g["grasp_error"][i]), "success": success[i]}
                   for i, name in enumerate(sb.names)])
    pen = motion_penetration(ro.q, sb, world)
    safety = ro.safety.sum(-1) if ro.safety is not None else None
    out = []
    for i, name in enumerate(sb.names):
        err = float(g["grasp_error"][i])
        clear = float(min_clear[i])
        ok_lim = bool(within[i])
        row = {
            "name": name,
            "grasp_error": err,
            "success": success[i],
            "geometric_success": geometric[i],
            "clearance_with_pad_allowance_m": clear,
            "max_penetration_m": float(max(pen["target"][i], pen["obstacles"][i])),
            "penetration_m": {k: float(v[i]) for k, v in pen.items()},
            "safety_interventions": int(safety[i]) if safety is not None else None,
            "within_limits": ok_lim,
            "epsilon": phys[i]["epsilon"],
            "finger_contacts": phys[i]["contacts"],
            "tip_distance_mm": [float(v) * 1000.0 for v in g["tip_sdf"][i]],
            "terms": {k: float(g[k][i]) for k in ("surface", "alignment", "opposition")},
        }
        if physics is not None:
            row["physics_success"] = bool(phys[i]["physics_success"])
            row["physics_drift_m"] = float(phys[i]["physics_drift_m"])
            row["physics_initial_penetration_m"] = float(phys[i]["physics_initial_penetration_m"])
        out.append(row)
    return out


def clearance_with_allowance(row: dict) -> float:
    """A scene row's allowance-based clearance, from this version's results or an older one (``min_clearance``)."""
    return row["clearance_with_pad_allowance_m"] if "clearance_with_pad_allowance_m" in row else row["min_clearance"]


def collision_free_with_allowance_rate(summary: dict) -> float:
    """A summary's allowance-based collision-free rate, from this version's results or an older one."""
    key = "collision_free_with_pad_allowance_rate"
    return summary[key] if key in summary else summary["collision_free_rate"]


def summarize(method_name: str, rows: list[dict]) -> dict:
    """The ``summary`` block of ``results.json``."""
    errs = torch.tensor([r["grasp_error"] for r in rows], dtype=torch.float64)
    n = len(rows)
    s = {
        "method": method_name,
        "scenes": n,
        "grasp_error_mean": float(errs.mean()) if n else math.nan,
        "grasp_error_std": float(errs.std(unbiased=False)) if n else math.nan,
        "success_rate": sum(r["success"] for r in rows) / n if n else math.nan,
        "geometric_success_rate": sum(r.get("geometric_success", r["success"]) for r in rows) / n if n else math.nan,
        "collision_free_with_pad_allowance_rate": sum(clearance_with_allowance(r) >= 0.0 for r in rows) / n
        if n else math.nan,
        "within_limits_rate": sum(r["within_limits"] for r in rows) / n if n else math.nan,
    }
    if n and all("max_penetration_m" in r for r in rows):
        s["max_penetration_mean_m"] = statistics.fmean(r["max_penetration_m"] for r in rows)
        s["max_penetration_max_m"] = max(r["max_penetration_m"] for r in rows)
    if n and all(r.get("safety_interventions") is not None for r in rows):
        s["safety_interventions_mean"] = statistics.fmean(r["safety_interventions"] for r in rows)
    if n and all("epsilon" in r for r in rows):
        s["epsilon_mean"] = statistics.fmean(r["epsilon"] for r in rows)
        s["force_closure_rate"] = sum(r["epsilon"] > 0 for r in rows) / n
    if n and all("physics_success" in r for r in rows):
        s["physics_success_rate"] = sum(r["physics_success"] for r in rows) / n
        s["physics_drift_mean_m"] = statistics.fmean(r["physics_drift_m"] for r in rows)
    return s


def evaluate(method, scenes, world, ctrl: ControllerConfig, physics=None,
             success_criterion: str = "geometric", home=None, on_labels=None) -> tuple[dict, object, object]:
    """Run and score a method (``physics``, ``success_criterion``: :func:`score`; ``home``: :func:`run_method`;
    ``on_labels(ro, sb, rows)``: :func:`score`'s ``on_labels`` with the rollout and its scene batch).

    Returns
    -------
    results : dict
        ``{"summary": {...}, "scenes": [...]}`` as written to ``results.json``.
    rollout : Rollout
    scene_batch : SceneBatch
    """
    ro, sb = run_method(method, scenes, world, ctrl, home=home)
    labels = None if on_labels is None else (lambda rows: on_labels(ro, sb, rows))
    rows = score(ro, sb, world, physics, success_criterion, labels)
    return {"summary": summarize(method.name, rows), "scenes": rows}, ro, sb


def format_table(results: dict) -> str:
    """A plain-text result table: one row per scene and the summary."""
    rows = results["scenes"]
    s = results["summary"]
    lines = [f"{'scene':<16}{'grasp error':>12}{'success':>9}{'clear+allow (mm)':>18}{'penetr. (mm)':>14}"
             f"{'safety':>8}{'epsilon':>9}{'holds':>7}{'drift (mm)':>12}{'in limits':>11}"]
    for r in rows:
        pen = r.get("max_penetration_m")
        saf = r.get("safety_interventions")
        pen_s = "" if pen is None else f"{1000 * pen:.1f}"
        saf_s = "" if saf is None else str(saf)
        eps_s = f"{r['epsilon']:.3f}" if "epsilon" in r else ""
        drift_s = f"{1000 * r['physics_drift_m']:.1f}" if "physics_drift_m" in r else "-"
        lines.append(f"{r['name']:<16}{r['grasp_error']:>12.3f}{str(r['success']):>9}"
                     f"{1000 * clearance_with_allowance(r):>18.1f}{pen_s:>14}{saf_s:>8}{eps_s:>9}"
                     f"{str(r.get('physics_success', '-')):>7}{drift_s:>12}{str(r['within_limits']):>11}")
    line = (f"{s['method']}: {s['scenes']} scenes, grasp error {s['grasp_error_mean']:.3f} +- "
            f"{s['grasp_error_std']:.3f}, success {s['success_rate']:.2f}, "
            f"collision-free (with pad allowance) {collision_free_with_allowance_rate(s):.2f}")
    if "physics_success_rate" in s:
        line += f", physics hold {s['physics_success_rate']:.2f}"
    if "epsilon_mean" in s:
        line += f", epsilon {s['epsilon_mean']:.3f}"
    if "max_penetration_mean_m" in s:
        line += f", max penetration {1000 * s['max_penetration_mean_m']:.1f} mm"
    lines.append(line)
    return "\n".join(lines)


def write_json(obj, path) -> None:
    """Write JSON atomically (:func:`tric.core.fileio.atomic_write`)."""
    text = json.dumps(obj, indent=2)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
