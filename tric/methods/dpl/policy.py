"""Direct policy learning (DPL) baselines: Sec. 2.1, Eq. (1) and Eq. (2), and Sec. 4.2.

The paper's second experiment (Sec. 4.2) compares TRIC with DPL that uses the features
``x = phi(q)`` as state and the joint step ``u = q_{t+1} - q_t`` as control, with a neural
network of 60 sigmoids as the policy ``pi``. Two losses are used:

* Eq. (1), least squares: ``E_dpl = sum_t ||pi(x_t) - u_t||^2``;
* Eq. (2), Howard et al. (2009): ``E_inc = sum_t (||u_t|| - pi(x_t)^T u_t / ||u_t||)^2``.

Both are averaged over the steps of all demonstrations ("extended to multiple demonstration
trajectories by averaging", Sec. 2.1).

Units. Both losses are written on *raw* joint steps (radians per step), i.e. on what
:meth:`Policy.forward` returns, never on the standardised network output. Eq. (2) is not
invariant to a per-joint rescaling of ``u`` (the projection direction changes), so computing
it on per-joint standardised steps would be a different loss. The per-joint output scaling
inside :class:`Policy` is only a reparameterisation of its last layer (same function class,
better conditioning). :func:`train_policy` divides the loss by one global constant (the loss
of a trivial predictor), which leaves the minimiser of both equations unchanged.

Eq. (2) only constrains the component of ``pi(x_t)`` along ``u_t``: any ``v`` orthogonal to
``u_t`` can be added to the prediction at no cost. This is why Eq. (2) alone does not make
the policy reproduce the demonstrated steps (Sec. 4.2: "DPL with loss Equation (2) could not
learn the train data").
"""

from __future__ import annotations

import math
import time
from typing import Mapping

import torch
from torch import nn

__all__ = [
    "Policy",
    "loss_mse",
    "loss_howard",
    "fit_metrics",
    "train_policy",
    "policy_step",
    "LOSSES",
]

_STATE_KEYS = (
    "x_mean",
    "x_std",
    "u_mean",
    "u_scale",
    "hidden.weight",
    "hidden.bias",
    "out.weight",
    "out.bias",
)


