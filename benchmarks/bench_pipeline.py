"""Speed of the pipeline: teacher rollouts, the data set, training, one controller step.

    python benchmarks/bench_pipeline.py [--runs 5] [--threads 2] [--end-to-end] [--cycle-breakdown] [--json out.json]

Prints, as the median of ``--runs`` runs (a fresh cache directory for the data set each run):

* 15 teacher rollouts (the validation scenes), batched, 200 control cycles  (target <= 10 s)
* the default data set: 27 demonstrations + M = 60 noisy samples per step     (target <= 30 s)
* TRIC training, K = 30, N = 27, M = 60, 100 L-BFGS iterations              (target <= 15 s)
* TRIC training, K = 0                                                       (target <= 3 s)
* one learned-controller cycle for one scene                                 (target <= 3 ms, goal 1 ms)
* ``python train.py`` from an empty cache to the printed table (``--end-to-end``) (target <= 90 s)
* with ``--cycle-breakdown``: the controller cycle's pieces, each timed alone, with their ATen call counts

The reference measured in the same run is the paper's own number where it gives one (30 min
for K = 30 training, "less than a minute" for K = 0) and, for the controller cycle, the 1 ms of
a 1 kHz control loop.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time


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
    t, ts, _ = median_time(lambda: run_method(TeacherMethod(robot), val, world, ctrl), args.runs)
    rows.append(("15 teacher rollouts (200 cycles, batched)", t, ts, 10.0, None))

    grid = load_scene_set("grid")
    dcfg = DataConfig()

    def build():
        q, lengths, _ = teacher_demonstrations(robot, world, grid, TeacherConfig(), ctrl)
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
    sb = batch(val[:1])
    tasks = method.tasks_for(sb, world)
    merit = method.merit_for(sb, world)
    one = ControllerConfig(steps=1)
    q0 = home_posture().unsqueeze(0)
    clearance = world.clearance_fn(sb)
    from tric.core.control import rollout

    rollout(tasks, q0, robot, clearance, one, merit)  # warm up

    def cycles():
        n = 50
        t = time.perf_counter()
        rollout(tasks, q0, robot, clearance, ControllerConfig(steps=n), merit)
        return (time.perf_counter() - t) / n

    per = [cycles() for _ in range(args.runs)]
    rows.append(("one learned-controller cycle, 1 scene", statistics.median(per), per, 3e-3, 1e-3))
    breakdown = cycle_breakdown(robot, world, method, sb, tasks, merit, clearance, args.runs) if args.cycle_breakdown \
        else None

    if args.end_to_end:
        import subprocess
        import sys
        from pathlib import Path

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
        print(f"{name:<42}{med:>12.4g}{target:>10.3g}{'yes' if med <= target else 'NO':>5}"
              f"{(ref if ref else float('nan')):>13.4g}{ratio:>9}")
        out.append({"task": name, "median_s": med, "runs_s": all_ts, "target_s": target, "reference_s": ref})
    if breakdown:
        print(f"\n{'one cycle, piece by piece (1 scene)':<42}{'median ms':>12}{'ATen calls':>12}")
        for name, ms, ops in breakdown:
            print(f"{name:<42}{ms:>12.3f}{ops:>12d}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"threads": args.threads, "torch": torch.__version__, "rows": out,
                       "cycle_breakdown": [{"piece": n, "median_ms": ms, "aten_calls": o} for n, ms, o in breakdown or []]},
                      f, indent=2)


def cycle_breakdown(robot, world, method, sb, tasks, merit, clearance, runs: int):
    """The learned-controller cycle's pieces, each timed alone (median of ``runs`` x 200 calls)
    and with its count of ATen calls (views included) from ``torch.profiler``.

    A cycle computes FK once, in the merit (8 candidates); the safety check's distances at the
    chosen candidate take its rows (:meth:`tric.core.robot.Robot.take_rows`), and the next cycle's
    features and gradient reuse them in turn: the "FK memoised" rows are what the cycle runs.
    """
    import torch
    import torch.profiler as tp

    from tric.core.control import ControllerConfig, prior_model, rollout, solve_step
    from tric.methods.teacher.controller import home_posture

    cfg = ControllerConfig()
    q0 = home_posture().unsqueeze(0)
    q = q0.clone()
    robot.forward_kinematics(q)  # the FK memo then serves the features, as in the cycle
    task_list = tasks(q, 0)
    cl = clearance(q, None, True)
    dq = solve_step(q, task_list, robot.lower, robot.upper, cl, cfg)
    fr = torch.tensor(tuple(cfg.merit_fractions) + (0.0,), dtype=q.dtype)
    trial = q.unsqueeze(0) + fr.view(-1, 1, 1) * dq
    pieces = [
        ("FK (pytorch-kinematics)", lambda: robot.forward_kinematics(q0.clone())),
        ("distances + Jacobian (FK included)", lambda: clearance(q0.clone(), None, True)),
        ("distances + Jacobian (FK memoised)", lambda: clearance(q, None, True)),  # as in the cycle
        ("f o phi and its gradient (FK memoised)", lambda: method.gradient(q, sb.target_pose)),
        # a fresh copy of the candidates each call: the FK memo would serve a second call on them
        ("exact Eq. (8) merit, 8 fractions (FK incl.)", lambda: merit(trial.clone(), q)),
        ("step: solve_step", lambda: solve_step(q, task_list, robot.lower, robot.upper, cl, cfg)),
        ("priors' part of the merit", lambda: prior_model(fr, dq, q, robot.lower, robot.upper, cl, cfg)),
    ]
    out = []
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
    return out


if __name__ == "__main__":
    with tempfile.TemporaryDirectory():
        main()
