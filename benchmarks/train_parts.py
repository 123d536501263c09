"""The parts of ``python train.py`` outside the control cycle and the L-BFGS fits that session 22 changed, each
against what it replaced, alternating in one process (or in fresh processes for the imports), one torch thread:

* the teacher's 27 grid demonstrations of the default data set, scored (what the build did) and unscored
  (``teacher_demonstrations(scored=False)``, what it does), and whether the motions are the same bits;
* the FK of a 16,384-row chunk of the noisy samples' collision check: pytorch-kinematics' ``_fk_impl``
  (``Robot.forward_kinematics``, what ``RobotCollisionModel.clear`` took) and ``LevelFK`` (``Robot.kinematics``,
  what it takes), and whether the poses are the same bits; and the whole check of that chunk as it is;
* one ``torch.broadcast_shapes`` call and one ``tric.core.geometry._util.broadcast_shape`` call, and, in a fresh
  process after a World is built, the first ``torch.broadcast_shapes`` call (its sympy import);
* in fresh processes: the preprocessing's fit on 64,800 + 1,107 rows of 224 random features followed by
  ``import torch._dynamo`` (what the first L-BFGS optimiser did), against the same with the import started on a
  thread before the fit (``tric.runs.fitting``).

Usage::

    python benchmarks/train_parts.py [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys

from timing import alternating_medians  # benchmarks/timing.py, beside this script

_PREPROCESS_THEN_DYNAMO = r"""
import sys, threading, time, torch
torch.set_num_threads(1)
from tric.core.allocator import tune; tune()
from tric.core.features import FeaturePreprocessor
y = torch.rand(65907, 224, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
t = time.perf_counter()
if sys.argv[1] == "thread":
    threading.Thread(target=__import__, args=("torch._dynamo",), daemon=True).start()
FeaturePreprocessor.fit(y, [f"f{i}" for i in range(224)], 0.98)
import torch._dynamo
print(time.perf_counter() - t)
"""

_FIRST_BROADCAST = r"""
import time, torch
from tric.core.robot import Robot
from tric.core.world import World
t = time.perf_counter(); World(Robot.load()); built = time.perf_counter() - t
t = time.perf_counter(); torch.broadcast_shapes((2, 1), (1, 3)); print(built, time.perf_counter() - t)
"""


def _subprocess_seconds(code: str, *args: str) -> list[float]:
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True).stdout
    return [float(v) for v in out.split()]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from hydra import compose, initialize_config_dir

    from tric.core.allocator import tune
    from tric.core.geometry._util import broadcast_shape
    from tric.core.paths import conf_dir
    from tric.runs.settings import as_settings
    from tric.runs.setup import setup
    from tric.runs.training_data import data_spec, demo_control, teacher_demonstrations, valid_sample_fn

    tune()  # as every job (tric.runs.guard.main_guard)
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        s = as_settings(compose("config"), "train")
    robot, world = setup(s)
    scenes = data_spec(s, robot)[1]
    ctrl = demo_control(s)
    rows = []

    def teacher(scored):
        return lambda: teacher_demonstrations(robot, world, scenes, s.teacher, ctrl, scored=scored)

    teacher(False)()  # warm up (the trace's recording, the physics models' first build)
    same = torch.equal(teacher(True)()[0], teacher(False)()[0])
    m = alternating_medians({"scored": teacher(True), "unscored": teacher(False)}, args.runs)
    rows += [(f"teacher, {len(scenes)} demonstrations, scored (before)", m["scored"], ""),
             (f"teacher, {len(scenes)} demonstrations, unscored (now)", m["unscored"], f"same motions: {same}")]

    g = torch.Generator().manual_seed(0)
    q = (robot.lower + (robot.upper - robot.lower) * torch.rand(16384, robot.dof, generator=g, dtype=torch.float64))
    q32 = q.to(torch.float32)
    same = torch.equal(robot.forward_kinematics(q32), robot.kinematics(q32, axes=False).T)
    m = alternating_medians({"library": lambda: robot.forward_kinematics(q32),
                             "level": lambda: robot.kinematics(q32, axes=False).T}, args.runs)
    valid = valid_sample_fn(robot, world, scenes)
    owner = torch.arange(16384) % len(scenes)
    check = alternating_medians({"check": lambda: valid(q, owner)}, args.runs)["check"]
    rows += [("FK of 16,384 rows, float32: pytorch-kinematics (before)", m["library"], ""),
             ("FK of 16,384 rows, float32: LevelFK (now)", m["level"], f"same poses: {same}"),
             ("the collision check of those rows, as it is now", check, "")]

    shapes = ((5, 1, 3), (4, 1), (3,))
    n = 2000
    m = alternating_medians({"torch": lambda: [torch.broadcast_shapes(*shapes) for _ in range(n)],
                             "numpy": lambda: [broadcast_shape(*shapes) for _ in range(n)]}, args.runs)
    built, first = zip(*(_subprocess_seconds(_FIRST_BROADCAST) for _ in range(args.runs)))
    rows += [("one torch.broadcast_shapes call (before)", m["torch"] / n, ""),
             ("one broadcast_shape call (now)", m["numpy"] / n,
              f"same shape: {broadcast_shape(*shapes) == tuple(torch.broadcast_shapes(*shapes))}"),
             ("fresh process: World(Robot.load()) (now)", statistics.median(built), ""),
             ("  then a first torch.broadcast_shapes call (its sympy import)", statistics.median(first), "")]

    after, beside = [], []
    for _ in range(args.runs):
        after += _subprocess_seconds(_PREPROCESS_THEN_DYNAMO, "after")
        beside += _subprocess_seconds(_PREPROCESS_THEN_DYNAMO, "thread")
    rows += [("fresh process: preprocessing fit, then import torch._dynamo (before)", statistics.median(after), ""),
             ("fresh process: the import on a thread beside the fit (now)", statistics.median(beside), "")]

    print(f"median of {args.runs} runs, 1 torch thread")
    print(f"{'part':72s} {'median s':>10s}")
    for name, sec, note in rows:
        print(f"{name:72s} {sec:10.4g}  {note}")


if __name__ == "__main__":
    main()
