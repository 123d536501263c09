"""Where a reproduction's time went, and which of its runs equal another reproduction's (not a timing run).

    python benchmarks/reproduction_summary.py OUT [--against OTHER_OUT] [--sweeps PREFIX ...] [--cores N]

Reads every ``results.json`` under ``OUT`` (``bash benchmarks/reproduce.sh OUT``: sweep folders
``OUT/<sweep>/<job>/`` and the teacher's ``OUT/teacher_<set>/``) and prints the number of jobs, the
sum of their own seconds (``seconds``: the job after start-up), and the sum of ``training.seconds``
(L-BFGS and the restarts' selection rollouts) over the fits not served by the cache
(``training.from_cache``), and, over the training jobs, the sum of the spans from each ``train.log``'s
"evaluating on" line to its last line (the evaluation, the run's files and pictures, the table: the part after the
fit, which ``seconds`` does not wholly hold, as it ends before the pictures are written). It then divides the two
sums by ``--cores`` (default: ``os.cpu_count()``): the wall time below which that reproduction could not have run on
that many cores, one job per core, with its jobs computing what they computed at the speed they ran, and the part
of it the fits alone take (the floor issue #15's 10-minute target is measured against in BENCHMARKS.md). With
``--against``, it also counts the jobs whose ``summary`` (timings
left out, at any depth) equals that of the same folder under ``OTHER_OUT``, and lists the others.
``--sweeps`` keeps the folders whose names start with one of the prefixes (e.g. ``obstacle_starts``:
that experiment's three sweeps).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from timing import log_stamp, untimed  # benchmarks/timing.py, beside this script

_TIMING = ("second", "time", "cpu")


def _is_timing(key: str) -> bool:
    """A summary key that holds a timing (``seconds``, ``time_s``, ``cpu_s``, ...)."""
    return any(t in key for t in _TIMING)


def _after_fit(log: Path):
    """Seconds from a job's "evaluating on" log line to its last log line, or None (no such line)."""
    lines = [ln for ln in log.read_text().splitlines() if ln.startswith("[20")]
    start = next((ln for ln in lines if "evaluating on" in ln), None)
    return None if start is None else (log_stamp(lines[-1]) - log_stamp(start)).total_seconds()


def _summary(path: Path) -> dict:
    return untimed(json.loads(path.read_text())["summary"], _is_timing)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--against", type=Path, default=None)
    ap.add_argument("--sweeps", nargs="+", default=None, metavar="PREFIX", help="only folders OUT/PREFIX*")
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 1, help="cores for the wall-time floor")
    args = ap.parse_args()
    if args.cores < 1:
        ap.error(f"--cores must be >= 1, got {args.cores}")

    files = sorted(args.out.glob("*/*/results.json")) + sorted(args.out.glob("teacher_*/results.json"))
    if args.sweeps:
        files = [f for f in files if f.relative_to(args.out).parts[0].startswith(tuple(args.sweeps))]
    jobs = fits = spans = 0
    job_s = fit_s = span_s = 0.0
    for f in files:
        r = json.loads(f.read_text())
        jobs += 1
        job_s += float(r.get("seconds") or 0.0)
        span = _after_fit(f.parent / "train.log") if (f.parent / "train.log").is_file() else None
        if span is not None:
            spans += 1
            span_s += span
        t = r.get("training") or {}
        if t and not t.get("from_cache") and t.get("seconds") is not None:
            fits += 1
            fit_s += float(t["seconds"])
    print(f"{jobs} jobs under {args.out}: their own seconds sum to {job_s:.0f} s; "
          f"{fits} fits not from the cache take {fit_s:.0f} s of it")
    print(f"{spans} training jobs: from \"evaluating on\" to the end of their logs {span_s:.1f} s")
    print(f"on {args.cores} core(s), one job per core, at these jobs' speed: at least {job_s / args.cores:.0f} s of wall, "
          f"of which the fits alone {fit_s / args.cores:.0f} s")
    if args.against is not None:
        same, other = 0, []
        for f in files:
            g = args.against / f.relative_to(args.out)
            if g.is_file() and _summary(f) == _summary(g):
                same += 1
            else:
                other.append(str(f.parent.relative_to(args.out)) + ("" if g.is_file() else " (absent there)"))
        print(f"{same} of {jobs} jobs have the same summary as under {args.against}; the others:")
        for o in other:
            print(f"  {o}")


if __name__ == "__main__":
    main()
