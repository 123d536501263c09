"""Full-batch quasi-Newton training of the TRIC cost (Sec. 3.2, Sec. 4.1: "100 iterations of BFGS").

:func:`train_cost` minimises Eq. (11) (:func:`tric.methods.tric.loss.tric_loss`) with
``torch.optim.LBFGS(line_search_fn="strong_wolfe")``, one L-BFGS iteration per ``step`` call
so that every iteration can be logged and checked. The optimiser state (curvature pairs) is
kept across calls; the function value at the start of each call is served from a cache of
the line search's evaluations (bit-identical parameters), so no evaluation is repeated.

The L1 term. L-BFGS assumes a smooth objective; ``|w|`` is not differentiable at 0, where a
quasi-Newton method with a Wolfe line search loses its guarantees (the curvature pairs become
meaningless near the kink and the line search can stall). The objective handed to L-BFGS
therefore uses the pseudo-Huber surrogate ``sqrt(w^2 + mu^2) - mu`` (``l1_smoothing = mu``,
default ``1e-3``): smooth, convex, within ``mu`` of ``|w|`` for every weight and with gradient
``alpha_w * sign(w)`` once ``|w| >> mu``. A weight whose data gradient at 0 is smaller than
``alpha_w`` (which exact L1 would set to 0) settles at ``|w| = O(mu)`` instead, far below the
weights that matter (after 100 iterations on the synthetic benchmark below: largest ``|W3|``
10-35, 17 % (K = 0) of ``W3`` and 78 % (K = 30) of ``W1`` below ``3 mu``);
:func:`active_features` counts features by their share of the score mass and is insensitive
to that floor. Logged ``L1`` and ``total`` are exact (non-smoothed) values;
``objective`` is the smoothed value that was minimised.

Precision and speed. Training runs in float64 by default: the line search compares objective
values whose late-iteration changes (~1e-7 relative) are at float32 resolution, and with
``reduction="sum"`` float32 stalls ("no progress") before 100 iterations where float64 does not.
Measured on the 2-core development machine (shared with other jobs, so wall times are noisy;
one torch thread, S = 1080, M = 60, D = 100, 100 iterations, ~105-120 evaluations): ``K = 30``
5.0-5.4 s CPU in float64 (2.5-2.9 s in float32), ``K = 0`` 2.4-2.8 s (0.8-1.1 s). float32 (``dtype=``)
reached the same losses to 4 digits there. The cost's forward/backward on the ``S * M`` noisy
samples (one matrix product each way, :class:`tric.methods.tric.cost.Cost`, by blocks of
:data:`tric.methods.tric.cost.SAMPLE_BLOCK` samples since session 28) dominates.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Callable, Optional

import torch

from tric.methods.tric.cost import Cost
from tric.methods.tric import loss as losses
from tric.methods.tric.loss import Steps


class TrainingError(RuntimeError):
    """Training hit a non-finite loss or gradient, or non-finite input.

    Attributes
    ----------
    iteration : int
        L-BFGS iteration being computed (0: the initial point / the input check).
    term : str
        What was non-finite: ``"L_n"``, ``"L_g"``, ``"L1"`` (value or gradient) or
        ``"input Steps.<field>"``.
    cost : Cost or None
        The cost at the last accepted iterate (``None`` for bad input).
    history : dict or None
        The history up to that iterate.
    """

    def __init__(self, message: str, *, iteration: int, term: str, cost: Optional[Cost] = None,
                 history: Optional[dict] = None):
        super().__init__(message)
        self.iteration = iteration
        self.term = term
        self.cost = cost
        self.history = history


def active_features(scores: torch.Tensor, mass: float = 0.95, relative: Optional[float] = None) -> torch.Tensor:
    """Features the cost uses, from the scores ``s(y)`` of Sec. 4.3 (:meth:`Cost.scores`).

    Default rule: the smallest set of features whose scores carry a fraction ``mass`` of the
    total score (ties broken by index). It is scale free and ignores the ``~mu`` floor the
    smoothed L1 leaves on unused weights. With ``relative`` given instead: the features with
    ``s > relative * max(s)``.

    Parameters
    ----------
    scores : (D,) tensor
        Non-negative.
    mass : float
        In ``(0, 1]``.
    relative : float or None
        In ``[0, 1)``; overrides ``mass``.

    Returns
    -------
    (D,) bool tensor
        ``mask.sum()`` is the number of active features. All ``False`` if every score is 0.
    """
    s = scores.detach()
    total = s.sum()
    if not total > 0:
        return torch.zeros_like(s, dtype=torch.bool)
    if relative is not None:
        return s > relative * s.max()
    if not 0.0 < mass <= 1.0:
        raise ValueError(f"mass must be in (0, 1], got {mass}")
    order = torch.sort(s, descending=True, stable=True).indices
    cum = torch.cumsum(s[order], 0)
    # number of leading features needed so that their share reaches `mass`
    k = int(torch.searchsorted(cum, mass * total * (1.0 - 1e-12)).item()) + 1
    mask = torch.zeros_like(s, dtype=torch.bool)
    mask[order[: min(k, s.numel())]] = True
    return mask


def _flat(tensors) -> torch.Tensor:
    return torch.cat([t.reshape(-1) for t in tensors])


def _check_input(steps: Steps, alpha_g: float) -> None:
    if steps.S == 0:
        raise TrainingError("no demonstration steps to train on (S = 0)", iteration=0, term="input Steps.y")
    for name in ("y", "J", "dq", "y_noise", "eps"):
        v = getattr(steps, name)
        if v is None or (name == "J" and alpha_g == 0.0):
            continue
        bad = ~torch.isfinite(v)
        if bool(bad.any()):
            first = tuple(int(i) for i in bad.nonzero()[0])
            raise TrainingError(
                f"input Steps.{name} has {int(bad.sum())} non-finite entries (first at index {first}); "
                "training not started", iteration=0, term=f"input Steps.{name}")


def train_cost(steps: Steps, K: int, alpha_n: float = 2.0, alpha_g: float = 0.4, alpha_w: float = 0.001,
               iterations: int = 100, seed: int = 0,
               callback: Optional[Callable[[int, dict, float, int], None]] = None, *,
               reduction: str = "mean", l1_smoothing: float = 1e-3, dtype: torch.dtype = torch.float64,
               history_size: int = 100, tolerance_grad: float = 1e-7, tolerance_change: float = 1e-9,
               active_mass: float = 0.95) -> tuple[Cost, dict]:
    """Train the cost ``f`` of Eqs. (19)-(20) on demonstration steps by minimising Eq. (11).

    Full batch, L-BFGS with a strong-Wolfe line search, deterministic for a given ``seed``
    (which seeds :class:`Cost`'s initialisation; nothing else is random).

    Parameters
    ----------
    steps : Steps
        Training data (cast to ``dtype``; not modified).
    K : int
        Sigmoid units (0: linear cost).
    alpha_n, alpha_g, alpha_w : float
        Weights of Eq. (11); ``alpha_g = 0`` switches ``L_g`` off.
    iterations : int
        Maximum L-BFGS iterations (the paper: 100).
    seed : int
        Initialisation seed.
    callback : callable or None
        ``callback(iteration, terms, grad_norm, n_active)`` after the initial evaluation
        (``iteration = 0``) and after every iteration; ``terms`` maps ``"L_n"``, ``"L_g"``,
        ``"L1"``, ``"total"``, ``"objective"`` to floats (as in :func:`tric_loss`),
        ``grad_norm`` is the 2-norm of the objective's gradient and ``n_active`` counts
        :func:`active_features` with ``mass = active_mass``.
    reduction : {"mean", "sum"}
        See :mod:`tric.methods.tric.loss` (default: mean over steps).
    l1_smoothing : float
        ``mu`` of the pseudo-Huber L1 surrogate minimised by L-BFGS (see the module docstring).
    dtype : torch.dtype
        Training dtype (float64 default: affordable here and robust for the line search).
    history_size, tolerance_grad, tolerance_change :
        Passed to ``torch.optim.LBFGS``; training stops early when ``max|grad| <=
        tolerance_grad``, when the objective changes by less than ``tolerance_change`` or when a
        line search makes no step.
    active_mass : float
        ``mass`` of :func:`active_features` for ``n_active``.

    Returns
    -------
    cost : Cost
        Trained (not normalised: call :meth:`Cost.normalize_` for control / comparisons).
    history : dict
        Lists indexed by iteration: ``"iteration"``, ``"L_n"``, ``"L_g"`` (``None`` entries
        when the term is switched off), ``"L1"``, ``"total"``, ``"objective"``, ``"grad_norm"``, ``"n_active"``, ``"func_evals"``
        (cumulative) and ``"seconds"`` (since start); ``"stop_reason"`` (str) and
        ``"settings"`` (dict). JSON serialisable.

    Raises
    ------
    TrainingError
        Non-finite input (before training) or a non-finite loss term or gradient (its
        ``cost`` holds the last accepted iterate).
    """
    if K < 0 or iterations < 0:
        raise ValueError(f"need K >= 0 and iterations >= 0, got K={K}, iterations={iterations}")
    if min(alpha_n, alpha_g, alpha_w) < 0 or l1_smoothing < 0:
        raise ValueError(f"alphas and l1_smoothing must be >= 0, got alpha_n={alpha_n}, alpha_g={alpha_g}, "
                         f"alpha_w={alpha_w}, l1_smoothing={l1_smoothing}")
    _check_input(steps, alpha_g)
    steps = steps.to(dtype)
    cost = Cost(steps.D, K, seed=seed, dtype=dtype)
    params = list(cost.parameters())
    max_ls = 25
    opt = torch.optim.LBFGS(params, lr=1.0, max_iter=1, max_eval=1 + max_ls, tolerance_grad=tolerance_grad,
                            tolerance_change=tolerance_change, history_size=history_size,
                            line_search_fn="strong_wolfe")
    kw = dict(alpha_n=alpha_n, alpha_g=alpha_g, alpha_w=alpha_w, reduction=reduction)
    history = {k: [] for k in ("iteration", "L_n", "L_g", "L1", "total", "objective", "grad_norm", "n_active",
                               "func_evals", "seconds")}
    history["stop_reason"] = "max iterations"
    history["settings"] = dict(K=K, alpha_n=alpha_n, alpha_g=alpha_g, alpha_w=alpha_w, iterations=iterations,
                               seed=seed, reduction=reduction, l1_smoothing=l1_smoothing, dtype=str(dtype),
                               S=steps.S, M=steps.M, D=steps.D, n_demos=steps.n_demos)
    cache: deque = deque(maxlen=max_ls + 8)  # (flat params, objective, flat grad, float terms)
    state = {"iteration": 0, "evals": 0}
    t0 = time.perf_counter()

    def lookup(x):
        for entry in reversed(cache):
            if torch.equal(entry[0], x):
                return entry
        return None

    def diagnose(terms):
        """Name the first term whose value or weight gradient is not finite."""
        weights = {"L_n": alpha_n, "L_g": alpha_g, "L1": alpha_w, "objective": 1.0}
        for name, alpha in weights.items():
            if name in terms and not math.isfinite(alpha * float(terms[name].detach())):
                return name, "value"
        fresh = {}
        if alpha_n:
            fresh["L_n"] = alpha_n * losses.loss_n(cost, steps.y, steps.y_noise, steps.eps).mean()
        if alpha_g:
            fresh["L_g"] = alpha_g * losses.loss_g(cost, steps.y, steps.J, steps.dq).mean()
        fresh["L1"] = alpha_w * losses.l1_norm(cost, l1_smoothing)
        for name, value in fresh.items():
            grads = torch.autograd.grad(value, params, allow_unused=True)
            if not all(g is None or bool(torch.isfinite(g).all()) for g in grads):
                return name, "gradient"
        return "objective", "gradient"

    def evaluate():
        x = _flat([p.detach() for p in params])
        hit = lookup(x)
        if hit is not None:
            offset = 0
            for p in params:
                p.grad = hit[2][offset: offset + p.numel()].view_as(p).clone()
                offset += p.numel()
            return hit[1]
        for p in params:
            p.grad = None
        terms = losses.tric_loss(cost, steps, **kw, l1_smoothing=l1_smoothing)
        obj = terms["objective"]
        if not bool(torch.isfinite(obj)):
            name, what = diagnose(terms)
            raise _Stop(name, what, {k: float(v.detach()) for k, v in terms.items()})
        obj.backward()
        g = _flat([p.grad if p.grad is not None else torch.zeros_like(p) for p in params])
        if not bool(torch.isfinite(g).all()):
            with torch.enable_grad():
                name, what = diagnose(terms)
            raise _Stop(name, what, {k: float(v.detach()) for k, v in terms.items()})
        state["evals"] += 1
        floats = {k: float(v.detach()) for k, v in terms.items()}
        cache.append((x, obj.detach(), g.clone(), floats))
        return obj.detach()

    def record(iteration):
        x = _flat([p.detach() for p in params])
        entry = lookup(x)
        if entry is None:  # not expected: the accepted point is one the line search evaluated
            with torch.enable_grad():
                evaluate()
            entry = lookup(x)
        _, obj, g, floats = entry
        gnorm = float(torch.linalg.vector_norm(g))
        n_active = int(active_features(cost.scores(), mass=active_mass).sum())
        history["iteration"].append(iteration)
        for k in ("L_n", "L_g", "L1", "total", "objective"):
            history[k].append(floats.get(k))  # None for a switched-off term
        history["grad_norm"].append(gnorm)
        history["n_active"].append(n_active)
        history["func_evals"].append(state["evals"])
        history["seconds"].append(time.perf_counter() - t0)
        if callback is not None:
            callback(iteration, dict(floats), gnorm, n_active)
        return x, float(obj), g

    def fail(stop: "_Stop", x_good):
        with torch.no_grad():
            offset = 0
            for p in params:
                p.copy_(x_good[offset: offset + p.numel()].view_as(p))
                offset += p.numel()
                p.grad = None
        it = state["iteration"]
        values = ", ".join(f"{k}={v:.6g}" for k, v in stop.values.items())
        where = "at the initial point" if it == 0 else f"in L-BFGS iteration {it}"
        kept = "its initial weights" if it <= 1 else f"the weights of iteration {it - 1}"
        msg = (f"training stopped {where}: the {stop.what} of {stop.term} is not finite ({values}); "
               f"the cost attached to this error (.cost) holds {kept}")
        history["stop_reason"] = f"non-finite {stop.what} of {stop.term} in iteration {it}"
        return TrainingError(msg, iteration=it, term=stop.term, cost=cost, history=history)

    x0 = _flat([p.detach() for p in params]).clone()
    try:
        with torch.enable_grad():
            evaluate()
    except _Stop as stop:
        raise fail(stop, x0) from None
    x, loss, g = record(0)
    if float(g.abs().max()) <= tolerance_grad:
        history["stop_reason"] = "converged: max|grad| <= tolerance_grad"
        iterations = 0
    for k in range(1, iterations + 1):
        state["iteration"] = k
        x_prev, loss_prev = x.clone(), loss
        try:
            opt.step(evaluate)
        except _Stop as stop:
            raise fail(stop, x_prev) from None
        x, loss, g = record(k)
        if torch.equal(x, x_prev):
            history["stop_reason"] = "no progress: the line search made no step"
            break
        if float(g.abs().max()) <= tolerance_grad:
            history["stop_reason"] = "converged: max|grad| <= tolerance_grad"
            break
        if abs(loss - loss_prev) < tolerance_change:
            history["stop_reason"] = "converged: objective change < tolerance_change"
            break
    for p in params:
        p.grad = None
    return cost, history


class _Stop(Exception):
    """Internal: raised inside the L-BFGS closure to abort on a non-finite value."""

    def __init__(self, term, what, values):
        super().__init__(term)
        self.term, self.what, self.values = term, what, values
