"""Time the physics figures of the evaluator: the MuJoCo hold test and the epsilon quality.

    python benchmarks/bench_physics.py [--runs 5] [--set validation]

Rows (median of --runs after one warm-up): the hold test of the teacher's final postures on the
scene set (15 scenes for validation; target <= 15 s, issue 12), epsilon alone, and the honest
penetration over the whole motion. The teacher's rollout is computed once, outside the timings.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch


def _median(fn, runs):
    fn()
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), min(ts), max(ts)


def main(argv=None):
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import motion_penetration, run_method
    from tric.core.physics import PhysicsConfig, assess
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.core.world import World

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--set", default="validation")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    robot = Robot.load()
    world = World(robot)
    ro, sb = run_method(TeacherMethod(robot), load_scene_set(a.set), world, ControllerConfig())
    q = robot.clamp(ro.q[:, -1])
    n = len(sb)
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    rows = [
        (f"hold test + epsilon, {n} scenes ({a.set}), teacher's grasps",
         _median(lambda: assess(robot, q, sb, PhysicsConfig()), a.runs), 15.0),
        (f"epsilon only (eval.physics=false), {n} scenes", _median(lambda: assess(robot, q, sb, physics=False), a.runs),
         None),
        (f"max_penetration_m over the motion, {n} x {ro.q.shape[1]} postures",
         _median(lambda: motion_penetration(ro.q, sb, world), a.runs), None),
    ]
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print("| task | median s | runs s | target s | |")
    print("|---|---:|---|---:|---|")
    for name, (med, lo, hi), target in rows:
        verdict = "" if target is None else ("pass" if med <= target else "fail")
        print(f"| {name} | {med:.2f} | {lo:.2f}-{hi:.2f} | {'' if target is None else target:} | {verdict} |")


if __name__ == "__main__":
    main()
