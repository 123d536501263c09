"""Pictures of one clutter scene's motion: the local controller and the planner, for a method.

    python benchmarks/clutter_motion.py [--checkpoint RUN_DIR] [--scene clutter_1] --out DIR

Writes ``DIR/<method>_<scene>_local.png`` (the controller from home, as ``planner=none``) and
``DIR/<method>_<scene>_ompl.png`` (``planner=ompl``: the tracked path, then the method's own
closing), each the ghosted postures with the palm-centre path (:func:`tric.viz.render.trajectory_figure`),
and prints the two grasp errors.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=None, help="a training run directory (default: the teacher)")
    ap.add_argument("--scene", default="clutter_1")
    ap.add_argument("--scenes", default="clutter")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    import torch

    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import run_method, score
    from tric.runs.planning import PlannerConfig, run_planned
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.viz.render import trajectory_figure
    from tric.core.world import World

    torch.set_num_threads(1)
    robot = Robot.load()
    world = World(robot)
    ctrl = ControllerConfig()
    cfg = PlannerConfig.shipped("ompl")
    method = TeacherMethod(robot) if args.checkpoint is None else controller_from_checkpoint(args.checkpoint, robot)[0]
    scene = [s for s in load_scene_set(args.scenes) if s.name == args.scene]
    if not scene:
        raise SystemExit(f"no scene {args.scene!r} in {args.scenes}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ro, sb = run_method(method, scene, world, ctrl)
    e = score(ro, sb, world)[0]["grasp_error"]
    trajectory_figure(robot, ro.q[0], scene[0], title=f"{method.name}, local: grasp error {e:.2f}",
                      path=out / f"{method.name}_{args.scene}_local.png")
    ro, sb, plans = run_planned(method, scene, world, ctrl, cfg)
    e2 = score(ro, sb, world)[0]["grasp_error"]
    trajectory_figure(robot, ro.q[0], scene[0], title=f"{method.name} + OMPL: grasp error {e2:.2f} ({plans[0].reason})",
                      path=out / f"{method.name}_{args.scene}_ompl.png")
    print(f"{method.name} {args.scene}: local {e:.3f}, planner {e2:.3f} ({plans[0].reason})")


if __name__ == "__main__":
    main()
