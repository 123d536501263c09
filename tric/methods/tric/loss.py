"""The TRIC training loss, Eq. (11), its terms Eqs. (15)-(16), and the data it reads.

Normalisation (a deliberate choice; the paper sums):

* Eq. (11) sums ``alpha_n L_n + alpha_g L_g`` over all demonstration steps ``(i, t)``. Here the
  default ``reduction="mean"`` *averages* over the ``S`` steps instead::

      L = alpha_n * mean_s L_n(s) + alpha_g * mean_s L_g(s) + alpha_w * ||w||_1

  This equals the paper's sum with ``alpha_w`` replaced by ``S * alpha_w`` (and the whole
  objective divided by ``S``), so the ratio ``alpha_n : alpha_g`` keeps the paper's meaning while
  the strength of the L1 term no longer shrinks as data are added (with the literal sum and
  ``S = 1080`` the default ``alpha_w = 0.001`` would be ~1e-6 per step, i.e. practically off).
  With ``S = 1080``, ``M = 60``, noise ``sigma = 0.05`` (``||q~ - q|| ~ 0.19``), the defaults give
  ``alpha_n L_n ~ 2 * 60 * 0.19 * log 2 ~ 16`` at initialisation, ``alpha_g |L_g| <= 0.4`` and an
  L1 term that bounds the growth of ``f`` which the log loss alone would reward forever.
  ``reduction="sum"`` gives the literal Eq. (11).
* Inside one step ``L_n`` *sums* over the ``M`` noisy samples as Eq. (15) does, so (as in the
  paper's Fig. 5 experiment, which keeps the ``alpha``) its weight grows with ``M``.
* ``||w||_1`` is over ``W1, W2, W3`` -- the weights that select features; the sigmoid bias
  ``b`` is not penalised (it is not in the paper's ``w`` and selects nothing).
* A term whose ``alpha`` is 0 is not computed (``alpha_g = 0`` needs no Jacobians:
  :attr:`Steps.J` may be ``None``) and its key is absent from the returned dict.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import torch
import torch.nn.functional as F

from tric.methods.tric.cost import Cost


@dataclass
class Steps:
    """All demonstration steps ``(i, t)``, ``t = 1..T_i``, flattened, with their noisy samples.

    Produced by the data-set module. Demonstrations may differ in length.

    Attributes
    ----------
    y : (S, D) tensor
        Features of the demonstration state ``q_t`` (preprocessed).
    J : (S, D, n) tensor or None
        Feature Jacobians ``dphi/dq`` at ``q_t``, chained through the preprocessing
        (``n = 14``). May be ``None`` when only ``alpha_g = 0`` is trained.
    dq : (S, n) tensor
        The demonstrated step ``q_t - q_{t-1}``.
    y_noise : (S, M, D) tensor
        Features of the noisy samples ``q~_{t,m} = q_{t-1} + N(0, sigma)``, Eqs. (12)-(13).
    eps : (S, M) tensor
        Their weights, Eq. (14) (see :func:`sample_weights`).
    demo : (S,) long tensor
        Index of the demonstration ``i`` each step belongs to.
    t : (S,) long tensor
        Time index ``t`` (1-based) of each step.
    """

    y: torch.Tensor
    J: Optional[torch.Tensor]
    dq: torch.Tensor
    y_noise: torch.Tensor
    eps: torch.Tensor
    demo: torch.Tensor
    t: torch.Tensor

    def __post_init__(self):
        if self.y.ndim != 2:
            raise ValueError(f"Steps.y must be (S, D), got shape {tuple(self.y.shape)}")
        S, D = self.y.shape
        n = self.dq.shape[-1] if self.dq.ndim == 2 else None
        want = {
            "dq": (S, n),
            "y_noise": (S, self.y_noise.shape[1] if self.y_noise.ndim == 3 else None, D),
            "demo": (S,),
            "t": (S,),
        }
        if self.J is not None:
            want["J"] = (S, D, n)
        for name, shape in want.items():
            got = tuple(getattr(self, name).shape)
            if None in shape or got != shape:
                raise ValueError(f"Steps.{name} has shape {got}, expected {tuple('?' if s is None else s for s in shape)}"
                                 f" (S={S}, D={D})")
        M = self.y_noise.shape[1]
        if tuple(self.eps.shape) != (S, M):
            raise ValueError(f"Steps.eps has shape {tuple(self.eps.shape)}, expected {(S, M)}")
        for name in ("demo", "t"):
            if getattr(self, name).dtype != torch.long:
                raise ValueError(f"Steps.{name} must be a long tensor, got {getattr(self, name).dtype}")

    @property
    def S(self) -> int:
        """Number of steps."""
        return self.y.shape[0]

    @property
    def D(self) -> int:
        """Feature dimension."""
        return self.y.shape[1]

    @property
    def M(self) -> int:
        """Noisy samples per step."""
        return self.y_noise.shape[1]

    @property
    def n_demos(self) -> int:
        """Number of distinct demonstrations present."""
        return int(torch.unique(self.demo).numel())

    def _fields(self):
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def subset(self, mask_or_index: torch.Tensor) -> "Steps":
        """The steps picked by a boolean mask (S,) or a long index (e.g. ``torch.isin(demo, ids)``).

        Parameters
        ----------
        mask_or_index : (S,) bool tensor or (S',) long tensor

        Returns
        -------
        Steps
        """
        idx = torch.as_tensor(mask_or_index)
        if idx.dtype == torch.bool and idx.shape != (self.S,):
            raise ValueError(f"subset mask has shape {tuple(idx.shape)}, expected ({self.S},)")
        return Steps(**{k: (None if v is None else v[idx]) for k, v in self._fields().items()})

    def select_samples(self, M: int) -> "Steps":
        """Keep the first ``M`` noisy samples of every step (``data.M`` below the generated count).

        Parameters
        ----------
        M : int
            ``1 <= M <= self.M``.

        Returns
        -------
        Steps
        """
        if not 1 <= M <= self.M:
            raise ValueError(f"select_samples: need 1 <= M <= {self.M}, got {M}")
        return dataclasses.replace(self, y_noise=self.y_noise[:, :M], eps=self.eps[:, :M])

    def to(self, dtype: torch.dtype) -> "Steps":
        """A copy with floating tensors cast to ``dtype`` (index tensors stay long)."""
        return Steps(**{k: (v if v is None or not v.is_floating_point() else v.to(dtype))
                        for k, v in self._fields().items()})


def sample_weights(q_demo: torch.Tensor, q_noise: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """Weights of the noisy samples, Eq. (14): distance to the demonstration *ahead* in time.

    ``eps[i, t-1, m] = min_{gamma = 0..T_i - t} || q^i_{t+gamma} - q~^i_{t,m} ||_2``.
    (Eq. (14) prints the range as ``gamma in {0, T - t}``; it is the integer range.) A sample
    near a future state gets ~0 weight, one near a past state or off the path a large one.

    Parameters
    ----------
    q_demo : (N, T+1, n) tensor
        Demonstrations ``q_0..q_{T_i}``, padded after ``T_i``.
    q_noise : (N, T, M, n) tensor
        Noisy samples of steps ``t = 1..T`` (index ``t - 1``).
    lengths : (N,) long tensor
        ``T_i`` (number of steps) of each demonstration, ``1 <= T_i <= T``.

    Returns
    -------
    (N, T, M) tensor
        Weights; entries of padded steps ``t > T_i`` are 0.
    """
    N, T1, n = q_demo.shape
    T = T1 - 1
    if q_noise.ndim != 4 or q_noise.shape[0] != N or q_noise.shape[1] != T or q_noise.shape[3] != n:
        raise ValueError(f"q_noise must be (N={N}, T={T}, M, {n}), got {tuple(q_noise.shape)}")
    lengths = torch.as_tensor(lengths, device=q_demo.device)
    if lengths.shape != (N,) or bool((lengths < 1).any()) or bool((lengths > T).any()):
        raise ValueError(f"lengths must be (N={N},) with values in 1..{T}, got {lengths.tolist()}")
    M = q_noise.shape[2]
    # all pairwise distances sample (t, m) <-> state s, exact (no matrix-product shortcut)
    d = torch.cdist(q_noise.reshape(N, T * M, n), q_demo, compute_mode="donot_use_mm_for_euclid_dist")
    d = d.view(N, T, M, T1)
    s = torch.arange(T1, device=q_demo.device)
    t = torch.arange(1, T + 1, device=q_demo.device)
    allowed = (s[None, None, :] >= t[None, :, None]) & (s[None, None, :] <= lengths[:, None, None])  # (N, T, T+1)
    d = d.masked_fill(~allowed[:, :, None, :], float("inf"))
    eps = d.amin(dim=-1)
    valid = t[None, :] <= lengths[:, None]  # (N, T)
    return torch.where(valid[:, :, None], eps, torch.zeros((), dtype=eps.dtype, device=eps.device))


def loss_n(cost: Cost, y: torch.Tensor, y_noise: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    """Discriminative term, Eq. (15), per step.

    ``L_n = sum_m eps_m * log(1 + exp(f(y) - f(y~_m)))``, with ``softplus`` for stability.

    Parameters
    ----------
    cost : Cost
    y : (S, D) tensor
    y_noise : (S, M, D) tensor
    eps : (S, M) tensor

    Returns
    -------
    (S,) tensor
    """
    diff = cost(y).unsqueeze(-1) - cost(y_noise)
    return (eps * F.softplus(diff)).sum(-1)


def loss_g(cost: Cost, y: torch.Tensor, J: torch.Tensor, dq: torch.Tensor) -> torch.Tensor:
    """Derivative-consistency term, Eq. (16), per step: cosine of ``grad_q f`` and the step.

    Minimising it turns the gradient against the demonstrated motion (cosine -> -1), as the
    motion model of Eq. (9) implies. Its weight gradient contains Eq. (17) because
    :meth:`Cost.grad_q` is differentiable in the parameters. A step with ``dq = 0`` (or a
    zero gradient) has cosine 0.

    Parameters
    ----------
    cost : Cost
    y : (S, D) tensor
    J : (S, D, n) tensor
    dq : (S, n) tensor

    Returns
    -------
    (S,) tensor
        Cosines in ``[-1, 1]``.
    """
    g = cost.grad_q(y, J)
    num = (g * dq).sum(-1)
    den = torch.linalg.vector_norm(g, dim=-1) * torch.linalg.vector_norm(dq, dim=-1)
    return num / den.clamp_min(torch.finfo(den.dtype).tiny)


def l1_norm(cost: Cost, smoothing: float = 0.0) -> torch.Tensor:
    """``||w||_1`` of Eq. (11) over ``W1, W2, W3`` (not the bias ``b``).

    Parameters
    ----------
    cost : Cost
    smoothing : float
        ``mu >= 0``. ``0``: the exact (non-smooth) norm. ``mu > 0``: the pseudo-Huber
        surrogate ``sum sqrt(w^2 + mu^2) - mu``, smooth, within ``mu`` of ``|w|`` per weight
        and equal to ``|w|`` up to ``O(mu)`` relative error where ``|w| >> mu``.

    Returns
    -------
    () tensor
    """
    params = cost.l1_parameters()
    if smoothing > 0.0:
        mu2 = float(smoothing) ** 2
        return sum((torch.sqrt(p * p + mu2) - smoothing).sum() for p in params)
    return sum(p.abs().sum() for p in params)


def tric_loss(cost: Cost, steps: Steps, alpha_n: float = 2.0, alpha_g: float = 0.4, alpha_w: float = 0.001, *,
              reduction: str = "mean", l1_smoothing: float = 0.0) -> dict:
    """The training loss of Eq. (11) and its terms.

    Parameters
    ----------
    cost : Cost
    steps : Steps
    alpha_n, alpha_g, alpha_w : float
        Weights of Eq. (11) (paper defaults 2, 0.4, 0.001). A zero weight skips its term.
    reduction : {"mean", "sum"}
        ``"mean"`` (default) averages ``L_n`` and ``L_g`` over the ``S`` steps, ``"sum"`` sums
        them as Eq. (11) prints (see the module docstring).
    l1_smoothing : float
        ``mu`` of the pseudo-Huber L1 surrogate used in ``"objective"`` (0: exact L1).

    Returns
    -------
    dict of () tensors
        ``"L_n"``: mean over steps of Eq. (15) (absent if ``alpha_n = 0``);
        ``"L_g"``: mean cosine of Eq. (16) (absent if ``alpha_g = 0``);
        ``"L1"``: exact ``||w||_1``;
        ``"total"``: Eq. (11) with the exact L1 and the chosen reduction;
        ``"objective"``: the same with the smoothed L1 (what a smooth optimiser minimises;
        equals ``"total"`` when ``l1_smoothing = 0``).
        All keep their graphs.
    """
    if reduction not in ("mean", "sum"):
        raise ValueError(f"reduction must be 'mean' or 'sum', got {reduction!r}")
    scale = 1.0 if reduction == "mean" else float(steps.S)
    terms = {}
    data = torch.zeros((), dtype=steps.y.dtype, device=steps.y.device)
    if alpha_n != 0.0:
        terms["L_n"] = loss_n(cost, steps.y, steps.y_noise, steps.eps).mean()
        data = data + alpha_n * terms["L_n"]
    if alpha_g != 0.0:
        if steps.J is None:
            raise ValueError("alpha_g != 0 needs the feature Jacobians Steps.J, which are None")
        terms["L_g"] = loss_g(cost, steps.y, steps.J, steps.dq).mean()
        data = data + alpha_g * terms["L_g"]
    data = scale * data
    terms["L1"] = l1_norm(cost)
    terms["total"] = data + alpha_w * terms["L1"]
    if l1_smoothing > 0.0:
        terms["objective"] = data + alpha_w * l1_norm(cost, l1_smoothing)
    else:
        terms["objective"] = terms["total"]
    return terms
