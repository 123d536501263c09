"""The teacher: an implicit-surface grasp controller after Dragiev et al. (2011).

The target's signed distance ``sdf(x)`` (> 0 outside) defines the potential

    d = s * sdf(x),   phi(x) = 1 - e^(1/2) * exp(-(d + 1)^2 / 2)        (s = 10 / m)

which is 0 on the surface, tends to 1 far away and is negative inside; ``grad phi`` points
along the outward surface normal. With ``n(x) = grad phi / |grad phi|`` and phi_palm, phi_tip,
phi_fing the potential at the palm centre and its means over the fingertips and the lower
digits (the robot description's landmarks: any number of fingertips from 2, one lower digit
per fingertip or none), the task variables (target; precision) recomputed every control cycle are

=================  =========================================  ======  ===========================================
task               value y                                    target  precision
=================  =========================================  ======  ===========================================
palm position      palm-centre position                       y - 0.05 n      1e3 * max(phi_palm, 0)
opposition         sum of the fingertip z axes (3)            0       10
zero level         phi at each fingertip                      0       2e3 * (1 - max(phi_tip, 0))
tip alignment      <n, z_tip> per fingertip                   -1      1e3 * (1 - max(phi_tip, 0))
digit alignment    <n, z_digit> per lower digit               -1      max(3e2 * sin(pi * phi_fing), 0)
posture            q                                          home    0.1
=================  =========================================  ======  ===========================================

Deviations from the lab's numbers and formulation, each found on this hand model and each a
setting of ``conf/teacher/default.yaml``:

* Zero-level precision 2e3 (lab: 4e2), digit alignment 3e2 (lab: 1e3): with the lab's numbers
  the lower digits' alignment held the fingertips 2 cm off the surface.
* Opposition is the 3-vector ``sum z_tip -> 0`` (cost ``10 ||sum z||^2``), not the scalar
  ``||sum z||^2 -> 0``: the scalar's gradient vanishes where the fingers oppose as well as they
  can, and its linearisation then asks for a step that overshoots; the knuckle flipped by the
  full velocity limit every cycle.
* The alignment Jacobians include the change of the surface normal along the surface (its
  curvature), so the linearised step follows the object's shape.
* Line search: each cycle takes the step fraction (of ``control.merit_fractions``) that
  minimises the cycle's objective evaluated exactly, ``step_cost ||dq||^2 + sum_k w_k
  ||y_k(q + dq) - target_k||^2`` (:meth:`Teacher.merit`; ``line_search: false`` switches it off).
  Without it the linearised step overshoots nonlinear tasks and the grasp chatters.
* The grasp's pre-shape depends on the object: the robot description's ``teacher.pre_shapes``
  give posture targets per object kind for some joints (the bundled hand's knuckle: 60 degrees,
  a centric grasp, for spheres; 0, a parallel grasp with two fingers against the thumb, for
  cylinders and boxes), held with ``teacher.pre_shape_precision``. With two fingertips the
  opposition task asks for antipodal pads (``z_1 + z_2 = 0``).
* Cylinders get two tasks: ``axis_alignment`` turns the palm's approach (z) and closing (x)
  directions across the cylinder's axis, so that the hand grasps its side rather than its end,
  and ``axis_centering`` moves the palm to the middle of its length (without it the lower digits
  caught the rim of an end cap on half of the rotations).

Each task moves ``gain`` = 0.1 of the way to its target per cycle; collisions and joint limits
are the controller core's C_prior (:mod:`tric.core.control`). All of it runs on
:func:`tric.core.control.rollout`, one batch for many scenes, from the home posture (the robot
description's ``home``), which is the same for every scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from tric.core.control import Plan, Task
from tric.core.kinematics import Kinematics
from tric.core.robot import axis_jacobian, frame_jacobians, matrix_times_jacobian, row_times_jacobian

def home_posture(dtype=torch.float64, device="cpu", robot=None) -> torch.Tensor:
    """(dof,) the fixed start posture of every method: the robot description's ``home``
    (``robot=None``: the bundled robot's, :func:`tric.core.description.default_description`)."""
    from tric.core.description import default_description

    desc = default_description() if robot is None else robot.description
    return torch.tensor(desc.home, dtype=dtype, device=device)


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
    home: tuple | None = None             # posture target (None: the robot description's home)
    axis_alignment: float = 100.0         # cylinders: palm z and palm x across the cylinder's axis
    axis_centering: float = 1000.0        # cylinders: the palm at the middle of the cylinder's length
    line_search: bool = True              # step fraction by the cycle's exact objective (Teacher.merit)
    step_cost: float = 0.2                # weight of ||dq||^2 in that objective (the core's damping)

    @classmethod
    def from_dict(cls, d) -> "TeacherConfig":
        from tric.core.settings import checked_fields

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


def pre_shape(robot, kinds: torch.Tensor, home: torch.Tensor):
    """Posture targets and precisions of the grasp's pre-shape (the description's ``teacher``).

    Parameters
    ----------
    robot : Robot
    kinds : (B,) long tensor
        Target object codes (:data:`tric.core.scenes.SPHERE`, ``CYLINDER``, ``BOX``).
    home : (dof,) tensor

    Returns
    -------
    target : (B, dof) tensor
        ``home`` with the pre-shape joints set per object kind.
    precision : dict of int to float
        Posture precision per joint index (the pre-shape joints).
    """
    from tric.core.scenes import BOX, CYLINDER, SPHERE

    desc = robot.description
    target = home.to(torch.float64).repeat(len(kinds), 1)
    for kind, code in (("sphere", SPHERE), ("cylinder", CYLINDER), ("box", BOX)):
        for joint, value in desc.pre_shapes.get(kind, {}).items():
            k = robot.joint_names.index(joint)
            target[:, k] = torch.where(kinds == code, torch.tensor(value, dtype=torch.float64), target[:, k])
    precision = {robot.joint_names.index(j): w for j, w in desc.pre_shape_precision.items()}
    return target, precision


class Teacher:
    """The hand-designed grasp controller: task terms for :func:`tric.core.control.rollout`.

    Parameters
    ----------
    robot : Robot
    target_sdf : callable ``(points (B, k, 3)) -> (sdf (B, k), grad (B, k, 3))``
        Signed distance of the batch's target objects and its spatial gradient.
    cfg : TeacherConfig
    """

    normal_step = 1e-5
    """The central differences' step (m) of :meth:`_normal_jacobian`."""

    def __init__(self, robot, target_sdf, cfg: TeacherConfig = TeacherConfig(), posture_target=None,
                 target_axis=None, target_center=None):
        self.robot = robot
        self.target_sdf = target_sdf
        self.cfg = cfg
        self.posture_target = posture_target  # (B, dof) or None: cfg.home or the description's home
        self.target_axis = target_axis        # (B, 3) unit axes of elongated targets (zeros: none) or None
        self.target_center = target_center    # (B, 3) their centres (needed with target_axis)
        desc = robot.description
        self._names = (desc.palm,) + desc.tips + desc.digits
        self._nt, self._nd = len(desc.tips), len(desc.digits)
        self._frames = robot.frame_indices(self._names)
        self._scenes = None if posture_target is None else posture_target.shape[0]  # the batch's scenes, if known
        self._precision = {robot.joint_names.index(j): w for j, w in desc.pre_shape_precision.items()}

    @property
    def has_digits(self) -> bool:
        """Whether the hand has lower digits (the digit alignment task, the 5th of :meth:`terms`)."""
        return self._nd > 0

    def _target_sdf(self, p: torch.Tensor, B: int):
        """The batch's target SDF at points ``p`` (A * B, k, 3) of A stacked copies of the batch of B scenes."""
        if p.shape[0] == B:
            return self.target_sdf(p)
        A, k = p.shape[0] // B, p.shape[1]
        pb = p.reshape(A, B, k, 3).transpose(0, 1).reshape(B, A * k, 3)
        sdf, grad = self.target_sdf(pb)
        return sdf.reshape(B, A, k).transpose(0, 1).reshape(A * B, k), \
            grad.reshape(B, A, k, 3).transpose(0, 1).reshape(A * B, k, 3)

    @staticmethod
    def _difference_points(p: torch.Tensor, h: float) -> torch.Tensor:
        """(B, 6 k, 3): the points ``p`` (B, k, 3) moved by +h and -h along each axis, for
        :meth:`_normal_jacobian`."""
        B, k, _ = p.shape
        e = h * torch.eye(3, dtype=p.dtype, device=p.device)
        return torch.cat([p.unsqueeze(2) + e, p.unsqueeze(2) - e], 2).reshape(B, k * 6, 3)

    @staticmethod
    def _normal_jacobian(g: torch.Tensor, h: float) -> torch.Tensor:
        """(B, k, 3, 3) d n / d p of the target's unit normal at k points, from the target's
        gradients ``g`` (B, 6 k, 3) at their :meth:`_difference_points`.

        Central differences of the primitives' analytic normals (the surface curvature: zero on
        flat faces, ``(I - n n^T) / r`` on a sphere of radius r).
        """
        B, k = g.shape[0], g.shape[1] // 6
        n = g / torch.linalg.vector_norm(g, dim=-1, keepdim=True).clamp_min(1e-12)
        n = n.reshape(B, k, 2, 3, 3)  # (B, k, +/-, d, c)
        return ((n[:, :, 0] - n[:, :, 1]) / (2.0 * h)).transpose(-1, -2)  # (B, k, c, d)

    def _per_row(self, x, rows: int):
        """A (B, ...) scene quantity repeated for ``rows`` = A * B stacked configurations."""
        return x if x.shape[0] == rows else x.repeat(rows // x.shape[0], *([1] * (x.ndim - 1)))

    def terms(self, q: torch.Tensor, jacobian: bool = True, kin: Kinematics | None = None, scenes: int | None = None):
        """The task variables at ``q`` (B, dof): a list of ``(y, A, target, w)``.

        ``y`` (B, m) value, ``A`` (B, m, 14) its Jacobian (None unless ``jacobian``),
        ``target`` (B, m) the value this cycle moves to (``gain`` of the way to the task's
        goal), ``w`` (B, m) or (B, 1) precision. ``kin``: the kinematics of ``q`` if computed
        (with the joint axes where ``jacobian``). ``scenes``: the rows of ``q`` are stacked copies
        of a batch of this many scenes (None: that of ``posture_target`` if given, else row i is scene i).
        """
        if scenes is None:
            scenes = q.shape[0] if self._scenes is None else self._scenes
        c = self.cfg
        if kin is None:
            kin = self.robot.kinematics(q, axes=jacobian)
        T = kin.T
        if jacobian:
            p, R, Jv, Jw = frame_jacobians(self.robot, T, self._names, (kin.z, kin.o))
        else:
            Tl = T[self._frames].transpose(0, 1)
            p, R, Jv, Jw = Tl[..., :3, 3], Tl[..., :3, :3], None, None
        if jacobian:  # the target at the landmarks and at their difference points, in one evaluation
            k, h = p.shape[1], self.normal_step
            sdf, grad = self._target_sdf(torch.cat([p, self._difference_points(p, h)], 1), scenes)
            dndp = self._normal_jacobian(grad[:, k:], h)
            sdf, grad = sdf[:, :k], grad[:, :k]
        else:
            sdf, grad = self._target_sdf(p, scenes)
        phi, dphi = potential(sdf, c.scale)
        gphi = dphi.unsqueeze(-1) * grad  # (B, 7, 3)
        normal = grad / torch.linalg.vector_norm(grad, dim=-1, keepdim=True).clamp_min(1e-12)
        tips, digs = slice(1, 1 + self._nt), slice(1 + self._nt, 1 + self._nt + self._nd)
        phi_palm, phi_tip = phi[:, 0], phi[:, tips].mean(-1)
        out = []

        def add(y, A, goal, w):
            out.append((y, A if jacobian else None, y + c.gain * (goal - y), w))

        # palm position: target y - 0.05 n, precision 1e3 max(phi_palm, 0)
        y_palm = p[:, 0]
        add(y_palm, Jv[:, 0] if jacobian else None, y_palm - c.palm_offset * normal[:, 0],
            (c.palm * phi_palm.clamp_min(0)).unsqueeze(-1))
        # opposition: the sum of the fingertip z axes -> 0 (cost: its squared norm)
        zt = R[:, tips, :, 2]  # (B, k, 3)
        dz = axis_jacobian(Jw[:, tips], zt) if jacobian else None  # (B, k, 3, n)
        s = zt.sum(1)
        add(s, dz.sum(1) if jacobian else None, torch.zeros_like(s), torch.full_like(s, c.opposition))
        # zero level: phi at the fingertips -> 0
        near = 1.0 - phi_tip.clamp_min(0)
        A_zero = row_times_jacobian(gphi[:, tips], Jv[:, tips]) if jacobian else None
        add(phi[:, tips], A_zero, torch.zeros_like(phi[:, tips]), (c.zero_level * near).unsqueeze(-1))
        if jacobian:  # the normal's change along the surface: d n / dq = (d n / d p) Jv
            dn = matrix_times_jacobian(dndp, Jv)
        # tip alignment: <n, z_tip> -> -1
        y_al = (normal[:, tips] * zt).sum(-1)
        A_al = (row_times_jacobian(normal[:, tips], dz)
                + row_times_jacobian(zt, dn[:, tips])) if jacobian else None
        add(y_al, A_al, torch.full_like(y_al, -1.0), (c.tip_alignment * near).unsqueeze(-1))
        if self._nd:  # digit alignment: <n, z_digit> -> -1
            phi_fing = phi[:, digs].mean(-1)
            zd = R[:, digs, :, 2]
            y_dg = (normal[:, digs] * zd).sum(-1)
            A_dg = (row_times_jacobian(normal[:, digs], axis_jacobian(Jw[:, digs], zd))
                    + row_times_jacobian(zd, dn[:, digs])) if jacobian else None
            w_dg = (c.digit_alignment * torch.sin(math.pi * phi_fing)).clamp_min(0).unsqueeze(-1)
            add(y_dg, A_dg, torch.full_like(y_dg, -1.0), w_dg)
        # axis alignment (cylinders): the palm's z (approach) and x (closing) directions across the axis
        if self.target_axis is not None:
            ax = self._per_row(self.target_axis.to(q), q.shape[0])
            on = (ax.abs().sum(-1, keepdim=True) > 0).to(q.dtype)
            Rp = R[:, 0]
            y_ax = torch.stack([(ax * Rp[..., k]).sum(-1) for k in (2, 0)], 1)
            A_ax = torch.stack([row_times_jacobian(ax, axis_jacobian(Jw[:, 0], Rp[..., k])) for k in (2, 0)],
                               1) if jacobian else None
            add(y_ax, A_ax, torch.zeros_like(y_ax), c.axis_alignment * on.expand_as(y_ax))
        if self.target_axis is not None and self.target_center is not None:
            # axis centring (cylinders): the palm at the middle of the cylinder's length
            ctr = self._per_row(self.target_center.to(q), q.shape[0])
            y_c = (ax * (p[:, 0] - ctr)).sum(-1, keepdim=True)
            A_c = row_times_jacobian(ax, Jv[:, 0]).unsqueeze(1) if jacobian else None
            add(y_c, A_c, torch.zeros_like(y_c), c.axis_centering * on)
        # posture: q -> home
        home = torch.tensor(self.robot.description.home if c.home is None else c.home, dtype=q.dtype,
                            device=q.device) if self.posture_target is None \
            else self._per_row(self.posture_target.to(q), q.shape[0])
        eye = torch.eye(q.shape[1], dtype=q.dtype, device=q.device).expand(q.shape[0], -1, -1)
        w_post = torch.full(q.shape, c.posture, dtype=q.dtype, device=q.device)
        for k, w in self._precision.items():  # the grasp's pre-shape (the description's teacher group)
            w_post[:, k] = w
        add(q, eye, home.expand_as(q), w_post)
        return out

    def tasks(self, kin: Kinematics, step: int = 0) -> Plan:
        """The teacher's task terms at the cycle's kinematics; the plan's state is each term's
        ``(target, w)``, which :meth:`merit` holds fixed."""
        terms = self.terms(kin.q, kin=kin)
        return Plan([Task(A, tgt - y, w) for y, A, tgt, w in terms], [(tgt, w) for _, _, tgt, w in terms])

    def merit(self, cand: Kinematics, kin: Kinematics, fixed) -> torch.Tensor:
        """The cycle's objective evaluated exactly at candidates ``cand`` (A * B rows, fraction-major).

        ``step_cost ||dq||^2 + sum_k w_k ||y_k(q_cand) - target_k||^2`` with the targets and
        precisions ``fixed`` of the cycle at ``kin`` (the state of :meth:`tasks`' plan); the
        controller core keeps the step fraction with the lowest value, so a linearised step
        cannot overshoot a task whose value is nonlinear in q (the cause of chattering).
        Returns (A, B).
        """
        q = kin.q
        B, n = q.shape
        A = cand.batch // B
        vals = self.terms(cand.q, jacobian=False, kin=cand, scenes=B)
        q_cand = cand.q.view(A, B, n)
        m = self.cfg.step_cost * ((q_cand - q.unsqueeze(0)) ** 2).sum(-1)
        for (y, _, _, _), (tgt, w) in zip(vals, fixed):
            r = y.reshape(A, B, -1) - tgt.unsqueeze(0)
            m = m + (w.unsqueeze(0) * r * r).sum(-1)
        return m


class TeacherMethod:
    """The teacher as a method for :func:`tric.runs.evaluation.run_method`."""

    name = "teacher"
    traceable = True  # tasks and merit: tensor functions of the cycle's kinematics (tric.methods.base.traceable)

    def __init__(self, robot, cfg: TeacherConfig = TeacherConfig()):
        if cfg.home is not None and len(cfg.home) != robot.dof:
            raise ValueError(f"teacher.home has {len(cfg.home)} values, robot {robot.name} has {robot.dof} joints "
                             f"(null: the robot description's home)")
        self.robot, self.cfg = robot, cfg

    def teacher_for(self, sb, world) -> Teacher:
        """The :class:`Teacher` of a scene batch.

        The cylinder tasks are left out of a batch without a cylinder: there their precision is 0 in
        every scene, so their rows add exact zeros to the step's normal equations and to the merit, and
        the rollout is the same to the last bit without them (``benchmarks/rollout_arrays.py``)."""
        from tric.core.scenes import CYLINDER

        c = self.cfg
        home = torch.tensor(self.robot.description.home if c.home is None else c.home, dtype=torch.float64)
        target, _ = pre_shape(self.robot, sb.target_code, home)
        cyl = sb.target_code == CYLINDER
        if bool(cyl.any()):
            axis, center = sb.target_pose[:, :3, 2] * cyl.to(torch.float64).unsqueeze(-1), sb.target_pose[:, :3, 3]
        else:
            axis = center = None
        return Teacher(self.robot, world.target_sdf(sb), c, posture_target=target, target_axis=axis,
                       target_center=center)

    def tasks_for(self, sb, world):
        return self.teacher_for(sb, world).tasks

    def merit_for(self, sb, world):
        """The line search of :meth:`Teacher.merit` (None when ``cfg.line_search`` is off)."""
        return self.teacher_for(sb, world).merit if self.cfg.line_search else None
