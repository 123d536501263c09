"""LevelFK's two layouts against each other, alternating in one process, one torch thread (session 23):

* per robot (the bundled one, the Panda) and batch size: ``LevelFK._batch_first`` (one ``bmm`` of (rows, 4, 4)
  matrices per level of the frame tree, what every batch took before session 23) and ``LevelFK._batch_last``
  (the same products as whole-row operations over (frames, 3, 4, B) poses), eager and as a traced cycle replays
  them (``torch.jit.trace`` with ``tric.core.cycle_trace``'s passes, graph optimisations off); whether both give
  pytorch-kinematics' poses bit for bit (``torch.equal``) and the same signs of zeros. ``BATCH_LAST_MIN`` is
  where the traced times cross;
* the learned controller's traced cycle (``tests/data/cycle_tric.pt``) on 15 validation scenes, recorded once
  with each layout for the merit's 120 candidates and replayed alternately at the same kinematics, and whether
  both recordings give the same cycle outputs bit for bit.

Usage::

    python benchmarks/fk_layouts.py [--runs 7] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from anywhere: tric from this checkout

BATCHES = (1, 8, 16, 32, 48, 64, 120, 240, 1000)


def _traced(fn, q):
    """``fn`` recorded as a cycle's pieces are (``tric.core.cycle_trace``: shapes fixed, the same passes)."""
    import torch

    from tric.core.cycle_trace import _PASSES, _fix_shapes

    def f(x):
        return fn(x)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = torch.jit.trace(f, (q,), check_trace=False)
    _fix_shapes(g.graph)
    for name in _PASSES:
        getattr(torch._C, name)(g.graph)

    def replay(x):
        with torch.jit.optimized_execution(False):
            return g(x)
    return replay


def _alternate(fns: dict, runs: int, reps: int) -> dict:
    """Median seconds per call of each function, the functions taking turns within every run."""
    out = {k: [] for k in fns}
    for _ in range(runs):
        for k, fn in fns.items():
            fn()
            t = time.perf_counter()
            for _ in range(reps):
                fn()
            out[k].append((time.perf_counter() - t) / reps)
    return {k: statistics.median(v) for k, v in out.items()}


def fk_rows(runs: int, batches=BATCHES) -> list:
    import torch

    from tric.core.kinematics import LevelFK
    from tric.core.robot import Robot

    rows = []
    for name in ("lwa3_sdh", "panda"):
        robot = Robot.load(description=name)
        fk = LevelFK(robot, torch.float64)
        g = torch.Generator().manual_seed(0)
        for B in batches:
            q = robot.lower + (robot.upper - robot.lower) * torch.rand(B, robot.dof, generator=g, dtype=torch.float64)
            with torch.inference_mode():
                ref = robot.forward_kinematics(q)
                first, last = fk._batch_first(q), fk._batch_last(q)
                same = (torch.equal(first, ref) and torch.equal(last, ref)
                        and torch.equal(torch.signbit(first), torch.signbit(last)))
                reps = max(3, 20000 // (B + 50))
                eager = _alternate({"first": lambda: fk._batch_first(q), "last": lambda: fk._batch_last(q)}, runs, reps)
                tf, tl = _traced(fk._batch_first, q), _traced(fk._batch_last, q)
                same = same and torch.equal(tf(q), ref) and torch.equal(tl(q), ref)
                traced = _alternate({"first": lambda: tf(q), "last": lambda: tl(q)}, runs, reps)
            rows.append({"robot": name, "batch": B, "eager_first_s": eager["first"], "eager_last_s": eager["last"],
                         "traced_first_s": traced["first"], "traced_last_s": traced["last"], "same_bits": bool(same)})
    return rows


def cycle_rows(runs: int) -> dict:
    """The 15-scene traced cycle with each layout for the candidates' FK (``BATCH_LAST_MIN`` patched while recording)."""
    import torch

    import tric.core.kinematics as kinematics
    from tric.core.control import ControllerConfig, _advance, _start
    from tric.core.cycle_trace import MIN_STEPS, _equal, _outputs, traced_advance
    from tric.core.robot import Robot
    from tric.core.scenes import batch, load_scene_set
    from tric.core.world import World
    from tric.methods.teacher.controller import home_posture
    from tric.runs.checkpoint import controller_from_checkpoint

    robot = Robot.load()
    world = World(robot)
    method = controller_from_checkpoint(ROOT / "tests/data/cycle_tric.pt", robot)[0]
    scenes = load_scene_set("validation")
    sb = batch(scenes)
    tasks, merit, clearance = method.tasks_for(sb, world), method.merit_for(sb, world), world.clearance_fn(sb)
    q0 = home_posture().expand(len(scenes), -1).clone()
    keep = kinematics.BATCH_LAST_MIN
    traced = {}
    with torch.inference_mode():
        kin0, _, consts, _ = _start(tasks, q0, robot, clearance, ControllerConfig(steps=MIN_STEPS), merit)
        try:
            for layout, threshold in (("first", 1 << 62), ("last", 0)):
                kinematics.BATCH_LAST_MIN = threshold
                t = traced_advance(_advance, kin0, consts)
                if t is None:
                    raise RuntimeError("the cycle was not traced")
                t(kin0, 0)  # the recorded cycle's own results
                traced[layout] = t
        finally:
            kinematics.BATCH_LAST_MIN = keep
        same = _equal(_outputs(*traced["first"](kin0, 2)), _outputs(*traced["last"](kin0, 2)))
        times = _alternate({k: (lambda t=t: t(kin0, 2)) for k, t in traced.items()}, runs, 100)
    return {"scenes": len(scenes), "cycle_first_s": times["first"], "cycle_last_s": times["last"],
            "operators_first": traced["first"].operators, "operators_last": traced["last"].operators,
            "same_bits": bool(same)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--batches", type=int, nargs="*", default=list(BATCHES))
    ap.add_argument("--json", default=None)
    args = ap.parse_args()

    import torch

    from tric.core.kinematics import BATCH_LAST_MIN

    torch.set_num_threads(1)
    rows = fk_rows(args.runs, tuple(args.batches))
    print(f"{'robot':<10}{'batch':>7}{'eager first':>13}{'eager last':>12}{'traced first':>14}{'traced last':>13}"
          f"{'last/first':>12}  same bits")
    for r in rows:
        print(f"{r['robot']:<10}{r['batch']:>7}{r['eager_first_s'] * 1e6:>11.1f}us{r['eager_last_s'] * 1e6:>10.1f}us"
              f"{r['traced_first_s'] * 1e6:>12.1f}us{r['traced_last_s'] * 1e6:>11.1f}us"
              f"{r['traced_last_s'] / r['traced_first_s']:>12.3f}  {r['same_bits']}")
    print(f"BATCH_LAST_MIN = {BATCH_LAST_MIN}")
    cyc = cycle_rows(args.runs)
    print(f"\nlearned cycle, {cyc['scenes']} scenes, traced: candidates' FK batch-first {cyc['cycle_first_s'] * 1e3:.3f} ms "
          f"({cyc['operators_first']} operators), batch-last {cyc['cycle_last_s'] * 1e3:.3f} ms "
          f"({cyc['operators_last']}); ratio {cyc['cycle_last_s'] / cyc['cycle_first_s']:.3f}; "
          f"same bits {cyc['same_bits']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"threads": 1, "torch": torch.__version__, "batch_last_min": BATCH_LAST_MIN, "fk": rows,
                       "cycle": cyc}, f, indent=2)


if __name__ == "__main__":
    main()
