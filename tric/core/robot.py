"""The robot: URDF loading and validation, joint coupling and batched forward kinematics.

Forward kinematics goes through pytorch-kinematics (``pk.build_chain_from_urdf``). Two things
the library does not do are done here:

* ``<mimic>`` joints are parsed but ignored by pytorch-kinematics; :class:`Robot` maps the
  actuated vector ``q`` (one entry per non-mimic joint, in file order) to the chain's joint
  vector with a fixed linear map ``th = q @ E.T + c``.
* Chains are built in float32; ``.to(float64)`` keeps float32-rounded offsets. The float64
  chain here gets its static offsets and axes rebuilt from the URDF numbers in float64.

:meth:`Robot.kinematics` is the control cycle's one kinematics result
(:class:`tric.core.kinematics.Kinematics`: FK and the joint axes, computed once per cycle and
passed explicitly; see :func:`tric.core.control.rollout`). Nothing is memoised.

For large batches, :func:`chain_fk` is the same FK as a pure tensor function (explicit tensor
arguments from :meth:`Robot.fk_inputs`), and :class:`CompiledKernel` wraps such a function in
``torch.compile`` with the 4 x 4 matrix products fused into the generated loops, falling back
to eager execution when compilation is unavailable (see ``BENCHMARKS.md``).
"""

from __future__ import annotations

import hashlib
import math
import io
import logging
import operator
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Sequence

import numpy as np
import torch

from tric.core.errors import RobotModelError
from tric.core.kinematics import Kinematics, LevelFK

_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
"""Joint types tric handles (the analytic Jacobians treat revolute/continuous and prismatic joints)."""


def default_urdf_path() -> Path:
    """Path of the bundled robot's URDF (:func:`tric.core.description.default_description`)."""
    from tric.core.description import default_description

    return default_description().urdf_path


@dataclass(frozen=True)
class CollisionPrimitive:
    """One ``<collision>`` primitive of a link, in the link frame.

    Attributes
    ----------
    link : str
        Name of the link carrying it.
    shape : str
        ``"sphere"``, ``"box"`` or ``"cylinder"`` (a cylinder's axis is its local z).
    size : tuple of float
        Sphere ``(r,)``, box ``(sx, sy, sz)`` full edge lengths, cylinder ``(r, length)``.
    origin : (4, 4) ndarray
        Pose of the primitive in the link frame.
    """

    link: str
    shape: str
    size: tuple
    origin: np.ndarray


def _strict_parse(path: Path, text: str):
    from lxml import etree

    try:
        root = etree.fromstring(text.encode())
    except etree.XMLSyntaxError as exc:
        raise RobotModelError(path, f"malformed XML: {exc}") from None
    if root.tag != "robot":
        raise RobotModelError(path, f"root element is <{root.tag}>, expected <robot>")
    links = [el.get("name") for el in root.findall("link")]
    if not links:
        raise RobotModelError(path, "no <link> elements")
    if len(set(links)) != len(links):
        dup = sorted({n for n in links if links.count(n) > 1})
        raise RobotModelError(path, f"duplicate link names {dup}")
    joints = root.findall("joint")
    if not joints:
        raise RobotModelError(path, "no <joint> elements")
    names = set()
    children: dict = {}
    for j in joints:
        name, typ = j.get("name"), j.get("type")
        if not name:
            raise RobotModelError(path, "a <joint> has no name")
        if name in names:
            raise RobotModelError(path, f"duplicate joint name '{name}'")
        names.add(name)
        if typ not in _JOINT_TYPES:
            raise RobotModelError(path, f"joint '{name}' has unknown type '{typ}' (expected one of {_JOINT_TYPES})")
        for tag in ("parent", "child"):
            el = j.find(tag)
            if el is None or el.get("link") is None:
                raise RobotModelError(path, f"joint '{name}' has no <{tag} link=...>")
            if el.get("link") not in links:
                raise RobotModelError(path, f"joint '{name}' names missing {tag} link '{el.get('link')}'")
        if typ != "fixed":
            ax = j.find("axis")
            if ax is None:
                raise RobotModelError(path, f"joint '{name}' has no <axis> (tools disagree on the default: write it)")
            try:
                axis = [float(v) for v in (ax.get("xyz") or "").split()]
            except ValueError:
                axis = []
            if len(axis) != 3 or not all(map(math.isfinite, axis)) or math.sqrt(sum(v * v for v in axis)) < 1e-9:
                raise RobotModelError(path, f"joint '{name}' has an invalid <axis xyz=\"{ax.get('xyz')}\"> "
                                            "(need three finite numbers, not all zero)")
            if typ in ("revolute", "prismatic"):
                lim = j.find("limit")
                if lim is None or lim.get("lower") is None or lim.get("upper") is None:
                    raise RobotModelError(path, f"joint '{name}' has no <limit lower=... upper=...>")
        child = j.find("child").get("link")
        if child in children:
            raise RobotModelError(path, f"link '{child}' is the child of two joints ('{children[child]}' and '{name}')")
        children[child] = name
        mim = j.find("mimic")
        if mim is not None and mim.get("joint") not in {jj.get("name") for jj in joints}:
            raise RobotModelError(path, f"joint '{name}' mimics unknown joint '{mim.get('joint')}'")
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in joints}
    roots = [ln for ln in links if ln not in parent_of]
    if len(roots) != 1:
        raise RobotModelError(path, f"expected one root link (a link that is no joint's child), found {roots}")
    for ln in links:  # every link reaches the root: no cycles, no detached links
        seen, cur = set(), ln
        while cur in parent_of:
            if cur in seen:
                raise RobotModelError(path, f"the joints form a cycle through link '{cur}'")
            seen.add(cur)
            cur = parent_of[cur]


