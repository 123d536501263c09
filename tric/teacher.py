"""The teacher: an implicit-surface grasp controller after Dragiev et al. (2011).

The target's signed distance ``sdf(x)`` (> 0 outside) defines the potential

    d = s * sdf(x),   phi(x) = 1 - e^(1/2) * exp(-(d + 1)^2 / 2)        (s = 10 / m)

which is 0 on the surface, tends to 1 far away and is negative inside; ``grad phi`` points
along the outward surface normal. With ``n(x) = grad phi / |grad phi|`` and phi_palm, phi_tip,
phi_fing the potential at the palm centre and its means over the fingertips and the lower
digits, the task variables (target; precision) recomputed every control cycle are

=================  =========================================  ======  ===========================================
task               value y                                    target  precision
=================  =========================================  ======  ===========================================
palm position      palm-centre position                       y - 0.05 n      1e3 * max(phi_palm, 0)
opposition         || z_tip1 + z_tip2 + z_tip3 ||^2           0       10
zero level         phi at each fingertip (3)                  0       4e2 * (1 - max(phi_tip, 0))
tip alignment      <n, z_tip> per fingertip                   -1      1e3 * (1 - max(phi_tip, 0))
digit alignment    <n, z_digit> per lower digit               -1      max(1e3 * sin(pi * phi_fing), 0)
posture            q                                          home    0.1
=================  =========================================  ======  ===========================================

Deviations from the lab's numbers, tuned on this hand model (``conf/teacher/default.yaml``): the
zero-level precision is 2e3 (lab: 4e2) and the digit alignment 3e2 (lab: 1e3); with the lab's
numbers the lower digits' alignment held the fingertips 2 cm off the surface. The posture
target of the knuckle depends on the object: 60 degrees (centric grasp) for spheres, 0
(parallel grasp, two fingers against the thumb) for cylinders and boxes; for cylinders an
extra task (precision ``axis_alignment``) turns the palm's approach (z) and closing (x)
directions across the cylinder's axis, so that the hand grasps the cylinder's side rather
than its end. The start posture is the same for every scene.

Each task moves ``gain`` = 0.1 of the way to its target per cycle; collisions and joint limits
are the controller core's C_prior (:mod:`tric.control`). The alignment tasks hold the surface
normal fixed over one step (its change with position is neglected in the linearisation).
All of it runs on :func:`tric.control.rollout`, one batch for many scenes, from the home posture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from tric.control import Task
from tric.robot import axis_jacobian, frame_jacobians

HOME_ARM = (0.0, 0.52, 0.0, -1.06, 0.0, -1.57, 0.0)
"""Arm part of the home posture: the hand 0.7 m up, in front of the shoulder, palm forward-down."""
HOME_HAND = (math.pi / 3, -0.35, 0.35, -0.35, 0.35, -0.35, 0.35)
"""Hand part: knuckle at 60 degrees (fingers 120 degrees apart), fingers opened."""


def home_posture(dtype=torch.float64, device="cpu") -> torch.Tensor:
    """(14,) the fixed start posture of every method."""
    return torch.tensor(HOME_ARM + HOME_HAND, dtype=dtype, device=device)


@dataclass
class TeacherConfig:
    """Task precisions of the teacher (``conf/teacher/default.yaml``)."""

    scale: float = 10.0          # s, 1/m
    gain: float = 0.1            # fraction of the way to the target per cycle
    palm_offset: float = 0.05    # m: palm target moves along -n by this
    palm: float = 1e3
    opposition: float = 10.0
    zero_level: float = 2e3      # lab: 4e2 (see module docstring)
    tip_alignment: float = 1e3
    digit_alignment: float = 3e2  # lab: 1e3
    posture: float = 0.1
    home: tuple = field(default_factory=lambda: HOME_ARM + HOME_HAND)
    knuckle_sphere: float = math.pi / 3   # posture target of the knuckle: centric grasp for spheres
    knuckle_elongated: float = 0.0        # parallel grasp (two fingers against the thumb) for cylinders, boxes
    axis_alignment: float = 100.0         # cylinders: palm z and palm x across the cylinder's axis
    knuckle_precision: float = 0.1        # posture precision of the knuckle (the grasp's pre-shape)

    @classmethod
    def from_dict(cls, d) -> "TeacherConfig":
        from tric.settings import checked_fields

        return cls(**checked_fields(cls, d, "teacher", tuples=("home",)))


def potential(sdf: torch.Tensor, scale: float = 10.0):
    """phi of the signed distance and d(phi)/d(sdf).

    Parameters
    ----------
    sdf : (...) tensor, metres

    Returns
    -------
    phi, dphi : (...) tensors
    """
    d = scale * sdf
    e = math.exp(0.5) * torch.exp(-0.5 * (d + 1.0) ** 2)
    return 1.0 - e, e * (d + 1.0) * scale


TIPS = ("tip_1", "tip_2", "tip_3")
DIGITS = ("digit_1", "digit_2", "digit_3")


class Teacher:
    """The hand-designed grasp controller: task terms for :func:`tric.control.rollout`.

    Parameters
    ----------
    robot : Robot
    target_sdf : callable ``(points (B, k, 3)) -> (sdf (B, k), grad (B, k, 3))``
        Signed distance of the batch's target objects and its spatial gradient.
    cfg : TeacherConfig
    """

    def __init__(self, robot, target_sdf, cfg: TeacherConfig = TeacherConfig(), posture_target=None,
                 target_axis=None):
        self.robot = robot
        self.target_sdf = target_sdf
        self.cfg = cfg
        self.posture_target = posture_target  # (B, 14) or None: cfg.home
        self.target_axis = target_axis        # (B, 3) unit axes of elongated targets (zeros: none) or None
        self._names = ("palm_center",) + TIPS + DIGITS
        names = robot.joint_names
        self._knuckle = names.index("sdh_knuckle_joint") if "sdh_knuckle_joint" in names else None

    def tasks(self, q: torch.Tensor, step: int = 0) -> list[Task]:
        """The teacher's task terms at ``q`` (B, 14)."""
        c = self.cfg
        T = self.robot.forward_kinematics(q)
        p, R, Jv, Jw = frame_jacobians(self.robot, T, self._names)
        sdf, grad = self.target_sdf(p)
        phi, dphi = potential(sdf, c.scale)
        gphi = dphi.unsqueeze(-1) * grad  # (B, 7, 3)
        normal = grad / torch.linalg.vector_norm(grad, dim=-1, keepdim=True).clamp_min(1e-12)
        phi_palm, phi_tip, phi_fing = phi[:, 0], phi[:, 1:4].mean(-1), phi[:, 4:7].mean(-1)
        tasks = []
        # palm position: target y - 0.05 n, precision 1e3 max(phi_palm, 0)
        w_palm = (c.palm * phi_palm.clamp_min(0)).unsqueeze(-1)
        tasks.append(Task(Jv[:, 0], c.gain * (-c.palm_offset) * normal[:, 0], w_palm))
        # opposition: || sum of fingertip z axes ||^2 -> 0
        zt = R[:, 1:4, :, 2]  # (B, 3, 3)
        dz = axis_jacobian(Jw[:, 1:4], zt)  # (B, 3, 3, n)
        s = zt.sum(1)
        y_opp = (s * s).sum(-1, keepdim=True)
        A_opp = 2.0 * torch.einsum("bc,bcn->bn", s, dz.sum(1)).unsqueeze(1)
        tasks.append(Task(A_opp, c.gain * (0.0 - y_opp), torch.full_like(y_opp, c.opposition)))
        # zero level: phi at the fingertips -> 0
        near = 1.0 - phi_tip.clamp_min(0)
        A_zero = torch.einsum("bkc,bkcn->bkn", gphi[:, 1:4], Jv[:, 1:4])
        tasks.append(Task(A_zero, c.gain * (0.0 - phi[:, 1:4]), (c.zero_level * near).unsqueeze(-1)))
        # tip alignment: <n, z_tip> -> -1
        y_al = (normal[:, 1:4] * zt).sum(-1)
        A_al = torch.einsum("bkc,bkcn->bkn", normal[:, 1:4], dz)
        tasks.append(Task(A_al, c.gain * (-1.0 - y_al), (c.tip_alignment * near).unsqueeze(-1)))
        # digit alignment: <n, z_digit> -> -1
        zd = R[:, 4:7, :, 2]
        dzd = axis_jacobian(Jw[:, 4:7], zd)
        y_dg = (normal[:, 4:7] * zd).sum(-1)
        A_dg = torch.einsum("bkc,bkcn->bkn", normal[:, 4:7], dzd)
        w_dg = (c.digit_alignment * torch.sin(math.pi * phi_fing)).clamp_min(0).unsqueeze(-1)
        tasks.append(Task(A_dg, c.gain * (-1.0 - y_dg), w_dg))
        # axis alignment (cylinders): the palm's z (approach) and x (closing) directions across the axis
        if self.target_axis is not None:
            ax = self.target_axis.to(q)
            on = (ax.abs().sum(-1, keepdim=True) > 0).to(q.dtype)
            Rp, Jp = R[:, 0], Jw[:, 0]
            ys, As = [], []
            for k in (2, 0):
                e = Rp[..., k]
                ys.append((ax * e).sum(-1))
                As.append(torch.einsum("bc,bcn->bn", ax, axis_jacobian(Jp, e)))
            y_ax = torch.stack(ys, 1)
            tasks.append(Task(torch.stack(As, 1), c.gain * (0.0 - y_ax), c.axis_alignment * on.expand_as(y_ax)))
        # posture: q -> home
        home = torch.tensor(c.home, dtype=q.dtype, device=q.device) if self.posture_target is None \
            else self.posture_target.to(q)
        eye = torch.eye(q.shape[1], dtype=q.dtype, device=q.device).expand(q.shape[0], -1, -1)
        w_post = torch.full(q.shape, c.posture, dtype=q.dtype, device=q.device)
        if self._knuckle is not None:  # the grasp's pre-shape: the knuckle is held firmly
            w_post[:, self._knuckle] = c.knuckle_precision
        tasks.append(Task(eye, c.gain * (home - q), w_post))
        return tasks


class TeacherMethod:
    """The teacher as a method for :func:`tric.evaluation.run_method`."""

    name = "teacher"

    def __init__(self, robot, cfg: TeacherConfig = TeacherConfig()):
        self.robot, self.cfg = robot, cfg

    def tasks_for(self, sb, world):
        from tric.scenes import SPHERE

        c = self.cfg
        target = torch.tensor(c.home, dtype=torch.float64).repeat(len(sb), 1)
        k = self.robot.joint_names.index("sdh_knuckle_joint") if "sdh_knuckle_joint" in self.robot.joint_names else None
        if k is not None:
            sphere = sb.target_code == SPHERE
            target[:, k] = torch.where(sphere, torch.tensor(c.knuckle_sphere, dtype=torch.float64),
                                       torch.tensor(c.knuckle_elongated, dtype=torch.float64))
        from tric.scenes import CYLINDER

        axis = sb.target_pose[:, :3, 2] * (sb.target_code == CYLINDER).to(torch.float64).unsqueeze(-1)
        return Teacher(self.robot, world.target_sdf(sb), c, posture_target=target, target_axis=axis).tasks
