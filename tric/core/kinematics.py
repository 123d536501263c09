"""One kinematics result per control cycle.

:class:`Kinematics` holds what a cycle knows about the robot at its configurations: the world
pose of every frame (forward kinematics, once), the world axes and origins of the chain's
joints (from which every frame, landmark and distance Jacobian follows), and, once the safety
check has computed them, the signed distances with their Jacobians. The controller core
(:func:`tric.core.control.rollout`) computes it once per cycle and passes it explicitly to the
method's tasks, its merit (the line search over step fractions) and the safety check, so no
result is shared through a cache and nothing depends on the order of the calls.

It is immutable: :meth:`Kinematics.rows`, :meth:`Kinematics.replace_rows` and
:meth:`Kinematics.with_clearance` return new objects (the tensors are shared, never written).
A joint-space system without frames (:class:`tric.core.control.JointSpace`) has ``T = None``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import torch


class Clearance(NamedTuple):
    """Signed distances of a batch of configurations (see :class:`tric.core.control.ClearanceFn`)."""

    d: torch.Tensor              # (B, P) signed distances (m); +inf for padded slots
    J: torch.Tensor | None       # (B, P, n) dd/dq, or None
    kind: torch.Tensor           # (P,) kind of each pair (tric.core.control.SCENE, TARGET, SELF, CONTACT)


@dataclass(frozen=True)
class Kinematics:
    """The robot at a batch of configurations.

    Attributes
    ----------
    q : (B, n) tensor
        The configurations (actuated joints).
    T : (F, B, 4, 4) tensor or None
        World pose of every frame, indexed by ``robot.frame_to_idx``; None for a joint-space system.
    z, o : (n_chain, B, 3) tensors or None
        World axis and origin of every chain joint (None where no Jacobian is needed).
    clearance : Clearance or None
        The distances at ``q`` once computed (:meth:`with_clearance`).
    """

    q: torch.Tensor
    T: torch.Tensor | None = None
    z: torch.Tensor | None = None
    o: torch.Tensor | None = None
    clearance: Clearance | None = None

    @property
    def batch(self) -> int:
        return self.q.shape[0]

    @property
    def has_axes(self) -> bool:
        return self.z is not None

    def rows(self, index: torch.Tensor) -> "Kinematics":
        """The configurations ``index`` (B',) with their results (FK is row by row: the same numbers)."""
        cl = self.clearance
        if cl is not None:
            cl = Clearance(cl.d.index_select(0, index), None if cl.J is None else cl.J.index_select(0, index), cl.kind)
        return Kinematics(self.q.index_select(0, index), _sel(self.T, 1, index), _sel(self.z, 1, index),
                          _sel(self.o, 1, index), cl)

    def replace_rows(self, index: torch.Tensor, other: "Kinematics") -> "Kinematics":
        """A copy with rows ``index`` replaced by ``other``'s (every field ``other`` has that this has)."""
        cl = self.clearance
        if cl is not None:
            if other.clearance is None:
                raise ValueError("replace_rows: the replacement rows have no clearance")
            ocl = other.clearance
            cl = Clearance(cl.d.index_copy(0, index, ocl.d),
                           None if cl.J is None else cl.J.index_copy(0, index, ocl.J), cl.kind)
        return Kinematics(self.q.index_copy(0, index, other.q), _put(self.T, 1, index, other.T),
                          _put(self.z, 1, index, other.z), _put(self.o, 1, index, other.o), cl)

    def with_clearance(self, clearance) -> "Kinematics":
        """The same kinematics with the distances at ``q`` (a :class:`Clearance` or a ``(d, J, kind)`` tuple)."""
        return dataclasses.replace(self, clearance=Clearance(*clearance))


def _sel(x, dim, index):
    return None if x is None else x.index_select(dim, index)


def _put(x, dim, index, y):
    if x is None:
        return None
    if y is None:
        raise ValueError("replace_rows: the replacement rows lack a field these kinematics have")
    return x.index_copy(dim, index, y)