def _max_m(name: str) -> float:
    from tric.core.limits import limit

    return float(limit(name))


class Robot:
    """A kinematic tree from a URDF, with coupled joints and batched FK.

    Use :meth:`load`. ``q`` is always the actuated vector: one entry per movable joint that is
    not a ``<mimic>``, in the order the joints appear in the file (:attr:`joint_names`).

    Parameters
    ----------
    text : str
        URDF XML.
    path : str or Path
        Where it came from (used in messages).
    landmarks : sequence of str or None
        Frames that must exist (the robot landmarks of Sec. 4.1; ``None``: the description's).
    dof : int or None
        Required number of actuated joints (``None``: the description's).
    description : tric.core.description.RobotDescription or None
        What tric knows about the robot beyond the URDF (``None``: the bundled robot's,
        :func:`tric.core.description.default_description`); its names are checked against the URDF.
    """

    def __init__(self, text: str, path="<string>", landmarks: Sequence[str] | None = None, dof: int | None = None,
                 description=None):
        import pytorch_kinematics as pk
        import yourdfpy

        from tric.core.description import DescriptionError, default_description

        path = Path(path) if not isinstance(path, Path) else path
        self.path = path
        self.description = default_description() if description is None else description
        landmarks = self.description.landmarks if landmarks is None else tuple(landmarks)
        dof = self.description.dof if dof is None else dof
        _strict_parse(path, text)
        # yourdfpy logs (does not raise) on problems; the strict parse above already ran
        logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
        try:
            urdf = yourdfpy.URDF.load(io.BytesIO(text.encode()), load_meshes=False, build_scene_graph=False)
        except Exception as exc:  # noqa: BLE001 - any parser failure is a bad file
            raise RobotModelError(path, f"yourdfpy cannot read it: {exc}") from None
        self.name = urdf.robot.name
        try:
            chain = pk.build_chain_from_urdf(text.encode())
        except Exception as exc:  # noqa: BLE001
            raise RobotModelError(path, f"pytorch-kinematics cannot build a chain: {type(exc).__name__}: {exc}") from None

        joints = {j.name: j for j in urdf.robot.joints}
        for j in urdf.robot.joints:  # NaN or inf numbers would surface as index errors deep in the geometry
            if j.origin is not None and not np.isfinite(np.asarray(j.origin, dtype=np.float64)).all():
                raise RobotModelError(path, f"joint '{j.name}' has a non-finite <origin>")
            if j.origin is not None and np.abs(np.asarray(j.origin, dtype=np.float64)[:3, 3]).max() > _max_m("TRIC_MAX_COORDINATE_M"):
                raise RobotModelError(path, f"joint '{j.name}' has an <origin> offset above "
                                            f"{_max_m('TRIC_MAX_COORDINATE_M'):g} m (TRIC_MAX_COORDINATE_M)")
            if j.type in ("revolute", "prismatic") and j.limit is not None:
                lo, hi = j.limit.lower, j.limit.upper
                if lo is None or hi is None or not (math.isfinite(float(lo)) and math.isfinite(float(hi))):
                    raise RobotModelError(path, f"joint '{j.name}' has a non-finite <limit lower={lo} upper={hi}>")
            if j.mimic is not None:
                for v in (j.mimic.multiplier, j.mimic.offset):
                    if v is not None and not math.isfinite(float(v)):
                        raise RobotModelError(path, f"joint '{j.name}' has a non-finite <mimic> value {v}")
        movable = [j for j in urdf.robot.joints if j.type != "fixed"]
        self.joint_names = [j.name for j in movable if j.mimic is None]
        if dof is not None and len(self.joint_names) != dof:
            raise RobotModelError(
                path, f"has {len(self.joint_names)} actuated (non-mimic) joints, expected {dof}: {self.joint_names}")
        for j in movable:
            if j.mimic is not None:
                src = joints[j.mimic.joint]
                if src.type == "fixed" or src.mimic is not None:
                    raise RobotModelError(path, f"joint '{j.name}' mimics '{src.name}', which is not an actuated joint")
        frames = set(chain.frame_to_idx)
        missing = [f for f in landmarks if f not in frames]
        if missing:
            raise RobotModelError(path, f"missing landmark frame(s) {missing}")
        self.landmarks = tuple(landmarks)
        try:
            self.description.check_against(self.joint_names, frames, {j.name for j in movable})
        except DescriptionError as exc:
            raise RobotModelError(path, f"does not match its robot description: {exc}") from None

        # limits of the actuated joints (continuous joints: +-inf)
        def limits(j):
            if j.type == "continuous" or j.limit is None:
                return -np.inf, np.inf
            return float(j.limit.lower), float(j.limit.upper)

        lim = np.array([limits(joints[n]) for n in self.joint_names], dtype=np.float64).reshape(-1, 2)
        if np.any(lim[:, 0] > lim[:, 1]):
            bad = [n for n, (lo, hi) in zip(self.joint_names, lim) if lo > hi]
            raise RobotModelError(path, f"joint limits with lower > upper: {bad}")
        self.lower = torch.tensor(lim[:, 0], dtype=torch.float64)
        self.upper = torch.tensor(lim[:, 1], dtype=torch.float64)

        # coupling: th = q @ E.T + c, chain joints in pytorch-kinematics' depth-first order
        self.chain_joint_names = chain.get_joint_parameter_names()
        E = np.zeros((len(self.chain_joint_names), len(self.joint_names)))
        c = np.zeros(len(self.chain_joint_names))
        for r, name in enumerate(self.chain_joint_names):
            j = joints[name]
            if j.mimic is None:
                E[r, self.joint_names.index(name)] = 1.0
            else:
                E[r, self.joint_names.index(j.mimic.joint)] = 1.0 if j.mimic.multiplier is None else j.mimic.multiplier
                c[r] = 0.0 if j.mimic.offset is None else j.mimic.offset
        self._E = torch.tensor(E, dtype=torch.float64)
        self._c = torch.tensor(c, dtype=torch.float64)
        self._columns = ActuatedColumns.of(self._E)
        self._columns_on: dict = {}  # device -> self._columns with its index there

        # rebuild static offsets and axes in float64 from the URDF numbers
        chain = chain.to(dtype=torch.float64)
        child_joint = {j.child: j for j in urdf.robot.joints}
        offsets = chain._static_offsets.clone()
        for name, idx in chain.frame_to_idx.items():
            j = child_joint.get(name)
            exact = np.eye(4) if j is None or j.origin is None else np.asarray(j.origin, dtype=np.float64)
            offsets[idx] = torch.from_numpy(exact)
        if (offsets - chain._static_offsets).abs().max() > 1e-5:  # link origins would break this rebuild
            raise RobotModelError(path, "pytorch-kinematics offsets disagree with the URDF joint origins")
        chain._static_offsets = offsets
        axes = chain.axes.clone()
        for r, name in enumerate(self.chain_joint_names):
            a = np.asarray(joints[name].axis, dtype=np.float64)
            axes[r] = torch.from_numpy(a / np.linalg.norm(a))
        chain.axes = axes
        self.prismatic = tuple(joints[n].type == "prismatic" for n in self.chain_joint_names)
        """Per chain joint: prismatic (True) or revolute/continuous."""
        self.has_prismatic = any(self.prismatic)
        self._prismatic64 = torch.tensor(self.prismatic, dtype=torch.bool)
        self._chain64 = chain
        self._chains = {(torch.float64, torch.device("cpu")): chain}
        self._fk_inputs: dict = {}
        self._level_fk: dict = {}  # (dtype, device) -> the cycle's LevelFK (constants, built once)
        self.frame_to_idx = dict(chain.frame_to_idx)

        # parent link of every frame, for adjacency in the collision model
        self.parent_link = {j.child: j.parent for j in urdf.robot.joints}
        self.collision_primitives = self._collision_primitives(urdf)
        for cp in self.collision_primitives:
            if not all(math.isfinite(v) and 0 < v <= _max_m("TRIC_MAX_SIZE_M") for v in cp.size):
                raise RobotModelError(path, f"link '{cp.link}' has a <collision> {cp.shape} with size {cp.size}: "
                                            f"every size must be a finite number > 0 and <= {_max_m('TRIC_MAX_SIZE_M'):g} m")
            if not np.isfinite(cp.origin).all():
                raise RobotModelError(path, f"link '{cp.link}' has a <collision> with a non-finite <origin>")
        # what the description says about the workspace (scene checks, tric.core.scenes.check_scenes_for_robot)
        path_joints = {}
        for ln in self.parent_link:
            chain_js, cur = [], ln
            while cur in child_joint:
                chain_js.append(child_joint[cur])
                cur = child_joint[cur].parent
            path_joints[ln] = chain_js
        self.static_links = tuple(sorted(
            {ln.name for ln in urdf.robot.links if ln.name not in self.parent_link}
            | {ln for ln, js in path_joints.items() if all(j.type == "fixed" for j in js)}))
        def travel(j):  # a prismatic joint moves its child by up to its largest limit
            return max(abs(float(j.limit.lower)), abs(float(j.limit.upper))) if j.type == "prismatic" else 0.0

        self.reach = max(sum((0.0 if j.origin is None else float(np.linalg.norm(np.asarray(j.origin)[:3, 3])))
                             + travel(j) for j in path_joints.get(f, ())) for f in self.landmarks) \
            if self.landmarks else 0.0
        """Upper bound (m) of a landmark's distance from the root frame's origin (the sum of the
        joint offsets along its chain), from the URDF."""
        self.fingerprint = hashlib.sha256(
            ("|".join(self.joint_names) + "#" + "|".join(self.landmarks) + "#" + text + "#"
             + self.description.digest()).encode()).hexdigest()[:16]
        """Hash of the joints, landmarks, URDF text and description (checkpoints and caches key on it)."""

    # ------------------------------------------------------------------ construction
    @classmethod
    def load(cls, path=None, landmarks: Sequence[str] | None = None, dof: int | None = None,
             description=None) -> "Robot":
        """Load a URDF file (default: the description's URDF; the default description is the bundled robot's).

        ``description`` is a :class:`tric.core.description.RobotDescription`, a robot name
        (``conf/robot/NAME.yaml``) or ``None`` (the bundled robot's).

        Raises
        ------
        RobotModelError
            Naming the file and the problem, for anything it cannot use.
        """
        from tric.core.description import DescriptionError, RobotDescription, default_description
        from tric.core.limits import check_file_size

        if description is None:
            description = default_description()
        elif not isinstance(description, RobotDescription):
            try:
                description = RobotDescription.load(description)
            except DescriptionError as exc:
                raise RobotModelError(exc.source, str(exc).split(": ", 1)[1]) from None
        path = Path(path) if path is not None else description.urdf_path

        def fail(problem):
            raise RobotModelError(path, problem)

        try:
            if path.is_file():
                check_file_size(path, "TRIC_MAX_URDF_MB", fail)  # before reading (tric.core.limits)
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise RobotModelError(path, f"cannot read: {exc.strerror or exc}") from None
        except UnicodeDecodeError as exc:
            raise RobotModelError(path, f"not UTF-8 text: {exc}") from None
        return cls(text, path, landmarks=landmarks, dof=dof, description=description)

    @staticmethod
    def _collision_primitives(urdf) -> list[CollisionPrimitive]:
        out = []
        for link in urdf.robot.links:
            for col in link.collisions:
                g = col.geometry
                origin = np.eye(4) if col.origin is None else np.asarray(col.origin, dtype=np.float64)
                if g.sphere is not None:
                    out.append(CollisionPrimitive(link.name, "sphere", (float(g.sphere.radius),), origin))
                elif g.box is not None:
                    out.append(CollisionPrimitive(link.name, "box", tuple(float(v) for v in g.box.size), origin))
                elif g.cylinder is not None:
                    out.append(CollisionPrimitive(
                        link.name, "cylinder", (float(g.cylinder.radius), float(g.cylinder.length)), origin))
                # meshes are not used for collision checking here
        return out

    # ------------------------------------------------------------------ kinematics
    @property
    def dof(self) -> int:
        return len(self.joint_names)

    def hand_mask(self, dtype: torch.dtype = torch.bool) -> torch.Tensor:
        """(dof,) the actuated joints the robot description names as the hand's (``hand.joints``)."""
        return torch.tensor([j in self.description.hand_joints for j in self.joint_names], dtype=dtype)

    def chain_for(self, dtype: torch.dtype, device) -> "object":
        """The pytorch-kinematics chain in ``dtype`` on ``device`` (built once, cached)."""
        if not dtype.is_floating_point:
            raise TypeError(f"joint configurations must be a floating-point tensor, got {dtype}")
        if dtype not in (torch.float32, torch.float64):
            raise TypeError(f"forward kinematics supports float32 and float64, got {dtype}")
        key = (dtype, torch.device(device))
        if key not in self._chains:
            import copy

            with torch.inference_mode(False):  # normal tensors even when first asked for in inference mode
                ch = copy.deepcopy(self._chain64)
                self._chains[key] = ch.to(dtype=dtype, device=key[1])
        return self._chains[key]

    def check_q(self, q: torch.Tensor) -> torch.Tensor:
        """Validate ``q`` and return it as ``(B, dof)``."""
        if not isinstance(q, torch.Tensor):
            raise TypeError(f"q must be a torch.Tensor, got {type(q).__name__}")
        if q.dim() not in (1, 2) or q.shape[-1] != self.dof:
            raise ValueError(f"q must have shape (B, {self.dof}) or ({self.dof},), got {tuple(q.shape)}")
        self.chain_for(q.dtype, q.device)  # refuses unsupported dtypes
        return q.reshape(-1, self.dof)

    def expand(self, q: torch.Tensor) -> torch.Tensor:
        """Actuated ``q`` (B, dof) to the chain's joint vector (B, n_chain), applying ``<mimic>``."""
        E, c = self.fk_inputs(q.dtype, q.device)[:2]
        return q @ E.T + c

    def forward_kinematics(self, q: torch.Tensor) -> torch.Tensor:
        """World poses of every frame.

        Parameters
        ----------
        q : (B, dof) tensor

        Returns
        -------
        (F, B, 4, 4) tensor
            Indexed by :attr:`frame_to_idx`.
        """
        q2 = self.check_q(q)
        return self.chain_for(q2.dtype, q2.device).forward_kinematics_tensor(self.expand(q2))

    def kinematics(self, q: torch.Tensor, T: torch.Tensor | None = None, axes: bool = True) -> Kinematics:
        """The :class:`tric.core.kinematics.Kinematics` of ``q`` (B, dof): FK and the joint axes.

        FK by :class:`tric.core.kinematics.LevelFK` (the same numbers as :meth:`forward_kinematics`
        in about half the tensor operations; :meth:`forward_kinematics` under autograd).

        Parameters
        ----------
        q : (B, dof) tensor
        T : (F, B, 4, 4) tensor, optional
            :meth:`forward_kinematics` of ``q`` if already computed (e.g. rows of a larger batch).
        axes : bool
            Also the world joint axes and origins (:meth:`joint_axes_world`), for Jacobians.
        """
        q = self.check_q(q)
        W = None  # the batch-last poses, where LevelFK computed them so (Kinematics.poses)
        if T is None:
            if q.requires_grad:  # LevelFK writes its levels in place: autograd takes the library's FK
                T = self.forward_kinematics(q)
            else:
                key = (q.dtype, q.device)
                if key not in self._level_fk:
                    with torch.inference_mode(False):
                        self._level_fk[key] = LevelFK(self, q.dtype, q.device)
                T, W = self._level_fk[key].frames(q)
        z, o = self.joint_axes_world(T) if axes else (None, None)
        return Kinematics(q, T, z, o, None, W)

    def frame_indices(self, names: Sequence[str]) -> list[int]:
        missing = [n for n in names if n not in self.frame_to_idx]
        if missing:
            raise KeyError(f"unknown frame(s) {missing} in {self.path}")
        return [self.frame_to_idx[n] for n in names]

    def link_poses(self, q: torch.Tensor, names: Sequence[str]) -> torch.Tensor:
        """World poses of the named links/frames.

        Parameters
        ----------
        q : (B, dof) or (dof,) tensor
        names : sequence of str

        Returns
        -------
        (B, len(names), 4, 4) tensor
        """
        idx = self.frame_indices(names)
        T = self.forward_kinematics(q)
        return T[idx].transpose(0, 1)

    def joint_axes_world(self, T: torch.Tensor):
        """World axis and origin of every chain joint from an FK result.

        Parameters
        ----------
        T : (F, B, 4, 4) tensor from :meth:`forward_kinematics`

        Returns
        -------
        z : (n_chain, B, 3) tensor, o : (n_chain, B, 3) tensor
        """
        ch = self.chain_for(T.dtype, T.device)
        Tj = T.index_select(0, ch._dof_frame_indices)
        z = (Tj[..., :3, :3] @ ch.axes.unsqueeze(1).unsqueeze(-1)).squeeze(-1)
        o = Tj[..., :3, 3]
        return z, o

    def fk_inputs(self, dtype: torch.dtype, device="cpu") -> tuple:
        """Tensors and flags for :func:`chain_fk` in ``dtype`` on ``device`` (built once, cached).

        ``chain_fk(q, *robot.fk_inputs(q.dtype, q.device))`` equals
        ``robot.forward_kinematics(q)`` for a ``(B, dof)`` tensor ``q`` without autograd.

        Returns
        -------
        tuple
            ``(E, c, static_offsets, joint_indices, joint_types, parents, bfs_levels, axes,
            has_revolute, has_prismatic, num_frames)``: the coupling of :meth:`expand`, then the
            arguments of pytorch-kinematics' ``_fk_impl`` for the chain of :meth:`chain_for`.
        """
        key = (dtype, torch.device(device))
        cache = self._fk_inputs
        if key not in cache:
            ch = self.chain_for(dtype, device)
            with torch.inference_mode(False):  # normal tensors even when first built in inference mode
                E, c = self._E.to(dtype=dtype, device=key[1]), self._c.to(dtype=dtype, device=key[1])
            cache[key] = (E, c,
                          ch._static_offsets, ch._joint_indices_clamped, ch.joint_type_indices,
                          ch._direct_parent_idx, list(ch._bfs_levels), ch.axes, ch._has_revolute,
                          ch._has_prismatic, ch._num_frames)
        return cache[key]

    def ancestor_mask(self, dtype=torch.float64, device="cpu") -> torch.Tensor:
        """(n_chain, F) mask: 1 where chain joint j moves frame f."""
        return self.chain_for(dtype, device)._dof_ancestor_mask

    def prismatic_mask(self, dtype=torch.float64, device="cpu") -> torch.Tensor:
        """(n_chain,) bool: chain joint j is prismatic (its world axis z_j is a translation)."""
        return self._prismatic64.to(device=device)

    def coupling(self, dtype=torch.float64, device="cpu") -> torch.Tensor:
        """(n_chain, dof) matrix E with d(th)/d(q) = E."""
        return self._E.to(dtype=dtype, device=device)

    def to_actuated(self, v: torch.Tensor) -> torch.Tensor:
        """Per-chain-joint columns to actuated joints, (..., n_chain, c) -> (..., c, dof), through the coupling:
        :func:`chain_to_actuated` with :meth:`coupling` and, where E allows, :meth:`actuated_columns`."""
        return chain_to_actuated(v, self.coupling(v.dtype, v.device), self.actuated_columns(v.device))

    def actuated_columns(self, device="cpu") -> "ActuatedColumns | None":
        """:meth:`coupling` as column picks (:class:`ActuatedColumns`), or None where E is not one."""
        if self._columns is None:
            return None
        key = torch.device(device)
        if key not in self._columns_on:
            with torch.inference_mode(False):
                self._columns_on[key] = self._columns._replace(first=self._columns.first.to(key))
        return self._columns_on[key]

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """Clamp ``q`` (B, dof) into the joint limits."""
        return torch.clamp(q, self.lower.to(q), self.upper.to(q))

    def within_limits(self, q: torch.Tensor, tol: float = 1e-9) -> torch.Tensor:
        """(B,) bool: every joint within its limits (up to ``tol``)."""
        return ((q >= self.lower.to(q) - tol) & (q <= self.upper.to(q) + tol)).all(-1)


