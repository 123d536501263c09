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
* by the fit's blocks, through numpy's ``matmul`` on the same memory: numpy's own BLAS (OpenBLAS in numpy's
  wheels; the table's first line names both libraries), the other BLAS an environment with torch's CPU build
  has (which links MKL; on the AMD EPYC of BENCHMARKS.md's platform C its kernels do these products at 13-23
  GFLOP/s);

and says whether each gives the same bits as the whole products, restart by restart. A layout whose bits
differ changes the L-BFGS path, so the fits and every result after them. A second table times the whole
forward and backward pass of the cost (``Cost`` through ``_SigmoidLinear``, the element-wise steps
included) with its blocks (the fit's) and as whole products (``SAMPLE_BLOCK`` raised above the sample
count), and compares the value and the weight gradients bit for bit. With ``--fit``, a third times the default
job's loss evaluation (Eq. (11) and its gradient, on the data set ``python train.py`` builds, in a temporary
cache) and one whole fit of it, both ways, and compares the evaluation's bits and the fitted weights. Usage::

    python benchmarks/fit_products.py [--runs 15] [--fit [--fit-runs 3] [--seed 2] [--iterations N]]
"""

from __future__ import annotations

import argparse
import contextlib
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # numpy's BLAS on one thread, as torch's (before numpy loads)

import numpy as np  # noqa: E402
import torch  # noqa: E402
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

    yn, Wn, Gn = y.numpy(), W.numpy(), G.numpy()

    def numpy_blocks():  # the fit's blocks and accumulation order, in numpy's BLAS
        f, b = [], []
        for s in parts:
            h, acc = np.empty((R, N)), np.zeros((R, y.shape[1]))
            for blk in blocks:
                h[:, blk] = Wn[s] @ yn[blk].T
                acc += Gn[s, blk] @ yn[blk]
            f.append(torch.from_numpy(h))
            b.append(torch.from_numpy(acc))
        return f, b

    reference = "whole products (per restart)"
    variants = {reference: whole, f"by blocks of {cost_module.SAMPLE_BLOCK} (the fit's)": by_blocks,
                "y stored transposed (per restart)": transposed, f"the {P} restarts as one product": one_product,
                "numpy's BLAS, by the fit's blocks": numpy_blocks}
    ref_f, ref_b = whole()
    times = alternating_medians(variants, args.runs)
    base = times[reference]
    flops = 2 * 2 * P * R * N * args.features  # each restart's two products
    print(f"{P} restarts x (units + weight gradient), {N} x {args.features} samples, {R} rows each; median of "
          f"{args.runs} runs, 1 thread; torch's BLAS: {_torch_blas()}, numpy's: {_numpy_blas()}")
    print(f"{'products':40s} {'median ms':>10s} {'ratio':>6s}  same bits (forward, backward) as the whole products; "
          f"GFLOP/s")
    for k, fn in variants.items():
        f, b = fn()
        same_f = all(torch.equal(x, r) for x, r in zip(f, ref_f))
        same_b = all(torch.equal(x, r) for x, r in zip(b, ref_b))
        dev = max(float((x - r).abs().max()) for x, r in zip(f + b, ref_f + ref_b))
        m = times[k]
        print(f"{k:40s} {m * 1e3:10.1f} {m / base:6.2f}  {same_f}, {same_b} (largest difference {dev:.2g}); "
              f"{flops / m / 1e9:.1f}")


def _torch_blas() -> str:
    """torch's BLAS as its build names it (``BLAS_INFO`` of ``torch.__config__.show()``)."""
    info = torch.__config__.show()
    return next((part.split("=", 1)[1] for part in info.replace(",", " ").split() if part.startswith("BLAS_INFO=")),
                "unknown")


def _numpy_blas() -> str:
    """numpy's BLAS as its build configuration names it."""
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        return f"{blas.get('name', 'unknown')} {blas.get('version', '')}".strip()
    except Exception:  # noqa: BLE001 - an older numpy without mode="dicts"
        return "unknown"


@contextlib.contextmanager
def _whole_products():
    """``SAMPLE_BLOCK`` raised above any sample count: the cost's products whole, as before session 28."""
    block = cost_module.SAMPLE_BLOCK
    cost_module.SAMPLE_BLOCK = 10 ** 12
    try:
        yield
    finally:
        cost_module.SAMPLE_BLOCK = block


