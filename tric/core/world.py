"""The scene-dependent functions every controller and the evaluator share.

:class:`World` holds the robot, its capsule collision model and the feature map, and turns a
:class:`tric.core.scenes.SceneBatch` into

* a clearance function ``(kinematics, index, jacobian) -> (d, J, kind)`` for the controller
  core's C_prior and safety check (from the cycle's :class:`tric.core.kinematics.Kinematics`): robot vs. table, obstacles and itself; palm and arm vs. the target; and the
  finger capsules vs. the target (*contact* pairs), shifted by ``pad_allowance`` (the robot
  description's ``collision.pad_allowance``): the capsules reach beyond the finger pads (the
  bundled hand's by 6-7 mm beside the pads and 17 mm beyond the finger ends), so a pad on the
  surface indents them; up to ``pad_allowance`` (3 cm for the bundled hand) of indentation
  counts as contact, more (a finger pushed into the object) as collision;
* the target's signed distance and normal at query points (the teacher's potential and the
  grasp metric).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from tric.core.control import CONTACT, SCENE, SELF, TARGET
from tric.core.kinematics import Clearance, Kinematics
from tric.core.geometry import CollisionScene, PreparedScene, Primitives, RobotCollisionModel, sdf_primitive
from tric.core.scenes import SceneBatch


def collision_scene(sb: SceneBatch) -> CollisionScene:
    """The geometry module's view of a scene batch (table at z = 0)."""
    obstacles = Primitives(sb.obstacle_code.clamp_min(0), sb.obstacle_pose, sb.obstacle_size, sb.obstacle_valid)
    target = Primitives.single(sb.target_code, sb.target_pose, sb.target_size)
    return CollisionScene(obstacles=obstacles, target=target, table_height=0.0)


class _WorldScene(NamedTuple):
    """A scene batch laid out for :meth:`World._distances`."""

    scene: PreparedScene
    shift: torch.Tensor  # (B, P) added to the distances: pad_allowance for contact pairs, +inf in padded slots
    kind: torch.Tensor   # (P,) kind of each pair


