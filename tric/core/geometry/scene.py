"""Obstacles and targets as padded tensors (:class:`Primitives`), a prepared scene, the distances' result."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from tric.core.geometry._util import _Shapes, _as, shape_code
@dataclass(frozen=True)
class Primitives:
    """A padded batch of primitive shapes (obstacles or targets), ``O`` slots per scene.

    Attributes
    ----------
    shape : (B, O) long tensor
        Shape codes (:data:`SPHERE`, :data:`BOX`, :data:`CYLINDER`).
    pose : (B, O, 4, 4) tensor
        World poses.
    size : (B, O, 3) tensor
        Sizes (sphere ``(r, 0, 0)``, box full edges, cylinder ``(r, length, 0)``).
    valid : (B, O) bool tensor or None
        Which slots hold a shape (``None``: all of them).
    """

    shape: torch.Tensor
    pose: torch.Tensor
    size: torch.Tensor
    valid: torch.Tensor | None = None

    def __post_init__(self):
        B, O = self.shape.shape
        if self.pose.shape != (B, O, 4, 4) or self.size.shape != (B, O, 3):
            raise ValueError(f"Primitives: shape {tuple(self.shape.shape)}, pose {tuple(self.pose.shape)}, "
                             f"size {tuple(self.size.shape)} do not agree on (B, O)")
        if self.valid is not None and self.valid.shape != (B, O):
            raise ValueError(f"Primitives: valid has shape {tuple(self.valid.shape)}, expected {(B, O)}")

    @property
    def batch(self) -> int:
        return self.shape.shape[0]

    @property
    def num(self) -> int:
        return self.shape.shape[1]

    def mask(self) -> torch.Tensor:
        """(B, O) bool validity mask."""
        if self.valid is None:
            return torch.ones(self.shape.shape, dtype=torch.bool, device=self.shape.device)
        return self.valid

    @classmethod
    def empty(cls, batch: int, dtype=torch.float64, device="cpu") -> "Primitives":
        """No shapes (O = 0)."""
        return cls(torch.zeros(batch, 0, dtype=torch.long, device=device),
                   torch.zeros(batch, 0, 4, 4, dtype=dtype, device=device),
                   torch.zeros(batch, 0, 3, dtype=dtype, device=device))

    @classmethod
    def single(cls, shape, pose: torch.Tensor, size) -> "Primitives":
        """One shape per scene (O = 1), e.g. the target object.

        Parameters
        ----------
        shape : str, int or (B,) long tensor
        pose : (B, 4, 4) tensor
        size : (B, 3) or (3,) tensor or sequence
        """
        B = pose.shape[0]
        if not isinstance(shape, torch.Tensor):
            shape = torch.full((B,), shape_code(shape), dtype=torch.long, device=pose.device)
        size = _as(size, pose).expand(B, 3)
        return cls(shape.reshape(B, 1).long(), pose.reshape(B, 1, 4, 4), size.reshape(B, 1, 3).contiguous())

    def to(self, dtype=None, device=None) -> "Primitives":
        return Primitives(self.shape.to(device=device), self.pose.to(dtype=dtype, device=device),
                          self.size.to(dtype=dtype, device=device),
                          None if self.valid is None else self.valid.to(device=device))


@dataclass(frozen=True)
class CollisionScene:
    """What the robot must keep away from, for a batch of ``B`` scenes.

    Attributes
    ----------
    obstacles : Primitives or None
        Checked against every robot capsule.
    target : Primitives or None
        The object to grasp, checked against the capsules not in
        :attr:`RobotCollisionModel.target_exempt_links` (the fingers may touch it).
    table_height : float or None
        The table is the plane ``z = table_height`` with normal +z (``None``: no table).
    """

    obstacles: Primitives | None = None
    target: Primitives | None = None
    table_height: float | None = 0.0


@dataclass(frozen=True)
class PreparedScene:
    """A :class:`CollisionScene` laid out per distance pair by :meth:`RobotCollisionModel.prepare`.

    Everything :meth:`RobotCollisionModel.evaluate` needs of the scene that does not depend on
    ``q``, so a caller evaluating one scene batch many times (the controller's clearance, every
    cycle) builds it once. Read-only: it shares tensors with its results.

    Attributes
    ----------
    scene : CollisionScene
    batch : int
        Number of scenes ``B`` (a scene of batch 1 is broadcast to it).
    dtype : torch.dtype
    device : torch.device
    layout : dict
        The model's pair layout (groups, pair indices) for this scene's slot counts.
    shapes : _Shapes or None
        Shape codes, masks and the shapes occurring, of the primitive pairs (P2, B): obstacles,
        target and contact (None: no such pairs).
    R : (3, 3, P2, B) tensor or None
    tr : (3, P2, B) tensor or None
        Rotation and translation of each pair's primitive.
    h : (3, P2, B) tensor or None
        Sizes in the form of :func:`_half_dims`.
    prim_valid : (P2, B) bool tensor or None
        Which primitive pairs are real slots; None when all are.
    valid : (B, P) bool tensor
        Which pairs are real (the ``valid`` of every :class:`CollisionDistances`).
    all_valid : bool
    """

    scene: CollisionScene
    batch: int
    dtype: torch.dtype
    device: torch.device
    layout: dict
    shapes: "_Shapes | None"
    R: torch.Tensor | None
    tr: torch.Tensor | None
    h: torch.Tensor | None
    prim_valid: torch.Tensor | None
    valid: torch.Tensor
    all_valid: bool


@dataclass
class CollisionDistances:
    """Result of :meth:`RobotCollisionModel.evaluate`: ``P`` signed distances per scene.

    Attributes
    ----------
    d : (B, P) tensor
        Signed distances (m). Padded (invalid) slots hold ``pad_distance`` with a zero Jacobian.
    J : (B, P, 14) tensor or None
        ``d(d)/d(q)`` (analytic).
    valid : (B, P) bool tensor
        Which pairs are real slots (the scene's :attr:`PreparedScene.valid`: do not modify it).
    groups : dict of str to slice
        ``"table"``, ``"obstacles"``, ``"target"``, ``"contact"`` (only for a model built with
        ``contact=True``), ``"self"``: where each kind of pair sits in P.
        Obstacle pairs are capsule-major (``p = start + c * O + o`` over the capsules checked),
        likewise target pairs.
    capsule : (P,) long tensor
        Robot capsule of each pair (the first capsule for self pairs).
    other : (P,) long tensor
        Obstacle or target slot, second capsule (self pairs), or -1 (table).
    points : (B, P, 3) tensor
        Witness point on the axis segment of the capsule ``capsule[p]``.
    normals : (B, P, 3) tensor
        Unit direction in which the distance grows fastest when that point moves.
    """

    d: torch.Tensor
    J: torch.Tensor | None
    valid: torch.Tensor
    groups: dict
    capsule: torch.Tensor
    other: torch.Tensor
    points: torch.Tensor
    normals: torch.Tensor