# ---------------------------------------------------------------------- frame Jacobians
def frame_jacobians(robot, T: torch.Tensor, names, axes=None):
    """Positions, rotations and their Jacobians for named frames.

    Parameters
    ----------
    robot : Robot
    T : (F, B, 4, 4) tensor, from ``robot.forward_kinematics(q)``
    names : sequence of str
    axes : (z, o) tensors or None
        ``robot.joint_axes_world(T)`` if already computed (a :class:`tric.core.kinematics.Kinematics` has them).

    Returns
    -------
    p : (B, L, 3) tensor
    R : (B, L, 3, 3) tensor
    Jv : (B, L, 3, n) tensor
        d p / dq (n actuated joints).
    Jw : (B, L, 3, n) tensor
        Angular velocity per unit joint rate; d(R e_k)/dq_j = Jw[..., j] x (R e_k).

    A revolute chain joint j with world axis z_j through o_j moves frame l's origin by
    ``z_j x (p_l - o_j)`` and turns it by ``z_j``; a prismatic one moves it by ``z_j`` and
    does not turn it.
    """
    idx = robot.frame_indices(names)
    Tl = T[idx].transpose(0, 1)
    p, R = Tl[..., :3, 3], Tl[..., :3, :3]
    z, o = robot.joint_axes_world(T) if axes is None else axes  # (nj, B, 3)
    mask = robot.ancestor_mask(T.dtype, T.device)[:, idx].T  # (L, nj)
    zb = z.transpose(0, 1).unsqueeze(1)  # (B, 1, nj, 3)
    lever = p.unsqueeze(2) - o.transpose(0, 1).unsqueeze(1)  # (B, L, nj, 3)
    m = mask.unsqueeze(0).unsqueeze(-1)
    v = torch.cross(zb.expand_as(lever), lever, dim=-1) * m
    w = zb * m
    if robot.has_prismatic:
        pri = robot.prismatic_mask(T.dtype, T.device).view(1, 1, -1, 1)
        v = torch.where(pri, zb.expand_as(lever) * m, v)
        w = torch.where(pri, torch.zeros_like(w), w)
    return p, R, robot.to_actuated(v), robot.to_actuated(w.expand_as(v))