def _pass_table(args, y) -> None:
    cost = Cost(args.features, args.rows - 1, seed=0)
    params = list(cost.parameters())
    weights = torch.linspace(-1.0, 2.0, y.shape[0], dtype=y.dtype)

    def one_pass():
        f = cost(y)
        return [f.detach(), *torch.autograd.grad((f * weights).sum(), params)]

    def whole():
        with _whole_products():
            return one_pass()

    variants = {"whole products": whole, f"by blocks of {cost_module.SAMPLE_BLOCK} (the fit's)": one_pass}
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


def _default_steps():
    """The default job's training steps (``python train.py``: its data set, built in a temporary cache, and its
    preprocessing, as ``tric.runs.fitting.fit_method`` fits it) and its settings."""
    import tempfile

    from hydra import compose, initialize_config_dir

    from tric.core.paths import conf_dir
    from tric.runs.fitting import fit_preprocessor
    from tric.runs.settings import as_settings
    from tric.runs.setup import setup
    from tric.runs.training_data import data_spec, dataset

    with tempfile.TemporaryDirectory() as cache, initialize_config_dir(str(conf_dir()), version_base="1.3"):
        s = as_settings(compose("config", overrides=[f"data.cache_dir={cache}"]), "train")
        robot, world = setup(s)
        ds_all, used, dcfg = dataset(s, robot, world, False, data_spec(s, robot))
    ds = ds_all.subset(used)
    return ds.steps(fit_preprocessor(ds, dcfg.M, s.model), dcfg.M, dtype=torch.float64), s


def _fit_table(args) -> None:
    """The default data set's loss evaluation (Eq. (11) and its gradient) and one whole fit, whole and by blocks."""
    from tric.methods.tric.fit import train_cost
    from tric.methods.tric.loss import tric_loss
    from tric.methods.tric.method import loss_weights

    steps, s = _default_steps()
    kw = loss_weights(s.loss)
    cost = Cost(steps.D, int(s.model.K), seed=args.seed)
    params = list(cost.parameters())

    def evaluation():
        obj = tric_loss(cost, steps, **kw, l1_smoothing=1e-3)["objective"]
        return [obj.detach(), *torch.autograd.grad(obj, params)]

    def whole_evaluation():
        with _whole_products():
            return evaluation()

    def fit():
        iterations = int(s.train.iterations) if args.iterations is None else args.iterations
        return train_cost(steps, int(s.model.K), iterations=iterations, seed=args.seed, **kw)

    def whole_fit():
        with _whole_products():
            return fit()

    block = f"by blocks of {cost_module.SAMPLE_BLOCK} (the fit's)"
    evals = alternating_medians({"whole products": whole_evaluation, block: evaluation}, args.runs, warm_up=True)
    same_eval = all(torch.equal(a, b) for a, b in zip(evaluation(), whole_evaluation()))
    fits = alternating_medians({"whole products": whole_fit, block: fit}, args.fit_runs)
    (c1, h1), (c2, h2) = whole_fit(), fit()
    same_fit = all(torch.equal(a, b) for a, b in zip(c1.state_dict().values(), c2.state_dict().values()))
    print(f"the default data set ({steps.S} steps x {steps.M} samples, D = {steps.D}, K = {s.model.K}), seed "
          f"{args.seed}: one loss evaluation (median of {args.runs}) and one fit ({h2['func_evals'][-1]} evaluations, "
          f"median of {args.fit_runs})")
    print(f"{'':40s} {'evaluation ms':>14s} {'fit s':>8s}  same bits (evaluation; the fit's weights)")
    for k in evals:
        print(f"{k:40s} {evals[k] * 1e3:14.1f} {fits[k]:8.2f}  {same_eval}; {same_fit}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--samples", type=int, default=64800, help="S * M (default: the default data set's)")
    ap.add_argument("--features", type=int, default=96)
    ap.add_argument("--rows", type=int, default=31, help="K + 1")
    ap.add_argument("--restarts", type=int, default=4)
    ap.add_argument("--fit", action="store_true", help="also time the default data set's loss evaluation and one fit")
    ap.add_argument("--fit-runs", type=int, default=3, help="fits of each kind with --fit")
    ap.add_argument("--seed", type=int, default=2, help="the fit's seed with --fit (2: the default job's kept restart)")
    ap.add_argument("--iterations", type=int, default=None, help="L-BFGS iterations with --fit (default: train.iterations)")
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
    if args.fit:
        print()
        _fit_table(args)


if __name__ == "__main__":
    main()
