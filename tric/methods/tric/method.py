"""TRIC as a registered method (:mod:`tric.methods.registry`): ``conf/model/tric.yaml`` (K = 30) and
``conf/model/tric_linear.yaml`` (K = 0).

Training (Sec. 3.2, 4.1): the cost of Eqs. (19)-(20) fitted by L-BFGS on Eq. (11)
(:func:`tric.methods.tric.fit.train_cost`), optionally with offending rounds
(:mod:`tric.methods.tric.offending`), then normalised; the controller descends it (Eqs. 8-10,
:class:`tric.methods.tric.controller.CostController`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch

from tric.methods.base import Fit, FitContext, Method, ModelSettings, intra_op_threads
from tric.methods.registry import register


@dataclass(frozen=True)
class TricSettings(ModelSettings):
    """``conf/model/tric.yaml``."""

    K: int = 30             # sigmoid units of Eq. (20); 0 is the linear model
    delta1: float = 1000.0  # Eq. (8) precision
    delta2: float = 0.03    # Eq. (8) decrease of f per control cycle
    contact_margin: float | None = None  # m: the learned controller's finger prior (C_prior); None: control.contact_margin


def _validate(s: TricSettings) -> None:
    if int(s.K) < 0:
        raise ValueError(f"model.K={s.K} must be >= 0")
    if s.contact_margin is not None and float(s.contact_margin) < 0:
        raise ValueError(f"model.contact_margin={s.contact_margin} must be >= 0 (or null)")


def _controller(robot, cost, pre, s):
    from tric.methods.tric.controller import CostController

    return CostController(robot, cost, pre, float(s["delta1"]), float(s["delta2"]),
                          contact_margin=s.get("contact_margin"))


def loss_weights(loss) -> dict:
    """The ``loss`` group as :func:`tric.methods.tric.fit.train_cost`'s keywords: Eq. (16)'s weights ``alpha_n``,
    ``alpha_g``, ``alpha_w`` and the ``reduction``."""
    return dict(alpha_n=float(loss.alpha_n), alpha_g=float(loss.alpha_g), alpha_w=float(loss.alpha_w),
                reduction=str(loss.reduction))


def fit(ctx: FitContext) -> Fit:
    """One training (one seed) of the cost on ``ctx.ds``; the offending rounds roll out through ``ctx.rollout``."""
    from tric.core.features import TaskFeatures
    from tric.methods.tric.fit import train_cost
    from tric.core.scenes import batch, parse_scenes
    from tric.methods.base import end_distance
    from tric.methods.tric.offending import augment, recorded_states

    s = ctx.settings
    K = int(s.K)
    hp_ctrl = {"delta1": float(s.delta1), "delta2": float(s.delta2)}
    if s.contact_margin is not None:  # only when set: a default checkpoint stays as it was
        hp_ctrl["contact_margin"] = float(s.contact_margin)
    steps = ctx.ds.steps(ctx.pre, ctx.M, dtype=torch.float64)
    kw = dict(loss_weights(ctx.loss), iterations=int(ctx.train.iterations), seed=ctx.seed)
    rounds = int(ctx.train.offending_rounds)
    threads = ctx.train.threads  # the L-BFGS products only; the offending rollouts keep the run's threads
    with intra_op_threads(threads):
        cost, hist = train_cost(steps, K, callback=None if rounds else ctx.callback, **kw)  # retrained below: replayed
    if rounds:
        features = TaskFeatures(ctx.robot, joints=TaskFeatures.has_joints(ctx.ds.feature_names))
        keep_best = str(ctx.train.offending_keep) == "best"
        obj = batch(parse_scenes({"scenes": ctx.ds.scenes}), dtype=torch.float64).target_pose  # the rollouts' targets
        fits, imitation = [(cost, hist, steps.M)], []
        for r in range(rounds + keep_best):  # Eq. (6)'s offending answers from the learned controller (tric.methods.tric.offending)
            probe = copy.deepcopy(cost)
            probe.normalize_()
            controller = _controller(ctx.robot, probe, ctx.pre, hp_ctrl)
            ro = ctx.rollout(controller)
            imitation.append(float(end_distance(controller, ro.q[:, -1], obj.to(ro.q), ctx.ds).mean()))
            if r == rounds:  # keep_best: the last round's fit rolled out too, to be compared
                break
            states = recorded_states(ro, ctx.ctrl.record_every, int(ctx.train.offending_states))
            steps = augment(steps, ctx.ds, ctx.pre, states, features, at=str(ctx.train.offending_at),
                            weight=float(ctx.train.offending_weight))
            with intra_op_threads(threads):
                cost, hist = train_cost(steps, K, **kw)
            fits.append((cost, hist, steps.M))
        kept = min(range(len(imitation)), key=imitation.__getitem__) if keep_best else rounds
        cost, hist, m_kept = fits[kept]
        hist["offending_rounds"] = rounds
        hist["offending_kept"] = kept
        if keep_best:
            hist["offending_imitation"] = imitation
        hist["samples_per_step"] = m_kept
    hist["normalisation_divisor"] = cost.normalize_()
    hp = {"K": K, "D": ctx.pre.dim, **hp_ctrl}
    return Fit(_controller(ctx.robot, cost, ctx.pre, hp), hp, cost.state_dict(), hist)


def rebuild(robot, hp: dict, state_dict: dict, pre):
    """The controller of a checkpoint: the cost from its tensors, checked against the preprocessing."""
    from tric.methods.tric.cost import Cost

    cost = Cost.from_state_dict(state_dict, K=int(hp["K"]), D=int(hp["D"]))
    if cost.D != pre.dim:
        raise ValueError(f"cost has {cost.D} inputs, preprocessing gives {pre.dim}")
    return _controller(robot, cost, pre, hp)


METHOD = register(Method("tric", TricSettings, fit=fit, rebuild=rebuild, validate=_validate,
                         iterations=lambda settings, train: int(train.iterations)))
