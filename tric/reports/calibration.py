"""Calibrate the geometric grasp success against physics: ``python -m tric.reports.calibration``.

Collects final grasps from

* the teacher and trained checkpoints (TRIC, the DPL baselines: ``--checkpoint NAME=RUN_DIR``),
  each run from the home posture by the evaluator on ``--sets`` (default ``validation``,
  ``cylinder_test``, ``obstacle``);
* spoiled grasps: the teacher's final postures plus Gaussian joint noise of ``--noise`` rad
  (0.05, 0.1, 0.2, 0.3), once on every joint and once on the hand's joints only (the arm kept,
  so the palm stays at the object and the fingers are what is wrong), clamped into the limits;

and scores each with the three criteria side by side: the geometric success (grasp error < 0.25,
collision-free with the pad allowance, within limits: :mod:`tric.runs.evaluation`), the MuJoCo hold
test (:mod:`tric.core.physics`) and force closure (Ferrari-Canny epsilon > 0,
:mod:`tric.core.grasp_quality`). Prints (and writes to ``--out``) the rates, the agreement in % and the
confusion tables.

A spoiled grasp has no motion: its clearance is that of the final posture alone.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch


def _rows_of_postures(robot, world, q, sb, phys_cfg):
    """Scores of bare final postures ``q`` (B, 14) in scenes ``sb`` (no motion)."""
    from tric.core.metrics import SUCCESS_THRESHOLD, grasp_error
    from tric.core.physics import assess

    g = grasp_error(robot, q, world.target_sdf(sb))
    d, _, _ = world.clearance(q, sb, jacobian=False)
    clear = d.amin(-1)
    ph = assess(robot, q, sb, phys_cfg)
    out = []
    for i in range(q.shape[0]):
        out.append({"name": sb.names[i], "grasp_error": float(g["grasp_error"][i]),
                    "geometric_success": bool(float(g["grasp_error"][i]) < SUCCESS_THRESHOLD and float(clear[i]) >= 0),
                    "physics_success": bool(ph[i]["physics_success"]), "physics_drift_m": ph[i]["physics_drift_m"],
                    "physics_initial_penetration_m": ph[i]["physics_initial_penetration_m"],
                    "epsilon": ph[i]["epsilon"]})
    return out


def collect(robot, world, ctrl, sets, checkpoints: dict, noise, seed: int = 0, progress=print) -> list[dict]:
    """Every grasp's three verdicts: dicts with ``source``, ``set`` and the scores."""
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.evaluation import evaluate
    from tric.core.physics import PhysicsConfig
    from tric.core.scenes import batch, load_scene_set
    from tric.methods.teacher.controller import TeacherMethod

    pc = PhysicsConfig()
    methods = {"teacher": TeacherMethod(robot)}
    for name, path in checkpoints.items():
        methods[name] = controller_from_checkpoint(path, robot)[0]
    hand = robot.hand_mask()
    rng = np.random.default_rng(seed)
    rows = []
    for set_name in sets:
        scenes = load_scene_set(set_name)
        sb = batch(scenes)
        for name, method in methods.items():
            res, ro, _ = evaluate(method, scenes, world, ctrl, pc)
            rows += [{"source": name, "set": set_name, **r} for r in res["scenes"]]
            progress(f"{set_name:<14} {name:<12} geometric {res['summary']['geometric_success_rate']:.2f} "
                     f"physics {res['summary']['physics_success_rate']:.2f} "
                     f"epsilon>0 {res['summary']['force_closure_rate']:.2f}")
            if name == "teacher":
                q_teacher = ro.q[:, -1]
        for s in noise:
            for which, mask in (("all joints", torch.ones_like(hand)), ("hand joints", hand)):
                eps = torch.as_tensor(rng.normal(0.0, s, tuple(q_teacher.shape)), dtype=q_teacher.dtype) * mask
                q = robot.clamp(q_teacher + eps)
                src = f"spoiled {s:g} rad, {which}"
                rs = _rows_of_postures(robot, world, q, sb, pc)
                rows += [{"source": src, "set": set_name, **r} for r in rs]
                progress(f"{set_name:<14} {src:<28} geometric {np.mean([r['geometric_success'] for r in rs]):.2f} "
                         f"physics {np.mean([r['physics_success'] for r in rs]):.2f}")
    return rows


