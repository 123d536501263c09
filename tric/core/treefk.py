"""Forward kinematics of a kinematic tree for large batches, batch last, without compilation.

The same FK as :meth:`tric.core.robot.Robot.forward_kinematics` (pytorch-kinematics'
``_fk_impl``, which stays the reference it is tested against), organised for throughput on a CPU:

* **Only the frames asked for.** The tree is reduced to the requested frames and the movable
  joints above them; chains of fixed joints are multiplied out once, in float64, into the
  constant offset of the next kept frame.
* **Closed-form joint transforms folded into constants.** For a kept frame with constant offset
  ``G = [R_G | t_G]`` and a revolute joint about the unit axis ``a`` (Rodrigues), the local pose
  is ``G Rot(a, th) = G_0 + cos(th) G_1 + sin(th) G_2`` with ``G_0 = [R_G a a^T | t_G]``,
  ``G_1 = [R_G (I - a a^T) | 0]``, ``G_2 = [R_G [a]_x | 0]``; a prismatic joint gives
  ``G_0 = [R_G | t_G]`` and ``th`` times ``G_2 = [0 | R_G a]``; a fixed frame ``G_0 = G``.
* **Batch last.** Poses are stored as ``(slots, 3, 4, B)``, so every operation runs over whole
  contiguous rows of B numbers (not B products of 4 x 4 matrices): per group of frames (one
  depth and kind; the requested leaves last, in one group), three multiply-adds for the local
  rows and four for the product ``[R | p] L + [0 | p]`` with the parent poses. :class:`_Plan`
  makes the buffers and views once per batch size.

Everything that defines the tree comes from :meth:`Robot.fk_inputs`, i.e. from the URDF.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

_FIXED, _REVOLUTE, _PRISMATIC = 0, 1, 2
"""pytorch-kinematics' joint type codes (``Chain.joint_type_indices``)."""


