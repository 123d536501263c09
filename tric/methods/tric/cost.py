"""The learned cost f(y): K sigmoid units plus a linear term, Eqs. (19)-(20).

.. math::

    f(y; w) = W_2^T \\sigma(W_1 y + b) + W_3^T y, \\qquad \\sigma(a) = 1 / (1 + e^{-a})

Conventions and deviations from the paper (Sec. 4.1):

* Sign: Eq. (19) writes ``z = 1 / (1 + e^{W1 y})``, i.e. ``sigma(-W1 y)``. We use the usual
  logistic ``sigma(W1 y + b)``; the two are the same family (flip the sign of ``W1`` and ``b``).
* Bias: a bias ``b`` (K,) is added inside the sigmoid. Eq. (19) has none; without it every unit
  is centred on ``y = 0``, a corner of the preprocessed feature cube ``[0, 1]^D``. ``b`` is not a
  feature weight: it is left out of the L1 term and of the feature scores.
* ``W3`` has one entry per *feature*, ``W3 in R^D``: the paper's ``W3 in R^K`` is a typo (the
  product ``y^T W3`` needs ``D`` entries).
* No constant offset: the losses of Eqs. (15)-(16) and the controller of Eq. (9) only see
  differences and gradients of ``f``.
* ``K = 0`` is the linear model ``f(y) = W3^T y``; it has no ``W1``, ``b``, ``W2``.

Initialisation (seeded, drawn in float64 from a private ``torch.Generator`` and then cast, so
float32 and float64 models of one seed start from the same numbers): the PyTorch ``nn.Linear``
default, ``W1, b ~ U(-1/sqrt(D), 1/sqrt(D))``, ``W2 ~ U(-1/sqrt(K), 1/sqrt(K))`` and
``W3 ~ U(-1/sqrt(D), 1/sqrt(D))``. ``W3`` is not started at zero so that the linear model has a
non-zero gradient and the cosine of Eq. (16) is defined from the first iteration.
"""

from __future__ import annotations

import math
from typing import Mapping

import torch
from torch import nn

PARAMETER_NAMES = ("W1", "b", "W2", "W3")
"""Parameter names of :class:`Cost` (``K = 0``: only ``W3``)."""

L1_PARAMETER_NAMES = ("W1", "W2", "W3")
"""The parameters that enter ``||w||_1`` of Eq. (11) (the bias ``b`` does not)."""


SAMPLE_BLOCK = 2304
"""Samples per block of :class:`_SigmoidLinear`'s products when ``y`` has more rows than this.

Each block's rows of ``y`` (1.8 MB in float64 at ``D = 96``) stay in cache while the block's units are
computed from them, passed through the sigmoid and summed, and again while their part of the weight
gradient is added up in the backward pass: one loss evaluation of the default fit takes 0.77x the time it took
with the whole products, one fit 0.71-0.82x (``python benchmarks/fit_products.py --fit``; BENCHMARKS.md,
session 28).

The results are the whole products' to the last bit (one thread; ``tests/test_cost_losses.py``):

* the units: a block starts at a multiple of 2304, so each output column is computed by the BLAS
  micro-kernel that computes it in the whole product. On this project's machines MKL's double-precision
  kernel covers 24 samples (a block starting off a multiple of 24 gives other bits); 2304 is also a
  multiple of 8, 12, 16, 32 and 48;
* the weight gradient: the blocks are added into one accumulator in sample order (``addmm_``), which gives
  the whole product's sums;
* the element-wise steps run block by block only where every row of a block is a whole number of vector
  steps (:func:`_lanes`), so no element moves between a vectorised loop and its scalar remainder (whose
  ``exp`` can differ in the last bit); otherwise they run on the whole tensors, as before.
"""


def _lanes(t: torch.Tensor) -> int:
    """Elements of two 512-bit vectors of ``t``'s dtype: the step of ATen's widest vectorised CPU loops."""
    return 128 // t.element_size()


def _blocks(N: int) -> list:
    """Row blocks of ``N`` samples: starts at multiples of :data:`SAMPLE_BLOCK`, a short last block joined to the one
    before (MKL gives a product over fewer than 12 samples other kernels, and other bits)."""
    starts = list(range(0, N, SAMPLE_BLOCK))
    if len(starts) > 1 and N - starts[-1] < SAMPLE_BLOCK // 4:
        starts.pop()
    return [slice(a, b) for a, b in zip(starts, starts[1:] + [N])]


def _block_plan(t: torch.Tensor, N: int):
    """``(blocks, by_block)`` for ``N`` samples: ``(None, False)`` up to :data:`SAMPLE_BLOCK` (the whole products);
    else the row blocks (:func:`_blocks`) and whether the element-wise steps run in them too (each block's rows a
    whole number of vector steps, :func:`_lanes`)."""
    if N <= SAMPLE_BLOCK:
        return None, False
    return _blocks(N), N % _lanes(t) == 0


