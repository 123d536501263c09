"""The scene-dependent functions every controller and the evaluator share.

:class:`World` holds the robot, its capsule collision model and the feature map, and turns a
:class:`tric.core.scenes.SceneBatch` into

* a clearance function ``(q, index, jacobian) -> (d, J, kind)`` for the controller core's C_prior
  and safety check: robot vs. table, obstacles and itself; palm and arm vs. the target; and the
  finger capsules vs. the target (*contact* pairs), shifted by ``pad_allowance``: the capsules
  reach 6-7 mm beyond the finger pads and 17 mm beyond the finger ends, so a pad on the surface
  indents them; up to ``pad_allowance`` (default 3 cm) of indentation counts as contact, more
  (a finger pushed into the object) as collision;
* the target's signed distance and normal at query points (the teacher's potential and the
  grasp metric).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from tric.core.control import CONTACT, SCENE, SELF, TARGET
from tric.core.geometry import CollisionScene, PreparedScene, Primitives, RobotCollisionModel, sdf_primitive
from tric.core.scenes import SceneBatch


def collision_scene(sb: SceneBatch) -> CollisionScene:
    """The geometry module's view of a scene batch (table at z = 0)."""
    obstacles = Primitives(sb.obstacle_code.clamp_min(0), sb.obstacle_pose, sb.obstacle_size, sb.obstacle_valid)
    target = Primitives.single(sb.target_code, sb.target_pose, sb.target_size)
    return CollisionScene(obstacles=obstacles, target=target, table_height=0.0)


LWA3_SDH_SELF_EXCLUSIONS = (
    ("arm_2_link", "arm_4_link"),          # upper arm / forearm around the elbow module
    ("arm_4_link", "arm_6_link"),          # forearm / wrist link around the wrist module
    ("sdh_palm_link", "sdh_finger_12_link"),  # proximal phalanges pivot above the palm:
    ("sdh_palm_link", "sdh_finger_22_link"),  # only the capsules' overshoot can touch it
    ("sdh_palm_link", "sdh_thumb_2_link"),
)
"""Self-collision pairs of the bundled robot that only the capsules' overshoot (their round
ends reach 4-6 cm past the modules) brings into contact: neighbours around one joint module."""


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
    extra_self_exclusions : sequence of (str, str)
        Link pairs left out of self-collision (default: :data:`LWA3_SDH_SELF_EXCLUSIONS`, only
        the pairs whose links the robot has).
    **collision_kw
        Passed to :class:`tric.core.geometry.RobotCollisionModel`.
    """

    def __init__(self, robot, extra_self_exclusions=None, pad_allowance: float = 0.03, **collision_kw):
        self.robot = robot
        self.pad_allowance = float(pad_allowance)
        self._kinds: dict = {}  # pair layout -> (P,) kind of each pair
        if extra_self_exclusions is None:
            extra_self_exclusions = [p for p in LWA3_SDH_SELF_EXCLUSIONS
                                     if p[0] in robot.frame_to_idx and p[1] in robot.frame_to_idx]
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
        return self._distances(q, self._prepare(sb, q), jacobian)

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

    def _distances(self, q: torch.Tensor, ws: "_WorldScene", jacobian: bool):
        if ws.scene.batch != q.shape[0]:
            raise ValueError(f"{q.shape[0]} configurations for {ws.scene.batch} scenes")
        r = self.collision.evaluate(q, ws.scene, jacobian=jacobian)
        return r.d + ws.shift, r.J, ws.kind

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
        """:meth:`clearance` bound to a scene batch: the controller core's :class:`tric.core.control.Clearance`."""
        whole: dict = {}  # (dtype, device) -> the batch laid out for the distances, built once

        def clearance(q, index=None, jacobian=True):
            if index is not None:
                return self.clearance(q, sb, index, jacobian)
            key = (q.dtype, q.device)
            if key not in whole:
                whole[key] = self._prepare(sb, q)
            return self._distances(q, whole[key], jacobian)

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