class ActuatedColumns(NamedTuple):
    """A coupling ``E`` (nj, n) whose entries are 0 or 1, with one or two ones per column (every
    actuated joint drives one chain joint, or two where a ``<mimic>`` joint of multiplier 1 follows
    it), as the chain joints it picks: ``v @ E`` is ``v[..., first]`` plus, for each ``(j, k)`` of
    ``second``, ``v[..., k]`` added to column j.

    That is the product's numbers, not merely close ones: each output is a sum of at most two
    nonzero exact products (``x * 1``) and exact zeros, whose one rounding no summation order (and
    no fused multiply-add) changes. The product's sums start from zero, so an output that is zero is
    +0 there; ``+ 0.0`` gives the picks the same signs (:func:`_picks`; ``tests/test_robot.py``
    compares both, signs included).
    """

    first: torch.Tensor              # (n,) long: the chain joint of each actuated joint's first one
    second: tuple                    # ((j, k), ...): actuated joint j's second chain joint k
    runs: tuple                      # ((j, k, length), ...): first[j:j+length] is k, k+1, ... (the picks as slices)

    @classmethod
    def of(cls, E: torch.Tensor) -> "ActuatedColumns | None":
        """The picks of ``E``, or None where it is not of that form (the product is used then)."""
        if not bool(((E == 0) | (E == 1)).all()):
            return None
        rows = [torch.nonzero(E[:, j]).flatten().tolist() for j in range(E.shape[1])]
        if any(len(r) not in (1, 2) for r in rows):
            return None
        first = [r[0] for r in rows]
        runs, start = [], 0
        for j in range(1, len(first) + 1):
            if j == len(first) or first[j] != first[j - 1] + 1:
                runs.append((start, first[start], j - start))
                start = j
        return cls(torch.tensor(first, dtype=torch.long),
                   tuple((j, r[1]) for j, r in enumerate(rows) if len(r) == 2), tuple(runs))


