"""Why a trained TRIC cost does or does not grasp: features kept, f at the right and wrong postures.

    python benchmarks/diagnose_tric.py RUN_DIR [--scene cylinder_train] [--json out.json]
    python benchmarks/diagnose_tric.py RUN_DIR --scene cylinder_train --pace 0.03:200:0.005 0.003:200:0.024

For a checkpoint and a scene set (the training rotations of a cylinder run, the obstacle scenes,
...), with the one evaluator (:func:`tric.runs.evaluation.run_method`):

1. the features that survive the run's preprocessing (names), counted by kind: object-frame
   coordinates ``x|y|z:a@object`` (the only pair features that see the object's orientation),
   norms ``n:``, the object in a hand frame ``*:object@b``, hand-internal pairs, joint angles ``q:``;
2. per scene, f o phi (normalised cost) at the teacher's final posture (for training scenes: the
   demonstration's end) and at the learned controller's final posture, with both grasp errors;
3. the joint-space straight line between the two final postures (21 points): the largest f along
   it above the learned end (a barrier: the learned end is a local minimum of f) and the smallest
   clearance along it (< 0: the collision prior C_prior blocks the direct way);
4. the learned controller started *at the teacher's final posture*: where it ends (grasp error).
   It stays when the teacher's grasp is a (local) minimum of f + C_prior; it leaves when f
   descends away from it (the cost is wrong there).

5. (``--continued``) the learned controller run for one more rollout (``control.steps``) from its own
   final posture: f there and the grasp error (is it still descending, and to where?).

6. (``--pace D2:STEPS:MARGIN ...``) the checkpoint's controller re-run with another Eq. (8) pace
   ``delta2``, horizon ``control.steps`` and finger ``control.contact_margin`` (e.g. ``0.03:200:0.005``,
   the defaults), scored as ``evaluate.py`` does (grasp error, geometric and physics success, the
   fingertips' signed distances): no retraining, so the restart kept is the one the run selected.

Every rollout runs with the run's own ``control`` group (the horizon, the margins; as ``evaluate.py
checkpoint=RUN``), and the learned controller with its model's settings on top (``model.contact_margin``).

Verdict per scene: ``cost wrong`` when f(learned end) < f(teacher end) and the controller leaves
the teacher's grasp; ``local minimum`` when f(teacher end) <= f(learned end) (a lower basin the
controller did not reach); ``ok`` when the learned controller grasps (error < 0.25).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere: tric from this checkout


def feature_kinds(names) -> dict:
    """Counts of the kept feature names by kind (see the module docstring)."""
    kinds = {"x|y|z:a@object": 0, "n:a@object": 0, "*:object@b": 0, "hand-internal": 0, "q: joints": 0}
    for n in names:
        if n.startswith("q:"):
            kinds["q: joints"] += 1
        elif n.endswith("@object"):
            kinds["n:a@object" if n.startswith("n:") else "x|y|z:a@object"] += 1
        elif re.match(r"^[xyzn]:object@", n):
            kinds["*:object@b"] += 1
        else:
            kinds["hand-internal"] += 1
    return kinds


def run_control(run):
    """The controller settings the run was trained and evaluated with (its ``control`` group, as
    ``evaluate.py checkpoint=RUN`` uses them: e.g. ``experiment=cylinder``'s 400 cycles and the
    teacher's finger prior), the defaults for keys its config lacks."""
    import dataclasses

    from tric.core.control import ControllerConfig
    from tric.runs.checkpoint import trained_control
    from tric.runs.settings import controller_config

    return controller_config(trained_control(run, dataclasses.asdict(ControllerConfig()), {}))


def diagnose(run, scene: str, continued: bool = False) -> dict:
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.evaluation import run_method, score
    from tric.core.robot import Robot
    from tric.core.scenes import batch, load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.core.world import World

    robot = Robot.load()
    world = World(robot)
    method, _ = controller_from_checkpoint(run, robot)
    scenes = load_scene_set(scene)
    ctrl = run_control(run)  # the learned controller's own settings on top (run_method: method_control)
    ro_l, sb = run_method(method, scenes, world, ctrl)
    ro_t, _ = run_method(TeacherMethod(robot), scenes, world, ctrl)
    q_l, q_t = ro_l.q[:, -1], ro_t.q[:, -1]
    f_l, f_t = method.value(q_l, sb.target_pose), method.value(q_t, sb.target_pose)
    e_l = [r["grasp_error"] for r in score(ro_l, sb, world)]
    e_t = [r["grasp_error"] for r in score(ro_t, sb, world)]
    # the straight joint-space line between the two ends
    s = torch.linspace(0, 1, 21, dtype=q_l.dtype)
    B, n = q_l.shape
    path = q_l.unsqueeze(1) + s.view(1, -1, 1) * (q_t - q_l).unsqueeze(1)  # (B, 21, n)
    obj = sb.target_pose.repeat_interleave(21, 0)
    f_path = method.value(path.reshape(-1, n), obj).reshape(B, 21)
    owner = torch.arange(B).repeat_interleave(21)
    d, _, _ = world.clearance(path.reshape(-1, n), batch(scenes, dtype=q_l.dtype), owner, jacobian=False)
    clear = d.min(-1).values.reshape(B, 21).min(-1).values
    barrier = (f_path.max(-1).values - torch.maximum(f_path[:, 0], f_path[:, -1]))
    # started at the teacher's grasp
    ro_s, _ = run_method(method, scenes, world, ctrl, home=q_t)
    e_s = [r["grasp_error"] for r in score(ro_s, sb, world)]
    move = (ro_s.q[:, -1] - q_t).norm(dim=-1)
    if continued:
        ro_c, _ = run_method(method, scenes, world, ctrl, home=q_l)
        f_c = method.value(ro_c.q[:, -1], sb.target_pose)
        e_c = [r["grasp_error"] for r in score(ro_c, sb, world)]
    rows = []
    for i, name in enumerate(sb.names):
        if e_l[i] < 0.25:
            verdict = "ok"
        elif float(f_l[i]) < float(f_t[i]):
            verdict = "cost wrong" if e_s[i] >= 0.25 else "cost lower at wrong end; teacher's grasp a local min"
        else:
            verdict = "local minimum"
        rows.append({"scene": name, "f_learned_end": float(f_l[i]), "f_teacher_end": float(f_t[i]),
                     "err_learned": e_l[i], "err_teacher": e_t[i], "barrier": float(barrier[i]),
                     "min_clear_line_mm": 1000 * float(clear[i]), "err_from_teacher_end": e_s[i],
                     "moved_from_teacher_end_rad": float(move[i]), "verdict": verdict})
        if continued:
            rows[-1].update(f_continued_end=float(f_c[i]), err_continued=e_c[i])
    pre = method.pre
    return {"run": str(run), "scene": scene, "features": pre.names, "kinds": feature_kinds(pre.names),
            "dim": pre.dim, "rows": rows}


def pace_scan(run, scene: str, specs) -> list[dict]:
    """Item 6 of the module docstring: one row per ``D2:STEPS:MARGIN`` spec."""
    import dataclasses

    from tric.core.physics import PhysicsConfig
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.core.world import World
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.evaluation import evaluate

    robot = Robot.load()
    world = World(robot)
    method, _ = controller_from_checkpoint(run, robot)
    scenes = load_scene_set(scene)
    base = run_control(run)
    rows = []
    for spec in specs:
        try:
            d2, steps, margin = (float(x) for x in spec.split(":"))
        except ValueError:
            raise SystemExit(f"--pace {spec!r}: expected D2:STEPS:MARGIN, e.g. 0.003:200:0.024") from None
        method.delta2 = d2
        method.contact_margin = margin  # the controller's own prior (a model.contact_margin of the checkpoint too)
        ctrl = dataclasses.replace(base, steps=int(steps), contact_margin=margin)
        res, _, _ = evaluate(method, scenes, world, ctrl, physics=PhysicsConfig(), success_criterion="both")
        sc = res["scenes"]
        rows.append({"delta2": d2, "steps": int(steps), "contact_margin": margin,
                     "grasp_error_mean": res["summary"]["grasp_error_mean"],
                     "success": sum(r["success"] for r in sc), "geometric": sum(r["geometric_success"] for r in sc),
                     "scenes": len(sc), "errors": [r["grasp_error"] for r in sc],
                     "tip_mm_mean": [sum(r["tip_distance_mm"][k] for r in sc) / len(sc) for k in range(len(sc[0]["tip_distance_mm"]))]})
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--scene", default="cylinder_train")
    ap.add_argument("--json", default=None)
    ap.add_argument("--names", action="store_true", help="print the kept feature names")
    ap.add_argument("--continued", action="store_true", help="also run the learned controller on from its end")
    ap.add_argument("--pace", nargs="+", default=None, metavar="D2:STEPS:MARGIN",
                    help="only re-run the controller with these delta2, control.steps, control.contact_margin")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.pace:
        rows = pace_scan(args.run, args.scene, args.pace)
        for r in rows:
            print(f"delta2 {r['delta2']:g}  steps {r['steps']}  contact_margin {r['contact_margin']:g}:  grasp error "
                  f"{r['grasp_error_mean']:.3f}, success {r['success']}/{r['scenes']} (geometric {r['geometric']}), "
                  f"mean fingertip distance (mm) " + ", ".join(f"{x:+.1f}" for x in r["tip_mm_mean"]))
        if args.json:
            from tric.runs.evaluation import write_json

            write_json({"run": str(args.run), "scene": args.scene, "pace": rows}, args.json)
        return
    out = diagnose(args.run, args.scene, args.continued)
    print(f"{out['dim']} features kept: {out['kinds']}")
    if args.names:
        print(" ".join(out["features"]))
    hdr = ["scene", "f_learned_end", "f_teacher_end", "err_learned", "err_teacher", "barrier", "min_clear_line_mm",
           "err_from_teacher_end"] + (["f_continued_end", "err_continued"] if args.continued else []) + ["verdict"]
    print("  ".join(f"{h:>14}" for h in hdr))
    for r in out["rows"]:
        print("  ".join(f"{r[h]:>14.3f}" if isinstance(r[h], float) else f"{str(r[h]):>14}" for h in hdr))
    v = [r["verdict"] for r in out["rows"]]
    print({k: v.count(k) for k in sorted(set(v))})
    if args.json:
        from tric.runs.evaluation import write_json

        write_json(out, args.json)


if __name__ == "__main__":
    main()