class Policy(nn.Module):
    """``pi : phi(q) -> q_{t+1} - q_t``, one hidden layer of sigmoids and a linear output.

    ``forward(y) = u_mean + u_scale * (W_2 sigmoid(W_1 (y - x_mean) / x_std + b_1) + b_2)``.
    The four normalisation vectors are buffers (saved in the state dict); the network itself
    works on standardised inputs and outputs, ``forward`` returns raw joint steps.

    Parameters
    ----------
    in_dim : int
        Feature dimension ``D`` of ``y = phi(q)``.
    out_dim : int
        Number of joints (14 for the LWA 3 + SDH).
    hidden : int
        Number of sigmoid units (60 in Sec. 4.2).
    seed : int
        Seed of the initialisation (a private generator; the global RNG is not touched).
    dtype : torch.dtype
        Dtype of parameters and buffers.

    Attributes
    ----------
    x_mean, x_std : (D,) tensor buffers
        Per-feature mean and standard deviation of the training features.
    u_mean, u_scale : (out_dim,) tensor buffers
        Per-joint mean and standard deviation of the demonstrated steps.
    hidden : nn.Linear
        ``D -> hidden`` layer, followed by a sigmoid.
    out : nn.Linear
        ``hidden -> out_dim`` linear output (standardised units).
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int = 14,
        hidden: int = 60,
        seed: int = 0,
        dtype: torch.dtype = torch.float64,
    ):
        super().__init__()
        if in_dim < 1 or out_dim < 1 or hidden < 1:
            raise ValueError(
                f"Policy sizes must be positive, got in_dim={in_dim}, out_dim={out_dim}, "
                f"hidden={hidden}"
            )
        self.in_dim, self.out_dim, self.n_hidden = int(in_dim), int(out_dim), int(hidden)
        self.hidden = nn.Linear(in_dim, hidden, dtype=dtype)
        self.out = nn.Linear(hidden, out_dim, dtype=dtype)
        self.register_buffer("x_mean", torch.zeros(in_dim, dtype=dtype))
        self.register_buffer("x_std", torch.ones(in_dim, dtype=dtype))
        self.register_buffer("u_mean", torch.zeros(out_dim, dtype=dtype))
        self.register_buffer("u_scale", torch.ones(out_dim, dtype=dtype))
        self.reset_parameters(seed)

    @torch.no_grad()
    def reset_parameters(self, seed: int = 0) -> None:
        """Seeded init: ``U(-1/sqrt(fan_in), 1/sqrt(fan_in))`` for every weight and bias.

        Parameters
        ----------
        seed : int
            Seed of a private ``torch.Generator``.
        """
        gen = torch.Generator().manual_seed(int(seed))
        for layer in (self.hidden, self.out):
            bound = 1.0 / math.sqrt(layer.in_features)
            for p in (layer.weight, layer.bias):
                r = torch.rand(p.shape, generator=gen, dtype=torch.float64)
                p.copy_(((2.0 * r - 1.0) * bound).to(p.dtype))

    @torch.no_grad()
    def set_normalisation(self, y: torch.Tensor, u: torch.Tensor) -> None:
        """Set the four normalisation buffers from training data.

        Constant features get ``x_std = 1`` (they are only centred). A joint that never
        moves gets the root-mean-square of all steps as its scale (1 if every step is 0).

        Parameters
        ----------
        y : (S, D) tensor
            Features of the states ``q_t``.
        u : (S, out_dim) tensor
            Steps ``q_{t+1} - q_t``.
        """
        y = y.to(self.x_mean.dtype)
        u = u.to(self.u_mean.dtype)
        x_mean = y.mean(0)
        x_std = y.std(0, unbiased=False)
        tiny = 1e-12 * (1.0 + x_mean.abs())
        self.x_mean.copy_(x_mean)
        self.x_std.copy_(torch.where(x_std > tiny, x_std, torch.ones_like(x_std)))
        u_mean = u.mean(0)
        u_std = u.std(0, unbiased=False)
        rms = float(u.pow(2).mean().sqrt())
        fallback = rms if rms > 0.0 else 1.0
        self.u_mean.copy_(u_mean)
        self.u_scale.copy_(
            torch.where(u_std > 1e-12 * fallback, u_std, torch.full_like(u_std, fallback))
        )

    def standardised(self, y: torch.Tensor) -> torch.Tensor:
        """Network output in standardised step units, ``(forward(y) - u_mean) / u_scale``.

        Parameters
        ----------
        y : (B, D) tensor

        Returns
        -------
        (B, out_dim) tensor
        """
        z = (y - self.x_mean) / self.x_std
        return self.out(torch.sigmoid(self.hidden(z)))

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        """Raw joint step proposed at features ``y``.

        Parameters
        ----------
        y : (B, D) tensor
            Features ``phi(q_t)``, same dtype as the policy.

        Returns
        -------
        (B, out_dim) tensor
            ``pi(phi(q_t))``, in radians per step.
        """
        return self.u_mean + self.u_scale * self.standardised(y)

    @classmethod
    def from_state_dict(cls, sd: Mapping[str, torch.Tensor]) -> "Policy":
        """Rebuild a policy from ``policy.state_dict()`` (no pickled code needed).

        Sizes and dtype are read from the tensors: ``D`` and ``hidden`` from
        ``hidden.weight`` (hidden, D), ``out_dim`` from ``out.weight`` (out_dim, hidden).

        Parameters
        ----------
        sd : mapping of str to tensor
            E.g. ``torch.load(path, weights_only=True)``.

        Returns
        -------
        Policy
        """
        missing = [k for k in _STATE_KEYS if k not in sd]
        if missing:
            raise ValueError(f"Policy state dict lacks {missing}; has {sorted(sd)}")
        w1, w2 = sd["hidden.weight"], sd["out.weight"]
        if w1.ndim != 2 or w2.ndim != 2 or w2.shape[1] != w1.shape[0]:
            raise ValueError(
                f"Policy state dict has inconsistent layer shapes: hidden.weight "
                f"{tuple(w1.shape)}, out.weight {tuple(w2.shape)}"
            )
        policy = cls(int(w1.shape[1]), int(w2.shape[0]), int(w1.shape[0]), dtype=w1.dtype)
        policy.load_state_dict(dict(sd), strict=True)
        return policy


def _check_pair(pred: torch.Tensor, u: torch.Tensor) -> None:
    if pred.shape != u.shape or pred.ndim != 2:
        raise ValueError(
            f"pred and u must both be (S, J) with the same shape, got {tuple(pred.shape)} "
            f"and {tuple(u.shape)}"
        )


def loss_mse(pred: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Eq. (1), averaged over steps: ``mean_t ||pi(x_t) - u_t||^2``.

    Parameters
    ----------
    pred : (S, J) tensor
        Predicted raw steps ``pi(x_t)``.
    u : (S, J) tensor
        Demonstrated raw steps ``q_{t+1} - q_t``.

    Returns
    -------
    () tensor
    """
    _check_pair(pred, u)
    return (pred - u).pow(2).sum(-1).mean()


