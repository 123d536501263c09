"""The DPL baselines' controller: q_{t+1} = q_t + pi(phi(q_t)) through the same priors.

The policy was trained on the demonstrations' recorded steps (``record_every`` control cycles
apart), so each control cycle asks for ``pi(phi(q)) / record_every`` as a task on q itself with
precision ``precision``; the controller core adds the same joint-limit and collision priors,
step limit and safety check as for every other method (:mod:`tric.core.control`).
"""

from __future__ import annotations

import torch

from tric.core.control import Task
from tric.core.kinematics import Kinematics
from tric.methods.dpl.policy import policy_step
from tric.core.features import TaskFeatures
from tric.methods.base import frozen_copy


class PolicyController:
    """A trained policy and its feature map as a method for :func:`tric.runs.evaluation.run_method`."""

    traceable = True  # its task is a tensor function of the cycle's kinematics (tric.methods.base.traceable)

    def __init__(self, robot, policy, pre, precision: float = 1000.0, record_every: int = 5, name: str = "dpl"):
        self.robot, self.policy, self.pre = robot, frozen_copy(policy), pre  # a copy without gradients
        self.precision, self.record_every, self.name = float(precision), int(record_every), name
        self.features = TaskFeatures(robot, joints=TaskFeatures.has_joints(pre.raw_names))  # features.joints

    def step(self, q: torch.Tensor, object_pose: torch.Tensor, kin: Kinematics | None = None) -> torch.Tensor:
        """(B, 14) the policy's step per recorded sample at ``q`` (B, 14); ``kin``: its kinematics, if computed."""
        y = self.pre.transform(self.features(q, object_pose.to(q), kin=kin))
        return policy_step(self.policy, y)

    def tasks_for(self, sb, world):
        obj = sb.target_pose

        def tasks(kin: Kinematics, step):
            q = kin.q
            u = self.step(q, obj, kin) / self.record_every
            B, n = q.shape
            eye = torch.eye(n, dtype=q.dtype, device=q.device).expand(B, n, n)
            return [Task(eye, u, torch.full((B, 1), self.precision, dtype=q.dtype, device=q.device))]

        return tasks
