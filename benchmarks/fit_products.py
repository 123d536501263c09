"""The two matrix products of a TRIC fit's evaluation, in other arrangements: faster, and with the same or other bits.

Each L-BFGS evaluation of Eq. (11) on the default data set (``S * M = 64,800`` noisy samples, ``D = 96``
features, ``K + 1 = 31`` rows: the units and the linear term) makes two float64 products over the
samples' features ``y`` (``tric.methods.tric.cost._SigmoidLinear``): the units ``Wc @ y.T`` and the
weight gradient ``G @ y``. They are most of a fit's time (BENCHMARKS.md, sessions 21 and 28). This script
times them, on random data of the same shapes, alternating in one process, one torch thread:

* as whole products (``Wc @ y.T``, ``G @ y``: the fit until session 28, and still for at most
  ``SAMPLE_BLOCK`` samples), the reference row;
* by blocks of ``SAMPLE_BLOCK`` samples, as the fit makes them since session 28 (each block's units into
  the rows' slice, the blocks' weight gradients added into one accumulator);
* with ``y`` stored transposed (``yT = y.T.contiguous()`` once per fit): ``Wc @ yT`` and ``G @ yT.T``;
* with the four restarts of ``python train.py`` as one product each way (``(4 * 31, D)`` weights);

and says whether each gives the same bits as the whole products, restart by restart. A layout whose bits
differ changes the L-BFGS path, so the fits and every result after them. A second table times the whole
forward and backward pass of the cost (``Cost`` through ``_SigmoidLinear``, the element-wise steps
included) with its blocks (the fit's) and as whole products (``SAMPLE_BLOCK`` raised above the sample
count), and compares the value and the weight gradients bit for bit. Usage::

    python benchmarks/fit_products.py [--runs 15]
"""

from __future__ import annotations

import argparse

import torch
from timing import alternating_medians  # benchmarks/timing.py, beside this script

import tric.methods.tric.cost as cost_module
from tric.core.allocator import tune
from tric.methods.tric.cost import Cost


def _products_table(args, y, W, G) -> None:
    N, R, P = args.samples, args.rows, args.restarts
    yT = y.T.contiguous()
    parts = [slice(r * R, (r + 1) * R) for r in range(P)]
    blocks = cost_module._blocks(N)

    def whole():
        return [W[s] @ y.T for s in parts], [G[s] @ y for s in parts]

    def by_blocks():
        f, b = [], []
        for s in parts:
            h, acc = y.new_empty((R, N)), y.new_zeros((R, y.shape[1]))
            for blk in blocks:
                torch.mm(W[s], y[blk].T, out=h[:, blk])
                acc.addmm_(G[s, blk], y[blk])
            f.append(h)
            b.append(acc)
        return f, b

    def transposed():
        return [W[s] @ yT for s in parts], [G[s] @ yT.T for s in parts]

    def one_product():
        f, b = W @ y.T, G @ y
        return [f[s] for s in parts], [b[s] for s in parts]

    reference = "whole products (per restart)"
    variants = {reference: whole, f"by blocks of {cost_module.SAMPLE_BLOCK} (the fit's)": by_blocks,
                "y stored transposed (per restart)": transposed, f"the {P} restarts as one product": one_product}
    ref_f, ref_b = whole()
    times = alternating_medians(variants, args.runs)
    base = times[reference]
    print(f"{P} restarts x (units + weight gradient), {N} x {args.features} samples, {R} rows each; median of "
          f"{args.runs} runs, 1 thread")
    print(f"{'products':40s} {'median ms':>10s} {'ratio':>6s}  same bits (forward, backward) as the whole products")
    for k, fn in variants.items():
        f, b = fn()
        same_f = all(torch.equal(x, r) for x, r in zip(f, ref_f))
        same_b = all(torch.equal(x, r) for x, r in zip(b, ref_b))
        dev = max(float((x - r).abs().max()) for x, r in zip(f + b, ref_f + ref_b))
        m = times[k]
        print(f"{k:40s} {m * 1e3:10.1f} {m / base:6.2f}  {same_f}, {same_b} (largest difference {dev:.2g})")


def _pass_table(args, y) -> None:
    cost = Cost(args.features, args.rows - 1, seed=0)
    params = list(cost.parameters())
    weights = torch.linspace(-1.0, 2.0, y.shape[0], dtype=y.dtype)

    def one_pass():
        f = cost(y)
        return [f.detach(), *torch.autograd.grad((f * weights).sum(), params)]

    block = cost_module.SAMPLE_BLOCK

    def whole():
        cost_module.SAMPLE_BLOCK = 10 ** 12
        try:
            return one_pass()
        finally:
            cost_module.SAMPLE_BLOCK = block

    variants = {"whole products": whole, f"by blocks of {block} (the fit's)": one_pass}
    times = alternating_medians(variants, args.runs)
    ref = whole()
    base = times["whole products"]
    print(f"one restart's cost, forward and backward ({y.shape[0]} samples, K = {args.rows - 1}); median of "
          f"{args.runs} runs")
    print(f"{'pass':40s} {'median ms':>10s} {'ratio':>6s}  same bits (value and the 4 weight gradients)")
    for k, fn in variants.items():
        same = all(torch.equal(a, b) for a, b in zip(fn(), ref))
        m = times[k]
        print(f"{k:40s} {m * 1e3:10.1f} {m / base:6.2f}  {same}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--samples", type=int, default=64800, help="S * M (default: the default data set's)")
    ap.add_argument("--features", type=int, default=96)
    ap.add_argument("--rows", type=int, default=31, help="K + 1")
    ap.add_argument("--restarts", type=int, default=4)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    tune()  # glibc keeps the freed temporaries, as in train.py (tric.core.allocator)
    g = torch.Generator().manual_seed(0)
    N, D, R, P = args.samples, args.features, args.rows, args.restarts
    y = torch.rand(N, D, dtype=torch.float64, generator=g)
    W = torch.randn(P * R, D, dtype=torch.float64, generator=g)
    G = torch.randn(P * R, N, dtype=torch.float64, generator=g)
    _products_table(args, y, W, G)
    print()
    _pass_table(args, y)


if __name__ == "__main__":
    main()
