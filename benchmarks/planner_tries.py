"""How reliably OMPL algorithms reach a method's pre-grasps in one scene, with and without the hand's hull.

    python benchmarks/planner_tries.py --checkpoint RUN_DIR --scenes clutter_dev --index 7 \
        --algorithms RRTConnect,LBKPIECE1 --hand-space hull,limits --tries 2 --limit 10

The goal postures come from ``planner=ompl``'s settings (``conf/planner/ompl.yaml``) once; then for
each algorithm, hand space and try (OMPL's RNG seeded ``1 + try``) one search from home to all of
the candidate pre-grasps, as :func:`tric.runs.planning.plan_scene` runs it. Prints whether a path
was found, the CPU seconds of the search (one core, this process) and the states checked.
"""

from __future__ import annotations

import argparse
import dataclasses
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=None, help="a training run directory (default: the teacher)")
    ap.add_argument("--scenes", default="clutter_dev")
    ap.add_argument("--index", type=int, required=True)
    ap.add_argument("--algorithms", default="RRTConnect,LBKPIECE1")
    ap.add_argument("--hand-space", default="hull")
    ap.add_argument("--tries", type=int, default=2)
    ap.add_argument("--limit", type=float, default=10.0, help="CPU s per search")
    args = ap.parse_args()

    import torch
    from ompl import util as ou

    from tric.core.control import ControllerConfig
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.core.world import World
    from tric.methods.teacher.controller import TeacherMethod, home_posture
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.planning import JointPlanner, PlannerConfig, StateChecker, goal_postures, search_bounds

    torch.set_num_threads(1)
    robot = Robot.load()
    world, ctrl, cfg = World(robot), ControllerConfig(), PlannerConfig.shipped("ompl")
    method = TeacherMethod(robot) if args.checkpoint is None else controller_from_checkpoint(args.checkpoint, robot)[0]
    scene = load_scene_set(args.scenes)[args.index]
    checker = StateChecker(world, scene, ctrl, cfg.margin_fraction, dtype=torch.float32)
    q_pre = goal_postures(method, scene, world, ctrl, cfg, checker).candidates()[0]
    q0 = home_posture(torch.float64, robot=robot)
    print(f"{scene.name}: {q_pre.shape[0]} candidate pre-grasps; method {method.name}", flush=True)
    for alg in args.algorithms.split(","):
        for hand in args.hand_space.split(","):
            for k in range(args.tries):
                ou.RNG.setSeed(1 + k)
                c = dataclasses.replace(cfg, algorithm=alg, hand_space=hand)
                jp = JointPlanner(checker, c, *search_bounds(robot, q0, q_pre, c))
                c0, n0 = time.process_time(), checker.states
                path, reason, _ = jp.plan(q0, q_pre, args.limit)
                print(f"{alg:<11} hand {hand:<6} try {k}: {reason:<50} cpu {time.process_time() - c0:5.2f} s, "
                      f"{checker.states - n0} states", flush=True)


if __name__ == "__main__":
    main()
