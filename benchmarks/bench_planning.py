"""Planning time of the global planner (tric.runs.planning) per clutter scene, on one core.

    python benchmarks/bench_planning.py [--checkpoint RUN_DIR] [--scenes clutter] [--checker torch] [--json out.json]

For each scene of the set: the goal postures (batched descents of the method's cost) and the
OMPL search with simplification, as ``planner=ompl`` runs them (``conf/planner/ompl.yaml``),
without the execution rollout. Prints per scene the CPU seconds of this process (one thread:
the figure that the load of other processes on a shared machine changes least) split into
goals and path, the wall seconds, and the medians; the target is a median of at most 5 s per
scene. The method is the teacher, or a trained run with ``--checkpoint``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=None, help="a training run directory (default: the teacher)")
    ap.add_argument("--scenes", default="clutter")
    ap.add_argument("--json", default=None)
    ap.add_argument("--checker", default=None, choices=("mujoco", "torch"),
                    help="the validity backend (default: conf/planner/ompl.yaml's); torch is the reference")
    ap.add_argument("--validity", action="store_true",
                    help="only time one validity check (StateChecker.valid) of 1 and of 20 states per scene, "
                         "with each checker backend")
    args = ap.parse_args()

    import torch

    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.core.control import ControllerConfig
    from tric.runs.planning import PlannerConfig, plan_scene
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod, home_posture
    from tric.core.world import World

    torch.set_num_threads(1)
    robot = Robot.load()
    world = World(robot)
    ctrl = ControllerConfig()
    if args.checkpoint is not None:  # the controller the run was trained and selected with, as evaluate.py takes it
        from tric.runs.checkpoint import trained_control

        ctrl = ControllerConfig.from_dict(trained_control(args.checkpoint, dataclasses.asdict(ctrl), {}))
    cfg = PlannerConfig.shipped("ompl")
    if args.checker is not None:
        cfg = dataclasses.replace(cfg, checker=args.checker)
    method = TeacherMethod(robot) if args.checkpoint is None else controller_from_checkpoint(args.checkpoint, robot)[0]
    print(f"load average before: {os.getloadavg()[0]:.2f}; method {method.name}; contact_margin {ctrl.contact_margin}; {cfg.algorithm}, "
          f"time limit {cfg.time_limit} CPU s, {cfg.starts} starts, checker {cfg.checker}", flush=True)
    if args.validity:
        _validity(robot, world, ctrl, cfg, load_scene_set(args.scenes))
        return
    rows = []
    for s in load_scene_set(args.scenes):
        t0 = time.perf_counter()
        p = plan_scene(method, s, world, ctrl, cfg, home_posture())
        wall = time.perf_counter() - t0
        rows.append({"scene": s.name, "found": p.path is not None, "cpu_s": p.cpu_seconds, "goal_cpu_s": p.goal_cpu_seconds,
                     "path_cpu_s": p.cpu_seconds - p.goal_cpu_seconds, "wall_s": wall, "reason": p.reason})
        r = rows[-1]
        print(f"{s.name:<12} found {str(r['found']):<6} cpu {r['cpu_s']:6.2f} s (goals {r['goal_cpu_s']:5.2f}, "
              f"path {r['path_cpu_s']:5.2f})  wall {wall:6.2f} s  {p.reason[:60]}", flush=True)
    med = {k: statistics.median(r[k] for r in rows) for k in ("cpu_s", "goal_cpu_s", "path_cpu_s", "wall_s")}
    print(f"median per scene: cpu {med['cpu_s']:.2f} s (goals {med['goal_cpu_s']:.2f}, path {med['path_cpu_s']:.2f}), "
          f"wall {med['wall_s']:.2f} s; target <= 5 s: {'pass' if med['cpu_s'] <= 5.0 else 'fail'}; "
          f"paths {sum(r['found'] for r in rows)}/{len(rows)}; load average after: {os.getloadavg()[0]:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "median": med, "method": method.name, "checker": cfg.checker}, f, indent=2)


def _validity(robot, world, ctrl, cfg, scenes, reps: int = 50):
    """Median ms of one :meth:`StateChecker.valid` call on 1 and on 20 random states, per scene and over all."""
    import torch

    from tric.runs.planning import StateChecker

    from tric.runs.planning import CHECKERS

    for backend in CHECKERS:
        gen = torch.Generator().manual_seed(0)  # the same states for each backend
        times = {1: [], 20: []}
        for s in scenes:
            checker = StateChecker(world, s, ctrl, cfg.margin_fraction, dtype=torch.float32, backend=backend)
            for B in times:
                q = robot.lower + torch.rand(B, robot.dof, generator=gen, dtype=torch.float64) * (robot.upper - robot.lower)
                checker.valid(q)  # warm-up (the scene laid out for B, or built in MuJoCo)
                t = []
                for _ in range(reps):
                    t0 = time.perf_counter()
                    checker.valid(q)
                    t.append(time.perf_counter() - t0)
                times[B].append(statistics.median(t) * 1e3)
        for B, v in times.items():
            print(f"{backend:>6}: validity check of {B} state(s): median {statistics.median(v):.3f} ms over "
                  f"{len(scenes)} scenes (per-scene medians {min(v):.3f}-{max(v):.3f} ms)", flush=True)


if __name__ == "__main__":
    main()
