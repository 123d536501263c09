"""Sessions 23-27's rewrites of the control cycle, each against what it replaced, alternating in one process, one
torch thread:

* **FK layouts**, per robot (the bundled one, the Panda) and batch size: ``LevelFK._batch_first`` (one ``bmm`` of
  (rows, 4, 4) matrices per level of the frame tree, what every batch took before) and ``LevelFK._batch_last``
  (the same products as whole-row operations over (frames, 3, 4, B) poses, what batches of ``BATCH_LAST_MIN`` or
  more take now), eager and as a traced cycle replays them (``torch.jit.trace`` with ``tric.core.cycle_trace``'s
  passes, graph optimisations off); whether both give pytorch-kinematics' poses bit for bit (``torch.equal``)
  and the same signs of zeros. ``BATCH_LAST_MIN`` is where the traced times cross;
* **the coupling**, per robot: ``chain_to_actuated`` as the (... x nj) @ (nj x n) product (before) and as the
  coupling's column picks (``ActuatedColumns``, now from ``PICKS_MIN_ROWS`` rows), on the shapes the cycle gives
  it (the features' 56 landmark pairs, the 8 landmarks' frame Jacobians; 1 and 15 scenes), and whether the picks
  give the product's bits;
* **the collision Jacobian's coupling**, per robot: ``masked_to_actuated`` as the mask's and the coupling's
  products (before) and as the masked column picks (now from ``MASKED_PICKS_MIN_ROWS`` rows), on 1, 4, 8 and 15
  scenes' 185 pairs, and whether the picks give the products' bits;
* **the arena** (``tric.core.cycle_trace.buffered``): an operator's cost with its result allocated, in a planned
  arena and in a buffer of its own, on chains of 72 B to 240 kB tensors, and whether all three give the same bits;
* **the cycle**: the learned controller (``tests/data/cycle_tric.pt``) on 15 and on 1 validation scene and the
  teacher on 1, each recorded eight times at the same kinematics (every rewrite off, as session 22's code; the
  FK layout only; with the coupling's picks too, as session 23's code; with the merit's kept features from the
  batch-last candidate poses too, ``tric.core.features.KeptFeatures``, as session 24's code; with the capsule
  normal's branch kept as a guard too, ``tric.core.branches``; with the collision Jacobian's masked column picks
  too, ``tric.core.robot.masked_to_actuated``, as session 25's code; with session 26's two too, as session 26's
  code: the learned controller's gradient from the kept features' Jacobian rows, ``KeptFeatures.with_jacobian``,
  and the teacher's cylinder tasks only in batches with a cylinder; with session 27's too, as now: the small
  intermediates written into a preallocated arena, ``tric.core.cycle_trace.buffered``) and replayed alternately;
  whether the eight recordings give the same cycle outputs bit for bit.

Usage::

    python benchmarks/cycle_products.py [--runs 7] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from timing import alternating_medians  # benchmarks/timing.py, beside this script

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from anywhere: tric from this checkout

BATCHES = (1, 8, 16, 32, 48, 64, 120, 240, 1000)


def _traced(fn, q):
    """``fn`` recorded and replayed as the cycle is (``tric.core.cycle_trace.record`` and ``play``)."""
    from tric.core.cycle_trace import play, record

    def f(x):
        return fn(x)

    graph = record(f, (q,))
    return lambda x: play(graph, (x,))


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
                eager = alternating_medians({"first": lambda: fk._batch_first(q), "last": lambda: fk._batch_last(q)},
                                            runs, reps, warm_up=True)
                tf, tl = _traced(fk._batch_first, q), _traced(fk._batch_last, q)
                same = same and torch.equal(tf(q), ref) and torch.equal(tl(q), ref)
                traced = alternating_medians({"first": lambda: tf(q), "last": lambda: tl(q)}, runs, reps, warm_up=True)
            rows.append({"robot": name, "batch": B, "eager_first_s": eager["first"], "eager_last_s": eager["last"],
                         "traced_first_s": traced["first"], "traced_last_s": traced["last"], "same_bits": bool(same)})
    return rows


def coupling_rows(runs: int) -> list:
    import torch

    from tric.core.robot import Robot, _picks, chain_to_actuated

    rows = []
    g = torch.Generator().manual_seed(0)
    for name in ("lwa3_sdh", "panda"):
        robot = Robot.load(description=name)
        E, cols = robot.coupling(), robot.actuated_columns()
        for B, k in ((1, 56), (15, 56), (1, 8), (15, 8)):
            v = torch.randn(B, k, E.shape[0], 3, generator=g, dtype=torch.float64)
            v[..., ::3, :] = 0.0  # the masks' zeros (joints that do not move a landmark), some negative
            v[..., 1::4, 1] = -0.0
            a, b = chain_to_actuated(v, E), _picks(v, cols)
            same = torch.equal(a, b) and torch.equal(torch.signbit(a), torch.signbit(b))
            t = alternating_medians({"product": lambda: chain_to_actuated(v, E), "picks": lambda: _picks(v, cols)},
                                    runs, 300, warm_up=True)
            rows.append({"robot": name, "shape": [B, k, E.shape[0], 3], "product_s": t["product"],
                         "picks_s": t["picks"], "same_bits": bool(same)})
    return rows


def masked_rows(runs: int) -> list:
    """``masked_to_actuated`` (the collision Jacobian's ``(Jc * mask) @ E``) as the two products and as the masked
    picks, on 1, 4, 8 and 15 scenes' 185 pairs (740 and 1,480 rows lie either side of ``MASKED_PICKS_MIN_ROWS``),
    with masks of -1, 0 and 1 as the pairs' joint masks are."""
    import torch

    import tric.core.robot as R

    rows = []
    g = torch.Generator().manual_seed(1)
    for name in ("lwa3_sdh", "panda"):
        robot = R.Robot.load(description=name)
        E, cols = robot.coupling(), robot.actuated_columns()
        for B, P in ((1, 185), (4, 185), (8, 185), (15, 185)):
            v = torch.randn(B, P, E.shape[0], generator=g, dtype=torch.float64)
            v[:, ::3] = 0.0
            v[:, 1::4, 1::2] = -0.0
            mask = torch.randint(-1, 2, (P, E.shape[0]), generator=g).to(v.dtype)
            keep = R.MASKED_PICKS_MIN_ROWS
            R.MASKED_PICKS_MIN_ROWS = 1  # the picks at either size
            try:
                a, b = R.masked_to_actuated(v, mask, E), R.masked_to_actuated(v, mask, E, cols)
                t = alternating_medians({"product": lambda: R.masked_to_actuated(v, mask, E),
                                         "picks": lambda: R.masked_to_actuated(v, mask, E, cols)}, runs, 300,
                                        warm_up=True)
            finally:
                R.MASKED_PICKS_MIN_ROWS = keep
            same = torch.equal(a, b) and torch.equal(torch.signbit(a), torch.signbit(b))
            rows.append({"robot": name, "shape": [B, P, E.shape[0]], "product_s": t["product"], "picks_s": t["picks"],
                         "same_bits": bool(same)})
    return rows


ARENA_SIZES = (9, 300, 3000, 30000)
"""The chains' tensor sizes (float64 elements: 72 B to 240 kB) in :func:`arena_rows`."""


def arena_rows(runs: int, sizes=ARENA_SIZES, length: int = 400) -> list:
    """What :func:`tric.core.cycle_trace.buffered` saves an operator, and why only small intermediates: a chain of
    ``length`` multiplications ``x = x * y`` recorded (``record``) and replayed three ways: as recorded (each result
    allocated), with the ``buffered`` graph (the results in its planned arena; a chain's results die at once, so two
    slots serve it) and with every result in a buffer of its own (``out=`` into ``length`` distinct tensors, no
    reuse: what ``BUFFER_MAX_BYTES``' limit is about). Microseconds per operator, and whether all three give the
    same bits."""
    import torch

    from tric.core.cycle_trace import buffered, play, record

    rows = []
    for n in sizes:
        y = torch.rand(n, dtype=torch.float64, generator=torch.Generator().manual_seed(n)) + 0.5
        bufs = [torch.empty(n, dtype=torch.float64) for _ in range(length)]

        def chain(x):
            for _ in range(length):
                x = x * y
            return x + 0.0

        def distinct(x):
            for b in bufs:
                x = torch.mul(x, y, out=b)
            return x + 0.0

        x = torch.ones(n, dtype=torch.float64)
        with torch.inference_mode():
            plain, own = record(chain, (x,)), record(distinct, (x,))
            arena, converted, _ = buffered(plain.graph, max_bytes=1 << 40)
            outs = [play(g, (x,)) for g in (plain, arena, own)]
            same = converted == length and all(torch.equal(outs[0], o) for o in outs[1:])
            t = alternating_medians({k: (lambda g=g: play(g, (x,))) for k, g in
                                     (("allocated", plain), ("arena", arena), ("distinct", own))},
                                    runs, max(3, 200000 // (n + 500)), warm_up=True)
        rows.append({"elements": n, "bytes": 8 * n, **{f"{k}_s": v / length for k, v in t.items()},
                     "same_bits": bool(same)})
    return rows


VARIANTS = (("session 22", False, False, False, False, False, False, False),
            ("FK layout", True, False, False, False, False, False, False),
            ("session 23", True, True, False, False, False, False, False),
            ("session 24", True, True, True, False, False, False, False),
            ("guards", True, True, True, True, False, False, False),
            ("session 25", True, True, True, True, True, False, False),
            ("session 26", True, True, True, True, True, True, False),
            ("now", True, True, True, True, True, True, True))
"""The cycle's recordings: (name, batch-last FK from ``BATCH_LAST_MIN``, the coupling's column picks, the merit's
kept features from batch-last poses, the capsule normal's branch as a guard (``tric.core.branches.GUARDS``), the
collision Jacobian's masked picks from ``MASKED_PICKS_MIN_ROWS``, session 26's: the gradient's kept Jacobian rows and
the teacher's cylinder tasks left out of batches without a cylinder, session 27's: the small intermediates written
into a preallocated arena, ``tric.core.cycle_trace.buffered``; off: ``cycle_trace.BUFFERS = False``)."""


class _Kept:
    """A learned controller's ``kept`` (:class:`tric.core.features.KeptFeatures`) with sessions 24 and 26's rewrites
    each on or off: the merit's features from batch-last poses (else the plain composition) and the gradient's
    kept Jacobian rows (else every row of ``features_and_jacobian``, then the preprocessing's rows)."""

    def __init__(self, kept, values: bool, jacobian: bool):
        self.kept, self.values, self.jacobian = kept, values, jacobian

    def __call__(self, kin, object_pose):
        return self.kept(kin, object_pose) if self.values else self.kept.composition(kin, object_pose)

    def with_jacobian(self, q, object_pose, kin=None):
        if self.jacobian:
            return self.kept.with_jacobian(q, object_pose, kin=kin)
        y, J = self.kept.features.features_and_jacobian(q, object_pose, kin=kin)
        return self.kept.pre.transform(y), self.kept.pre.transform_jacobian(J)


class _EveryTask:
    """The teacher as before session 26: its cylinder tasks (precision 0 where the target is not a cylinder) in
    every batch."""

    def __init__(self, method):
        self.method = method

    def teacher_for(self, sb, world):
        import torch

        teacher = self.method.teacher_for(sb, world)
        if teacher.target_axis is None:
            teacher.target_axis = torch.zeros(sb.target_pose.shape[0], 3, dtype=torch.float64)
            teacher.target_center = sb.target_pose[:, :3, 3]
        return teacher

    def tasks_for(self, sb, world):
        return self.teacher_for(sb, world).tasks

    def merit_for(self, sb, world):
        return self.teacher_for(sb, world).merit


def cycle_rows(runs: int) -> list:
    """Each case's traced cycle recorded with each of :data:`VARIANTS` (``BATCH_LAST_MIN``,
    ``Robot.actuated_columns``, the learned controller's ``kept`` (:class:`_Kept`), ``GUARDS`` and ``MASKED_PICKS_MIN_ROWS`` patched
    while recording), replayed alternately at the same kinematics."""
    import torch

    import tric.core.branches as branches
    import tric.core.cycle_trace as cycle_trace
    import tric.core.kinematics as kinematics
    import tric.core.robot as robot_module
    from tric.core.control import ControllerConfig, _advance, _start
    from tric.core.cycle_trace import MIN_STEPS, _equal, _outputs, traced_advance
    from tric.core.robot import Robot
    from tric.core.scenes import batch, load_scene_set
    from tric.core.world import World
    from tric.methods.teacher.controller import TeacherMethod, home_posture
    from tric.runs.checkpoint import controller_from_checkpoint

    robot = Robot.load()
    world = World(robot)
    learned = controller_from_checkpoint(ROOT / "tests/data/cycle_tric.pt", robot)[0]
    scenes = load_scene_set("validation")
    keep_min, keep_cols, keep_masked = kinematics.BATCH_LAST_MIN, robot.actuated_columns, robot_module.MASKED_PICKS_MIN_ROWS
    out = []
    for case, method, n in (("learned, 15 scenes", learned, 15), ("learned, 1 scene", learned, 1),
                            ("teacher, 1 scene", TeacherMethod(robot), 1)):
        sb = batch(scenes[:n])
        tasks, merit, clearance = method.tasks_for(sb, world), method.merit_for(sb, world), world.clearance_fn(sb)
        q0 = home_posture().expand(n, -1).clone()
        traced = {}
        with torch.inference_mode():
            kin0, _, consts, _ = _start(tasks, q0, robot, clearance, ControllerConfig(steps=MIN_STEPS), merit)
            own_kept = getattr(method, "kept", None)
            try:
                for name, layout, picks, kept, guards, masked, s26, buffers in VARIANTS:
                    kinematics.BATCH_LAST_MIN = keep_min if layout else 1 << 62
                    robot.actuated_columns = keep_cols if picks else (lambda device="cpu": None)
                    branches.GUARDS = guards
                    robot_module.MASKED_PICKS_MIN_ROWS = keep_masked if masked else 1 << 62
                    cycle_trace.BUFFERS = buffers
                    c = consts
                    if own_kept is not None:
                        method.kept = _Kept(own_kept, kept, s26)
                    elif not s26:  # the teacher before session 26: its cylinder tasks in every batch
                        every = _EveryTask(method)
                        c = consts._replace(tasks_fn=every.tasks_for(sb, world), merit=every.merit_for(sb, world))
                    t = traced_advance(_advance, kin0, c)
                    if t is None:
                        raise RuntimeError(f"{case}: the cycle was not traced")
                    t(kin0, 0)  # the recorded cycle's own results
                    traced[name] = t
            finally:
                kinematics.BATCH_LAST_MIN, robot.actuated_columns = keep_min, keep_cols
                branches.GUARDS, robot_module.MASKED_PICKS_MIN_ROWS = True, keep_masked
                cycle_trace.BUFFERS = True
                if own_kept is not None:
                    method.kept = own_kept
            ref = _outputs(*traced[VARIANTS[0][0]](kin0, 2))
            same = all(_equal(ref, _outputs(*t(kin0, 2))) for t in traced.values())
            times = alternating_medians({k: (lambda t=t: t(kin0, 2)) for k, t in traced.items()}, runs, 100, warm_up=True)
        out.append({"case": case, "seconds": times, "operators": {k: t.operators for k, t in traced.items()},
                    "buffered": {k: t.buffered for k, t in traced.items()}, "same_bits": bool(same)})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--batches", type=int, nargs="*", default=list(BATCHES))
    ap.add_argument("--json", default=None)
    args = ap.parse_args()

    import torch

    from tric.core.kinematics import BATCH_LAST_MIN
    from tric.core.cycle_trace import BUFFER_MAX_BYTES
    from tric.core.robot import MASKED_PICKS_MIN_ROWS

    torch.set_num_threads(1)
    rows = fk_rows(args.runs, tuple(args.batches))
    print(f"{'robot':<10}{'batch':>7}{'eager first':>13}{'eager last':>12}{'traced first':>14}{'traced last':>13}"
          f"{'last/first':>12}  same bits")
    for r in rows:
        print(f"{r['robot']:<10}{r['batch']:>7}{r['eager_first_s'] * 1e6:>11.1f}us{r['eager_last_s'] * 1e6:>10.1f}us"
              f"{r['traced_first_s'] * 1e6:>12.1f}us{r['traced_last_s'] * 1e6:>11.1f}us"
              f"{r['traced_last_s'] / r['traced_first_s']:>12.3f}  {r['same_bits']}")
    print(f"BATCH_LAST_MIN = {BATCH_LAST_MIN}")
    coupling = coupling_rows(args.runs)
    print(f"\n{'robot':<10}{'chain_to_actuated on':>22}{'product':>10}{'picks':>10}{'picks/product':>15}  same bits")
    for r in coupling:
        print(f"{r['robot']:<10}{str(tuple(r['shape'])):>22}{r['product_s'] * 1e6:>8.1f}us{r['picks_s'] * 1e6:>8.1f}us"
              f"{r['picks_s'] / r['product_s']:>15.3f}  {r['same_bits']}")
    masked = masked_rows(args.runs)
    print(f"\n{'robot':<10}{'masked_to_actuated on':>22}{'products':>10}{'picks':>10}{'picks/products':>15}  same bits")
    for r in masked:
        print(f"{r['robot']:<10}{str(tuple(r['shape'])):>22}{r['product_s'] * 1e6:>8.1f}us{r['picks_s'] * 1e6:>8.1f}us"
              f"{r['picks_s'] / r['product_s']:>15.3f}  {r['same_bits']}")
    print(f"MASKED_PICKS_MIN_ROWS = {MASKED_PICKS_MIN_ROWS}")
    arena = arena_rows(args.runs)
    print(f"\n{'chain of x * y':<16}{'allocated':>12}{'arena':>10}{'distinct':>11}{'arena/allocated':>17}  same bits")
    for r in arena:
        print(f"{r['bytes']:>8} bytes {r['allocated_s'] * 1e6:>10.3f}us{r['arena_s'] * 1e6:>8.3f}us"
              f"{r['distinct_s'] * 1e6:>9.3f}us{r['arena_s'] / r['allocated_s']:>17.3f}  {r['same_bits']}")
    print(f"BUFFER_MAX_BYTES = {BUFFER_MAX_BYTES}")
    cycles = cycle_rows(args.runs)
    names = [v[0] for v in VARIANTS]
    print(f"\n{'traced cycle':<20}" + "".join(f"{n:>22}" for n in names)
          + f"{'now/session 22':>16}{'now/session 26':>16}  same bits")
    for c in cycles:
        cells = "".join(f"{c['seconds'][n] * 1e3:>10.3f} ms ({c['operators'][n]:>4})" for n in names)
        sec = c["seconds"]
        print(f"{c['case']:<20}{cells}{sec['now'] / sec['session 22']:>16.3f}{sec['now'] / sec['session 26']:>16.3f}"
              f"  {c['same_bits']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"threads": 1, "torch": torch.__version__, "batch_last_min": BATCH_LAST_MIN, "fk": rows,
                       "coupling": coupling, "masked_picks_min_rows": MASKED_PICKS_MIN_ROWS, "masked": masked, "buffer_max_bytes": BUFFER_MAX_BYTES,
                       "arena": arena, "cycle": cycles}, f, indent=2)


if __name__ == "__main__":
    main()