def _confusion(rows, a: str, b: str) -> dict:
    A = np.array([bool(r[a]) for r in rows])
    B = np.array([bool(r[b]) for r in rows])
    return {"both": int((A & B).sum()), f"{a} only": int((A & ~B).sum()), f"{b} only": int((~A & B).sum()),
            "neither": int((~A & ~B).sum()), "agreement": float((A == B).mean()) if len(rows) else float("nan")}


def tables(rows) -> str:
    """The calibration tables (Markdown)."""
    for r in rows:
        r["force_closure"] = r["epsilon"] > 0
    groups = {}
    for r in rows:
        key = r["source"] if not r["source"].startswith("spoiled") else "spoiled " + r["source"].split(", ")[1]
        groups.setdefault(key, []).append(r)
    groups["all grasps"] = rows
    lines = ["| grasps | n | geometric success | physics hold | epsilon > 0 | agreement geometric-physics | "
             "agreement epsilon-physics | agreement geometric-epsilon |", "|---|---|---|---|---|---|---|---|"]
    for k, rs in groups.items():
        g = np.mean([r["geometric_success"] for r in rs])
        p = np.mean([r["physics_success"] for r in rs])
        e = np.mean([r["force_closure"] for r in rs])
        lines.append(f"| {k} | {len(rs)} | {g:.2f} | {p:.2f} | {e:.2f} | "
                     f"{100 * _confusion(rs, 'geometric_success', 'physics_success')['agreement']:.0f} % | "
                     f"{100 * _confusion(rs, 'force_closure', 'physics_success')['agreement']:.0f} % | "
                     f"{100 * _confusion(rs, 'geometric_success', 'force_closure')['agreement']:.0f} % |")
    lines += ["", "Confusion over all grasps (rows: the criterion, columns: the physics hold):", "",
              "| | holds | drops |", "|---|---|---|"]
    for a, label in (("geometric_success", "geometric success"), ("force_closure", "epsilon > 0")):
        A = np.array([bool(r[a]) for r in rows])
        P = np.array([bool(r["physics_success"]) for r in rows])
        lines.append(f"| {label}: yes | {int((A & P).sum())} | {int((A & ~P).sum())} |")
        lines.append(f"| {label}: no | {int((~A & P).sum())} | {int((~A & ~P).sum())} |")
    fp = [r for r in rows if r["geometric_success"] and not r["physics_success"]]
    fn = [r for r in rows if not r["geometric_success"] and r["physics_success"]]
    pen = lambda r: 1000 * r.get("physics_initial_penetration_m", float("nan"))  # noqa: E731
    lines += ["", f"Geometric success but drops ({len(fp)}): hand geoms start inside the target by "
              + ", ".join(f"{pen(r):.0f}" for r in fp) + " mm; drift "
              + ", ".join(f"{1000 * r['physics_drift_m']:.0f}" for r in fp) + " mm.",
              "", f"Geometric failure but holds ({len(fn)}): grasp errors "
              + ", ".join(f"{r['grasp_error']:.2f}" for r in fn) + "; epsilon "
              + ", ".join(f"{r['epsilon']:.3f}" for r in fn) + "."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import write_json
    from tric.core.robot import Robot
    from tric.core.world import World

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", action="append", default=[], metavar="NAME=RUN_DIR",
                    help="a trained run to include (repeatable), e.g. tric=outputs/DATE/TIME")
    ap.add_argument("--sets", nargs="+", default=["validation", "cylinder_test", "obstacle"])
    ap.add_argument("--noise", nargs="+", type=float, default=[0.05, 0.1, 0.2, 0.3])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("calibration"))
    a = ap.parse_args(argv)
    ck = {}
    for item in a.checkpoint:
        if "=" not in item:
            ap.error(f"--checkpoint wants NAME=RUN_DIR, got {item!r}")
        k, v = item.split("=", 1)
        ck[k] = v
    torch.set_num_threads(1)
    robot = Robot.load()
    world = World(robot)
    rows = collect(robot, world, ControllerConfig(), a.sets, ck, a.noise, a.seed)
    text = tables(rows)
    print(text)
    a.out.mkdir(parents=True, exist_ok=True)
    write_json({"rows": rows}, a.out / "calibration.json")
    (a.out / "calibration.md").write_text(text)
    return rows


if __name__ == "__main__":
    main()
