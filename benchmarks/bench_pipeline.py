"""Speed of the pipeline: teacher rollouts, the data set, training, one controller step.

    python benchmarks/bench_pipeline.py [--runs 5] [--threads 2] [--end-to-end] [--cycle-breakdown] [--cycle-only]
                                        [--json out.json]

Prints, as the median of ``--runs`` runs (a fresh cache directory for the data set each run):

* 15 teacher rollouts (the validation scenes), batched, 200 control cycles  (target <= 10 s)
* the default data set: 27 demonstrations + M = 60 noisy samples per step     (target <= 30 s)
* TRIC training, K = 30, N = 27, M = 60, 100 L-BFGS iterations              (target <= 15 s)
* TRIC training, K = 0                                                       (target <= 3 s)
* one learned-controller cycle for one scene                                 (target <= 3 ms, goal 1 ms)
* the same for a batch of the 15 validation scenes (goal 2 ms) and the teacher's cycle for one scene;
  each cycle as the rollouts run it (replayed from a TorchScript trace, tric.core.cycle_trace) and
  eagerly (``trace=False``) in the same run, as (t(200 cycles) - t(100 cycles)) / 100, with what
  recording the trace costs once per rollout (both rollouts at least ``tric.core.cycle_trace.MIN_STEPS``
  cycles long, so both are traced; the audited cycles, every 100th, are in the difference), and the
  99th percentile and the longest of the single cycles of a 200-cycle rollout (a 1 kHz loop has a
  deadline per cycle)
* pinocchio FK + the 7 landmark Jacobians of one configuration, in the same process (the reference)
* ``python train.py`` from an empty cache to the printed table (``--end-to-end``) (target <= 90 s)
* with ``--cycle-breakdown``: the controller cycle's pieces, each timed alone, with their ATen call counts,
  and the learned and the teacher's traced cycles alone with their graphs' ATen operators
* with ``--cycle-only``: only the cycle rows, with the trained checkpoint ``tests/data/cycle_tric.pt``
  (the default TRIC model) instead of a cost trained in the run

``--json OUT`` writes the rows and, at the top level, ``cycle_s`` (median seconds of one
learned-controller cycle, one scene, traced), ``cycle_batch15_s``, ``teacher_cycle_s``, each also
as ``*_eager_s``, with ``*_record_s`` (the recording's own seconds per rollout, timed around
``traced_advance``), ``*_p99_s`` and ``*_max_s`` (single cycles of the traced rollout), and
``pin_fk_jac_s`` (pinocchio FK plus the 7 landmark Jacobians of one configuration; null without
pinocchio).

The reference measured in the same run is the paper's own number where it gives one (30 min
for K = 30 training, "less than a minute" for K = 0) and, for the controller cycle, the 1 ms of
a 1 kHz control loop.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere: tric from this checkout


def median_time(fn, runs: int):
    ts = []
    out = None
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), ts, out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--end-to-end", action="store_true", help="also time `python train.py` (empty cache)")
    ap.add_argument("--cycle-breakdown", action="store_true", help="also time the controller cycle's pieces")
    ap.add_argument("--cycle-only", action="store_true", help="only the cycle rows (a stored trained checkpoint)")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(args.threads)
    from tric.core.control import ControllerConfig
    from tric.runs.dataset import DataConfig, build_dataset
    from tric.runs.evaluation import run_method
    from tric.core.features import FeaturePreprocessor
    from tric.methods.tric.controller import CostController
    from tric.runs.jobs import teacher_demonstrations, valid_sample_fn
    from tric.core.robot import Robot
    from tric.core.scenes import batch, load_scene_set
    from tric.methods.teacher.controller import TeacherConfig, TeacherMethod, home_posture
    from tric.methods.tric.fit import train_cost
    from tric.core.world import World

    robot = Robot.load()
    world = World(robot)
    ctrl = ControllerConfig()
    rows = []

    val = load_scene_set("validation")
    if args.cycle_only:
        from tric.runs.checkpoint import controller_from_checkpoint

        method = controller_from_checkpoint(Path(__file__).resolve().parents[1] / "tests/data/cycle_tric.pt", robot)[0]
    else:
        t, ts, _ = median_time(lambda: run_method(TeacherMethod(robot), val, world, ctrl), args.runs)
        rows.append(("15 teacher rollouts (200 cycles, batched)", t, ts, 10.0, None))

        grid = load_scene_set("grid")
        dcfg = DataConfig()

        def build():
            q, lengths, _ = teacher_demonstrations(robot, world, grid, TeacherConfig(), ctrl, scored=False)
            return build_dataset(robot, grid, q, lengths, valid_sample_fn(robot, world, grid), dcfg, progress=False)

        t, ts, ds = median_time(build, args.runs)
        rows.append(("data set: 27 demos + 60 samples/step", t, ts, 30.0, None))

        pre = FeaturePreprocessor.fit(ds.raw_training_features(60), ds.feature_names, 0.98)
        steps = ds.steps(pre, 60, dtype=torch.float64)
        t, ts, (cost, _) = median_time(lambda: train_cost(steps, 30, iterations=100), args.runs)
        rows.append(("train K=30, N=27, M=60, 100 it", t, ts, 15.0, 1800.0))
        t0, ts0, _ = median_time(lambda: train_cost(steps, 0, iterations=100), args.runs)
        rows.append(("train K=0, 100 it", t0, ts0, 3.0, 60.0))

        cost.normalize_()
        method = CostController(robot, cost, pre)

    from tric.core.control import rollout

    import tric.core.control as control_core
    import tric.core.cycle_trace as cycle_trace
    from tric.core.cycle_trace import MIN_STEPS

    class CycleClock:
        """Stands in for the rollout's progress bar, whose ``update`` runs at the start of every
        cycle: the times between updates are the single cycles (the last one ends at ``close``)."""

        def __init__(self):
            self.stamps = []

        def update(self, n=1):
            self.stamps.append(time.perf_counter())

        def close(self):
            self.stamps.append(time.perf_counter())

    def per_cycle(meth, scenes, trace: bool, n=(MIN_STEPS, MIN_STEPS + 100)):
        """One cycle's seconds: the median over runs of (t(n2 cycles) - t(n1 cycles)) / (n2 - n1), so
        what a rollout pays once (the first kinematics, recording the trace) cancels; the median of the
        recordings' own seconds (the ``traced_advance`` call: record, replay once, compare; NaN eagerly);
        and the single cycles of the runs' n2-cycle rollouts (after the first 10), for their 99th
        percentile and maximum. Both lengths are at least ``MIN_STEPS``, so a traced run records and
        replays its trace in both."""
        assert n[0] >= MIN_STEPS, "a rollout shorter than MIN_STEPS cycles runs eagerly"
        sb = batch(scenes)
        tasks, merit, clearance = meth.tasks_for(sb, world), meth.merit_for(sb, world), world.clearance_fn(sb)
        q0 = home_posture().expand(len(scenes), -1).clone()
        singles, recordings = [], []
        record = cycle_trace.traced_advance

        def timed_record(*a, **k):  # the rollout records its trace here, once
            t = time.perf_counter()
            try:
                return record(*a, **k)
            finally:
                recordings.append(time.perf_counter() - t)

        def run(steps):
            clock = CycleClock()
            bar, control_core.bar = control_core.bar, lambda *a, **k: clock
            cycle_trace.traced_advance = timed_record
            try:
                t = time.perf_counter()
                rollout(tasks, q0, robot, clearance, ControllerConfig(steps=steps), merit, trace=trace)
                t = time.perf_counter() - t
            finally:
                control_core.bar, cycle_trace.traced_advance = bar, record
            if steps == n[1]:
                singles.extend(b - a for a, b in zip(clock.stamps[10:-1], clock.stamps[11:]))
            return t

        run(2)  # warm up
        per = []
        recordings.clear()
        for _ in range(args.runs):
            t1, t2 = run(n[0]), run(n[1])
            per.append((t2 - t1) / (n[1] - n[0]))
        singles.sort()
        p99 = singles[min(len(singles) - 1, int(0.99 * len(singles)))]
        return (statistics.median(per), per, statistics.median(recordings) if trace else float("nan"), p99,
                singles[-1])

    top = {}
    for key, label, meth, scenes, target, goal in (
            ("cycle_s", "learned-controller cycle, 1 scene", method, val[:1], 3e-3, 1e-3),
            ("cycle_batch15_s", "learned-controller cycle, 15 scenes", method, val, 6e-3, 2e-3),
            ("teacher_cycle_s", "teacher cycle, 1 scene", TeacherMethod(robot), val[:1], 3e-3, 1e-3)):
        te, per_e, _, _, _ = per_cycle(meth, scenes, False)
        t, per, recording, p99, worst = per_cycle(meth, scenes, True)
        rows.append((f"one {label}, eager", te, per_e, float("nan"), None))
        rows.append((f"one {label} (traced)", t, per, target, goal))
        base = key[:-2]  # e.g. cycle_batch15
        top[key], top[f"{base}_eager_s"] = t, te
        # what a traced rollout pays once: recording the trace and checking its replay (timed where it happens)
        top[f"{base}_record_s"] = recording
        top[f"{base}_p99_s"], top[f"{base}_max_s"] = p99, worst
        rows.append(("  recording its trace, once per rollout", recording, [], float("nan"), None))
        rows.append(("  single traced cycles: 99th percentile", p99, [], float("nan"), None))
        rows.append(("  single traced cycles: longest (an audit)", worst, [], float("nan"), None))
    top["pin_fk_jac_s"] = pin_fk_jac(robot, args.runs)
    if top["pin_fk_jac_s"] is not None:
        rows.append(("pinocchio FK + 7 landmark Jacobians, 1 q", top["pin_fk_jac_s"], [], float("nan"), None))
    sb = batch(val[:1])
    tasks, merit, clearance = method.tasks_for(sb, world), method.merit_for(sb, world), world.clearance_fn(sb)
    breakdown = cycle_breakdown(robot, world, method, sb, tasks, merit, clearance, args.runs) if args.cycle_breakdown \
        else None

    if args.end_to_end:
        import subprocess

        repo = Path(__file__).resolve().parents[1]

        def script():
            with tempfile.TemporaryDirectory() as tmp:
                subprocess.run([sys.executable, "train.py", f"data.cache_dir={tmp}/cache", f"hydra.run.dir={tmp}/run",
                                f"threads={args.threads}"], cwd=repo, check=True, capture_output=True)

        t, ts, _ = median_time(script, args.runs)
        rows.append(("python train.py, empty cache -> table", t, ts, 90.0, None))

    print(f"{'task':<42}{'median s':>12}{'target s':>10}{'ok':>5}{'reference s':>13}{'ratio':>9}")
    out = []
    for name, med, all_ts, target, ref in rows:
        ratio = f"{med / ref:.3g}" if ref else "-"
        ok = "" if target != target else ("yes" if med <= target else "NO")
        print(f"{name:<42}{med:>12.4g}{target:>10.3g}{ok:>5}"
              f"{(ref if ref else float('nan')):>13.4g}{ratio:>9}")
        out.append({"task": name, "median_s": med, "runs_s": all_ts, "target_s": None if target != target else target,
                    "reference_s": ref})
    if top["pin_fk_jac_s"]:
        print(f"cycle / pinocchio FK + Jacobians: {top['cycle_s'] / top['pin_fk_jac_s']:.3g} "
              f"(teacher {top['teacher_cycle_s'] / top['pin_fk_jac_s']:.3g})")
    if breakdown:
        print(f"\n{'one cycle, piece by piece (1 scene)':<42}{'median ms':>12}{'ATen calls':>12}")
        for name, ms, ops in breakdown:
            print(f"{name:<42}{ms:>12.3f}{ops:>12d}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**top, "threads": args.threads, "torch": torch.__version__, "rows": out,
                       "cycle_breakdown": [{"piece": n, "median_ms": ms, "aten_calls": o} for n, ms, o in breakdown or []]},
                      f, indent=2)


def pin_fk_jac(robot, runs: int):
    """Median seconds of pinocchio's FK + the 7 landmark Jacobians of one configuration
    (``benchmarks/bench_kinematics.py``'s model; None without pinocchio)."""
    try:
        from bench_kinematics import Pinocchio
    except ImportError:
        return None
    from tric.methods.teacher.controller import home_posture

    try:
        pin = Pinocchio(robot)
    except ImportError:
        return None
    Q = pin.q(home_posture().unsqueeze(0))
    n = 2000
    pin.fk_jacobians(Q)
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        for _ in range(n):
            pin.fk_jacobians(Q)
        ts.append((time.perf_counter() - t) / n)
    return statistics.median(ts)


def cycle_breakdown(robot, world, method, sb, tasks, merit, clearance, runs: int):
    """The learned-controller cycle's pieces, each timed alone (median of ``runs`` x 200 calls)
    and with its count of ATen calls (views included) from ``torch.profiler``.

    A cycle computes one :class:`tric.core.kinematics.Kinematics` result: FK once, for the
    merit's 8 candidates; the chosen candidate keeps its rows (the joint axes are computed for
    it), and the safety check's distances and the next cycle's features and gradient use them.
    """
    import torch
    import torch.profiler as tp

    from tric.core.control import ControllerConfig, Plan, _advance, _start, prior_model, rollout, solve_step
    from tric.core.cycle_trace import MIN_STEPS, traced_advance
    from tric.methods.teacher.controller import TeacherMethod, home_posture

    cfg = ControllerConfig()
    q0 = home_posture().unsqueeze(0)
    q = q0.clone()
    kin = robot.kinematics(q)
    plan = tasks(kin, 0)
    task_list, state = (plan.tasks, plan.state) if isinstance(plan, Plan) else (plan, None)
    cl = clearance(kin, None, True)
    dq = solve_step(q, task_list, robot.lower, robot.upper, cl, cfg)
    fr = torch.tensor(tuple(cfg.merit_fractions) + (0.0,), dtype=q.dtype)
    trial = (q.unsqueeze(0) + fr.view(-1, 1, 1) * dq).reshape(-1, q.shape[1])
    cand = robot.kinematics(trial, axes=False)
    trial120 = trial.repeat(15, 1)
    pieces = [
        ("FK (pytorch-kinematics), 8 candidates", lambda: robot.forward_kinematics(trial)),
        ("the cycle's kinematics: LevelFK of 8, axes of 1",
         lambda: robot.kinematics(q, robot.kinematics(trial, axes=False).T[:, :1])),
        ("LevelFK of 120 (the candidates of 15 scenes)", lambda: robot.kinematics(trial120, axes=False)),
        ("distances + Jacobian (given kinematics)", lambda: clearance(kin, None, True)),
        ("f o phi and its gradient (given kinematics)", lambda: method.gradient(q, sb.target_pose, kin)),
        ("exact Eq. (8) merit, 8 fractions (given FK)", lambda: merit(cand, kin, state)),
        ("step: solve_step", lambda: solve_step(q, task_list, robot.lower, robot.upper, cl, cfg)),
        ("priors' part of the merit", lambda: prior_model(fr, dq, q, robot.lower, robot.upper, cl, cfg)),
    ]
    out = []
    with torch.inference_mode():  # as the rollout runs them (tric.core.control.rollout)
        for name, fn in pieces:
            fn()
            times = []
            for _ in range(runs):
                t = time.perf_counter()
                for _ in range(200):
                    fn()
                times.append((time.perf_counter() - t) / 200 * 1e3)
            with tp.profile() as prof:
                fn()
            ops = sum(e.count for e in prof.key_averages() if e.key.startswith("aten::"))
            out.append((name, statistics.median(times), ops))
        with tp.profile() as prof:
            rollout(tasks, q0, robot, clearance, ControllerConfig(steps=10), merit)
        ops = sum(e.count for e in prof.key_averages() if e.key.startswith("aten::"))
        out.append(("whole cycle (10-cycle rollout / 10)", float("nan"), ops // 10))
        # the same cycle up to the safety check, as a traced rollout replays it (tric.core.cycle_trace), and the teacher's
        teacher = TeacherMethod(robot)
        for name, tasks_fn, merit_fn in (
                ("traced cycle to the safety check (graph's ATen operators)", tasks, merit),
                ("the teacher's traced cycle (graph's ATen operators)", teacher.tasks_for(sb, world),
                 teacher.merit_for(sb, world))):
            kin0, _, consts, _ = _start(tasks_fn, q0, robot, clearance, ControllerConfig(steps=MIN_STEPS), merit_fn)
            traced = traced_advance(_advance, kin0, consts)
            if traced is None:
                continue
            traced(kin0, 0)  # the recorded cycle itself
            times = []
            for _ in range(runs):
                t = time.perf_counter()
                for _ in range(200):
                    traced(kin0, 2)  # a cycle that is not audited
                times.append((time.perf_counter() - t) / 200 * 1e3)
            out.append((name, statistics.median(times), traced.operators))
    return out


if __name__ == "__main__":
    with tempfile.TemporaryDirectory():
        main()