PICKS_MIN_ROWS = 64
""":func:`chain_to_actuated` takes the column picks from this many rows (the product of ``v``'s leading
dimensions): below, the product's four operations cost less than the picks' six or more
(``benchmarks/cycle_products.py``: one scene's 8 landmarks, 8 rows; 15 scenes' 56 pairs, 840)."""


def chain_to_actuated(v: torch.Tensor, E: torch.Tensor, columns: ActuatedColumns | None = None) -> torch.Tensor:
    """Per-chain-joint columns to actuated joints: (..., nj, c) and the coupling ``E`` (nj, n) ->
    (..., c, n), the numbers of einsum ``"...jc,jk->...ck"``: as one (... c, nj) @ (nj, n) product,
    or, given ``columns`` (:meth:`Robot.actuated_columns`; :meth:`Robot.to_actuated` passes both) and at
    least :data:`PICKS_MIN_ROWS` rows,
    as its column picks without the transposed copy the product needs (the same numbers, zeros'
    signs included: :class:`ActuatedColumns`)."""
    nj, c = v.shape[-2:]
    if columns is None or v.numel() < PICKS_MIN_ROWS * nj * c:
        return torch.mm(v.transpose(-1, -2).reshape(-1, nj), E).view(*v.shape[:-2], c, E.shape[1])
    return _picks(v, columns)


