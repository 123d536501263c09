"""TRIC's learned controller: motion-rate control on f o phi, Eqs. (8)-(10).

Each control cycle asks f o phi to decrease by ``delta_2`` with precision ``delta_1``

    C(q) = ||q - q_t||^2 + delta_1 || f(phi(q)) - f(phi(q_t)) + delta_2 ||^2 + C_prior(q)     (8)

linearised with the gradient J = (df/dy)(dphi/dq) of Eq. (10), through the same controller
core, C_prior and home posture as the teacher (:mod:`tric.core.control`). Without C_prior the step
is Eq. (9)'s pseudo-inverse step ``-delta_2 J / ||J||^2`` (damped by the step-length term).
"""

from __future__ import annotations

import dataclasses

import torch

from tric.core.control import ControllerConfig, Plan, Task
from tric.core.kinematics import Kinematics
from tric.core.features import KeptFeatures, TaskFeatures
from tric.methods.base import frozen_copy


class CostController:
    """A trained cost and its feature map as a method for :func:`tric.runs.evaluation.run_method`.

    Parameters
    ----------
    robot : Robot
    cost : tric.methods.tric.cost.Cost
        Normalised (Sec. 4.1: W2, W3 divided by |W2| + |W3|); the controller keeps a copy without
        gradients (:func:`tric.methods.base.frozen_copy`).
    pre : tric.core.features.FeaturePreprocessor
    delta1, delta2 : float
        Precision and per-cycle decrease of Eq. (8) (the paper: 1000 and 0.03).
    contact_margin : float or None
        This controller's finger prior in C_prior (m beyond the pad allowance, ``model.contact_margin``):
        its rollouts run with it instead of the run's ``control.contact_margin``, which stays the
        teacher's (:meth:`control_for`). None: the run's.
    name : str
    """

    traceable = True  # Eq. (8)'s task and merit: tensor functions of the cycle's kinematics (tric.methods.base.traceable)

    def __init__(self, robot, cost, pre, delta1: float = 1000.0, delta2: float = 0.03, name: str = "tric",
                 contact_margin: float | None = None):
        self.robot, self.cost, self.pre = robot, frozen_copy(cost), pre
        self.delta1, self.delta2, self.name = float(delta1), float(delta2), name
        self.contact_margin = None if contact_margin is None else float(contact_margin)
        self.features = TaskFeatures(robot, joints=TaskFeatures.has_joints(pre.raw_names))  # features.joints
        self.kept = KeptFeatures(self.features, pre)  # the merit's f o phi, the gradient's kept Jacobian rows

    def control_for(self, ctrl: ControllerConfig) -> ControllerConfig:
        """The controller settings this method's rollouts run with: ``ctrl`` with its own finger prior, if set."""
        if self.contact_margin is None:
            return ctrl
        return dataclasses.replace(ctrl, contact_margin=self.contact_margin)

    def gradient(self, q: torch.Tensor, object_pose: torch.Tensor, kin: Kinematics | None = None):
        """f o phi and its gradient J of Eq. (10).

        Parameters
        ----------
        q : (B, 14) tensor
        object_pose : (B, 4, 4) tensor
        kin : Kinematics of ``q`` (with the joint axes), if computed

        Returns
        -------
        f : (B,) tensor, J : (B, 14) tensor
        """
        yp, Jp = self.kept.with_jacobian(q, object_pose.to(q), kin=kin)  # the kept features' rows only
        dt = next(self.cost.parameters()).dtype
        yp, Jp = yp.to(dt), Jp.to(dt)
        with torch.no_grad():
            f = self.cost(yp)
            J = self.cost.grad_q(yp, Jp)
        return f.to(q), J.to(q)

    def tasks_for(self, sb, world):
        """Task function of Eq. (8) for a scene batch; the plan's state is f(phi(q_t)) for the merit."""
        obj = sb.target_pose
        rw: dict = {}  # (B, dtype, device) -> the task's r and w (constants)

        def tasks(kin: Kinematics, step) -> Plan:
            q = kin.q
            f, J = self.gradient(q, obj, kin)
            key = (q.shape[0], q.dtype, q.device)
            if key not in rw:
                rw[key] = (torch.full((q.shape[0], 1), -self.delta2, dtype=q.dtype, device=q.device),
                           torch.full((q.shape[0], 1), self.delta1, dtype=q.dtype, device=q.device))
            return Plan([Task(J.unsqueeze(1), *rw[key])], f)

        return tasks

    def merit_for(self, sb, world):
        """Eq. (8) without C_prior, evaluated exactly at candidate configurations.

        ``C(q) = ||q - q_t||^2 + delta_1 (f(phi(q)) - f(phi(q_t)) + delta_2)^2``; the controller
        core takes the candidate step fraction with the lowest C (0 included), which stops the
        linearised step from chattering across a sharp minimum of f. ``f0`` is f(phi(q_t)), the
        state of the cycle's plan.
        """
        obj = sb.target_pose
        stacked: dict = {}  # (A, dtype, device) -> the object poses of A stacked copies of the batch

        def merit(cand: Kinematics, kin: Kinematics, f0) -> torch.Tensor:
            q = kin.q
            B, n = q.shape
            A = cand.batch // B
            key = (A, q.dtype, q.device)
            if key not in stacked:
                stacked[key] = obj.to(q).repeat(A, 1, 1)
            f = self.value(cand.q, stacked[key], cand).reshape(A, B)
            dq = cand.q.view(A, B, n) - q.unsqueeze(0)
            e = f - f0.unsqueeze(0) + self.delta2
            return (dq * dq).sum(-1) + self.delta1 * (e * e)

        return merit

    def value(self, q: torch.Tensor, object_pose: torch.Tensor, kin: Kinematics | None = None) -> torch.Tensor:
        """(B,) f o phi at ``q`` (B, 14); ``kin``: its kinematics, if computed."""
        obj = object_pose.to(q)
        yp = self.pre.transform(self.features(q, obj)) if kin is None else self.kept(kin, obj)
        dt = next(self.cost.parameters()).dtype
        with torch.no_grad():
            return self.cost(yp.to(dt)).to(q)
