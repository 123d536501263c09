"""A run with the garbage collector as before (``TRIC_GC=0``) and with the start-up's objects frozen out of it (the
default since session 30, :mod:`tric.core.collector`), in fresh processes, alternating:

* ``python train.py`` on the default job from an empty cache (each run its own): the data set, the 4 restarts,
  the evaluation, the pictures and the table;
* ``python evaluate.py checkpoint=RUN`` on the first run's checkpoint.

Per run: the wall time of the process, and, in the run's own process (not its forked picture children), the
seconds the collector took, its full collections, the objects frozen at the end and the peak resident memory
(``gc.callbacks`` and ``getrusage``, installed by a bootstrap that then runs the script with ``runpy``, so the
script's own first line still comes first). Then it checks that both ways wrote the same files: every PNG, the
``.glb`` and ``rollout.npz`` byte for byte, and ``results.json`` but for its timings.

Last, in this process with a run's modules loaded, the first run's grasp pictures (``tric.runs.tblog.grasp_pictures``:
the figure, its PNG and the glTF scene) drawn in forked children (``tric.runs.background.Background``), alternating
the child's collector as before and with what it inherited frozen (``TRIC_GC``, read by the child): the handle's
wall time, the child's own seconds for the pictures, its collector's seconds and full collections, and whether the
pictures are the same bytes. Usage::

    python benchmarks/run_gc.py [--runs 3] [--json OUT] [--train-overrides KEY=VALUE ...]   # a smaller job: the test's
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timing import collector_clock, same_run_files  # benchmarks/timing.py, beside this script

ROOT = Path(__file__).resolve().parents[1]

MODES = ("off", "frozen")  # TRIC_GC=0 (the collector as before), the default

# the collector's seconds, its collections (all, full) in this process, the objects frozen and the peak resident
# memory (MB), written at exit (the scripts' fast exit runs atexit)
BOOT = r"""
import atexit, gc, json, os, resource, runpy, sys
sys.path.insert(0, os.environ["TRIC_GC_BENCH"])
from timing import collector_clock  # benchmarks/timing.py: stdlib only, so the script's first line still comes first
_t, _pid = collector_clock(), os.getpid()
atexit.register(lambda: os.getpid() == _pid and open(os.environ["TRIC_GC_PROBE"], "w").write(
    json.dumps({**_t, "frozen": gc.get_freeze_count(),
                "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})))
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def _run(script: str, overrides: list, out: Path, mode: str) -> dict:
    probe = out.with_suffix(".gc.json")
    env = dict(os.environ, TRIC_GC="0" if mode == "off" else "1", TRIC_GC_PROBE=str(probe),
               TRIC_GC_BENCH=str(Path(__file__).resolve().parent))
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", BOOT, str(ROOT / script), *overrides, f"hydra.run.dir={out}"], cwd=ROOT,
                   env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t
    return {"wall": wall, **json.loads(probe.read_text())}


def _child_table(run: Path, runs: int) -> dict:
    """The grasp pictures of ``run`` drawn in forked children, alternating ``TRIC_GC=0`` and the default."""
    import gc

    import numpy as np
    import torch
    import torch._dynamo  # noqa: F401 - what the first L-BFGS optimiser of a training run imports

    import tric.runs.jobs  # noqa: F401 - a run's modules (torch, Hydra, the jobs), so the child inherits a run's heap
    import tric.viz.render  # noqa: F401 - matplotlib, as the run has it
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.runs.background import Background
    from tric.runs.tblog import grasp_pictures

    robot, scenes = Robot.load(), load_scene_set("validation")
    q = torch.from_numpy(np.load(run / "rollout.npz")["q"][:, -1])
    names = [sc.name for sc in scenes]

    def job():
        acc = collector_clock()
        t = time.perf_counter()
        pics, glb = grasp_pictures(robot, q, scenes, names, [0.05] * len(names), [True] * len(names), "tric")
        return {"child": time.perf_counter() - t, "s": acc["s"], "full": acc["full"],
                "bytes": [p.png for p in pics] + [glb]}

    rows, before = {m: [] for m in MODES}, os.environ.get("TRIC_GC")
    try:
        for _ in range(runs):
            for mode in MODES:
                os.environ["TRIC_GC"] = "0" if mode == "off" else "1"
                t = time.perf_counter()
                r = Background(job, "the grasp pictures").result()
                rows[mode].append({"wall": time.perf_counter() - t, **r})
    finally:
        if before is None:
            os.environ.pop("TRIC_GC", None)
        else:
            os.environ["TRIC_GC"] = before
    same = all(x["bytes"] == rows["off"][0]["bytes"] for m in MODES for x in rows[m])
    for m in MODES:
        for x in rows[m]:
            del x["bytes"]
    return {"rows": rows, "same": same, "objects": len(gc.get_objects())}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json", default=None, help="write the figures there")
    ap.add_argument("--train-overrides", nargs="*", default=[], metavar="KEY=VALUE",
                    help="more overrides for train.py (a smaller job; default: none, the default job)")
    args = ap.parse_args(argv)
    rows = {what: {m: [] for m in MODES} for what in ("train", "eval")}
    with tempfile.TemporaryDirectory(prefix="tric-run-gc-") as tmp:
        tmp = Path(tmp)
        for r in range(args.runs):
            for mode in MODES:
                run = tmp / f"train_{mode}_{r}"
                rows["train"][mode].append(_run("train.py", [f"data.cache_dir={tmp / f'cache_{mode}_{r}'}",
                                                             *args.train_overrides], run, mode))
        for r in range(args.runs):
            for mode in MODES:
                rows["eval"][mode].append(_run("evaluate.py", [f"checkpoint={tmp / 'train_off_0'}"],
                                               tmp / f"eval_{mode}_{r}", mode))
        same = {what: all(same_run_files(tmp / f"{what}_frozen_{r}", tmp / f"{what}_off_{r}") for r in range(args.runs))
                for what in ("train", "eval")}
        child = _child_table(tmp / "train_off_0", args.runs)
    med = {what: {m: {k: statistics.median(x[k] for x in v[m]) for k in ("wall", "s", "full", "rss")} for m in MODES}
           for what, v in rows.items()}
    print(f"{'fresh processes, median of ' + str(args.runs):<52}{'TRIC_GC=0 s':>12}{'frozen s':>10}{'ratio':>7}"
          f"{'GC s (full): TRIC_GC=0':>25}{'frozen':>15}{'peak MB: off':>13}{'frozen':>8}")
    for what, name in (("train", "python train.py from an empty cache"), ("eval", "python evaluate.py checkpoint=RUN")):
        o, f = med[what]["off"], med[what]["frozen"]
        print(f"{name:<52}{o['wall']:>12.2f}{f['wall']:>10.2f}{f['wall'] / o['wall']:>7.2f}"
              f"{o['s']:>17.3f} ({o['full']:.0f}){f['s']:>9.3f} ({f['full']:.0f})"
              f"{o['rss']:>12.0f}{f['rss']:>9.0f}")
        for mode in MODES:
            print(f"  {mode}: wall " + ", ".join(f"{x['wall']:.2f}" for x in rows[what][mode])
                  + "; GC s " + ", ".join(f"{x['s']:.3f}" for x in rows[what][mode]))
    print("objects frozen at the end of each process: " + "; ".join(
        f"{what} {mode} " + ", ".join(str(x["frozen"]) for x in rows[what][mode]) for what in rows for mode in MODES))
    print(f"same files (PNGs, .glb, rollout.npz, results.json but its timings): train.py {same['train']}, "
          f"evaluate.py {same['eval']}")
    print()
    print(f"{'the grasp pictures in a forked child, median of ' + str(args.runs):<52}{'TRIC_GC=0 s':>12}{'frozen s':>10}"
          f"{'ratio':>7}  (this process tracks {child['objects']:,} objects)")
    for key, name in (("wall", "the handle: fork to result"), ("child", "the child's pictures"),
                      ("s", "the child's collector"), ("full", "the child's full collections")):
        o, f = (statistics.median(x[key] for x in child["rows"][m]) for m in MODES)
        print(f"  {name:<50}{o:>12.3f}{f:>10.3f}{(f / o if o else float('nan')):>7.2f}")
    print(f"the same pictures (PNG and .glb bytes) in every child: {child['same']}")
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": rows, "medians": med, "same_files": same, "child": child},
                                              indent=1))


if __name__ == "__main__":
    main()