def _picks(v: torch.Tensor, columns: ActuatedColumns) -> torch.Tensor:
    """:func:`chain_to_actuated` by ``columns``: the first picks, the mimic columns' second added, ``+ 0.0``."""
    out = v.transpose(-1, -2).index_select(-1, columns.first)
    for j, k in columns.second:
        out.select(-1, j).add_(v.select(-2, k))
    return out.add_(0.0)


MASKED_PICKS_MIN_ROWS = 1024
""":func:`masked_to_actuated` takes the column picks from this many rows: below, the mask's product and the
coupling's (two operations) cost less than the picks' slices (``benchmarks/cycle_products.py``, the collision
Jacobian's 185 pairs: picks / products about 2.2 for one scene, 1.1 for 4 (740 rows), 0.7 for 8 (1,480) and 0.5
for 15; the same bits at every size)."""


def masked_to_actuated(v: torch.Tensor, mask: torch.Tensor, E: torch.Tensor,
                       columns: ActuatedColumns | None = None) -> torch.Tensor:
    """``(v * mask) @ E`` for per-chain-joint rows: (B, P, nj) and a mask (P, nj) -> (B, P, n).

    As the mask's product and one (B P, nj) @ (nj, n) product, or, given ``columns`` and at least
    :data:`MASKED_PICKS_MIN_ROWS` rows ``B P``, as the coupling's column picks: each run of picked columns one
    product of ``v``'s and the mask's slices written into the output, each mimic column's second masked column
    added, ``+ 0.0``. The masked products are the same ones, and each output is then a sum of at most two of them
    and exact zeros (:class:`ActuatedColumns`): the product's numbers, zeros' signs included."""
    B, P, nj = v.shape
    if columns is None or B * P < MASKED_PICKS_MIN_ROWS:
        return torch.mm((v * mask).view(B * P, nj), E).view(B, P, E.shape[1])
    out = v.new_empty(B, P, E.shape[1])
    for j, k, length in columns.runs:
        torch.mul(v.narrow(-1, k, length), mask.narrow(-1, k, length), out=out.narrow(-1, j, length))
    for j, k in columns.second:
        out.select(-1, j).add_(v.select(-1, k) * mask.select(-1, k))
    return out.add_(0.0)


