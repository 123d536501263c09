"""A run's work after the training, with its pictures drawn in forked child processes (the default since session 29,
``tric.runs.background``) and in the run itself (``TRIC_FORK=0``, as before), in fresh processes, alternating:

* ``python train.py`` on the default job with the data set and the fit taken from the cache (``train.cache=true``,
  both built once first in a temporary folder), so that what is timed is the start-up and everything after the
  fit: the evaluation (rollouts, scores, MuJoCo hold test), ``rollout.npz``, the curves, the feature and grasp
  pictures, the glTF scene and the table. Per run: the wall time of the process, and the seconds from the log's
  "trained model from the fit cache" line to its result table (the part the pictures were moved beside);
* ``python evaluate.py checkpoint=THAT_RUN``: the same evaluation and its grasp pictures.

Then it checks that both ways wrote the same files: every PNG, the ``.glb`` and ``rollout.npz`` byte for byte, and
``results.json`` but for its timings. A third column runs both without pictures (``eval.pictures=false``, as the
Fig. 5-7 sweeps of the reproduction do) and checks that their ``rollout.npz`` and ``results.json`` are the same. A third table times, on one and on two threads at once, an in-cache matrix
product and a pass over a 64 MB array: how far this machine's second core adds to the first (BENCHMARKS.md,
session 29: on platform C two threads of products do about 1.1x the work of one). Usage::

    python benchmarks/run_pictures.py [--runs 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from timing import log_stamp, same_run_files  # benchmarks/timing.py, beside this script

ROOT = Path(__file__).resolve().parents[1]


MODES = ("inline", "fork", "none")  # pictures drawn in the run (TRIC_FORK=0), forked, none (eval.pictures=false)


def _run(script: str, overrides: list, out: Path, mode: str) -> float:
    env = dict(os.environ, TRIC_FORK="0" if mode == "inline" else "1")
    if mode == "none":
        overrides = [*overrides, "eval.pictures=false"]
    t = time.perf_counter()
    subprocess.run([sys.executable, str(ROOT / script), *overrides, f"hydra.run.dir={out}"], cwd=ROOT, env=env,
                   check=True, capture_output=True, text=True)
    return time.perf_counter() - t


def _after_fit(run: Path) -> float:
    """Seconds from the log's fit-cache line to its result table."""
    lines = (run / "train.log").read_text().splitlines()
    start = next(ln for ln in lines if "trained model from the fit cache" in ln)
    table = next(ln for ln in lines if "grasp error  success" in ln)
    return (log_stamp(table) - log_stamp(start)).total_seconds()


def _threads_table(runs: int) -> list:
    import torch

    torch.set_num_threads(1)
    a, b = torch.randn(256, 256, dtype=torch.float64), torch.randn(256, 256, dtype=torch.float64)
    big = [torch.randn(8_000_000, dtype=torch.float64) for _ in range(2)]

    def products(_k):
        for _ in range(400):
            torch.mm(a, b)

    def stream(k):
        for _ in range(20):
            big[k].mul_(1.0)

    def on_threads(fn, n):
        ths = [threading.Thread(target=fn, args=(k,)) for k in range(n)]
        t = time.perf_counter()
        for th in ths:
            th.start()
        for th in ths:
            th.join()
        return time.perf_counter() - t

    rows = []
    for name, fn in (("400 products of 256 x 256 float64 matrices (in cache)", products),
                     ("20 passes of mul_ over 64 MB of float64 (from memory)", stream)):
        one, two = [], []
        for _ in range(runs):
            one.append(on_threads(fn, 1))
            two.append(on_threads(fn, 2))
        m1, m2 = statistics.median(one), statistics.median(two)
        rows.append((name, m1, m2, 2 * m1 / m2))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="tric-run-pictures-") as tmp:
        tmp = Path(tmp)
        common = [f"data.cache_dir={tmp / 'cache'}", "train.cache=true"]
        _run("train.py", common, tmp / "build", "fork")  # the data set and the fit, into the cache
        walls, after, evals = ({m: [] for m in MODES} for _ in range(3))
        for r in range(args.runs):
            for mode in MODES:
                run = tmp / f"train_{mode}_{r}"
                walls[mode].append(_run("train.py", common, run, mode))
                after[mode].append(_after_fit(run))
                evals[mode].append(_run("evaluate.py", [f"checkpoint={tmp / 'build'}"], tmp / f"eval_{mode}_{r}", mode))
        same = {what: all(same_run_files(tmp / f"{what}_fork_{r}", tmp / f"{what}_inline_{r}") for r in range(args.runs))
                for what in ("train", "eval")}
        same_none = {what: all(same_run_files(tmp / f"{what}_none_{r}", tmp / f"{what}_inline_{r}", (".npz",))
                               and not list((tmp / f"{what}_none_{r}").glob("*.png")) for r in range(args.runs))
                     for what in ("train", "eval")}
    med = {k: {m: statistics.median(v[m]) for m in MODES} for k, v in
           (("wall", walls), ("after", after), ("eval", evals))}
    print(f"{'python ... (fresh processes, median of ' + str(args.runs) + ')':<64}{'in the run s':>14}{'forked s':>10}"
          f"{'forked/in':>11}{'no pictures s':>15}")
    for key, name in (("wall", "train.py, data set and fit cached: the process"),
                      ("after", "train.py: from the cached fit to the table"),
                      ("eval", "evaluate.py checkpoint=RUN: the process")):
        m = med[key]
        print(f"{name:<64}{m['inline']:>14.2f}{m['fork']:>10.2f}{m['fork'] / m['inline']:>11.2f}{m['none']:>15.2f}")
    for key, vals in (("wall", walls), ("after", after), ("eval", evals)):
        print(f"  runs, {key}: in the run " + ", ".join(f"{v:.2f}" for v in vals["inline"])
              + "; forked " + ", ".join(f"{v:.2f}" for v in vals["fork"])
              + "; no pictures " + ", ".join(f"{v:.2f}" for v in vals["none"]))
    print(f"same files (PNGs, .glb, rollout.npz, results.json but its timings): train.py {same['train']}, "
          f"evaluate.py {same['eval']}")
    print(f"no pictures: no PNG, the same rollout.npz and results.json but its timings: train.py {same_none['train']}, "
          f"evaluate.py {same_none['eval']}")
    print()
    print(f"{'one thread, then two threads at once (median of ' + str(args.runs) + ')':<60}{'1 thread s':>12}"
          f"{'2 threads s':>13}{'work done by 2 / by 1':>23}")
    for name, one, two, ratio in _threads_table(args.runs):
        print(f"{name:<60}{one:>12.3f}{two:>13.3f}{ratio:>23.2f}")


if __name__ == "__main__":
    main()