def _units(h, b, W2, out=None):
    """``z = sigmoid(h[:K] + b)`` in place and ``f = h[K] + z^T W2`` for the product's rows ``h`` (K+1, n)."""
    K = h.shape[0] - 1
    z = h[:K]
    z.add_(b.unsqueeze(1)).sigmoid_()
    return torch.addmv(h[K], z.T, W2, out=out), z


def _sigmoid_linear(y, W1, b, W2, W3):
    """:class:`_SigmoidLinear`'s forward: ``f`` (N,), the units ``z`` (K, N) and ``[W1; W3]`` (K+1, D)."""
    K, N = W1.shape[0], y.shape[0]
    Wc = torch.cat([W1, W3.unsqueeze(0)])  # (K+1, D)
    blocks, by_block = _block_plan(y, N)
    if blocks is None:  # one product (the control cycle's calls, which a traced cycle records)
        h = Wc @ y.T  # (K+1, N): the unit rows form one contiguous block
    else:
        h, f = y.new_empty((K + 1, N)), y.new_empty(N)
        for s in blocks:
            torch.mm(Wc, y[s].T, out=h[:, s])
            if by_block:
                _units(h[:, s], b, W2, out=f[s])
    if not by_block:
        return (*_units(h, b, W2), Wc)
    return f, h[:K], Wc


def _unit_gradient(G, z, W2, gf):
    """``G[:K] = z (1 - z) W2 gf^T`` and ``G[K] = gf``, the backward pass's gradient of the product's rows."""
    K = z.shape[0]
    Gk = G[:K]
    torch.addcmul(z, z, z, value=-1.0, out=Gk)  # z (1 - z)
    Gk.mul_(torch.outer(W2, gf))
    G[K] = gf


class _SigmoidLinear(torch.autograd.Function):
    """``f = W2^T sigmoid(W1 y + b) + W3^T y`` for ``y`` (N, D) with a hand-written backward.

    The hot path of Eq. (15) (``N = S * M`` noisy samples): one matrix product over ``y`` for
    the units and the linear term together in the forward pass and one in the backward pass
    (above :data:`SAMPLE_BLOCK` samples by blocks of rows, with the same bits), without the
    zero-filled slice gradients autograd would build. First derivatives only
    (``once_differentiable``); ``Cost.grad_y`` is the differentiable gradient in ``y``.
    """

    @staticmethod
    def forward(ctx, y, W1, b, W2, W3):
        f, z, Wc = _sigmoid_linear(y, W1, b, W2, W3)
        ctx.save_for_backward(y, z, Wc, W2)
        return f

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gf):
        y, z, Wc, W2 = ctx.saved_tensors
        K, N = z.shape
        G = torch.empty((K + 1, N), dtype=z.dtype, device=z.device)
        Gk = G[:K]
        blocks, by_block = _block_plan(z, N)
        if not by_block:
            _unit_gradient(G, z, W2, gf)
        if blocks is None:
            gWc = G @ y
        else:  # one accumulator, the blocks in sample order
            gWc = y.new_zeros((K + 1, y.shape[1]))
            for s in blocks:
                if by_block:
                    _unit_gradient(G[:, s], z[:, s], W2, gf[s])
                gWc.addmm_(G[:, s], y[s])
        gy = G.T @ Wc if ctx.needs_input_grad[0] else None
        return gy, gWc[:K], Gk.sum(1), z @ gf, gWc[K]


