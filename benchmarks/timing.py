"""Timing helpers shared by the benchmark scripts (imported by name: run them as ``python benchmarks/NAME.py``)."""

from __future__ import annotations

import statistics
import time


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
