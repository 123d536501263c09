"""The DPL baselines as registered methods (:mod:`tric.methods.registry`): ``dpl_mse`` (Eq. 1,
``conf/model/dpl_mse.yaml``) and ``dpl_howard`` (Eq. 2, ``conf/model/dpl_howard.yaml``).

Training: a policy pi(phi(q)) regressed on the demonstrations' recorded steps
(:func:`tric.methods.dpl.policy.train_policy`); the controller asks for its step through the
controller core (:class:`tric.methods.dpl.controller.PolicyController`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from tric.methods.base import Fit, FitContext, Method, ModelSettings
from tric.methods.registry import register


@dataclass(frozen=True)
class PolicySettings(ModelSettings):
    """``conf/model/dpl_mse.yaml`` / ``dpl_howard.yaml``."""

    loss: str = "mse"          # mse (Eq. 1) or howard (Eq. 2)
    hidden: int = 60           # hidden units of the policy
    precision: float = 1000.0  # precision of the policy's step in the controller core


def _validate(s: PolicySettings) -> None:
    if s.loss not in ("mse", "howard"):
        raise ValueError(f"model.loss={s.loss!r} must be mse or howard")
    if int(s.hidden) < 1:
        raise ValueError(f"model.hidden={s.hidden} must be >= 1")


def _fit_for(name: str):
    def fit(ctx: FitContext) -> Fit:
        """One training (one seed) of the policy on every recorded step of ``ctx.ds``."""
        from tric.methods.dpl.controller import PolicyController
        from tric.methods.dpl.policy import train_policy

        ds, pre, s = ctx.ds, ctx.pre, ctx.settings
        N, T1, n = ds.q.shape
        t = torch.arange(T1 - 1)
        valid = t.unsqueeze(0) < ds.lengths.unsqueeze(1)
        ii, tt = torch.nonzero(valid, as_tuple=True)
        y = pre.transform(ds.y[ii, tt].to(torch.float64))
        u = (ds.q[ii, tt + 1] - ds.q[ii, tt]).to(torch.float64)
        policy, hist = train_policy(y, u, loss=str(s.loss), seed=ctx.seed, hidden=int(s.hidden))
        record_every = ctx.ctrl.record_every
        method = PolicyController(ctx.robot, policy, pre, float(s.precision), record_every, name=name)
        hp = {"D": pre.dim, "hidden": int(s.hidden), "precision": float(s.precision), "record_every": record_every}
        return Fit(method, hp, policy.state_dict(), hist)

    return fit


def _rebuild_for(name: str):
    def rebuild(robot, hp: dict, state_dict: dict, pre):
        """The controller of a checkpoint: the policy from its tensors."""
        from tric.methods.dpl.controller import PolicyController
        from tric.methods.dpl.policy import Policy

        policy = Policy.from_state_dict(state_dict)
        return PolicyController(robot, policy, pre, float(hp["precision"]), int(hp["record_every"]), name=name)

    return rebuild


METHODS = tuple(register(Method(name, PolicySettings, fit=_fit_for(name), rebuild=_rebuild_for(name), validate=_validate))
                for name in ("dpl_mse", "dpl_howard"))
