"""Forward kinematics of a kinematic tree for large batches, batch-last, as a few big GEMMs.

The same FK as :meth:`tric.core.robot.Robot.forward_kinematics` (pytorch-kinematics'
``_fk_impl``, which stays the reference it is tested against), organised for throughput on a
CPU without compilation:

* **Only the frames asked for.** The tree is reduced to the requested frames and the movable
  joints above them; chains of fixed joints are multiplied out once, in float64, into the
  constant offset of the next kept frame.
* **Closed-form joint transforms folded into constants.** For a kept frame with constant offset
  ``G = [R_G | t_G]`` and a revolute joint about the unit axis ``a`` (Rodrigues),
  ``G Rot(a, th) = G_0 + cos(th) G_1 + sin(th) G_2`` with ``G_0 = R_G a a^T``,
  ``G_1 = R_G (I - a a^T)``, ``G_2 = R_G [a]_x`` and the translation ``t_G`` in ``G_0``; a
  prismatic joint gives ``G_0 = [R_G | t_G]`` and ``th`` times ``[0 | R_G a]``; a fixed frame
  ``G_0 = G``. The world pose of a frame with parent pose ``W = [R | p]`` is then
  ``[R | p] [[G_k], [0 0 0 delta_k]]`` for the three blocks k = 0, 1, 2, weighted by
  ``(1, cos th, sin th)`` (revolute) or ``(1, 0, th)`` (prismatic).
* **Batch last, one GEMM per tree level.** Poses are stored as ``(frames, 3, 4, B)``: the
  product of every frame of a tree level with its parent is one matrix product
  ``(12, 4) @ (4, B)`` per frame and row with B columns (not B products of 4 x 4 matrices),
  and the weighting by ``cos``/``sin`` is two fused multiply-adds over contiguous rows.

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

    Notes
    -----
    Call it with a ``(B, dof)`` tensor of actuated joint values; it returns ``(K, 3, 4, B)``,
    the rotation and translation rows of the K frames' world poses, batch last.
    """

    def __init__(self, robot, frames: Sequence[str]):
        E, c, offsets, jidx, jtype, parents, _levels, axes = robot.fk_inputs(torch.float64, "cpu")[:8]
        E, c = E.numpy(), c.numpy()
        offsets, jidx, jtype = offsets.numpy(), jidx.numpy(), jtype.numpy()
        parents, axes = parents.numpy(), axes.numpy()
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

        order = sorted(kept, key=lambda f: (dep(f), f))  # level by level: one slice per level
        slot = {f: i + 1 for i, f in enumerate(order)}  # slot 0: the identity (parent of the roots)
        n = len(order)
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
        self._parent_slot = [slot[par[f]] if par[f] >= 0 else 0 for f in order]
        levels: list[tuple[int, int, list[int]]] = []
        for i, f in enumerate(order):
            s = slot[f]
            if levels and depth[order[levels[-1][0] - 1]] == depth[f]:
                levels[-1] = (levels[-1][0], s + 1, levels[-1][2] + [self._parent_slot[i]])
            else:
                levels.append((s, s + 1, [self._parent_slot[i]]))
        def parent_rows(p):  # an int: the slice P[p0 : p0 + k] (or P[p0 : p0 + 1] broadcast), else an index
            if p == list(range(p[0], p[0] + len(p))):
                return p[0], len(p)
            if len(set(p)) == 1:
                return p[0], 1
            return torch.tensor(p), None

        self._levels = [(s, e) + parent_rows(p) for s, e, p in levels]
        self._C64 = torch.from_numpy(C)
        self._E64, self._c64 = torch.from_numpy(th_E), torch.from_numpy(th_c)
        self._prismatic = torch.from_numpy(prismatic)
        self._any_prismatic = bool(prismatic.any())
        self._out_slots = [slot[f] for f in want]
        self._out_range = (self._out_slots[0], self._out_slots[-1] + 1) if self._out_slots == list(
            range(self._out_slots[0], self._out_slots[0] + len(want))) else None
        self._out_index = torch.tensor(self._out_slots)
        self.n_slots = n + 1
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

    def poses(self, q: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
        """World poses of every kept slot, batch last.

        Parameters
        ----------
        q : (B, dof) tensor
            Actuated joint values (not checked: see :meth:`Robot.check_q`).
        out : (n_slots, 3, 4, B) tensor, optional
            Buffer to fill (reused across chunks).

        Returns
        -------
        (n_slots, 3, 4, B) tensor
            Slot 0 is the identity; see :meth:`__call__` for the requested frames.
        """
        C, Eth, cth, pris, _ = self._constants(q.dtype, q.device)
        B = q.shape[0]
        P = torch.empty(self.n_slots, 3, 4, B, dtype=q.dtype, device=q.device) if out is None else out
        th = torch.addmm(cth, Eth, q.T)  # (n, B): the kept frames' joint values (mimic coupling included)
        k1 = torch.cos(th)
        k2 = torch.sin(th)
        if self._any_prismatic:
            k2 = torch.where(pris, th, k2)
        k1, k2 = k1.unsqueeze(1).unsqueeze(1), k2.unsqueeze(1).unsqueeze(1)  # (n, 1, 1, B)
        P[0].zero_()
        P[0, 0, 0].fill_(1.0), P[0, 1, 1].fill_(1.0), P[0, 2, 2].fill_(1.0)
        for s, e, ps, k in self._levels:
            W = P[ps:ps + k] if k is not None else P.index_select(0, ps)  # (k or 1, 3, 4, B) parent poses
            C0, C1, C2 = C[s - 1:e - 1].unbind(1)  # (k, 3, 4, 1) each
            L = torch.addcmul(C0, k1[s - 1:e - 1], C1).addcmul_(k2[s - 1:e - 1], C2)  # (k, 3, 4, B) local rows
            dst = P[s:e]
            torch.mul(W[:, :, 0:1], L[:, 0:1], out=dst)  # [R_c | p_c] = R_W L + [0 | p_W]
            dst.addcmul_(W[:, :, 1:2], L[:, 1:2]).addcmul_(W[:, :, 2:3], L[:, 2:3])
            dst[:, :, 3].add_(W[:, :, 3])
        return P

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
