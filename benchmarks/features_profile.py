"""Where the default feature path's time goes: a profile, and the transposed copy into the output alone.

    python benchmarks/features_profile.py [--runs 7] [--keep]
    THP_MEM_ALLOC_ENABLE=1 python benchmarks/features_profile.py [--keep]   # torch's allocations on huge pages

One torch thread, float32, 64,800 random configurations within the limits and one object pose each, as
``benchmarks/bench_kinematics.py``'s default row. Prints the median of ``--runs`` calls of
``TaskFeatures.features_batched`` (the default eager path), the ``torch.profiler`` table of one call (by
operator, then by operator and input shape), and the median time of the chunks' transposed copies
(``_RowsPlan.run``'s last step: batch-last (224, 2048) features into (2048, 224) rows) done four ways,
each checked to give the same bits: into a fresh 64,800-row output as the path does ("direct"), through a
cached (2048, 224) scratch buffer, by tiles of 256 rows, and into one chunk-sized buffer that stays in
cache (the copy without the memory writes), and the chunks copied without transposing into a feature-major
(224, 64,800) buffer (the layout a ``.T`` view of the output would have). Last, one plain write of a 64,800 x 224
float32 output into fresh memory and into memory touched before: the difference is the kernel zeroing the
output's new pages on first touch, which every call pays; on Linux also into a fresh ``mmap`` that the kernel
pre-faults (``MAP_POPULATE``) and into fresh huge-page mappings (``madvise(MADV_HUGEPAGE)``, as
``THP_MEM_ALLOC_ENABLE`` does), each kept until the timing ends. ``--keep`` holds every call's output until the timing ends
(as a data-set build keeps its features), so each call writes fresh memory; without it each output is
freed before the next call.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

N, CHUNK = 64800, 2048


def _median_s(fn, runs: int) -> float:
    fn()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _copies(torch, runs: int) -> dict:
    """Median seconds of the 32 chunk copies of one call, each way (the result checked bit for bit)."""
    Y = torch.randn(224, CHUNK, generator=torch.Generator().manual_seed(0))
    scratch, hot = torch.empty(CHUNK, 224), torch.empty(CHUNK, 224)

    def chunks(copy):
        def run():
            out = torch.empty(N, 224)
            for s in range(0, N, CHUNK):
                n = min(CHUNK, N - s)
                copy(out[s:s + n], Y[:, :n])
            return out
        return run

    def scratch_copy(dst, src):
        scratch[:src.shape[1]].copy_(src.T)
        dst.copy_(scratch[:src.shape[1]])

    def tiles(dst, src):
        for j in range(0, src.shape[1], 256):
            dst[j:j + 256].copy_(src[:, j:j + 256].T)

    ways = {"direct": lambda d, s: d.copy_(s.T), "scratch": scratch_copy, "tiles of 256": tiles}
    ref = chunks(ways["direct"])()
    out = {}
    for name, copy in ways.items():
        assert torch.equal(chunks(copy)(), ref), name
        out[name] = _median_s(chunks(copy), runs)
    out["in cache (one chunk-sized buffer)"] = _median_s(
        lambda: [hot[:min(CHUNK, N - s)].copy_(Y[:, :min(CHUNK, N - s)].T) for s in range(0, N, CHUNK)], runs)

    def feature_major():  # no transpose: the chunks side by side in a (224, N) buffer (the output would be its .T)
        fm = torch.empty(224, N)
        for s in range(0, N, CHUNK):
            n = min(CHUNK, N - s)
            fm[:, s:s + n].copy_(Y[:, :n])
        return fm

    assert torch.equal(feature_major().T, ref), "feature-major"
    out["feature-major, no transpose (a (224, N) buffer)"] = _median_s(feature_major, runs)
    return out


def _fresh_memory(torch, runs: int) -> dict:
    """Median seconds to write a 64,800 x 224 float32 output that is freshly allocated (the kernel
    zeroes every new page on first touch) and one whose pages were touched before."""
    import mmap

    touched = torch.empty(N, 224)
    touched.fill_(0.0)
    out = {"fresh (a new output, as each call makes)": _median_s(lambda: torch.empty(N, 224).fill_(1.0), runs),
           "touched before (the same buffer again)": _median_s(lambda: touched.fill_(1.0), runs)}
    if not hasattr(mmap, "MAP_POPULATE"):  # Linux only
        return out

    def mapped(flags=0, advice=None):  # a fresh anonymous mapping as the output, written once
        m = mmap.mmap(-1, N * 224 * 4, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | flags)
        if advice is not None:
            m.madvise(advice)
        return torch.frombuffer(m, dtype=torch.float32).fill_(1.0)

    kept = []
    out["fresh, mmap with MAP_POPULATE (the kernel pre-faults it)"] = _median_s(
        lambda: mapped(mmap.MAP_POPULATE), runs)
    out["fresh, mmap madvise(MADV_HUGEPAGE), every output kept"] = _median_s(
        lambda: kept.append(mapped(advice=mmap.MADV_HUGEPAGE)), runs)
    kept.clear()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--keep", action="store_true", help="hold every timed call's output (fresh memory per call)")
    args = ap.parse_args()

    import torch

    from tric.core.features import TaskFeatures
    from tric.core.robot import Robot

    torch.set_num_threads(1)
    robot = Robot.load()
    tf = TaskFeatures(robot)
    lo, hi = robot.lower.float(), robot.upper.float()
    q = lo + (hi - lo) * torch.rand(N, 14, generator=torch.Generator().manual_seed(0))
    obj = torch.eye(4).repeat(N, 1, 1)
    obj[:, :3, 3] = torch.tensor([0.55, 0.0, 0.30])
    kept = []
    total = _median_s(lambda: kept.append(tf.features_batched(q, obj)) if args.keep else tf.features_batched(q, obj),
                      args.runs)
    kept.clear()
    print(f"features_batched, {N} configurations, 1 thread, float32: median {total * 1e3:.1f} ms of {args.runs}"
          + (" (outputs kept)" if args.keep else ""))
    with torch.profiler.profile(record_shapes=True) as prof:
        tf.features_batched(q, obj)
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=8))
    print(prof.key_averages(group_by_input_shape=True).table(sort_by="self_cpu_time_total", row_limit=4))
    for name, s in _copies(torch, args.runs).items():
        print(f"transposed copies of one call, {name}: median {s * 1e3:.1f} ms")
    for name, s in _fresh_memory(torch, args.runs).items():
        print(f"writing the 58 MB output once, {name}: median {s * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