class Cost(nn.Module):
    """The cost ``f(y; w)`` of Eqs. (19)-(20) on preprocessed features ``y``.

    Parameters
    ----------
    D : int
        Number of features (inputs).
    K : int
        Number of sigmoid units; ``0`` gives the linear model.
    seed : int
        Seed of the initialisation (see the module docstring).
    dtype : torch.dtype
        Parameter dtype.

    Attributes
    ----------
    W1 : (K, D) Parameter or None
    b : (K,) Parameter or None
    W2 : (K,) Parameter or None
    W3 : (D,) Parameter
    """

    def __init__(self, D: int, K: int = 30, *, seed: int = 0, dtype: torch.dtype = torch.float64):
        super().__init__()
        if D < 1 or K < 0:
            raise ValueError(f"Cost needs D >= 1 and K >= 0, got D={D}, K={K}")
        self.D, self.K = int(D), int(K)
        gen = torch.Generator().manual_seed(int(seed))

        def uniform(shape, bound):
            x = (torch.rand(shape, generator=gen, dtype=torch.float64) * 2.0 - 1.0) * bound
            return nn.Parameter(x.to(dtype))

        if self.K > 0:
            self.W1 = uniform((self.K, self.D), 1.0 / math.sqrt(self.D))
            self.b = uniform((self.K,), 1.0 / math.sqrt(self.D))
            self.W2 = uniform((self.K,), 1.0 / math.sqrt(self.K))
        else:
            self.W1 = self.b = self.W2 = None
        self.W3 = uniform((self.D,), 1.0 / math.sqrt(self.D))

    @classmethod
    def from_state_dict(cls, state_dict: Mapping[str, torch.Tensor], K: int, D: int) -> "Cost":
        """Rebuild a cost from :meth:`state_dict` tensors (checkpoint loading, no unpickling).

        Parameters
        ----------
        state_dict : mapping of str to tensor
            ``W3`` (D,) and, for ``K > 0``, ``W1`` (K, D), ``b`` (K,), ``W2`` (K,).
        K, D : int
            Expected sizes; a mismatch raises ``ValueError``.

        Returns
        -------
        Cost
            With the dtype of ``state_dict["W3"]``.
        """
        expected = {"W3": (D,)}
        if K > 0:
            expected.update({"W1": (K, D), "b": (K,), "W2": (K,)})
        keys = set(state_dict)
        if keys != set(expected):
            raise ValueError(f"Cost state dict for K={K}, D={D} needs keys {sorted(expected)}, got {sorted(keys)}")
        for name, shape in expected.items():
            if tuple(state_dict[name].shape) != shape:
                raise ValueError(f"Cost state dict: {name} has shape {tuple(state_dict[name].shape)}, expected {shape}")
        cost = cls(D, K, dtype=state_dict["W3"].dtype)
        cost.load_state_dict({k: torch.as_tensor(v) for k, v in state_dict.items()})
        return cost

    def extra_repr(self) -> str:
        return f"D={self.D}, K={self.K}, dtype={self.W3.dtype}"

    def _hidden(self, y: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(y @ self.W1.T + self.b)

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        """Cost values, Eq. (20).

        Parameters
        ----------
        y : (..., D) tensor
            Preprocessed features.

        Returns
        -------
        (...,) tensor
        """
        if self.K == 0:
            return y @ self.W3
        flat = y.reshape(-1, self.D)
        if not torch.is_grad_enabled():  # the same products without the autograd Function (a traced cycle records them)
            return _sigmoid_linear(flat, self.W1, self.b, self.W2, self.W3)[0].reshape(y.shape[:-1])
        return _SigmoidLinear.apply(flat, self.W1, self.b, self.W2, self.W3).reshape(y.shape[:-1])

    def grad_y(self, y: torch.Tensor) -> torch.Tensor:
        """Analytic ``df/dy = W1^T (W2 * z * (1 - z)) + W3``, differentiable in the parameters.

        Parameters
        ----------
        y : (..., D) tensor

        Returns
        -------
        (..., D) tensor
        """
        g = self.W3.expand(y.shape)
        if self.K > 0:
            z = self._hidden(y)
            g = g + (z * (1.0 - z) * self.W2) @ self.W1
        return g

    def grad_q(self, y: torch.Tensor, J: torch.Tensor) -> torch.Tensor:
        """Joint-space gradient of ``f o phi``, Eq. (10): ``df/dy @ dphi/dq``.

        Differentiable in the parameters, so the weight gradient of anything built on it
        contains Eq. (17) automatically.

        Parameters
        ----------
        y : (..., D) tensor
            Features at ``q``.
        J : (..., D, n) tensor
            Feature Jacobian ``dphi/dq`` at ``q`` (``n = 14`` joints).

        Returns
        -------
        (..., n) tensor
        """
        return (self.grad_y(y).unsqueeze(-2) @ J).squeeze(-2)

    def l1_parameters(self) -> list[torch.Tensor]:
        """The parameters entering ``||w||_1`` of Eq. (11): ``W1, W2, W3`` (not ``b``)."""
        return [p for p in (self.W1, self.W2, self.W3) if p is not None]

    def scores(self) -> torch.Tensor:
        """Feature scores of Sec. 4.3, ``s(y) = |W1|^T |W2| + |W3|``.

        Returns
        -------
        (D,) tensor
            Non-negative, detached.
        """
        with torch.no_grad():
            s = self.W3.abs().clone()
            if self.K > 0:
                s += self.W1.abs().T @ self.W2.abs()
        return s

    @torch.no_grad()
    def normalize_(self) -> float:
        """Divide ``W2`` and ``W3`` by ``sum|W2| + sum|W3|`` in place (Sec. 4.1).

        ``f`` is scaled by a positive constant, so the direction of ``grad_q`` and hence the
        motion of Eq. (9) are unchanged (the training losses are not scale invariant: call it
        after training, not during).

        Returns
        -------
        float
            The divisor ``c``. A zero divisor raises ``ValueError``.
        """
        c = self.W3.abs().sum()
        if self.K > 0:
            c = c + self.W2.abs().sum()
        c = float(c)
        if not c > 0.0 or not math.isfinite(c):
            raise ValueError(f"cannot normalise a cost with sum|W2| + sum|W3| = {c}")
        self.W3.div_(c)
        if self.K > 0:
            self.W2.div_(c)
        return c
