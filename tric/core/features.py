"""Task-space features of Eq. (18), their Jacobians, and the fitted preprocessing (Sec. 4.1).

Landmarks (Sec. 4.1): a1 = the target object, then the robot description's landmarks
(:attr:`tric.core.description.RobotDescription.landmarks`): the fingertips, the lower digits and
the palm centre (a2..a4, a5..a7, a8 for a three-fingered hand). For every ordered pair (a, b),
a != b, the features hold ``x_a^b = R_b^T (p_a - p_b)`` (landmark a's origin in landmark b's
frame) and its norm: with L landmarks L x (L - 1) x 4 numbers (8 x 7 x 4 = 224 for three
fingers, 6 x 5 x 4 = 120 for two).

Layout of the vector (and :attr:`TaskFeatures.names`): coordinate-major. Index
``c * P + k`` with ``c`` in (x, y, z, n), P = L (L - 1) and ``k`` the pair index, pairs
enumerated with b (the reference frame) outer and a inner, both in landmark order, skipping
a == b. Names are ``"<coord>:<a>@<b>"`` from the landmark names (the first is
``"x:<first tip>@object"``); each block of P reshapes to the L x L landmark-pair map of
Fig. 10 (rows b, columns a, diagonal empty). The shapes below say 224 and 14 for the
three-fingered bundled robot.

The Jacobian d(phi)/dq is analytic: with v_a the velocity of landmark a's origin and w_b the
angular velocity of frame b for a unit rate of one joint,
``d x_a^b = R_b^T (v_a - v_b - w_b x (p_a - p_b))`` and ``d n = x . dx / n``, mapped from the
chain's joints to the actuated ones through the coupling (``<mimic>``). For a revolute joint j
with world axis z_j through o_j, ``v_a = m_aj z_j x (p_a - o_j)`` and ``w_b = m_bj z_j`` (m_aj = 1
where j moves landmark a, 0 for the object), so the bracket is
``(m_aj - m_bj) z_j x (p_a - o_j)``: one cross product per landmark, not per pair. A prismatic
joint translates along z_j and turns nothing: the bracket is ``(m_aj - m_bj) z_j``.

Large batches (e.g. the 27 x 40 x 60 noisy samples) go through
:meth:`TaskFeatures.features_batched`: chunks without autograd, by default with the landmark
poses from :class:`tric.core.treefk.TreeFK` (batch last, only the landmarks and the joints above
them) and Eq. (18) as a few whole-row operations (:func:`_pair_features_rows`); optionally the
generic FK ``torch.compile``-d into one fused CPU kernel (see ``BENCHMARKS.md``).

A learned cost's merit (the control cycle's search over step fractions) needs only the kept,
rescaled features of its candidates: :class:`KeptFeatures` computes them from the candidates'
batch-last poses (:attr:`tric.core.kinematics.Kinematics.poses`), only for the pairs the
preprocessing reads, with the numbers of ``pre.transform(features(...))`` to the last bit.
"""

from __future__ import annotations

from typing import Sequence

import torch

from tric.core.fileio import atomic_torch_save
from tric.core.kinematics import Kinematics
from tric.core.robot import CompiledKernel, Robot, chain_fk, compile_requested, row_times_jacobian
from tric.core.treefk import TreeFK

COORDS = ("x", "y", "z", "n")

EAGER_CHUNK = 2048
"""Default chunk of :meth:`TaskFeatures.features_batched` when eager (rows of a chunk stay in
the L2 cache; see ``BENCHMARKS.md``: 4096 until session 14, whose machine is about 10 % faster at
1536-2560). A speed setting only: the features do not depend on it to the last bit."""
COMPILED_CHUNK = 2048
"""Default chunk when compiled (buffers stay in cache, few parallel regions; best of 512..16k)."""
SMALL_EAGER = 64
"""Batches and last partial chunks of at most this many configurations run eagerly even when
compiling is asked for: a small call never waits for a compilation or pays for padding."""


def _pair_vectors(p: torch.Tensor, R: torch.Tensor, pair_index: torch.Tensor) -> torch.Tensor:
    """x_a^b = R_b^T (p_a - p_b) of Eq. (18) for the ordered pairs ``pair_index = b * L + a``.

    All L x L differences are rotated with one (L x 3) @ (3 x 3) product per reference frame b
    (not one 3 x 3 product per pair: on a CPU the count of small products sets the time).

    Parameters
    ----------
    p : (B, L, 3) tensor, R : (B, L, 3, 3) tensor
        Landmark positions and orientations.
    pair_index : (P,) long tensor

    Returns
    -------
    (B, P, 3) tensor
    """
    B, L = p.shape[:2]
    d = p.unsqueeze(1) - p.unsqueeze(2)  # (B, L_b, L_a, 3): p_a - p_b
    return (d @ R).reshape(B, L * L, 3).index_select(1, pair_index)  # rows (R_b^T (p_a - p_b))^T


