"""The two matrix products of a TRIC fit's evaluation, in other layouts: faster, and with other bits.

Each L-BFGS evaluation of Eq. (11) on the default data set (``S * M = 64,800`` noisy samples, ``D = 96``
features, ``K + 1 = 31`` rows: the units and the linear term) makes two float64 products over the
samples' features ``y`` (``tric.methods.tric.cost._SigmoidLinear``): the units ``Wc @ y.T`` and the
weight gradient ``G @ y``. They are most of a fit's time (BENCHMARKS.md, session 21). This script times
them as the fit makes them and in two other arrangements, on random data of the same shapes, alternating
in one process, one torch thread:

* ``y`` stored transposed (``yT = y.T.contiguous()`` once per fit): ``Wc @ yT`` and ``G @ yT.T``;
* the four restarts of ``python train.py`` as one product each way (``(4 * 31, D)`` weights).

and says whether each gives the same bits as the fit's own products, restart by restart. A layout whose
bits differ changes the L-BFGS path, so the fits and every result after them. Usage::

    python benchmarks/fit_products.py [--runs 15]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--samples", type=int, default=64800, help="S * M (default: the default data set's)")
    ap.add_argument("--features", type=int, default=96)
    ap.add_argument("--rows", type=int, default=31, help="K + 1")
    ap.add_argument("--restarts", type=int, default=4)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(0)
    N, D, R, P = args.samples, args.features, args.rows, args.restarts
    y = torch.rand(N, D, dtype=torch.float64, generator=g)
    W = torch.randn(P * R, D, dtype=torch.float64, generator=g)
    G = torch.randn(P * R, N, dtype=torch.float64, generator=g)
    yT = y.T.contiguous()
    parts = [slice(r * R, (r + 1) * R) for r in range(P)]

    def fit_layout():
        return [W[s] @ y.T for s in parts], [G[s] @ y for s in parts]

    def transposed():
        return [W[s] @ yT for s in parts], [G[s] @ yT.T for s in parts]

    def one_product():
        f, b = W @ y.T, G @ y
        return [f[s] for s in parts], [b[s] for s in parts]

    variants = {"as the fit makes them (per restart)": fit_layout, "y stored transposed (per restart)": transposed,
                f"the {P} restarts as one product": one_product}
    ref_f, ref_b = fit_layout()
    times = {k: [] for k in variants}
    for _ in range(args.runs):
        for k, fn in variants.items():
            t = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t)
    base = statistics.median(times["as the fit makes them (per restart)"])
    print(f"{P} restarts x (units + weight gradient), {N} x {D} samples, {R} rows each; median of {args.runs} runs, "
          "1 thread")
    print(f"{'products':40s} {'median ms':>10s} {'ratio':>6s}  same bits (forward, backward) as the fit's")
    for k, fn in variants.items():
        f, b = fn()
        same_f = all(torch.equal(x, r) for x, r in zip(f, ref_f))
        same_b = all(torch.equal(x, r) for x, r in zip(b, ref_b))
        dev = max(float((x - r).abs().max()) for x, r in zip(f + b, ref_f + ref_b))
        m = statistics.median(times[k])
        print(f"{k:40s} {m * 1e3:10.1f} {m / base:6.2f}  {same_f}, {same_b} (largest difference {dev:.2g})")


if __name__ == "__main__":
    main()
