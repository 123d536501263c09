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
    poses : (F, 3, 4, B) tensor or None
        ``T``'s top three rows ``[R | p]`` batch last, where :class:`LevelFK` computed them so
        (``B >= BATCH_LAST_MIN``): the same numbers, for consumers that work over whole rows of
        configurations (:class:`tric.core.features.KeptFeatures`). None elsewhere.
    """

    q: torch.Tensor
    T: torch.Tensor | None = None
    z: torch.Tensor | None = None
    o: torch.Tensor | None = None
    clearance: Clearance | None = None
    poses: torch.Tensor | None = None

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
                          _sel(self.o, 1, index), cl, _sel(self.poses, 3, index))

    def replace_rows(self, index: torch.Tensor, other: "Kinematics") -> "Kinematics":
        """A copy with rows ``index`` replaced by ``other``'s (every field ``other`` has that this has;
        the batch-last :attr:`poses`, a second copy of ``T``, are dropped)."""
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


class LevelFK:
    """Forward kinematics for the control cycle's small batches: the same products as
    pytorch-kinematics' ``_fk_impl`` in far fewer tensor operations.

    One batched Rodrigues formula gives the joint transform of every moving frame (prismatic: a
    translation along the axis), one batched product its local transform ``offset @ joint``, and
    each level of the frame tree one ``index_select`` and one ``bmm`` written in place. A fixed
    frame's joint transform is the identity for every configuration, so its local transform
    ``offset @ identity`` is computed once, by the same ``bmm``, when the object is built. The
    rotation entries are computed as pytorch-kinematics computes them (``c + k_x k_x (1 - c)``,
    ``k_x k_y (1 - c) - k_z s``, ...), so the poses agree with
    :meth:`tric.core.robot.Robot.forward_kinematics` to rounding (about 1e-16).

    Batches of :data:`BATCH_LAST_MIN` configurations or more (the merit's candidates of a batch of
    scenes, the data set's validity chunks) take a batch-last layout instead (:meth:`_batch_last`):
    the same arithmetic as whole-row products, with the same bits.

    Parameters
    ----------
    robot : Robot
    dtype, device
    """

    def __init__(self, robot, dtype=torch.float64, device="cpu"):
        ch = robot.chain_for(dtype, device)
        E, c = robot.fk_inputs(dtype, device)[:2]
        self.E_T, self.c = E.T.contiguous(), c
        F = int(ch._num_frames)
        jt = ch.joint_type_indices.tolist()
        # the tree by levels: frames renumbered in breadth-first order, each level a contiguous range
        levels = [lv.tolist() for lv in ch._bfs_levels]
        order = [f for lv in levels for f in lv]
        pos = {f: i for i, f in enumerate(order)}
        parent = ch._direct_parent_idx.tolist()
        # the constants below are in breadth-first order; "moving" frames have a revolute or prismatic joint
        moving = [i for i, f in enumerate(order) if jt[f] in (1, 2)]
        fixed = [i for i, f in enumerate(order) if jt[f] not in (1, 2)]
        frames = torch.tensor([order[i] for i in moving], dtype=torch.long, device=device)
        ax = ch.axes.to(dtype=dtype, device=device)[ch._joint_indices_clamped[frames]]  # (Fm, 3) joint axes
        rev = torch.tensor([jt[order[i]] == 1 for i in moving], dtype=dtype, device=device)
        pri = torch.tensor([jt[order[i]] == 2 for i in moving], dtype=dtype, device=device)
        Fm = len(moving)
        kx, ky, kz = ax.unbind(-1)
        zero = torch.zeros_like(kx)
        # rotation (revolute frames): R = c I + (1 - c) k k^T + s [k]x, entry by entry as pytorch-kinematics
        kk = (ax.unsqueeze(-1) * ax.unsqueeze(-2)) * rev.view(Fm, 1, 1)          # (Fm, 3, 3)
        skew = torch.stack([torch.stack([zero, -kz, ky], -1), torch.stack([kz, zero, -kx], -1),
                            torch.stack([-ky, kx, zero], -1)], -2) * rev.view(Fm, 1, 1)
        self.kk = torch.zeros(Fm, 4, 4, dtype=dtype, device=device)
        self.kk[:, :3, :3] = kk
        self.skew = torch.zeros(Fm, 4, 4, dtype=dtype, device=device)
        self.skew[:, :3, :3] = skew
        self.cI = torch.zeros(Fm, 4, 4, dtype=dtype, device=device)             # the c I part (revolute frames)
        self.cI[:, :3, :3] = torch.eye(3, dtype=dtype, device=device) * rev.view(Fm, 1, 1)
        base = torch.eye(4, dtype=dtype, device=device).repeat(Fm, 1, 1)
        base[:, :3, :3] *= (1.0 - rev).view(Fm, 1, 1)                           # identity for prismatic
        self.base = base
        self.trans = torch.zeros(Fm, 4, 4, dtype=dtype, device=device)          # prismatic: d * axis in the last column
        self.trans[:, :3, 3] = ax * pri.view(Fm, 1)
        self.rev, self.pri = bool(rev.any()), bool(pri.any())
        self.jidx = ch._joint_indices_clamped.to(device)[frames]
        offsets = ch._static_offsets.to(dtype=dtype, device=device)
        self.offsets = offsets.index_select(0, frames).contiguous()              # (Fm, 4, 4)
        # a fixed frame's local transform: offset @ identity, by the cycle's own bmm (row by row the same numbers)
        fixed_frames = torch.tensor([order[i] for i in fixed], dtype=torch.long, device=device)
        eye = torch.eye(4, dtype=dtype, device=device).expand(len(fixed), 4, 4)
        self.fixed_local = torch.bmm(offsets.index_select(0, fixed_frames), eye.contiguous())  # (Ff, 4, 4)
        self.moving = torch.tensor(moving, dtype=torch.long, device=device)
        self.fixed = torch.tensor(fixed, dtype=torch.long, device=device)
        self.order = torch.tensor(order, dtype=torch.long, device=device)
        self.inverse = torch.empty_like(self.order)
        self.inverse[self.order] = torch.arange(F, device=device)
        self.identity_order = order == list(range(F))
        self.levels = []
        start = 0
        for lv in levels:
            stop = start + len(lv)
            self.levels.append((start, stop, [pos[parent[f]] for f in lv] if start else None))
            start = stop
        self.num_frames = F
        self._rows: dict = {}  # batch size -> each level's parent rows in the flat (F * B) layout
        self._batch_last_constants()

    def _batch_last_constants(self) -> None:
        """The constants of :meth:`_batch_last`, batch last: the Rodrigues terms' 3 x 3 blocks
        (Fm, 3, 3, 1), the offsets' columns (Fm, 3, 1, 1), the fixed frames' top rows (Ff, 3, 4, 1)
        and, per level whose parents are not one contiguous range, their frames as an index."""
        Fm = self.offsets.shape[0]

        def block(M):
            return M[:, :3, :3].unsqueeze(-1).contiguous()

        self._bl_terms = tuple(block(M) for M in (self.base, self.cI, self.kk, self.skew))
        self._bl_trans = self.trans[:, :3, 3].unsqueeze(-1).contiguous()                 # (Fm, 3, 1)
        self._bl_offset_cols = tuple(self.offsets[:, :3, k].reshape(Fm, 3, 1, 1).contiguous() for k in range(4))
        # a revolute frame's translation: what bmm sums from zero, (0 + O_i0 0 + O_i1 0 + O_i2 0) + O_i3
        self._bl_offset_t = (self.offsets[:, :3, 3] + 0.0).unsqueeze(-1).contiguous()    # (Fm, 3, 1)
        self._bl_fixed = self.fixed_local[:, :3, :].unsqueeze(-1).contiguous()           # (Ff, 3, 4, 1)
        self._bl_last_row = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=self.base.dtype, device=self.base.device)
        self._bl_parents = [None if par is None or par == list(range(par[0], par[0] + stop - start))
                            else torch.tensor(par, dtype=torch.long, device=self.base.device)
                            for start, stop, par in self.levels]

    def _parent_rows(self, B: int, device) -> list:
        """Per level, the rows ``parent * B + b`` of the flat (F * B, 4, 4) poses: None for the root
        level, a ``slice`` where they are one contiguous range (a level of one frame whose parent is
        the level before it, as along an arm), else a long tensor. Made from Python integers, so a
        traced cycle (:mod:`tric.core.cycle_trace`) holds them as constants."""
        B = int(B)
        rows = self._rows.get(B)
        if rows is None:
            rows = []
            for _, _, par in self.levels:
                if par is None:
                    rows.append(None)
                    continue
                flat = [p * B + b for p in par for b in range(B)]
                if flat == list(range(flat[0], flat[0] + len(flat))):
                    rows.append(slice(flat[0], flat[0] + len(flat)))
                else:
                    with torch.inference_mode(False):  # a normal tensor, like the other constants
                        rows.append(torch.tensor(flat, dtype=torch.long, device=device))
            self._rows[B] = rows
        return rows

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """(F, B, 4, 4) world pose of every frame for actuated ``q`` (B, dof), as ``Robot.forward_kinematics``."""
        return self.frames(q)[0]

    def frames(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """:meth:`__call__`'s poses ``T`` and, where computed batch last (``B >= BATCH_LAST_MIN``), the
        same ``[R | p]`` as (F, 3, 4, B) (else None)."""
        if q.shape[0] >= BATCH_LAST_MIN:
            W = self._batch_last_poses(q)
            return self._batch_first_poses(W), W
        return self._batch_first(q), None

    def _batch_first(self, q: torch.Tensor) -> torch.Tensor:
        """:meth:`__call__` with each level's products as one ``bmm`` of (rows, 4, 4) matrices."""
        B = q.shape[0]
        F = self.num_frames
        Fm = self.offsets.shape[0]
        th = torch.addmm(self.c, q, self.E_T).index_select(1, self.jidx).T.reshape(Fm, B, 1, 1)  # (Fm, B, 1, 1)
        J = self.base.unsqueeze(1)
        if self.rev:
            c = torch.cos(th)
            J = J + c * self.cI.unsqueeze(1) + (1 - c) * self.kk.unsqueeze(1) + torch.sin(th) * self.skew.unsqueeze(1)
        if self.pri:
            J = J + th * self.trans.unsqueeze(1)
        local = torch.empty(F, B, 4, 4, dtype=q.dtype, device=q.device)         # breadth-first order
        local.index_copy_(0, self.moving, torch.bmm(self.offsets.unsqueeze(1).expand(Fm, B, 4, 4).reshape(Fm * B, 4, 4),
                                                    J.expand(Fm, B, 4, 4).reshape(Fm * B, 4, 4)).view(Fm, B, 4, 4))
        if self.fixed.numel():
            local.index_copy_(0, self.fixed, self.fixed_local.unsqueeze(1).expand(-1, B, 4, 4))
        W = torch.empty(F * B, 4, 4, dtype=q.dtype, device=q.device)
        local = local.view(F * B, 4, 4)
        for (start, stop, _), rows in zip(self.levels, self._parent_rows(B, q.device)):
            if rows is None:
                W[start * B:stop * B] = local[start * B:stop * B]
            else:  # the parents' poses: a view of W's rows where contiguous, else gathered (the same numbers)
                parents = W[rows] if isinstance(rows, slice) else W.index_select(0, rows)
                torch.bmm(parents, local[start * B:stop * B], out=W[start * B:stop * B])
        W = W.view(F, B, 4, 4)
        return W if self.identity_order else W.index_select(0, self.inverse)

    def _batch_last(self, q: torch.Tensor) -> torch.Tensor:
        """:meth:`__call__` batch last (:meth:`_batch_last_poses`, then the (F, B, 4, 4) copy)."""
        return self._batch_first_poses(self._batch_last_poses(q))

    def _batch_last_poses(self, q: torch.Tensor) -> torch.Tensor:
        """The poses' ``[R | p]`` batch last, as (frames, 3, 4, B), each product as whole-row operations.

        ``bmm`` of 4 x 4 matrices (fewer than 400 multiply-adds each) runs ATen's plain loop, which
        sums ``0 + a_i0 b_0j + a_i1 b_1j + a_i2 b_2j + a_i3 b_3j`` from left to right, one rounding
        per operation. With the bottom rows ``[0 0 0 1]`` of both factors the last term adds a
        zero (columns 0-2) or ``a_i3`` (column 3), so three multiplications, two additions and one
        for the translation give the same numbers, each over whole rows of B contiguous values:
        fewer loops of four where the levels and the batch are large. The joint transforms are
        the same elementwise operations as :meth:`_batch_first`'s, on the same ``cos``/``sin`` of
        the same contiguous joint values.
        """
        B = q.shape[0]
        F = self.num_frames
        Fm = self.offsets.shape[0]
        opts = dict(dtype=q.dtype, device=q.device)
        th = torch.addmm(self.c, q, self.E_T).index_select(1, self.jidx).T.reshape(Fm, B)
        base, cI, kk, skew = self._bl_terms
        R = base                                                                   # (Fm, 3, 3, B) joint rotations
        if self.rev:
            c = torch.cos(th).view(Fm, 1, 1, B)
            R = R + c * cI + (1 - c) * kk + torch.sin(th).view(Fm, 1, 1, B) * skew
        O0, O1, O2, O3 = self._bl_offset_cols
        # views by narrow/select: a traced cycle records every index of a subscript, ``:`` included
        moving = torch.empty(Fm, 3, 4, B, **opts)                                  # offset @ joint transform
        rot = moving.narrow(2, 0, 3)
        torch.mul(O0, R.narrow(1, 0, 1), out=rot)
        rot.add_(O1 * R.narrow(1, 1, 1)).add_(O2 * R.narrow(1, 2, 1))
        if self.pri:
            t = th.view(Fm, 1, B) * self._bl_trans                                 # (Fm, 3, B): the joints' translations
            o0, o1, o2, o3 = (o.squeeze(-1) for o in (O0, O1, O2, O3))
            moving.select(2, 3).copy_(((o0 * t.narrow(1, 0, 1) + o1 * t.narrow(1, 1, 1)) + o2 * t.narrow(1, 2, 1)) + o3)
        else:
            moving.select(2, 3).copy_(self._bl_offset_t)
        local = torch.empty(F, 3, 4, B, **opts)                                    # breadth-first order
        local.index_copy_(0, self.moving, moving)
        if self.fixed.numel():
            local.index_copy_(0, self.fixed, self._bl_fixed.expand(-1, 3, 4, B))
        W = torch.empty(F, 3, 4, B, **opts)
        for (start, stop, par), index in zip(self.levels, self._bl_parents):
            k = stop - start
            L, dst = local.narrow(0, start, k), W.narrow(0, start, k)
            if par is None:
                dst.copy_(L)
                continue
            P = W.narrow(0, par[0], k) if index is None else W.index_select(0, index)
            torch.mul(P.narrow(2, 0, 1), L.narrow(1, 0, 1), out=dst)               # [R | p] L + [0 | p]
            dst.add_(P.narrow(2, 1, 1) * L.narrow(1, 1, 1)).add_(P.narrow(2, 2, 1) * L.narrow(1, 2, 1))
            dst.select(2, 3).add_(P.select(2, 3))
        return W if self.identity_order else W.index_select(0, self.inverse)

    def _batch_first_poses(self, W: torch.Tensor) -> torch.Tensor:
        """(F, B, 4, 4) poses from :meth:`_batch_last_poses`' (F, 3, 4, B): a copy, and the rows ``[0 0 0 1]``."""
        F, B = W.shape[0], W.shape[-1]
        T = torch.empty(F, B, 4, 4, dtype=W.dtype, device=W.device)
        T.narrow(2, 0, 3).copy_(W.permute(0, 3, 1, 2))
        T.select(2, 3).copy_(self._bl_last_row)
        return T


BATCH_LAST_MIN = 48
"""Batches from which :class:`LevelFK` takes its batch-last layout. Below, one ``bmm`` per level
costs less than its six whole-row operations and their views; above, more. As a traced cycle
replays them on this project's 2-core machine, the two cross between 32 and 48 configurations of
the bundled robot and between 48 and 64 of the Panda (``benchmarks/cycle_products.py``, BENCHMARKS.md
session 23). Either layout gives the same numbers, so the choice moves no result."""
