"""Timing helpers shared by the benchmark scripts (imported by name: run them as ``python benchmarks/NAME.py``)."""

from __future__ import annotations

import datetime
import gc
import json
import statistics
import time
from pathlib import Path


def alternating_medians(fns: dict, runs: int, reps: int = 1, warm_up: bool = False) -> dict:
    """Median seconds per call of each function in ``fns``, the functions taking turns within each of
    ``runs`` runs (so a drift of the machine's speed reaches all of them alike): per run and function,
    one untimed call first if ``warm_up``, then ``reps`` timed calls."""
    out = {k: [] for k in fns}
    for _ in range(runs):
        for k, fn in fns.items():
            if warm_up:
                fn()
            t = time.perf_counter()
            for _ in range(reps):
                fn()
            out[k].append((time.perf_counter() - t) / reps)
    return {k: statistics.median(v) for k, v in out.items()}


def collector_clock() -> dict:
    """A dict the garbage collector keeps up to date from now on (``gc.callbacks``): ``s``, its seconds; ``all``
    and ``full``, its collections and its full (oldest generation) ones."""
    clock, started = {"s": 0.0, "all": 0, "full": 0}, {}

    def tick(phase, info):
        if phase == "start":
            started["t"] = time.perf_counter()
        else:
            clock["s"] += time.perf_counter() - started["t"]
            clock["all"] += 1
            clock["full"] += info["generation"] == 2

    gc.callbacks.append(tick)
    return clock


def untimed(x, timing=lambda key: key == "seconds"):
    """``x`` (a run's ``results.json``, or a part of it, parsed) without the keys, at any depth, for which
    ``timing(key)`` holds; by default its ``seconds`` keys (the run's and the fit's timings, the L-BFGS history's
    ``seconds``)."""
    if isinstance(x, dict):
        return {k: untimed(v, timing) for k, v in x.items() if not timing(k)}
    if isinstance(x, list):
        return [untimed(v, timing) for v in x]
    return x


def log_stamp(line: str) -> datetime.datetime:
    """The time stamp that opens a line of a run's ``train.log`` (``[2026-12-25 12:00:06,000][...``)."""
    return datetime.datetime.strptime(line[1:24], "%Y-%m-%d %H:%M:%S,%f")


def same_run_files(a: Path, b: Path, suffixes=(".png", ".glb", ".npz")) -> bool:
    """Whether run folders ``a`` and ``b`` hold the same files of ``suffixes`` (at least one), byte for byte, and the
    same ``results.json`` but for its timings (:func:`untimed`)."""
    names = sorted(p.name for p in a.iterdir() if p.suffix in suffixes)
    if names != sorted(p.name for p in b.iterdir() if p.suffix in suffixes) or not names:
        return False
    results = [untimed(json.loads((d / "results.json").read_text())) for d in (a, b)]
    return all((a / n).read_bytes() == (b / n).read_bytes() for n in names) and results[0] == results[1]