def row_times_jacobian(a: torch.Tensor, J: torch.Tensor) -> torch.Tensor:
    """``sum_c a[..., c] J[..., c, n]``: (..., c) and (..., c, n) -> (..., n), as one ``bmm``.

    The numbers ``torch.einsum("...c,...cn->...n", a, J)`` gives (the same batched product), without
    einsum's equation parsing and operand permutations.
    """
    c, n = J.shape[-2], J.shape[-1]
    return torch.bmm(a.reshape(-1, 1, c), J.reshape(-1, c, n)).view(*a.shape[:-1], n)


def matrix_times_jacobian(M: torch.Tensor, J: torch.Tensor) -> torch.Tensor:
    """``M @ J`` for (..., c, d) and (..., d, n) with the same leading dimensions, as one ``bmm``
    (what ``torch.einsum("...cd,...dn->...cn", M, J)`` computes)."""
    lead = M.shape[:-2]
    return torch.bmm(M.reshape(-1, *M.shape[-2:]), J.reshape(-1, *J.shape[-2:])).view(*lead, M.shape[-2], J.shape[-1])


def axis_jacobian(Jw: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """d(axis)/dq from the angular Jacobian: (..., 3, n) given axis (..., 3)."""
    return torch.cross(Jw, axis.unsqueeze(-1).expand_as(Jw), dim=-2)


# ---------------------------------------------------------------------- kernels for large batches
def chain_fk(q: torch.Tensor, E, c, static_offsets, joint_indices, joint_types, parents, bfs_levels, axes,
             has_revolute, has_prismatic, num_frames) -> torch.Tensor:
    """:meth:`Robot.forward_kinematics` as a pure tensor function (no checks, no autograd hook).

    The coupling ``th = q @ E.T + c`` of :meth:`Robot.expand`, then pytorch-kinematics'
    ``_fk_impl`` (the function behind ``Chain.forward_kinematics_tensor``). Every argument after
    ``q`` comes from :meth:`Robot.fk_inputs`; taking them as arguments (not from a closure) lets
    one ``torch.compile`` of a caller serve every robot and dtype with the same shapes.

    Parameters
    ----------
    q : (B, dof) tensor

    Returns
    -------
    (F, B, 4, 4) tensor
        World pose of every frame, indexed by :attr:`Robot.frame_to_idx`.
    """
    from pytorch_kinematics.chain import _fk_impl

    th = q @ E.T + c
    return _fk_impl(th, static_offsets, joint_indices, joint_types, parents, bfs_levels, axes,
                    has_revolute, has_prismatic, num_frames)


def _matmul_small(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``a @ b`` (both at least 2-D, broadcasting) as a product and a sum over the inner index."""
    return (a.unsqueeze(-1) * b.unsqueeze(-3)).sum(-2)


_SMALL = 16
"""Matrix products with every dimension at most this are fused (4 x 4 poses, 3 x 3 rotations)."""


def _fuse_small_matmuls(gm, example_inputs):
    """``torch.compile`` backend: inductor, with tiny matrix products rewritten as pointwise code.

    Inductor hands every ``@`` to an external batched GEMM. For 4 x 4 blocks the per-matrix call
    cost (about 0.1 us on the benchmark CPU) is most of the FK time, so ``@`` nodes whose
    operands are at most 16 x 16 are replaced by :func:`_matmul_small` before inductor sees the
    graph; they then fuse into the generated C++ loops. The rewritten graph is what inductor's
    caches key on.
    """
    from torch._inductor.compile_fx import compile_fx

    for node in gm.graph.nodes:
        if node.op != "call_function" or node.target not in (operator.matmul, torch.matmul, torch.bmm):
            continue
        va, vb = (getattr(n, "meta", {}).get("example_value") for n in node.args[:2])
        if (isinstance(va, torch.Tensor) and isinstance(vb, torch.Tensor) and va.dim() >= 2 and vb.dim() >= 2
                and max(va.shape[-2], va.shape[-1], vb.shape[-1]) <= _SMALL):
            node.target = _matmul_small
    gm.recompile()
    return compile_fx(gm, example_inputs)


def compile_requested(compile: bool | None) -> bool:
    """Resolve a ``compile`` argument: ``None`` means the ``TRIC_COMPILE`` environment variable
    (``"1"``: compile; unset or anything else: eager)."""
    if compile is None:
        return os.environ.get("TRIC_COMPILE", "0").strip() == "1"
    return bool(compile)


class CompiledKernel:
    """A pure tensor function, run through ``torch.compile`` with an eager fallback.

    Compiled with ``dynamic=False`` (one specialisation per input shape and dtype: call it with
    fixed-size chunks) and the :func:`_fuse_small_matmuls` backend. The first call per shape
    compiles (seconds to tens of seconds on 2 cores; inductor's on-disk cache makes later
    processes faster). If compilation or the compiled call raises, a ``RuntimeWarning`` is
    issued once, :attr:`error` keeps the reason, and this and every later call run ``fn``
    eagerly (same numbers up to rounding).

    Parameters
    ----------
    fn : callable
        Tensors in, tensor out; no Python side effects.
    """

    def __init__(self, fn):
        self.fn = fn
        self.error: str | None = None
        self._compiled = None

    def __call__(self, *args):
        if self.error is None:
            try:
                if self._compiled is None:
                    self._compiled = torch.compile(self.fn, dynamic=False, backend=_fuse_small_matmuls)
                return self._compiled(*args)
            except Exception as exc:  # noqa: BLE001 - no compiler, unsupported platform, inductor bug
                self.error = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"
                warnings.warn(f"torch.compile of {getattr(self.fn, '__name__', self.fn)} failed ({self.error}); "
                              "running it eagerly from now on", RuntimeWarning, stacklevel=2)
        return self.fn(*args)