class World:
    """Robot + collision model, the shared physical setting of all methods.

    Parameters
    ----------
    robot : Robot
    extra_self_exclusions : sequence of (str, str) or None
        Link pairs left out of self-collision (``None``: the description's
        ``collision.self_exclusions``, pairs that only the capsules' overshoot brings into
        contact, such as neighbours around one joint module).
    pad_allowance : float or None
        Indentation of the finger capsules into the target that still counts as contact (m;
        ``None``: the description's ``collision.pad_allowance``).
    **collision_kw
        Passed to :class:`tric.core.geometry.RobotCollisionModel`.
    """

    def __init__(self, robot, extra_self_exclusions=None, pad_allowance: float | None = None, **collision_kw):
        self.robot = robot
        self.pad_allowance = float(robot.description.pad_allowance if pad_allowance is None else pad_allowance)
        self._kinds: dict = {}  # pair layout -> (P,) kind of each pair
        if extra_self_exclusions is None:
            extra_self_exclusions = robot.description.self_exclusions
        self.collision = RobotCollisionModel(robot, extra_self_exclusions=[tuple(p) for p in extra_self_exclusions],
                                             contact=True, **collision_kw)

    def clearance(self, q: torch.Tensor, sb: SceneBatch, index: torch.Tensor | None = None, jacobian: bool = True):
        """Signed distances for configurations of scenes.

        Parameters
        ----------
        q : (B', 14) tensor
        sb : SceneBatch
        index : (B',) long tensor or None
            Scene of each row of ``q`` (None: row i is scene i).
        jacobian : bool

        Returns
        -------
        d : (B', P) tensor
            ``+inf`` in padded obstacle slots.
        J : (B', P, 14) tensor or None
        kind : (P,) long tensor
            :data:`tric.core.control.SCENE`, ``TARGET`` or ``SELF`` per pair.
        """
        if index is not None:
            sb = sb[index]
        return self._distances(self.robot.kinematics(q, axes=jacobian), self._prepare(sb, q), jacobian)

    def collision_free(self, q: torch.Tensor, sb: SceneBatch, index: torch.Tensor | None = None) -> torch.Tensor:
        """``(B',)`` bool: every distance of :meth:`clearance` is ``>= 0`` (the same answer as
        ``clearance(q, sb, index, jacobian=False)[0].min(-1).values >= 0``), with far self pairs
        pruned by a bound (:meth:`tric.core.geometry.collision_model.RobotCollisionModel.clear`)."""
        if index is not None:
            sb = sb[index]
        ws = self._prepare(sb, q)
        return self.collision.clear(q, ws.scene, ws.shift)

    def _prepare(self, sb: SceneBatch, like: torch.Tensor) -> "_WorldScene":
        """The scene batch laid out for :meth:`_distances` in ``like``'s dtype and device."""
        cs = collision_scene(sb.to(dtype=like.dtype, device=like.device))
        prep = self.collision.prepare(cs, cs.target.batch, like.dtype, like.device)
        groups = prep.layout["groups"]
        P = prep.layout["num_pairs"]
        key = (P, prep.device, tuple((g.start, g.stop) for g in groups.values()))
        if key not in self._kinds:
            kind = torch.full((P,), SCENE, dtype=torch.long, device=prep.device)
            kind[groups["target"]] = TARGET
            kind[groups["contact"]] = CONTACT
            kind[groups["self"]] = SELF
            self._kinds[key] = kind
        shift = torch.zeros(P, dtype=like.dtype, device=prep.device)
        shift[groups["contact"]] = self.pad_allowance
        return _WorldScene(prep, shift.masked_fill(~prep.valid, float("inf")), self._kinds[key])

    def _distances(self, kin: Kinematics, ws: "_WorldScene", jacobian: bool) -> Clearance:
        if ws.scene.batch != kin.batch:
            raise ValueError(f"{kin.batch} configurations for {ws.scene.batch} scenes")
        if jacobian and not kin.has_axes:
            raise ValueError("distance Jacobians need kinematics with the joint axes (robot.kinematics(q, axes=True))")
        r = self.collision.evaluate(kin.q, ws.scene, kin.T, jacobian, (kin.z, kin.o) if jacobian else None)
        return Clearance(r.d + ws.shift, r.J, ws.kind)

    def penetration(self, q: torch.Tensor, sb: SceneBatch, index: torch.Tensor | None = None) -> dict:
        """Deepest penetration of any robot capsule, with no pad allowance.

        Parameters
        ----------
        q : (B', 14) tensor
        sb : SceneBatch
        index : (B',) long tensor or None
            Scene of each row (None: row i is scene i).

        Returns
        -------
        dict of (B',) tensors (m, >= 0): ``target`` (every capsule, fingers included, into the
        target), ``obstacles`` (into the obstacles; 0 without any) and ``table``.
        """
        if index is not None:
            sb = sb[index]
        ws = self._prepare(sb, q)
        r = self.collision.evaluate(q, ws.scene, jacobian=False)
        d = r.d.masked_fill(~ws.scene.valid, float("inf"))
        groups = ws.scene.layout["groups"]
        out = {}
        for name, parts in (("target", ("target", "contact")), ("obstacles", ("obstacles",)), ("table", ("table",))):
            cols = [d[:, groups[g]] for g in parts if g in groups and groups[g].stop > groups[g].start]
            dmin = torch.cat(cols, 1).amin(1) if cols else q.new_full((q.shape[0],), float("inf"))
            out[name] = (-dmin).clamp_min(0.0)
        return out

    def clearance_fn(self, sb: SceneBatch):
        """The distances of a scene batch from a cycle's kinematics: the controller core's
        :class:`tric.core.control.ClearanceFn` ``(kin, index=None, jacobian=True) -> Clearance``
        (``index``: the scene of each row of ``kin``; None: row i is scene i)."""
        whole: dict = {}  # (dtype, device) -> the batch laid out for the distances, built once

        def clearance(kin: Kinematics, index=None, jacobian=True) -> Clearance:
            q = kin.q
            if index is not None:
                return self._distances(kin, self._prepare(sb[index], q), jacobian)
            key = (q.dtype, q.device)
            if key not in whole:
                whole[key] = self._prepare(sb, q)
            return self._distances(kin, whole[key], jacobian)

        return clearance

    @staticmethod
    def target_sdf(sb: SceneBatch):
        """``points (B, k, 3) -> (sdf (B, k), outward unit normal (B, k, 3))`` for the batch's targets."""

        cast: dict = {}  # (dtype, device) -> the batch in that dtype, built once

        def f(points: torch.Tensor):
            key = (points.dtype, points.device)
            if key not in cast:
                cast[key] = sb.to(dtype=points.dtype, device=points.device)
            s = cast[key]
            k = points.shape[1]
            return sdf_primitive(points, s.target_code.view(-1, 1).expand(-1, k), s.target_pose.unsqueeze(1),
                                 s.target_size.unsqueeze(1), return_normal=True)

        return f