class TreeFK:
    """Batched FK of selected frames, batch-last (see the module docstring).

    Parameters
    ----------
    robot : Robot
    frames : sequence of str
        Frames whose world poses are computed (e.g. the feature landmarks).
    extra_slots : int
        Free slots of the pose buffer reserved just before the requested frames' slots
        (:attr:`extra_start`), for the caller to fill (e.g. with the target object's pose).

    Notes
    -----
    Call it with a ``(B, dof)`` tensor of actuated joint values; it returns ``(K, 3, 4, B)``,
    the rotation and translation rows of the K frames' world poses, batch last.
    """

    def __init__(self, robot, frames: Sequence[str], extra_slots: int = 0):
        E, c, offsets, jidx, jtype, parents, _levels, axes = robot.fk_inputs(torch.float64, "cpu")[:8]
        E, c = E.numpy(), c.numpy()
        offsets, jidx, jtype = offsets.numpy(), jidx.numpy(), jtype.numpy()
        parents, axes = parents.numpy(), axes.numpy()
        if not len(frames):
            raise ValueError("TreeFK needs at least one frame")
        want = robot.frame_indices(list(frames))
        self.frames = tuple(frames)
        unsupported = sorted(set(int(t) for t in jtype) - {_FIXED, _REVOLUTE, _PRISMATIC})
        if unsupported:
            raise ValueError(f"{robot.path}: joint type codes {unsupported} are not supported by TreeFK")

        def ancestors(f):
            out = []
            while parents[f] >= 0:
                f = int(parents[f])
                out.append(f)
            return out

        # kept frames: the requested ones and every movable joint frame above them
        kept = set(want)
        for f in want:
            kept.update(a for a in ancestors(f) if jtype[a] != _FIXED)
        # nearest kept ancestor and the constant offset from it (fixed frames multiplied out)
        par, G = {}, {}
        for f in kept:
            M, cur = offsets[f].copy(), f
            while parents[cur] >= 0 and int(parents[cur]) not in kept:
                cur = int(parents[cur])
                if jtype[cur] != _FIXED:  # pragma: no cover - kept holds every movable ancestor
                    raise AssertionError("a movable ancestor was not kept")
                M = offsets[cur] @ M
            par[f] = int(parents[cur]) if parents[cur] >= 0 else -1
            G[f] = M
        depth = {}

        def dep(f):
            if f not in depth:
                depth[f] = 0 if par[f] < 0 else dep(par[f]) + 1
            return depth[f]

        children = {f: [g for g in kept if par[g] == f] for f in kept}
        # Groups computed one after the other, each with one set of whole-row operations: frames of
        # one depth and kind (movable or fixed); requested leaves (no kept children) are deferred
        # to one last group per kind, in the order asked for, so that their slots are contiguous.
        leaf = {f: f in want and not children[f] for f in kept}
        movable = {f: bool(jtype[f] != _FIXED) for f in kept}
        rank = {f: i for i, f in enumerate(want)}

        def key(f):
            return (1, 0, not movable[f], rank[f]) if leaf[f] else (0, dep(f), not movable[f], f)

        order = sorted(kept, key=key)
        n = len(order)
        first_out = min((i for i, f in enumerate(order) if leaf[f]), default=n)
        slot = {f: i + 1 + (extra_slots if i >= first_out else 0) for i, f in enumerate(order)}
        # slot 0: the identity (parent of the roots); extra_slots free slots just before the leaves
        C = np.zeros((n, 3, 3, 4))  # per kept frame: the top rows [R | t] of the three blocks
        th_E = np.zeros((n, E.shape[1]))
        th_c = np.zeros(n)
        prismatic = np.zeros(n, dtype=bool)
        for i, f in enumerate(order):
            M = G[f]
            R, t = M[:3, :3], M[:3, 3]
            blocks = C[i]  # block k: the local pose's k-th term, weighted by (1, cos th, sin th) or (1, 0, th)
            blocks[0, :3, 3] = t
            if jtype[f] == _REVOLUTE:
                a = axes[jidx[f]] / np.linalg.norm(axes[jidx[f]])
                aa = np.outer(a, a)
                ax = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
                blocks[0, :3, :3] = R @ aa
                blocks[1, :3, :3] = R @ (np.eye(3) - aa)
                blocks[2, :3, :3] = R @ ax
            elif jtype[f] == _PRISMATIC:
                a = axes[jidx[f]] / np.linalg.norm(axes[jidx[f]])
                blocks[0, :3, :3] = R
                blocks[2, :3, 3] = R @ a
                prismatic[i] = True
            else:
                blocks[0, :3, :3] = R
            if jtype[f] != _FIXED:
                th_E[i], th_c[i] = E[jidx[f]], c[jidx[f]]
        groups = []  # (first row in order, stop row, movable, parent slots)
        for i, f in enumerate(order):
            g = key(f)[:3]
            if groups and groups[-1][0] == g:
                groups[-1][2].append(i)
            else:
                groups.append((g, movable[f], [i]))
        self._groups = [(rows[0], rows[-1] + 1, mov, [slot[par[order[i]]] if par[order[i]] >= 0 else 0 for i in rows])
                        for _, mov, rows in groups]
        self._slot_of_row = [slot[f] for f in order]
        self._C64 = torch.from_numpy(C)
        self._E64, self._c64 = torch.from_numpy(th_E), torch.from_numpy(th_c)
        self._prismatic = torch.from_numpy(prismatic)
        self._any_prismatic = bool(prismatic.any())
        self._out_slots = [slot[f] for f in want]
        self._out_range = (self._out_slots[0], self._out_slots[-1] + 1) if self._out_slots == list(
            range(self._out_slots[0], self._out_slots[0] + len(want))) else None
        self._out_index = torch.tensor(self._out_slots)
        self.extra_slots = int(extra_slots)
        self.extra_start = first_out + 1
        self.n_slots = n + 1 + self.extra_slots
        self._consts: dict = {}

    def _constants(self, dtype, device):
        key = (dtype, torch.device(device))
        if key not in self._consts:
            with torch.inference_mode(False):
                self._consts[key] = (self._C64.to(dtype=dtype, device=key[1]).unsqueeze(-1),  # (n, 3, 3, 4, 1)
                                     self._E64.to(dtype=dtype, device=key[1]),
                                     self._c64.to(dtype=dtype, device=key[1]).unsqueeze(1),
                                     self._prismatic.to(key[1]).unsqueeze(1),
                                     self._out_index.to(key[1]))
        return self._consts[key]

    def plan(self, B: int, dtype: torch.dtype, device="cpu") -> "_Plan":
        """Buffers and views for repeated calls on ``B`` configurations (see :class:`_Plan`)."""
        return _Plan(self, B, dtype, device)

    def poses(self, q: torch.Tensor) -> torch.Tensor:
        """World poses of every slot, batch last.

        Parameters
        ----------
        q : (B, dof) tensor
            Actuated joint values (not checked: see :meth:`Robot.check_q`).

        Returns
        -------
        (n_slots, 3, 4, B) tensor
            Slot 0 is the identity, the extra slots are uninitialised; see :meth:`__call__`
            for the requested frames.
        """
        return self.plan(q.shape[0], q.dtype, q.device).run(q)

    @property
    def output_range(self):
        """``(start, stop)`` of the requested frames' slots when contiguous and in order, else None."""
        return self._out_range

    def output_slots(self, device) -> torch.Tensor | None:
        """The requested frames' slots in :meth:`poses` as an index, or None if :attr:`output_range`."""
        return None if self._out_range is not None else self._constants(torch.float64, device)[4]

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """World poses of the requested frames.

        Parameters
        ----------
        q : (B, dof) tensor

        Returns
        -------
        (K, 3, 4, B) tensor
            ``[R | p]`` of each requested frame (in the order given), batch last.
        """
        P = self.poses(q)
        if self._out_range is not None:
            return P[self._out_range[0]:self._out_range[1]]
        return P.index_select(0, self._constants(q.dtype, q.device)[4])


