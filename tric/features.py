"""Task-space features of Eq. (18), their Jacobians, and the fitted preprocessing (Sec. 4.1).

Landmarks (Sec. 4.1): a1 = the target object, a2..a4 = fingertips ``tip_1..3``, a5..a7 = lower
digits ``digit_1..3``, a8 = ``palm_center``. For every ordered pair (a, b), a != b, the features
hold ``x_a^b = R_b^T (p_a - p_b)`` (landmark a's origin in landmark b's frame) and its norm:
8 x 7 x 4 = 224 numbers.

Layout of the 224-vector (and :attr:`TaskFeatures.names`): coordinate-major. Index
``c * 56 + k`` with ``c`` in (x, y, z, n) and ``k`` the pair index, pairs enumerated with b
(the reference frame) outer and a inner, both in landmark order, skipping a == b. The first
name is ``"x:tip_1@object"``; each block of 56 reshapes to the 8 x 8 landmark-pair map of
Fig. 10 (rows b, columns a, diagonal empty).

The Jacobian d(phi)/dq is analytic: with v_a the velocity of landmark a's origin and w_b the
angular velocity of frame b for a unit rate of one joint,
``d x_a^b = R_b^T (v_a - v_b - w_b x (p_a - p_b))`` and ``d n = x . dx / n``, mapped from the
chain's joints to the 14 actuated ones through the knuckle coupling.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Sequence

import torch

from tric.robot import LANDMARK_FRAMES, Robot

COORDS = ("x", "y", "z", "n")


class TaskFeatures:
    """Raw pairwise landmark features phi(q) of Eq. (18) and their Jacobians.

    Parameters
    ----------
    robot : Robot
    landmarks : sequence of str
        The robot landmark frames; the object is prepended as landmark ``"object"``.
    """

    def __init__(self, robot: Robot, landmarks: Sequence[str] = LANDMARK_FRAMES):
        self.robot = robot
        self.landmarks = ("object",) + tuple(landmarks)
        self._frames = robot.frame_indices(landmarks)
        L = len(self.landmarks)
        pairs = [(b, a) for b in range(L) for a in range(L) if a != b]
        self._pb = torch.tensor([b for b, _ in pairs])
        self._pa = torch.tensor([a for _, a in pairs])
        self.n_pairs = len(pairs)
        self.names = [f"{c}:{self.landmarks[a]}@{self.landmarks[b]}" for c in COORDS for b, a in pairs]
        self.dim = len(self.names)

    # ------------------------------------------------------------------ helpers
    def _landmark_poses(self, T: torch.Tensor, object_pose: torch.Tensor):
        """Stack object + robot landmark poses: returns p (B, L, 3), R (B, L, 3, 3)."""
        B = T.shape[1]
        obj = self._object_pose(object_pose, B, T)
        Tl = torch.cat([obj.unsqueeze(1), T[self._frames].transpose(0, 1)], dim=1)  # (B, L, 4, 4)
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

    def _pairs(self, p, R):
        """x_a^b for all pairs: (B, P, 3), with diff p_a - p_b (B, P, 3) and R_b (B, P, 3, 3)."""
        diff = p[:, self._pa] - p[:, self._pb]
        Rb = R[:, self._pb]
        x = (Rb.transpose(-1, -2) @ diff.unsqueeze(-1)).squeeze(-1)
        return x, diff, Rb

    @staticmethod
    def _stack(x: torch.Tensor) -> torch.Tensor:
        n = torch.linalg.vector_norm(x, dim=-1, keepdim=True)
        return torch.cat([x, n], dim=-1).transpose(1, 2).reshape(x.shape[0], -1)

    # ------------------------------------------------------------------ public API
    def __call__(self, q: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
        """Raw features, Eq. (18).

        Parameters
        ----------
        q : (B, 14) tensor
        object_pose : (B, 4, 4) or (4, 4) tensor
            World pose of the target object (landmark a1), same dtype/device as ``q``.

        Returns
        -------
        (B, 224) tensor
        """
        T = self.robot.forward_kinematics(q)
        p, R = self._landmark_poses(T, object_pose)
        x, _, _ = self._pairs(p, R)
        return self._stack(x)

    def jacobian(self, q: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
        """Feature Jacobian d(phi)/dq.

        Returns
        -------
        (B, 224, 14) tensor
        """
        return self.features_and_jacobian(q, object_pose)[1]

    def features_and_jacobian(self, q: torch.Tensor, object_pose: torch.Tensor):
        """Features and Jacobian from one FK pass.

        Parameters
        ----------
        q : (B, 14) tensor
        object_pose : (B, 4, 4) or (4, 4) tensor

        Returns
        -------
        y : (B, 224) tensor
        J : (B, 224, 14) tensor
        """
        robot = self.robot
        T = robot.forward_kinematics(q)
        B = T.shape[1]
        p, R = self._landmark_poses(T, object_pose)
        x, diff, Rb = self._pairs(p, R)
        z, o = robot.joint_axes_world(T)  # (n_chain, B, 3)
        mask = robot.ancestor_mask(T.dtype, T.device)[:, self._frames]  # (n_chain, L-1)
        # velocities of the robot landmarks for a unit rate of each chain joint: (B, L-1, nj, 3)
        lever = p[:, 1:].unsqueeze(2) - o.transpose(0, 1).unsqueeze(1)
        zb = z.transpose(0, 1).unsqueeze(1)  # (B, 1, nj, 3)
        m = mask.T.unsqueeze(0).unsqueeze(-1)  # (1, L-1, nj, 1)
        v = torch.cross(zb.expand_as(lever), lever, dim=-1) * m
        w = zb * m
        zeros = torch.zeros_like(v[:, :1])
        v = torch.cat([zeros, v], dim=1)  # object does not move with q
        w = torch.cat([zeros, w.expand_as(v[:, 1:])], dim=1)
        wb = w[:, self._pb]  # (B, P, nj, 3)
        rel = v[:, self._pa] - v[:, self._pb] - torch.cross(wb, diff.unsqueeze(2).expand_as(wb), dim=-1)
        dx = rel @ Rb  # (B, P, nj, 3): row-vector form of R_b^T rel
        dx = torch.einsum("bpjc,jk->bpck", dx, robot.coupling(T.dtype, T.device))  # (B, P, 3, 14)
        n = torch.linalg.vector_norm(x, dim=-1, keepdim=True)  # (B, P, 1)
        dn = torch.einsum("bpc,bpck->bpk", x / n.clamp_min(1e-12), dx).unsqueeze(2)
        J = torch.cat([dx, dn], dim=2).transpose(1, 2).reshape(B, self.dim, -1)
        y = torch.cat([x, n], dim=-1).transpose(1, 2).reshape(B, -1)
        return y, J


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

    @property
    def dim(self) -> int:
        return int(self.keep.numel())

    @classmethod
    def fit(cls, y: torch.Tensor, names: Sequence[str], threshold: float = 0.98, min_range: float = 1e-6):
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
        """
        if y.dim() != 2 or y.shape[1] != len(names):
            raise ValueError(f"y must have shape (S, {len(names)}), got {tuple(y.shape)}")
        if not torch.isfinite(y).all():
            raise ValueError("features to fit contain NaN or inf")
        y = y.to(torch.float64)
        lo, hi = y.min(0).values, y.max(0).values
        rng = hi - lo
        varying = rng > min_range
        scale = torch.where(varying, 1.0 / rng.clamp_min(min_range), torch.zeros_like(rng))
        y01 = (y - lo) * scale
        idx = torch.nonzero(varying).squeeze(1)
        yc = y01[:, idx] - y01[:, idx].mean(0)
        yc = yc / torch.linalg.vector_norm(yc, dim=0).clamp_min(1e-300)
        C = (yc.T @ yc).abs()
        kept: list[int] = []
        for k in range(idx.numel()):
            if not kept or bool((C[k, kept] <= threshold).all()):
                kept.append(k)
        keep = idx[torch.tensor(kept, dtype=torch.long)]
        return cls(names, lo, scale, keep, threshold)

    def transform(self, y: torch.Tensor) -> torch.Tensor:
        """(..., 224) raw features -> (..., D) pruned features in [0, 1] on the fitted data."""
        k = self.keep.to(y.device)
        return (y[..., k] - self.lo.to(y)[k]) * self.scale.to(y)[k]

    def transform_jacobian(self, J: torch.Tensor) -> torch.Tensor:
        """(..., 224, 14) raw Jacobian -> (..., D, 14), the chain rule through ``transform``."""
        k = self.keep.to(J.device)
        return J[..., k, :] * self.scale.to(J)[k].unsqueeze(-1)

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


def atomic_torch_save(obj, path) -> None:
    """``torch.save`` to a temporary file in the same folder, then rename: no partial files."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