def loss_howard(pred: torch.Tensor, u: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Eq. (2) (Howard et al., 2009), averaged over steps.

    ``mean_t (||u_t|| - pi(x_t)^T u_t / ||u_t||)^2``. A step with ``||u_t|| <= eps`` has no
    direction; it contributes 0 (and a zero gradient) but still counts in the mean.

    Parameters
    ----------
    pred : (S, J) tensor
        Predicted raw steps ``pi(x_t)``.
    u : (S, J) tensor
        Demonstrated raw steps ``q_{t+1} - q_t``.
    eps : float
        Norm below which a step counts as zero.

    Returns
    -------
    () tensor
    """
    _check_pair(pred, u)
    n = u.norm(dim=-1)
    valid = n > eps
    n_safe = torch.where(valid, n, torch.ones_like(n))
    proj = (pred * u).sum(-1) / n_safe
    term = torch.where(valid, (n - proj).pow(2), torch.zeros_like(n))
    return term.mean()


LOSSES = {"mse": loss_mse, "howard": loss_howard}
"""Loss name (as used by :func:`train_policy`) to function."""


@torch.no_grad()
def fit_metrics(pred: torch.Tensor, u: torch.Tensor) -> dict:
    """How well predicted steps match demonstrated ones.

    Parameters
    ----------
    pred : (S, J) tensor
        Predicted raw steps.
    u : (S, J) tensor
        Demonstrated raw steps.

    Returns
    -------
    dict
        ``r2``: pooled ``1 - sum ||pred - u||^2 / sum ||u - mean(u)||^2``;
        ``r2_per_joint``: list of J per-joint R^2 (nan for a joint that never moves);
        ``cosine``: mean over steps with ``u_t != 0`` of ``cos(pred_t, u_t)`` (0 where
        ``pred_t = 0``); ``loss_mse`` and ``loss_howard``: Eq. (1) and Eq. (2), averaged.
    """
    _check_pair(pred, u)
    res = (pred - u).pow(2)
    dev = (u - u.mean(0)).pow(2)
    tot = float(dev.sum())
    r2 = 1.0 - float(res.sum()) / tot if tot > 0 else float("nan")
    tot_j = dev.sum(0)
    r2_j = torch.where(tot_j > 0, 1.0 - res.sum(0) / tot_j.clamp_min(1e-300), float("nan"))
    nu, npred = u.norm(dim=-1), pred.norm(dim=-1)
    valid = nu > 0
    cos = (pred * u).sum(-1) / (nu * npred).clamp_min(1e-300)
    cosine = float(cos[valid].mean()) if bool(valid.any()) else float("nan")
    return {
        "r2": r2,
        "r2_per_joint": [float(v) for v in r2_j],
        "cosine": cosine,
        "loss_mse": float(loss_mse(pred, u)),
        "loss_howard": float(loss_howard(pred, u)),
    }


def train_policy(
    y: torch.Tensor,
    u: torch.Tensor,
    loss: str = "mse",
    seed: int = 0,
    iterations: int = 1000,
    weight_decay: float = 1e-4,
    *,
    hidden: int = 60,
    optimizer: str = "lbfgs",
    rtol: float = 1e-3,
    block: int = 20,
    lr: float | None = None,
    num_threads: int | None = 1,
) -> tuple[Policy, dict]:
    """Fit a :class:`Policy` to demonstrated steps with Eq. (1) or Eq. (2), full batch.

    The optimiser minimises ``E(pi(y), u) / E_0 + weight_decay * (||W_1||^2 + ||W_2||^2)``
    where ``E`` is the chosen loss on raw steps, ``E_0`` the loss of a trivial predictor (the
    mean step for Eq. (1), so the first term is ``1 - R^2``; the zero step for Eq. (2)), and
    ``W_1, W_2`` the weight matrices (not biases) of the standardised network. Dividing by
    ``E_0`` does not move the minimiser of ``E``; it makes ``weight_decay`` and ``rtol`` mean
    the same for both losses and any step size.

    Optimisation runs in blocks of ``block`` iterations; it stops when the objective drops by
    less than ``rtol`` (relative) over a block, or after ``iterations`` iterations.

    Parameters
    ----------
    y : (S, D) tensor
        Features ``phi(q_t)`` of the demonstrated states (all trajectories stacked).
    u : (S, J) tensor
        Demonstrated steps ``q_{t+1} - q_t``.
    loss : {"mse", "howard"}
        Eq. (1) or Eq. (2).
    seed : int
        Seed of the network initialisation; training is otherwise deterministic.
    iterations : int
        Maximum number of optimiser iterations (L-BFGS iterations or Adam steps).
    weight_decay : float
        L2 penalty on the weights, relative to the normalised loss (see above).
    hidden : int
        Number of sigmoid units (60 in Sec. 4.2).
    optimizer : {"lbfgs", "adam"}
        Full-batch L-BFGS with strong-Wolfe line search, or full-batch Adam.
    rtol : float
        Relative objective decrease per block below which training stops.
    block : int
        Iterations between convergence checks.
    lr : float, optional
        Step size (L-BFGS default 1, Adam default 1e-2).
    num_threads : int or None
        Intra-op threads used while fitting (restored afterwards); None leaves torch's
        setting. The matrices are small (S x D x 60), so one thread is as fast as two on an
        idle 2-core machine and much faster on a loaded one.

    Returns
    -------
    policy : Policy
        Trained policy in ``y``'s dtype (float32 input gives a float32 policy), eval mode.
    history : dict
        ``loss``, ``optimizer``, ``seed``, ``weight_decay``; ``objective`` and ``train_loss``
        (lists, one entry per block, the first before training); ``iterations``,
        ``function_evals``, ``converged`` (stopped by ``rtol`` or by the optimiser's own
        tolerances rather than by ``iterations``), ``time_s`` (wall time of fitting);
        ``final_loss`` (chosen loss on training data, raw units), ``final_objective``; and
        the training fit from :func:`fit_metrics`: ``r2``, ``r2_per_joint``, ``cosine``,
        ``loss_mse``, ``loss_howard``.
    """
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {sorted(LOSSES)}, got {loss!r}")
    if optimizer not in ("lbfgs", "adam"):
        raise ValueError(f"optimizer must be 'lbfgs' or 'adam', got {optimizer!r}")
    if y.ndim != 2 or u.ndim != 2 or y.shape[0] != u.shape[0] or y.shape[0] < 2:
        raise ValueError(
            f"y must be (S, D) and u (S, J) with the same S >= 2, got {tuple(y.shape)} and "
            f"{tuple(u.shape)}"
        )
    if not (y.is_floating_point() and bool(torch.isfinite(y).all())):
        raise ValueError("y must be a finite floating-point tensor")
    if not bool(torch.isfinite(u).all()):
        raise ValueError("u must be finite")
    if iterations < 1 or block < 1 or weight_decay < 0 or rtol < 0:
        raise ValueError(
            f"need iterations >= 1, block >= 1, weight_decay >= 0, rtol >= 0; got "
            f"{iterations}, {block}, {weight_decay}, {rtol}"
        )

    old_threads = torch.get_num_threads()
    if num_threads is not None:
        torch.set_num_threads(int(num_threads))
    try:
        return _fit(y, u.to(y.dtype), loss, seed, iterations, weight_decay, hidden,
                    optimizer, rtol, block, lr)
    finally:
        torch.set_num_threads(old_threads)


def _fit(y, u, loss, seed, iterations, weight_decay, hidden, optimizer, rtol, block, lr):
    """Body of :func:`train_policy` (arguments already checked)."""
    dtype = y.dtype
    loss_fn = LOSSES[loss]
    policy = Policy(y.shape[1], u.shape[1], hidden, seed=seed, dtype=dtype)
    policy.set_normalisation(y, u)

    if loss == "mse":
        e0 = float((u - u.mean(0)).pow(2).sum(-1).mean())
    else:
        e0 = float(u.pow(2).sum(-1).mean())
    if not e0 > 0:
        e0 = float(u.pow(2).sum(-1).mean())
    if not e0 > 0:
        e0 = 1.0

    weights = [policy.hidden.weight, policy.out.weight]
    params = list(policy.parameters())

    def objective() -> tuple[torch.Tensor, torch.Tensor]:
        raw = loss_fn(policy(y), u)
        obj = raw / e0
        if weight_decay > 0:
            obj = obj + weight_decay * sum(w.pow(2).sum() for w in weights)
        return obj, raw

    if optimizer == "lbfgs":
        opt = torch.optim.LBFGS(
            params,
            lr=1.0 if lr is None else lr,
            max_iter=block,
            max_eval=block * 5 // 4 + 1,
            tolerance_grad=1e-9,
            tolerance_change=1e-12,
            history_size=20,
            line_search_fn="strong_wolfe",
        )
    else:
        opt = torch.optim.Adam(params, lr=1e-2 if lr is None else lr)

    def closure() -> torch.Tensor:
        opt.zero_grad(set_to_none=False)
        obj, _ = objective()
        obj.backward()
        return obj

    t0 = time.perf_counter()
    with torch.no_grad():
        obj, raw = objective()
    objs, raws = [float(obj)], [float(raw)]
    n_iter, n_eval, converged = 0, 0, False
    policy.train()
    while n_iter < iterations:
        todo = min(block, iterations - n_iter)
        if optimizer == "lbfgs":
            opt.param_groups[0]["max_iter"] = todo
            state = opt.state[params[0]]
            it0, ev0 = state.get("n_iter", 0), state.get("func_evals", 0)
            opt.step(closure)
            done = state["n_iter"] - it0
            n_eval += state["func_evals"] - ev0
        else:
            for _ in range(todo):
                opt.step(closure)
            done = todo
            n_eval += todo
        n_iter += done
        with torch.no_grad():
            obj, raw = objective()
        objs.append(float(obj))
        raws.append(float(raw))
        if not math.isfinite(objs[-1]):
            raise FloatingPointError(f"DPL training diverged (objective {objs[-1]})")
        stalled = done < todo  # L-BFGS stopped on its own tolerances
        small = (objs[-2] - objs[-1]) <= rtol * abs(objs[-2])
        if stalled or (small and objs[-1] <= objs[-2]):
            converged = True
            break
    elapsed = time.perf_counter() - t0
    policy.eval()
    for p in params:
        p.grad = None

    with torch.no_grad():
        metrics = fit_metrics(policy(y), u)
    history = {
        "loss": loss,
        "optimizer": optimizer,
        "seed": int(seed),
        "weight_decay": float(weight_decay),
        "objective": objs,
        "train_loss": raws,
        "iterations": int(n_iter),
        "function_evals": int(n_eval),
        "converged": bool(converged),
        "time_s": float(elapsed),
        "final_loss": raws[-1],
        "final_objective": objs[-1],
        **metrics,
    }
    return policy, history


@torch.no_grad()
def policy_step(policy: Policy, y: torch.Tensor) -> torch.Tensor:
    """Proposed joint steps ``pi(phi(q_t))`` for a batch of feature vectors.

    The DPL controller sets ``q_{t+1} = q_t + pi(phi(q_t))`` before its joint-limit and
    collision priors (Sec. 4.2).

    Parameters
    ----------
    policy : Policy
    y : (B, D) tensor
        Features of the current configurations, any floating dtype.

    Returns
    -------
    (B, J) tensor
        Raw joint steps, in ``y``'s dtype.
    """
    if y.ndim != 2 or y.shape[1] != policy.in_dim:
        raise ValueError(f"y must be (B, {policy.in_dim}), got {tuple(y.shape)}")
    p = policy.x_mean
    return policy(y.to(device=p.device, dtype=p.dtype)).to(y.dtype)
