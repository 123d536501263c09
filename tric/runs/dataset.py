"""The demonstration data set: teacher demonstrations, noisy samples and their weights.

For a scene set, :func:`build_dataset` runs the teacher (one batch, all scenes), records its
trajectory every ``record_every`` control cycles (T = 40 samples over 5 s: every 125 ms) and
draws, for every recorded time step t = 1..T, M noisy samples (Eq. 12)

    q~_{t,m} = q_{t-1} + N(0, sigma^2 I),     sigma = 0.05 rad,

redrawn (batched, in rounds) until every one is within the joint limits and collision-free.
Features (Eq. 13, 18) of demonstrations and samples and the feature Jacobians of the
demonstrations are stored raw (before the fitted preprocessing, which training fits on the
training data only); the weights of Eq. (14) come from :func:`tric.methods.tric.loss.sample_weights`.

Caching: a data set is stored under ``cache_dir`` in a file named by a key derived from
everything that made it (the data config, the scenes, the robot's URDF fingerprint, the
teacher and controller configs and the format version), written atomically, and rebuilt when
any of these change.

Users' own demonstrations (:func:`load_demonstrations`) come as an ``.npz`` file with

* ``q``: float array (N, T_max + 1, 14), joint trajectories in the robot's joint order,
  padded after each demonstration's end (any finite padding value);
* ``lengths``: int array (N,), the number of steps T_i of each (T_i + 1 samples, T_i >= 1);
* ``scenes``: a string holding the scenes in the scene-file YAML format (:mod:`tric.core.scenes`),
  one scene per demonstration, in the same order.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from tric.core.features import TaskFeatures
from tric.core.fileio import atomic_torch_save, atomic_write
from tric.methods.tric.loss import Steps, sample_weights

FORMAT_VERSION = 1


class DemonstrationError(ValueError):
    """A demonstration file that cannot be used (names the file and the problem)."""

    def __init__(self, path, problem):
        super().__init__(f"{path}: {' '.join(str(problem).split())}")


@dataclass
class DataConfig:
    """``conf/data/default.yaml``."""

    M: int = 60                 # noisy samples per time step (a subset is taken with data.M)
    M_build: int = 60           # samples drawn and cached (data.M <= M_build)
    N: int = 27                 # demonstrations (3, 9 or 27: nested subsets of the grid)
    sigma: float = 0.05         # rad, Eq. (12)
    single_joint: float = 0.0   # fraction of samples perturbing one joint only (the lab's script); 0: Eq. (12)
    fingers_only: float = 0.0   # fraction of the samples of the last ``fingers_steps`` steps perturbing the hand's joints only (the lab's script)
    fingers_steps: int = 0      # recorded steps at the end of each demonstration that get fingers-only samples
    holdout: int = 0            # > 1: leave every holdout-th used demonstration out (a split of the training scenes)
    holdout_fold: int = 0       # which residue is left out: demonstrations i with i % holdout == holdout_fold
    seed: int = 0
    starts: int = 0             # extra teacher demonstrations per scene from perturbed home postures (an extension beyond the paper)
    start_sigma: float = 0.3    # rad: the arm joints' perturbation of those starts (the hand stays at its home pre-shape)
    demo_steps: int | None = None   # control cycles of the teacher's demonstrations (None: control.steps, the rollouts' horizon)
    max_rounds: int = 200       # redraw rounds for the noisy samples
    cache_dir: str = ".cache/tric"
    demonstrations: str | None = None   # an .npz of users' demonstrations instead of the teacher

    @classmethod
    def from_dict(cls, d) -> "DataConfig":
        from tric.core.settings import checked_fields

        out = cls(**checked_fields(cls, d, "data"))
        if out.M < 1 or out.M > out.M_build:
            raise ValueError(f"data.M={out.M} must be between 1 and data.M_build={out.M_build}")
        if not 0.0 <= out.fingers_only <= 1.0 or out.fingers_steps < 0:
            raise ValueError(f"data.fingers_only={out.fingers_only} must be in [0, 1] and "
                             f"data.fingers_steps={out.fingers_steps} >= 0")
        if out.starts < 0 or out.start_sigma < 0:
            raise ValueError(f"data.starts={out.starts} and data.start_sigma={out.start_sigma} must be >= 0")
        if out.starts and out.demonstrations:
            raise ValueError("data.starts makes extra teacher demonstrations; it cannot be used with data.demonstrations")
        if out.demo_steps is not None and out.demo_steps < 1:
            raise ValueError(f"data.demo_steps={out.demo_steps} must be >= 1 or null (control.steps)")
        if out.holdout < 0 or out.holdout == 1 or (out.holdout and not 0 <= out.holdout_fold < out.holdout):
            raise ValueError(f"data.holdout={out.holdout} must be 0 (off) or >= 2 and data.holdout_fold="
                             f"{out.holdout_fold} in [0, holdout)")
        return out

    def split(self, used: Sequence) -> tuple[list, list]:
        """``used`` -> (trained on, held out): every ``holdout``-th item (residue ``holdout_fold``) left out."""
        used = list(used)
        if not self.holdout:
            return used, []
        held = [u for i, u in enumerate(used) if i % self.holdout == self.holdout_fold]
        return [u for i, u in enumerate(used) if i % self.holdout != self.holdout_fold], held


@dataclass
class DemoSet:
    """Demonstrations and noisy samples, raw features.

    Attributes
    ----------
    q : (N, T+1, 14) tensor
        Demonstrations, padded after ``lengths``.
    lengths : (N,) long tensor
        Steps T_i of each demonstration.
    y : (N, T+1, 224) tensor
        Raw features of the demonstration states.
    J : (N, T+1, 224, 14) tensor
        Raw feature Jacobians at the demonstration states.
    q_noise : (N, T, M, 14) tensor
        Noisy samples for t = 1..T (index t - 1), Eq. (12).
    y_noise : (N, T, M, 224) tensor
        Their raw features, Eq. (13).
    eps : (N, T, M) tensor
        Their weights, Eq. (14); zero on padded steps.
    scenes : list of dict
        The scenes (scene-file dicts), one per demonstration.
    feature_names : list of str
    """

    q: torch.Tensor
    lengths: torch.Tensor
    y: torch.Tensor
    J: torch.Tensor
    q_noise: torch.Tensor
    y_noise: torch.Tensor
    eps: torch.Tensor
    scenes: list
    feature_names: list

    _TENSORS = ("q", "lengths", "y", "J", "q_noise", "y_noise", "eps")

    @property
    def N(self) -> int:
        return self.q.shape[0]

    def with_joints(self, joint_names: Sequence[str]) -> "DemoSet":
        """The same data with the joint angles appended to every feature vector (``features.joints``).

        Matches :class:`tric.core.features.TaskFeatures` with ``joints=True``: features ``(..., F + n)``
        (``q`` after the pair features), Jacobians gain the identity block ``d q / d q``.
        """
        from tric.core.features import TaskFeatures

        if TaskFeatures.has_joints(self.feature_names):
            return self
        N, T1, n = self.q.shape
        eye = torch.eye(n, dtype=self.J.dtype).expand(N, T1, n, n)
        return DemoSet(self.q, self.lengths, torch.cat([self.y, self.q.to(self.y)], -1), torch.cat([self.J, eye], -2),
                       self.q_noise, torch.cat([self.y_noise, self.q_noise.to(self.y_noise)], -1), self.eps,
                       self.scenes, list(self.feature_names) + [TaskFeatures.JOINT_PREFIX + j for j in joint_names])

    def subset(self, index: Sequence[int]) -> "DemoSet":
        idx = torch.as_tensor(list(index), dtype=torch.long)
        return DemoSet(*(getattr(self, t)[idx] for t in self._TENSORS),
                       [self.scenes[i] for i in idx.tolist()], self.feature_names)

    def check(self) -> None:
        """Raise ``ValueError`` unless the tensors agree on (N, T, M, features, joints)."""
        N, T1, n = self.q.shape
        T, M, F = T1 - 1, self.q_noise.shape[2], len(self.feature_names)
        want = {"lengths": (N,), "y": (N, T1, F), "J": (N, T1, F, n), "q_noise": (N, T, M, n),
                "y_noise": (N, T, M, F), "eps": (N, T, M)}
        for name, shape in want.items():
            if tuple(getattr(self, name).shape) != shape:
                raise ValueError(f"DemoSet.{name} has shape {tuple(getattr(self, name).shape)}, expected {shape}")
        if len(self.scenes) != N:
            raise ValueError(f"DemoSet has {len(self.scenes)} scenes for {N} demonstrations")

    def state_dict(self) -> dict:
        d = {t: getattr(self, t) for t in self._TENSORS}
        d["scenes_json"] = json.dumps(self.scenes)
        d["feature_names"] = list(self.feature_names)
        d["format_version"] = FORMAT_VERSION
        return d

    @classmethod
    def from_state_dict(cls, d) -> "DemoSet":
        return cls(*(d[t] for t in cls._TENSORS), json.loads(d["scenes_json"]), list(d["feature_names"]))

    def steps(self, pre, M: int | None = None, dtype=torch.float32) -> Steps:
        """Flatten the valid steps into :class:`tric.methods.tric.loss.Steps` through the preprocessing.

        Parameters
        ----------
        pre : FeaturePreprocessor
        M : int, optional
            Keep the first M noisy samples.
        """
        N, T1, n = self.q.shape
        T = T1 - 1
        t = torch.arange(1, T + 1)
        valid = t.unsqueeze(0) <= self.lengths.unsqueeze(1)  # (N, T)
        ii, tt = torch.nonzero(valid, as_tuple=True)
        y = pre.transform(self.y[ii, tt + 1])
        J = pre.transform_jacobian(self.J[ii, tt + 1])
        dq = self.q[ii, tt + 1] - self.q[ii, tt]
        yn = self.y_noise[ii, tt]
        eps = self.eps[ii, tt]
        if M is not None:
            yn, eps = yn[:, :M], eps[:, :M]
        yn = pre.transform(yn)
        return Steps(y.to(dtype), J.to(dtype), dq.to(dtype), yn.to(dtype), eps.to(dtype), ii.clone(), (tt + 1).clone())

    def raw_training_features(self, M: int | None = None) -> torch.Tensor:
        """(S, 224) every valid raw feature vector (demonstrations and samples) for fitting."""
        N, T1, _ = self.q.shape
        mask = torch.arange(T1).unsqueeze(0) <= self.lengths.unsqueeze(1)
        yn_mask = (torch.arange(1, T1).unsqueeze(0) <= self.lengths.unsqueeze(1))
        yn = self.y_noise[yn_mask]
        if M is not None:
            yn = yn[:, :M]
        return torch.cat([self.y[mask], yn.reshape(-1, yn.shape[-1])]).to(torch.float64)


def _noise(k: int, n: int, sigma: float, single_joint: float, generator, dtype, only=None) -> torch.Tensor:
    """(k, n) Gaussian noise; a fraction ``single_joint`` of the rows perturb one random joint only.

    ``only``: optional (k, n) 0/1 mask; each row's noise is multiplied by it (all ones: no restriction;
    the hand's joints: a fingers-only sample).
    """
    e = sigma * torch.randn(k, n, generator=generator, dtype=dtype)
    if single_joint > 0:
        one = torch.rand(k, generator=generator, dtype=dtype) < single_joint
        j = torch.randint(n, (k,), generator=generator)
        mask = torch.nn.functional.one_hot(j, n).to(dtype)
        e = torch.where(one.unsqueeze(-1), e * mask, e)
    if only is not None:
        e = e * only.to(dtype)
    return e


def hand_joints(robot) -> torch.Tensor:
    """(n,) bool: the actuated joints that do not move the palm (the fingers), read off the URDF's tree.

    An actuated joint is the hand's when none of the chain joints it drives (through the
    coupling of :meth:`tric.core.robot.Robot.coupling`) is an ancestor of the palm landmark.
    """
    palm = robot.ancestor_mask(torch.float64)[:, robot.frame_indices([robot.description.palm])[0]]  # (n_chain,)
    drives = robot.coupling(torch.float64) != 0  # (n_chain, n)
    return ~(drives & (palm != 0).unsqueeze(1)).any(0)


def draw_noisy_samples(q_prev: torch.Tensor, M: int, sigma, generator: torch.Generator, valid_fn,
                       max_rounds: int = 200, single_joint: float = 0.0, fingers=None, fingers_only: float = 0.0,
                       hand=None) -> torch.Tensor:
    """Eq. (12): M samples around each configuration, redrawn until ``valid_fn`` accepts them.

    Parameters
    ----------
    q_prev : (P, n) tensor
        The configurations q_{t-1}.
    sigma : float or (n,) tensor
        Noise standard deviation (rad), per joint when a tensor (the description's ``sample_scale``).
    valid_fn : callable ``(q (K, n), owner (K,) long) -> (K,) bool``
        Within limits and collision-free for the scene of configuration ``owner``.
    single_joint : float
        Fraction of samples that perturb one joint only (the lab's variant; 0 is Eq. (12)).
    fingers : (P,) bool tensor, optional
        Configurations (the last steps of each demonstration) where a fraction ``fingers_only``
        of the samples perturb the ``hand`` joints ((n,) bool) only: the lab's samples that
        teach the cost the finger shape at the goal. None / 0: every sample as Eq. (12).

    Returns
    -------
    (P, M, n) tensor
    """
    P, n = q_prev.shape
    only = None
    if fingers is not None and fingers_only > 0:
        pick = (torch.rand(P, M, generator=generator, dtype=q_prev.dtype) < fingers_only) & fingers.unsqueeze(1)
        only = torch.where(pick.reshape(-1, 1), hand.to(q_prev.dtype).expand(P * M, n),
                           torch.ones(P * M, n, dtype=q_prev.dtype))
    out = q_prev.unsqueeze(1) + _noise(P * M, n, sigma, single_joint, generator, q_prev.dtype, only).reshape(P, M, n)
    owner = torch.arange(P).unsqueeze(1).expand(P, M).reshape(-1)
    flat = out.reshape(P * M, n)
    bad = ~valid_fn(flat, owner)
    for _ in range(max_rounds):
        if not bool(bad.any()):
            return flat.reshape(P, M, n)
        idx = torch.nonzero(bad).squeeze(1)
        flat[idx] = q_prev[owner[idx]] + _noise(idx.numel(), n, sigma, single_joint, generator, q_prev.dtype,
                                                None if only is None else only[idx])
        bad[idx] = ~valid_fn(flat[idx], owner[idx])
    raise RuntimeError(f"{int(bad.sum())} noisy samples still invalid after {max_rounds} redraw rounds "
                       f"(sigma={sigma}); a demonstration state may be in collision")


def cache_key(parts: dict) -> str:
    """A stable hash of the JSON-serialisable ``parts``."""
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def build_dataset(robot, scenes, demos_q: torch.Tensor, lengths: torch.Tensor, valid_fn, cfg: DataConfig,
                  progress: bool = True) -> DemoSet:
    """Features, Jacobians, noisy samples and weights for given demonstrations.

    Parameters
    ----------
    robot : Robot
    scenes : list of Scene
    demos_q : (N, T+1, 14) float64 tensor
    lengths : (N,) long tensor
    valid_fn : callable, see :func:`draw_noisy_samples` (owner indexes the scenes)
    cfg : DataConfig
    """
    from tric.core.scenes import batch

    tf = TaskFeatures(robot)
    N, T1, n = demos_q.shape
    T = T1 - 1
    sb = batch(scenes, dtype=torch.float64)
    obj = sb.target_pose  # (N, 4, 4)
    gen = torch.Generator().manual_seed(int(cfg.seed))
    bar = _progress(progress, total=3, desc="data set")
    y, J = tf.features_and_jacobian(demos_q.reshape(-1, n), obj.repeat_interleave(T1, 0))
    y, J = y.reshape(N, T1, -1), J.reshape(N, T1, -1, n)
    bar.update(1)
    q_prev = demos_q[:, :T].reshape(-1, n)
    owner_scene = torch.arange(N).repeat_interleave(T)

    def valid_owner(q, owner):
        return valid_fn(q, owner_scene[owner])

    fingers, hand = None, None
    if cfg.fingers_only > 0 and cfg.fingers_steps > 0:  # q_{t-1} of the last fingers_steps steps of each demonstration
        t_prev = torch.arange(T).unsqueeze(0).expand(N, T)
        fingers = (t_prev >= (lengths.unsqueeze(1) - cfg.fingers_steps)).reshape(-1)
        hand = hand_joints(robot)
    sigma = cfg.sigma
    if robot.description.sample_scale:  # joints in other units than rad (the robot description's sample_scale)
        sigma = cfg.sigma * torch.tensor([robot.description.sample_scale.get(j, 1.0) for j in robot.joint_names],
                                         dtype=torch.float64)
    q_noise = draw_noisy_samples(q_prev, cfg.M_build, sigma, gen, valid_owner, cfg.max_rounds, cfg.single_joint,
                                 fingers, cfg.fingers_only, hand)
    q_noise = q_noise.reshape(N, T, cfg.M_build, n)
    bar.update(1)
    flat = q_noise.reshape(-1, n).to(torch.float32)
    owners = torch.arange(N).repeat_interleave(T * cfg.M_build)
    y_noise = tf.features_batched(flat, obj.to(torch.float32)[owners]).reshape(N, T, cfg.M_build, -1)
    eps = sample_weights(demos_q, q_noise, lengths)
    bar.update(1)
    bar.close()
    return DemoSet(demos_q, lengths, y.to(torch.float32), J.to(torch.float32), q_noise, y_noise, eps.to(torch.float32),
                   [s.to_dict() for s in scenes], list(tf.names))


def cached(key_parts: dict, cache_dir, build, progress: bool = True) -> DemoSet:
    """Load the data set for ``key_parts`` from ``cache_dir`` or build and store it atomically."""
    from tric.core.fileio import file_lock

    key = cache_key({**key_parts, "format_version": FORMAT_VERSION})
    path = Path(cache_dir) / f"dataset-{key}.pt"
    ds = _read_cached(path)
    if ds is not None:
        return ds
    lock = path.with_name(path.name + ".lock")
    with file_lock(lock):  # concurrent runs on one key build it once
        try:
            ds = _read_cached(path)  # another run may have built it while this one waited
            if ds is None:
                ds = build()
                atomic_torch_save(ds.state_dict(), path)
        finally:  # removed while held: a later run finds the entry (or takes a fresh lock) and re-checks under it
            lock.unlink(missing_ok=True)
    return ds


def _read_cached(path: Path) -> DemoSet | None:
    """The cached data set at ``path``, or None when absent, unreadable or inconsistent."""
    if not path.is_file():
        return None
    try:
        ds = DemoSet.from_state_dict(torch.load(path, weights_only=True))
        ds.check()
        os.utime(path)  # the prune command (python -m tric.runs.cache) keeps the most recently used
        return ds
    except Exception:  # noqa: BLE001 - a corrupt or inconsistent cache entry is rebuilt, never trusted
        return None


def _progress(enabled: bool, **kw):
    """A bar (:func:`tric.core.progress.bar`) when ``enabled`` and someone watches (a terminal, no multirun)."""
    from tric.core.progress import bar, watched

    return bar(kw.get("total"), kw.get("desc", ""), on=bool(enabled) and watched())


def load_demonstrations(path, robot):
    """Read users' demonstrations from an ``.npz`` (format in the module docstring).

    Returns
    -------
    q : (N, T+1, 14) float64 tensor, lengths : (N,) long tensor, scenes : list of Scene

    Raises
    ------
    DemonstrationError
        Naming the file and the problem: missing keys, wrong shapes, non-finite values, joints
        outside the limits, bad lengths, scenes that do not match.
    """
    from tric.core.scenes import parse_scenes

    path = Path(path)
    data = _read_npz(path)
    q, lengths = data["q"], data["lengths"]
    from tric.core.limits import limit

    if q.ndim == 3 and (q.shape[0] > limit("TRIC_MAX_SCENES") or q.shape[1] > limit("TRIC_MAX_STEPS") + 1):
        raise DemonstrationError(path, f"q has shape {q.shape}: above the limits of {limit('TRIC_MAX_SCENES')} "
                                       f"demonstrations (TRIC_MAX_SCENES) and {limit('TRIC_MAX_STEPS')} steps "
                                       "(TRIC_MAX_STEPS)")
    n = robot.dof
    if q.ndim != 3 or q.shape[2] != n or q.shape[1] < 2:
        raise DemonstrationError(path, f"q must have shape (N, T+1, {n}) with T >= 1, got {q.shape}")
    if not np.issubdtype(q.dtype, np.floating):
        raise DemonstrationError(path, f"q must be floating point, got {q.dtype}")
    N, T1, _ = q.shape
    if lengths.shape != (N,) or not np.issubdtype(lengths.dtype, np.integer):
        raise DemonstrationError(path, f"lengths must be an integer array of shape ({N},), got {lengths.dtype} {lengths.shape}")
    if (lengths < 1).any() or (lengths > T1 - 1).any():
        raise DemonstrationError(path, f"lengths must be between 1 and {T1 - 1}, got {lengths.tolist()}")
    lo, hi = robot.lower.numpy(), robot.upper.numpy()
    for i in range(N):
        qi = q[i, : lengths[i] + 1]
        if not np.isfinite(qi).all():
            r, c = np.argwhere(~np.isfinite(qi))[0]
            raise DemonstrationError(path, f"demonstration {i}: q[{r}] joint '{robot.joint_names[c]}' is not finite")
        out = (qi < lo - 1e-9) | (qi > hi + 1e-9)
        if out.any():
            r, c = np.argwhere(out)[0]
            raise DemonstrationError(path, f"demonstration {i}: q[{r}] joint '{robot.joint_names[c]}' = {qi[r, c]:.4f} "
                                           f"outside its limits [{lo[c]:.4f}, {hi[c]:.4f}]")
    import yaml

    from tric.core.limits import safe_yaml_load

    if data["scenes"].ndim != 0 or data["scenes"].dtype.kind != "U":
        raise DemonstrationError(path, f"scenes must be one string (the scene-file YAML), got "
                                       f"{data['scenes'].dtype} {data['scenes'].shape}")

    def fail(problem):
        raise DemonstrationError(f"{path}[scenes]", problem)

    try:
        scenes = parse_scenes(safe_yaml_load(str(data["scenes"]), fail), source=f"{path}[scenes]")
    except yaml.YAMLError as exc:
        raise DemonstrationError(path, f"scenes is not valid YAML: {' '.join(str(exc).split())}") from None
    if len(scenes) != N:
        raise DemonstrationError(path, f"{len(scenes)} scenes for {N} demonstrations")
    qt = torch.from_numpy(np.where(np.isfinite(q), q, 0.0).astype(np.float64))
    for i in range(N):  # pad with the last state: padded entries never enter training
        qt[i, lengths[i] + 1:] = qt[i, lengths[i]]
    return qt, torch.from_numpy(lengths.astype(np.int64)), scenes


DEMO_MEMBERS = {"q": ("f",), "lengths": ("i", "u"), "scenes": ("U",)}
"""The members of a demonstrations ``.npz`` and the dtype kinds each may have."""


def _read_npz(path: Path) -> dict:
    """The arrays of a demonstrations ``.npz``, bounded before anything is decompressed.

    The zip directory is read first: only the members of :data:`DEMO_MEMBERS` are accepted,
    each at most ``TRIC_MAX_NPZ_MB`` uncompressed (the sizes the directory declares; the reader
    stops there). Each member's ``.npy`` header is then read and its dtype and declared size
    checked before its data are.
    """
    import zipfile

    from tric.core.limits import max_bytes

    def fail(problem):
        raise DemonstrationError(path, problem)

    if not path.is_file():
        fail("cannot read: " + ("no such file" if not path.exists() else "not a regular file"))
    cap = max_bytes("TRIC_MAX_NPZ_MB")
    if path.stat().st_size > cap:
        fail(f"file is {path.stat().st_size / 2**20:.1f} MB, above the limit of {cap / 2**20:g} MB (TRIC_MAX_NPZ_MB)")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        fail(f"cannot read as .npz (not a zip archive, or truncated): {type(exc).__name__}")
    out = {}
    with zf:
        infos = zf.infolist()
        names = [i.filename for i in infos]
        extra = sorted(set(names) - {f"{k}.npy" for k in DEMO_MEMBERS})
        if extra or len(names) != len(set(names)):
            fail(f"unexpected member(s) {extra or names}: a demonstrations file holds only q, lengths and scenes")
        missing = sorted(k for k in DEMO_MEMBERS if f"{k}.npy" not in names)
        if missing:
            fail(f"missing array(s) {missing} (need q, lengths, scenes)")
        for info in infos:
            name = info.filename[:-4]
            if info.file_size > cap:
                fail(f"member {name} is {info.file_size / 2**20:.1f} MB uncompressed, above the limit of "
                     f"{cap / 2**20:g} MB (TRIC_MAX_NPZ_MB)")
            try:
                with zf.open(info) as f:
                    version = np.lib.format.read_magic(f)
                    read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                                   (2, 0): np.lib.format.read_array_header_2_0}.get(version)
                    if read_header is None:
                        fail(f"member {name}: unsupported .npy version {version}")
                    shape, _, dtype = read_header(f)
                    if dtype.hasobject or dtype.kind not in DEMO_MEMBERS[name]:
                        fail(f"member {name} has dtype {dtype}, expected "
                             f"{ {'q': 'floating point', 'lengths': 'integer', 'scenes': 'a string'}[name] } values")
                    n = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
                    if n > info.file_size:
                        fail(f"member {name} declares {n} bytes of data in a {info.file_size}-byte member")
                with zf.open(info) as f:  # checked: read it (read_array reads the header again)
                    out[name] = np.lib.format.read_array(f, allow_pickle=False)
            except DemonstrationError:
                raise
            except Exception as exc:  # noqa: BLE001 - a damaged member: CRC, truncation, bad header
                fail(f"member {name} cannot be read: {type(exc).__name__}: {' '.join(str(exc).split())[:200]}")
    return out


def save_demonstrations(path, q: torch.Tensor, lengths: torch.Tensor, scenes) -> None:
    """Write demonstrations in the ``.npz`` format of :func:`load_demonstrations`."""
    import yaml

    text = yaml.safe_dump({"scenes": [s.to_dict() for s in scenes]}, sort_keys=False)
    q_np, len_np = q.detach().cpu().numpy(), lengths.cpu().numpy().astype(np.int64)
    atomic_write(path, lambda tmp: np.savez(tmp, q=q_np, lengths=len_np, scenes=np.array(text)), suffix=".tmp.npz")