def _row_times_rotation(d: torch.Tensor, R: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """``out[..., j, :] = sum_k d[..., k, :] R[..., k, j, :]`` for batch-last (..., 3, B) and (..., 3, 3, B): the
    numbers of ``d^T @ R`` by ATen's plain ``bmm`` loop (contractions below 400 multiply-adds), which sums
    ``0 + d_0 R_0j + d_1 R_1j + d_2 R_2j`` from left to right with one rounding per operation (the ``+ 0.0``
    gives its sign of zero where the first product is ``-0``)."""
    torch.mul(d.narrow(-2, 0, 1), R.select(-3, 0), out=out)
    return out.add_(0.0).add_(d.narrow(-2, 1, 1) * R.select(-3, 1)).add_(d.narrow(-2, 2, 1) * R.select(-3, 2))


def _norms_and_stack(x: torch.Tensor):
    """(B, P, 3) pair vectors -> their norms (B, P, 1) and the (B, 4 P) features, coordinate-major (x, y, z, norm)."""
    n = torch.linalg.vector_norm(x, dim=-1, keepdim=True)
    return n, torch.cat([x, n], dim=-1).transpose(1, 2).reshape(x.shape[0], -1)


def _stack_norms(x: torch.Tensor) -> torch.Tensor:
    """(B, P, 3) pair vectors -> (B, 4 P) features, coordinate-major (x, y, z, norm)."""
    return _norms_and_stack(x)[1]


def _features_kernel(q, object_pose, frames, pair_index, *fk_inputs):
    """FK and Eq. (18) features as one pure tensor function (what gets compiled).

    Parameters
    ----------
    q : (B, dof) tensor
    object_pose : (B, 4, 4) or (1, 4, 4) tensor
    frames : (L-1,) long tensor, FK indices of the robot landmarks
    pair_index : (P,) long tensor, the pair enumeration of :class:`TaskFeatures`
    *fk_inputs
        :meth:`tric.core.robot.Robot.fk_inputs`.

    Returns
    -------
    (B, 4 P) tensor
    """
    T = chain_fk(q, *fk_inputs)
    B = q.shape[0]
    Tl = torch.cat([object_pose.expand(B, 4, 4).unsqueeze(1), T[frames].transpose(0, 1)], dim=1)  # (B, L, 4, 4)
    return _stack_norms(_pair_vectors(Tl[..., :3, 3], Tl[..., :3, :3], pair_index))


def _pair_features_rows(poses: torch.Tensor, pair_index: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """Eq. (18) for all ordered pairs from batch-last landmark poses, into ``out``.

    ``G[b, a] = (R_b^T p_a)_c`` for every (b, a), one coordinate c at a time, with three whole-row
    multiply-adds, then
    ``x_a^b = G[b, :, a] - G[b, :, b]`` (= ``R_b^T (p_a - p_b)``), the pairs selected and the norms.

    Parameters
    ----------
    poses : (L, 3, 4, B) tensor
        ``[R | p]`` of the landmarks (the object first), batch last.
    pair_index : (P,) long tensor
        ``b * L + a`` of the pairs, in the order of :attr:`TaskFeatures.names`.
    out : (4, P, B) tensor
        Filled with x, y, z and the norm (coordinate-major, batch last).

    Returns
    -------
    (4, P, B) tensor
        ``out``.
    """
    L, B = poses.shape[0], poses.shape[-1]
    R, p = poses[:, :, :3], poses[:, :, 3]  # (L_b, 3i, 3c, B), (L_a, 3i, B)
    G = torch.empty(L, L, B, dtype=poses.dtype, device=poses.device)  # one coordinate at a time: stays in cache
    for c in range(3):
        torch.mul(R[:, 0, c].unsqueeze(1), p[:, 0], out=G)  # G[b, a] = (R_b^T p_a)_c
        G.addcmul_(R[:, 1, c].unsqueeze(1), p[:, 1]).addcmul_(R[:, 2, c].unsqueeze(1), p[:, 2])
        G.sub_(G.diagonal().T.unsqueeze(1).clone())  # minus (R_b^T p_b)_c
        torch.index_select(G.view(L * L, B), 0, pair_index, out=out[c])
    n = torch.mul(out[0], out[0], out=out[3])  # the norm, row by row (a reduction over dim 0 is slow)
    n.addcmul_(out[1], out[1]).addcmul_(out[2], out[2]).sqrt_()
    return out


class _RowsPlan:
    """FK (:class:`tric.core.treefk.TreeFK`) and Eq. (18) for chunks of ``B`` configurations,
    batch last, with every buffer allocated once (the eager path of
    :meth:`TaskFeatures.features_batched`)."""

    def __init__(self, tfk: TreeFK, n_pairs: int, pair_index: torch.Tensor, B: int, dtype, device):
        self.fk = tfk.plan(B, dtype, device)
        P = self.fk.P
        L = len(tfk.frames) + 1
        r = tfk.output_range
        if r is not None and tfk.extra_slots == 1 and r[0] == tfk.extra_start + 1:
            self.poses, self.gather = P[tfk.extra_start:r[1]], None  # the object's slot, then the landmarks
        else:
            self.poses = torch.empty(L, 3, 4, B, dtype=dtype, device=device)
            self.gather = tfk.output_slots(device) if r is None else torch.arange(r[0], r[1], device=device)
        self.Y = torch.empty(4, n_pairs, B, dtype=dtype, device=device)
        self.pair_index, self.B = pair_index, B

    def run(self, q: torch.Tensor, object_pose: torch.Tensor, out: torch.Tensor) -> None:
        """Write the (B, 4 P) features of ``q`` (B, dof) and ``object_pose`` ((B or 1), 4, 4) into ``out``."""
        P = self.fk.run(q)
        if self.gather is not None:
            torch.index_select(P, 0, self.gather, out=self.poses[1:])
        self.poses[0].copy_(object_pose[:, :3].permute(1, 2, 0))  # (3, 4, B or 1), broadcast
        Y = _pair_features_rows(self.poses, self.pair_index, self.Y)
        out.copy_(Y.view(-1, self.B).T)  # to (B, 4 P): one transposed copy


_COMPILED_FEATURES = CompiledKernel(_features_kernel)
"""Shared by every :class:`TaskFeatures` (shapes, not values, select the specialisation)."""


class TaskFeatures:
    """Raw pairwise landmark features phi(q) of Eq. (18) and their Jacobians.

    Parameters
    ----------
    robot : Robot
    landmarks : sequence of str or None
        The robot landmark frames (``None``: ``robot.landmarks``, the description's fingertips,
        lower digits and palm centre); the object is prepended as landmark ``"object"``. With
        L landmarks (the object included) there are 4 L (L - 1) pair features, named from the
        landmark names.
    joints : bool
        Append the robot's joint angles q (14 more features named ``"q:<joint>"``, Jacobian the
        identity), as the lab's code did (``features.joints``; ``GetFeatures`` in
        cambyse/PO-LGP ``usr/NJ/10-nik-graspdata/EnergyRoutines.h``). Off: Eq. (18) alone.
    """

    JOINT_PREFIX = "q:"

    def __init__(self, robot: Robot, landmarks: Sequence[str] | None = None, joints: bool = False):
        self.robot = robot
        landmarks = robot.landmarks if landmarks is None else tuple(landmarks)
        self.landmarks = ("object",) + tuple(landmarks)
        self._frames = robot.frame_indices(landmarks)
        self._frames_t = torch.tensor(self._frames, dtype=torch.long)
        self._tree_fk: TreeFK | None | bool = False  # built by features_batched when first needed
        self._signs: dict = {}
        self._on_device: dict = {}  # device -> (frames, pair index) there
        L = len(self.landmarks)
        pairs = [(b, a) for b in range(L) for a in range(L) if a != b]
        self._pb = torch.tensor([b for b, _ in pairs])
        self._pa = torch.tensor([a for _, a in pairs])
        self._pidx = self._pb * L + self._pa  # index into the L x L pair grid
        self.n_pairs = len(pairs)
        self.names = [f"{c}:{self.landmarks[a]}@{self.landmarks[b]}" for c in COORDS for b, a in pairs]
        self.joints = bool(joints)
        if self.joints:
            self.names += [self.JOINT_PREFIX + j for j in robot.joint_names]
        self.dim = len(self.names)

    @classmethod
    def has_joints(cls, names: Sequence[str]) -> bool:
        """Whether a feature-name list (e.g. a preprocessor's ``raw_names``) holds the joint angles."""
        return any(str(n).startswith(cls.JOINT_PREFIX) for n in names)

    def _append_q(self, y: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """(B, 224) pair features -> (B, dim): q appended when :attr:`joints`."""
        return torch.cat([y, q.to(y)], dim=-1) if self.joints else y

    # ------------------------------------------------------------------ helpers
    def _indices(self, device):
        """The landmarks' FK indices and the pair index (:attr:`_pidx`) on ``device`` (cached)."""
        device = torch.device(device)
        if device not in self._on_device:
            with torch.inference_mode(False):  # normal tensors even when first built in inference mode
                self._on_device[device] = (self._frames_t.to(device), self._pidx.to(device))
        return self._on_device[device]

    def _landmark_poses(self, T: torch.Tensor, object_pose: torch.Tensor):
        """Stack object + robot landmark poses: returns p (B, L, 3), R (B, L, 3, 3)."""
        B = T.shape[1]
        obj = self._object_pose(object_pose, B, T)
        frames = self._indices(T.device)[0]
        Tl = torch.cat([obj.unsqueeze(1), T.index_select(0, frames).transpose(0, 1)], dim=1)  # (B, L, 4, 4)
        return Tl[..., :3, 3], Tl[..., :3, :3]

    @staticmethod
    def _object_pose(object_pose, B, like):
        if not isinstance(object_pose, torch.Tensor):
            raise TypeError(f"object_pose must be a torch.Tensor, got {type(object_pose).__name__}")
        if object_pose.shape == (4, 4):
            object_pose = object_pose.expand(B, 4, 4)
        if object_pose.shape != (B, 4, 4):
            raise ValueError(f"object_pose must have shape (4, 4) or ({B}, 4, 4), got {tuple(object_pose.shape)}")
        if object_pose.dtype != like.dtype or object_pose.device != like.device:
            raise TypeError(f"object_pose is {object_pose.dtype} on {object_pose.device}, "
                            f"q is {like.dtype} on {like.device}: pass both alike")
        return object_pose

    @staticmethod
    def _stack(x: torch.Tensor) -> torch.Tensor:
        return _stack_norms(x)

    # ------------------------------------------------------------------ public API
    def __call__(self, q: torch.Tensor, object_pose: torch.Tensor, kin: Kinematics | None = None) -> torch.Tensor:
        """Raw features, Eq. (18).

        Parameters
        ----------
        q : (B, 14) tensor
        object_pose : (B, 4, 4) or (4, 4) tensor
            World pose of the target object (landmark a1), same dtype/device as ``q``.
        kin : Kinematics or None
            The kinematics of ``q`` if already computed (the control cycle's).

        Returns
        -------
        (B, 224) tensor
        """
        T = self.robot.forward_kinematics(q) if kin is None else kin.T
        p, R = self._landmark_poses(T, object_pose)
        return self._append_q(_stack_norms(_pair_vectors(p, R, self._indices(T.device)[1])), q)

    def features_batched(self, q: torch.Tensor, object_pose: torch.Tensor, chunk: int | None = None,
                         compile: bool | None = None) -> torch.Tensor:
        """Raw features, Eq. (18), for large batches: chunked, no autograd, optionally compiled.

        The same numbers as :meth:`__call__` up to rounding (about 1e-15 in float64 and 3e-7 in
        float32: another order of operations), computed ``chunk`` configurations at a time under
        ``torch.no_grad`` so intermediates stay in cache, in ``q``'s dtype. Use :meth:`__call__`
        or :meth:`features_and_jacobian` where derivatives are needed.

        The default (eager) path computes the landmark poses with :class:`tric.core.treefk.TreeFK`
        (batch last; only the landmarks and the joints above them) and Eq. (18) with
        :func:`_pair_features_rows`, with buffers made once per chunk size (:class:`_RowsPlan`).
        For a robot whose joint types TreeFK lacks it runs the generic kernel (pytorch-kinematics'
        FK), whose numbers are bit-identical to :meth:`__call__`.

        With ``compile``, the generic FK and features run as one ``torch.compile``-d kernel
        (:class:`tric.core.robot.CompiledKernel`), which is slower than the default path on the
        benchmark CPU (``BENCHMARKS.md``). The first call per (dtype, chunk, object-pose form)
        compiles, which takes seconds to tens of seconds. The last partial chunk is padded to
        ``chunk`` rows (copies of its last row) so one specialisation serves every batch size;
        batches and last chunks of at most :data:`SMALL_EAGER` (64) configurations run eagerly.
        Without a C++ compiler (or if compilation fails otherwise) it warns once and runs eagerly.

        Parameters
        ----------
        q : (B, 14) tensor
        object_pose : (B, 4, 4) or (4, 4) tensor
            Same dtype/device as ``q``; a (4, 4) pose is shared by every configuration.
        chunk : int, optional
            Configurations per kernel call; default :data:`COMPILED_CHUNK` (2048) compiled,
            :data:`EAGER_CHUNK` (2048) eager.
        compile : bool, optional
            Default: the ``TRIC_COMPILE`` environment variable (``"1"``: compile), else eager.

        Returns
        -------
        (B, 224) tensor
        """
        q = self.robot.check_q(q)
        B = q.shape[0]
        shared = isinstance(object_pose, torch.Tensor) and object_pose.shape == (4, 4)
        obj = self._object_pose(object_pose, B, q)  # validates shape, dtype, device
        obj = object_pose.reshape(1, 4, 4) if shared else obj
        use_compile = compile_requested(compile) and _COMPILED_FEATURES.error is None
        C = int(chunk) if chunk is not None else (COMPILED_CHUNK if use_compile else EAGER_CHUNK)
        if C < 1:
            raise ValueError(f"chunk must be a positive integer, got {chunk}")
        q, obj = q.contiguous(), obj.contiguous()
        dev = q.device
        args = self._indices(dev) + tuple(self.robot.fk_inputs(q.dtype, dev))
        out = torch.empty(B, 4 * self.n_pairs, dtype=q.dtype, device=dev)
        plans = {}  # chunk size -> _RowsPlan (the full chunks and the last partial one)
        if self._tree_fk is False:
            try:  # the batch-last FK of the landmarks (None: joint types it lacks -> the generic kernel)
                with torch.inference_mode(False):  # normal tensors even when first built in inference mode
                    self._tree_fk = TreeFK(self.robot, self.landmarks[1:], extra_slots=1)  # the object's slot first
            except ValueError:
                self._tree_fk = None
        with torch.no_grad():
            for s in range(0, B, C):
                qc = q[s:s + C]
                oc = obj if shared else obj[s:s + C]
                n = qc.shape[0]
                if not use_compile or n <= SMALL_EAGER:
                    if self._tree_fk is None:
                        out[s:s + n] = _features_kernel(qc, oc, *args)
                        continue
                    if n not in plans:
                        plans[n] = _RowsPlan(self._tree_fk, self.n_pairs, args[1], n, q.dtype, dev)
                    plans[n].run(qc, oc, out[s:s + n])
                    continue
                if n < C:  # pad: one compiled specialisation per chunk size
                    qc = torch.cat([qc, qc[-1:].expand(C - n, -1)])
                    oc = oc if shared else torch.cat([oc, oc[-1:].expand(C - n, 4, 4)])
                out[s:s + n] = _COMPILED_FEATURES(qc, oc, *args)[:n]
        return self._append_q(out, q)

    def jacobian(self, q: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
        """Feature Jacobian d(phi)/dq.

        Returns
        -------
        (B, 224, 14) tensor
        """
        return self.features_and_jacobian(q, object_pose)[1]

    def features_and_jacobian(self, q: torch.Tensor, object_pose: torch.Tensor, kin: Kinematics | None = None):
        """Features and Jacobian from one FK pass.

        Parameters
        ----------
        q : (B, 14) tensor
        object_pose : (B, 4, 4) or (4, 4) tensor
        kin : Kinematics or None
            The kinematics of ``q`` with the joint axes, if already computed (the control cycle's).

        Returns
        -------
        y : (B, 224) tensor
        J : (B, 224, 14) tensor
        """
        x, u, kin = self._pair_levers(q, object_pose, kin)
        T = kin.T
        B = T.shape[1]
        dx = u.index_select(1, self._indices(T.device)[1]) * self._pair_signs(T.dtype, T.device)  # (B, P, nj, 3)
        P = dx.shape[1]
        dx = self.robot.to_actuated(dx)  # (B, P, 3, 14)
        n, y = _norms_and_stack(x)  # (B, P, 1), (B, 224)
        # d n = (x / n) . d x, per pair: one batch of (1 x 3) @ (3 x 14) products
        dn = row_times_jacobian(x / n.clamp_min(1e-12), dx)  # (B, P, 14)
        J = torch.cat([dx.transpose(1, 2), dn.unsqueeze(1)], dim=1).reshape(B, 4 * P, -1)
        if self.joints:  # d q / d q = I
            J = torch.cat([J, torch.eye(J.shape[-1], dtype=J.dtype, device=J.device).expand(B, -1, -1)], dim=1)
        return self._append_q(y, q), J

    def _pair_levers(self, q: torch.Tensor, object_pose: torch.Tensor, kin: Kinematics | None):
        """What :meth:`features_and_jacobian` and :meth:`KeptFeatures.with_jacobian` share: the pair vectors
        x (B, P, 3), the rotated levers ``u`` (B, L * L, n_chain, 3) on the pair grid ``b * L + a`` (rows
        ``(R_b^T z_j x (p_a - o_j))^T``, before the pairs' signs ``m_aj - m_bj``) and the kinematics used."""
        if kin is None:
            kin = self.robot.kinematics(q)
        elif not kin.has_axes:
            raise ValueError("the features' Jacobian needs kinematics with the joint axes (robot.kinematics(q, axes=True))")
        T = kin.T
        B = T.shape[1]
        p, R = self._landmark_poses(T, object_pose)
        L = p.shape[1]
        x = _pair_vectors(p, R, self._indices(T.device)[1])
        z, o = kin.z, kin.o  # (n_chain, B, 3)
        nj = z.shape[0]
        # d(p_a - p_b)/dth_j + (p_a - p_b) x w_b = (m_aj - m_bj) z_j x (p_a - o_j): one lever per landmark
        lever = p.unsqueeze(2) - o.transpose(0, 1).unsqueeze(1)  # (B, L, nj, 3), the object included
        u = torch.linalg.cross(z.transpose(0, 1).unsqueeze(1), lever)  # (B, L, nj, 3)
        if self.robot.has_prismatic:  # a prismatic joint translates along z_j and turns nothing: (m_aj - m_bj) z_j
            u = torch.where(self.robot.prismatic_mask(T.dtype, T.device).view(1, 1, -1, 1),
                            z.transpose(0, 1).unsqueeze(1).expand_as(u), u)
        return x, (u.reshape(B, 1, L * nj, 3) @ R).reshape(B, L * L, nj, 3), kin

    def _pair_signs(self, dtype, device) -> torch.Tensor:
        """(P, n_chain, 1) tensor m_aj - m_bj, with m the ancestor mask (joint j moves landmark
        a; 0 for the object), for the pair enumeration; cached per dtype/device."""
        key = (dtype, torch.device(device))
        if key not in self._signs:
            with torch.inference_mode(False):  # a normal tensor even when first built in inference mode
                mask = self.robot.ancestor_mask(torch.float64, "cpu")[:, self._frames].T  # (L-1, n_chain)
                m = torch.cat([torch.zeros_like(mask[:1]), mask])  # (L, n_chain)
                s = (m[self._pa] - m[self._pb]).unsqueeze(-1)
                self._signs[key] = s.to(dtype=dtype, device=key[1])
        return self._signs[key]


class FeaturePreprocessor:
    """Rescaling to [0, 1] and correlation pruning of the raw features (Sec. 4.1).

    Fitted on training data only. ``transform`` maps raw (..., 224) features to the pruned,
    rescaled (..., D); ``transform_jacobian`` applies the same map's derivative to (..., 224, 14)
    Jacobians, so training and control use exactly the same feature map.

    Parameters
    ----------
    names : list of str
        Raw feature names.
    lo, scale : (224,) tensors
        ``y01 = (y - lo) * scale``.
    keep : (D,) long tensor
        Indices of the raw features that survive pruning.
    """

    def __init__(self, names, lo, scale, keep, threshold: float | None = None):
        self.raw_names = list(names)
        self.lo = lo.to(torch.float64)
        self.scale = scale.to(torch.float64)
        self.keep = keep.to(torch.long)
        self.threshold = threshold
        self.names = [self.raw_names[i] for i in self.keep.tolist()]
        self._kept_cache: dict = {}  # (dtype, device) -> keep, lo[keep], scale[keep] there (fixed once fitted)

    @property
    def dim(self) -> int:
        return int(self.keep.numel())

    @classmethod
    def fit(cls, y: torch.Tensor, names: Sequence[str], threshold: float = 0.98, min_range: float = 1e-6,
            range_floor: float = 0.0):
        """Fit on raw features.

        Parameters
        ----------
        y : (S, 224) tensor
            Raw features of the training set (demonstration states and noisy samples).
        names : sequence of str
        threshold : float
            A feature is dropped when its absolute Pearson correlation with an already kept
            feature exceeds this (greedy, in feature order).
        min_range : float
            Features whose range over the data is below this (metres) are constant and dropped.
        range_floor : float
            Divide by ``max(range, range_floor)`` (metres): a feature with a smaller range maps
            into a sub-interval of [0, 1] instead of being stretched to it (0: plain [0, 1]).
        """
        if y.dim() != 2 or y.shape[1] != len(names):
            raise ValueError(f"y must have shape (S, {len(names)}), got {tuple(y.shape)}")
        if not torch.isfinite(y).all():
            raise ValueError("features to fit contain NaN or inf")
        y = y.to(torch.float64)
        lo, hi = y.amin(0), y.amax(0)  # (min(0) also computes indices: several times slower on CPU)
        rng = hi - lo
        varying = rng > min_range
        scale = torch.where(varying, 1.0 / rng.clamp_min(max(min_range, range_floor)), torch.zeros_like(rng))
        y01 = (y - lo) * scale
        idx = torch.nonzero(varying).squeeze(1)
        if idx.numel() == 0:
            raise ValueError(f"no feature varies by more than min_range={min_range:g} over the {y.shape[0]} fitting "
                             "rows (equal postures?): fit the preprocessing on varied data (demonstrations and "
                             "noisy samples)")
        yc = y01[:, idx]
        yc = yc - yc.mean(0)
        yc = yc / yc.square().sum(0).sqrt().clamp_min(1e-300)  # column norms (a dim-0 vector_norm is slow on CPU)
        C = (yc.T @ yc).abs()
        kept: list[int] = []
        for k in range(idx.numel()):
            if not kept or bool((C[k, kept] <= threshold).all()):
                kept.append(k)
        keep = idx[torch.tensor(kept, dtype=torch.long)]
        return cls(names, lo, scale, keep, threshold)

    def transform(self, y: torch.Tensor) -> torch.Tensor:
        """(..., 224) raw features -> (..., D) pruned features in [0, 1] on the fitted data."""
        k, lo, scale = self._kept(y)
        return (y.index_select(-1, k) - lo) * scale

    def transform_jacobian(self, J: torch.Tensor) -> torch.Tensor:
        """(..., 224, 14) raw Jacobian -> (..., D, 14), the chain rule through ``transform``."""
        k, _, scale = self._kept(J)
        return J.index_select(-2, k) * scale.unsqueeze(-1)

    def _kept(self, like: torch.Tensor):
        """``keep``, ``lo[keep]`` and ``scale[keep]`` in ``like``'s dtype and device (cached)."""
        key = (like.dtype, like.device)
        if key not in self._kept_cache:
            with torch.inference_mode(False):  # normal tensors even when first built in inference mode
                k = self.keep.to(like.device)
                self._kept_cache[key] = (k, self.lo.to(like)[k], self.scale.to(like)[k])
        return self._kept_cache[key]

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict:
        """Plain tensors and strings (loadable with ``torch.load(weights_only=True)``)."""
        return {"raw_names": list(self.raw_names), "lo": self.lo.clone(), "scale": self.scale.clone(),
                "keep": self.keep.clone(), "threshold": self.threshold}

    @classmethod
    def from_state_dict(cls, sd: dict) -> "FeaturePreprocessor":
        missing = {"raw_names", "lo", "scale", "keep"} - set(sd)
        if missing:
            raise ValueError(f"feature preprocessing state lacks {sorted(missing)}")
        n = len(sd["raw_names"])
        if sd["lo"].shape != (n,) or sd["scale"].shape != (n,):
            raise ValueError("feature preprocessing state: lo/scale do not match the feature names")
        return cls(sd["raw_names"], sd["lo"], sd["scale"], sd["keep"], sd.get("threshold"))

    def save(self, path) -> None:
        """Write atomically (a temporary file renamed into place)."""
        atomic_torch_save(self.state_dict(), path)

    @classmethod
    def load(cls, path) -> "FeaturePreprocessor":
        return cls.from_state_dict(torch.load(path, weights_only=True))


class KeptFeatures:
    """``pre.transform(features(q, object_pose, kin))`` from kinematics with batch-last poses, only
    the pairs that ``pre`` keeps, with the same numbers bit for bit.

    The merit of a learned cost evaluates f o phi at A step fractions of every scene, so it needs
    the D kept features of A * B configurations, not their Jacobian. Where :class:`LevelFK`
    computed their poses batch last (:attr:`tric.core.kinematics.Kinematics.poses`), each
    operation here runs over whole rows of configurations, on the pairs that some kept feature
    reads: ``p_a - p_b``; ``R_b^T (p_a - p_b)`` as the three products and sums, left to right from
    zero, of ATen's plain ``bmm`` loop (which :func:`_pair_vectors` runs for its L x 3 by 3 x 3
    products); the norm by ``torch.linalg.vector_norm`` over a contiguous last dimension of 3, as
    :func:`_stack_norms` takes it (its rounding: ``torch.sqrt`` of the same sum rounds otherwise);
    then the kept rows, ``(y - lo) * scale`` and one transposed copy to (B, D). Kinematics without
    batch-last poses (a batch below ``BATCH_LAST_MIN``, a joint-space system) take the plain composition.

    Parameters
    ----------
    features : TaskFeatures
    pre : FeaturePreprocessor
        Fitted on ``features``' names (joint features included where ``features.joints``).
    """

    def __init__(self, features: TaskFeatures, pre: FeaturePreprocessor):
        ours, theirs = list(features.names), list(pre.raw_names)
        if theirs != ours:
            first = next((i for i, (x, y) in enumerate(zip(theirs, ours)) if x != y), min(len(theirs), len(ours)))
            raise ValueError(f"the preprocessing was fitted on {len(theirs)} features, these are {len(ours)}; "
                             f"the first that differs is #{first} ({theirs[first] if first < len(theirs) else 'none'} "
                             f"against {ours[first] if first < len(ours) else 'none'})")
        self.features, self.pre = features, pre
        P = features.n_pairs
        keep = pre.keep
        on_pairs = keep < 4 * P
        need = torch.unique(keep[on_pairs] % P)                 # the pairs some kept feature reads
        slot = torch.full((P,), -1, dtype=torch.long)
        slot[need] = torch.arange(need.numel())
        Pn = need.numel()
        # the kept features as rows of [x; y; z; n of the needed pairs; q^T]
        self._rows = torch.where(on_pairs, keep // P * Pn + slot[keep % P], 4 * Pn + keep - 4 * P)
        self._b, self._a = features._pb[need], features._pa[need]
        self._consts: dict = {}  # (dtype, device) -> the index tensors and lo, scale as columns there
        # with_jacobian: the needed pairs' d x, those with a kept norm first (their d n reads the first rows)
        coord, pair = keep // P, keep % P
        normed = torch.unique(pair[on_pairs & (coord == 3)])
        jpairs = torch.cat([normed, need[~torch.isin(need, normed)]])
        jslot = torch.full((P,), -1, dtype=torch.long)
        jslot[jpairs] = torch.arange(jpairs.numel())
        Pj, Pd = jpairs.numel(), normed.numel()
        # the kept features as rows of [d x of jpairs (3 rows each); d n of the normed pairs; I of q]
        self._jrows = torch.where(on_pairs, torch.where(coord < 3, jslot[pair] * 3 + coord, 3 * Pj + jslot[pair]),
                                  3 * Pj + Pd + keep - 4 * P)
        self._jpairs, self._normed = jpairs, normed
        self._jconsts: dict = {}  # (dtype, device) -> with_jacobian's index tensors and pair signs there

    def composition(self, kin: Kinematics, object_pose: torch.Tensor) -> torch.Tensor:
        """The same (B, D) as :meth:`__call__`, as the plain composition: every feature from ``kin.T``,
        then the preprocessing (what kinematics without batch-last poses take)."""
        return self.pre.transform(self.features(kin.q, object_pose, kin=kin))

    def _on(self, like: torch.Tensor):
        key = (like.dtype, like.device)
        if key not in self._consts:
            with torch.inference_mode(False):  # normal tensors even when first built in inference mode
                frames = self.features._indices(like.device)[0]
                _, lo, scale = self.pre._kept(like)
                dev = like.device
                self._consts[key] = (frames, self._a.to(dev), self._b.to(dev), self._rows.to(dev),
                                     lo.unsqueeze(1), scale.unsqueeze(1))
        return self._consts[key]

    def _on_jac(self, like: torch.Tensor):
        key = (like.dtype, like.device)
        if key not in self._jconsts:
            with torch.inference_mode(False):  # normal tensors even when first built in inference mode
                f, dev = self.features, like.device
                pidx = f._indices(dev)[1]
                jp = self._jpairs.to(dev)
                self._jconsts[key] = (pidx.index_select(0, jp), f._pair_signs(like.dtype, dev).index_select(0, jp),
                                      self._normed.to(dev), self._jrows.to(dev))
        return self._jconsts[key]

    def with_jacobian(self, q: torch.Tensor, object_pose: torch.Tensor, kin: Kinematics | None = None):
        """``pre.transform(y)`` and ``pre.transform_jacobian(J)`` of :meth:`TaskFeatures.features_and_jacobian`
        (the learned controller's gradient, Eq. (10)), with the same numbers bit for bit: the Jacobian's rows
        only for the kept features. Every row is computed as there (the pairs' ``d x`` through the coupling,
        ``d n`` by the same (1 x 3) @ (3 x 14) products), for the pairs some kept feature reads and, for
        ``d n``, those whose norm is kept; then the kept rows times ``scale``.

        Parameters
        ----------
        q : (B, dof) tensor
        object_pose : (B, 4, 4) or (4, 4) tensor
        kin : Kinematics or None
            The kinematics of ``q`` with the joint axes, if computed.

        Returns
        -------
        yp : (B, D) tensor, Jp : (B, D, dof) tensor
        """
        f = self.features
        x, u, _ = f._pair_levers(q, object_pose, kin)
        B = x.shape[0]
        pidx, signs, normed, jrows = self._on_jac(x)
        dx = f.robot.to_actuated(u.index_select(1, pidx) * signs)  # (B, Pj, 3, dof)
        n, y = _norms_and_stack(x)  # (B, P, 1), (B, 4 P)
        y = f._append_q(y, q)
        parts = [dx.reshape(B, -1, dx.shape[-1])]
        Pd = normed.numel()
        if Pd:
            xn = x.index_select(1, normed) / n.index_select(1, normed).clamp_min(1e-12)
            parts.append(row_times_jacobian(xn, dx.narrow(1, 0, Pd)))  # (B, Pd, dof)
        if f.joints:
            parts.append(torch.eye(dx.shape[-1], dtype=dx.dtype, device=dx.device).expand(B, -1, -1))
        J = torch.cat(parts, dim=1) if len(parts) > 1 else parts[0]
        k, lo, scale = self.pre._kept(y)
        return (y.index_select(-1, k) - lo) * scale, J.index_select(1, jrows) * scale.unsqueeze(-1)

    def __call__(self, kin: Kinematics, object_pose: torch.Tensor) -> torch.Tensor:
        """(B, D) kept, rescaled features at ``kin`` (with ``object_pose`` (B, 4, 4) or (4, 4))."""
        W = kin.poses
        if W is None:
            return self.composition(kin, object_pose)
        B = W.shape[-1]
        obj = TaskFeatures._object_pose(object_pose, B, W)
        frames, a, b, rows, lo, scale = self._on(W)
        Pl = torch.cat([obj.narrow(1, 0, 3).permute(1, 2, 0).unsqueeze(0), W.index_select(0, frames)])  # (L, 3, 4, B)
        p = Pl.select(2, 3)                                                       # (L, 3, B)
        d = p.index_select(0, a) - p.index_select(0, b)                           # (Pn, 3, B): p_a - p_b
        Rb = Pl.index_select(0, b)                                                # (Pn, 3k, 4, B)
        Pn = a.numel()
        X = torch.empty(4, Pn, B, dtype=W.dtype, device=W.device)
        _row_times_rotation(d, Rb.narrow(2, 0, 3), X.narrow(0, 0, 3).permute(1, 0, 2))  # R_b^T (p_a - p_b)
        torch.linalg.vector_norm(torch.stack([X[0], X[1], X[2]], -1), dim=-1, out=X[3])
        Y = X.view(4 * Pn, B)
        if self.features.joints:
            Y = torch.cat([Y, kin.q.T.to(Y)])
        return ((Y.index_select(0, rows) - lo) * scale).T.contiguous()