class _Plan:
    """:meth:`TreeFK.poses` for a fixed batch size: buffers and every view made once.

    :meth:`run` then issues only the arithmetic: per group of frames, three multiply-adds for the
    local rows ``L = G_0 + k1 G_1 + k2 G_2`` (movable frames only) and four for ``W L`` with the
    parent poses W.
    """

    def __init__(self, fk: TreeFK, B: int, dtype, device):
        C, Eth, cth, pris, _ = fk._constants(dtype, device)
        self.fk, self.B = fk, B
        n = C.shape[0]
        opts = dict(dtype=dtype, device=device)
        self.P = P = torch.empty(fk.n_slots, 3, 4, B, **opts)
        P[0].zero_()
        for i in range(3):
            P[0, i, i].fill_(1.0)
        self.th = torch.empty(n, B, **opts)
        self.k1, self.k2 = torch.empty(n, 1, 1, B, **opts), torch.empty(n, 1, 1, B, **opts)
        self.Eth, self.cth, self.pris = Eth, cth, pris if fk._any_prismatic else None
        self.steps = []
        for r0, r1, movable, parents in fk._groups:
            s0 = fk._slot_of_row[r0]
            k = r1 - r0
            if parents == list(range(parents[0], parents[0] + k)):
                W, gather = P[parents[0]:parents[0] + k], None
            elif len(set(parents)) == 1:
                W, gather = P[parents[0]:parents[0] + 1], None
            else:
                idx = torch.tensor(parents, device=device)
                W, gather = torch.empty(k, 3, 4, B, **opts), idx
            C0, C1, C2 = (C[r0:r1, j] for j in range(3))  # (k, 3, 4, 1)
            if movable:
                L = torch.empty(k, 3, 4, B, **opts)
                local = (L, self.k1[r0:r1], C1, C0, self.k2[r0:r1], C2)
                Lr = [L[:, r:r + 1] for r in range(3)]
            else:
                local = None
                Lr = [C0[:, r:r + 1] for r in range(3)]
            dst = P[s0:s0 + k]
            if movable and parents == [0] * k:  # children of the identity: the pose is L itself
                L = dst
                local = (L, self.k1[r0:r1], C1, C0, self.k2[r0:r1], C2)
                self.steps.append((None, None, local, None, None, None, None, None))
                continue
            self.steps.append((gather, W, local, [W[:, :, r:r + 1] for r in range(3)], Lr, dst, dst[:, :, 3],
                               W[:, :, 3]))

    def run(self, q: torch.Tensor) -> torch.Tensor:
        """Fill and return the pose buffer ``(n_slots, 3, 4, B)`` for ``q`` (B, dof)."""
        th = torch.addmm(self.cth, self.Eth, q.T, out=self.th)  # joint values of the kept frames (mimic included)
        k1, k2 = self.k1.view_as(th), self.k2.view_as(th)
        torch.cos(th, out=k1)
        torch.sin(th, out=k2)
        if self.pris is not None:
            torch.where(self.pris, th, k2, out=k2)
        P = self.P
        for gather, W, local, Wr, Lr, dst, dst_t, W_t in self.steps:
            if gather is not None:
                torch.index_select(P, 0, gather, out=W)
            if local is not None:
                L, a1, C1, C0, a2, C2 = local
                torch.mul(a1, C1, out=L).add_(C0).addcmul_(a2, C2)
                if W is None:
                    continue
            torch.mul(Wr[0], Lr[0], out=dst)  # [R_c | p_c] = R_W L + [0 | p_W]
            dst.addcmul_(Wr[1], Lr[1]).addcmul_(Wr[2], Lr[2])
            dst_t.add_(W_t)
        return P
