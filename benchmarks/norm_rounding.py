"""How this build's float64 kernels round the pieces of a 3-vector norm, against exact rational arithmetic
(``fractions.Fraction``; ``float()`` of a Fraction is correctly rounded). Not a timing: it prints, for N random
inputs, how many results of each kernel differ from the exact formula, which is why
``tric.core.features.KeptFeatures`` takes its norms from ``torch.linalg.vector_norm`` and not from an elementwise
rewrite:

* ``torch.linalg.vector_norm`` over a contiguous last dimension of 3 against ``sqrt(fma(x2, x2, fma(x1, x1, x0 * x0)))``
  with a correctly rounded root (the formula it was found to compute);
* ``torch.addcmul(c, a, b)`` against ``fma(a, b, c)``, and against ``c + a * b`` rounded twice;
* ``torch.sqrt`` against the correctly rounded root (``math.sqrt``).

Usage::

    python benchmarks/norm_rounding.py [--n 3000] [--seed 5]
"""

from __future__ import annotations

import argparse
import math
from fractions import Fraction


def _fma(a: float, b: float, c: float) -> float:
    return float(Fraction(a) * Fraction(b) + Fraction(c))


def counts(n: int, seed: int) -> dict:
    """Mismatch counts of the three kernels on ``n`` random float64 inputs each (see the module docstring)."""
    import torch

    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 3, generator=g, dtype=torch.float64)
    exact_norm = torch.tensor([math.sqrt(_fma(z, z, _fma(y, y, w * w))) for w, y, z in x.tolist()], dtype=torch.float64)
    a, b, c = (torch.randn(n, generator=g, dtype=torch.float64) for _ in range(3))
    exact_fma = torch.tensor([_fma(u, v, w) for u, v, w in zip(a.tolist(), b.tolist(), c.tolist())], dtype=torch.float64)
    s = torch.rand(n, generator=g, dtype=torch.float64) * 4.0
    exact_sqrt = torch.tensor([math.sqrt(v) for v in s.tolist()], dtype=torch.float64)
    addcmul = torch.addcmul(c, a, b)
    return {
        "n": n,
        "vector_norm_vs_fma_formula": int((torch.linalg.vector_norm(x, dim=-1) != exact_norm).sum()),
        "addcmul_vs_fma": int((addcmul != exact_fma).sum()),
        "addcmul_vs_two_roundings": int((addcmul != c + a * b).sum()),
        "sqrt_vs_correctly_rounded": int((torch.sqrt(s) != exact_sqrt).sum()),
        "torch": torch.__version__,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    r = counts(args.n, args.seed)
    print(f"torch {r['torch']}, CPU capability {r['cpu_capability']}, {r['n']} float64 inputs per row")
    for k in ("vector_norm_vs_fma_formula", "addcmul_vs_fma", "addcmul_vs_two_roundings", "sqrt_vs_correctly_rounded"):
        print(f"{k:<30}{r[k]:>8} differ")


if __name__ == "__main__":
    main()
