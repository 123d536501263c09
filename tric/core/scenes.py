"""Scenes: a target object and obstacles above a table, the built-in scene sets and scene files.

World frame as in :mod:`tric.core.robot`: arm base at the origin, z up, table top at z = 0. Units
are metres and radians. A pose is a position and roll-pitch-yaw angles about the fixed axes
X, Y, Z, as in URDF: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

Shapes
------
``sphere`` (radius), ``box`` (full edge lengths ``sx, sy, sz`` along the object's x, y, z) and
``cylinder`` (radius, length; the axis is the object's z, centred on the origin).

Scene file format (``load_scene_file`` / ``save_scene_file``, ``eval.scenes_file=PATH``)
---------------------------------------------------------------------------------------
::

    scenes:
      - name: s0
        target: {shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3], rpy: [0, 0, 0]}
        obstacles:
          - {shape: box, size: [0.1, 0.3, 0.02], position: [0.5, 0.0, 0.45], rpy: [0, 0, 0]}
      - name: s1
        target: {shape: cylinder, radius: 0.05, length: 0.3, position: [0.55, 0.0, 0.3],
                 rpy: [0, 0.7, 0]}

Every object has ``shape``, its size fields (sphere ``radius``; box ``size: [sx, sy, sz]``;
cylinder ``radius`` and ``length``) and ``position``; ``rpy`` is optional (default zeros).
``obstacles`` is optional (default none). Scene names must be unique strings. A file is refused
with one :class:`SceneError` naming the file, the scene and the field, e.g.
``scenes.yaml: scene 's3': target.radius: missing``, for: an unknown shape, a missing or an
unknown field, a value that is not a finite number (or a size that is not positive), any part
of an object below the table top (exact lowest point of each shape), or an obstacle that
overlaps the target. Obstacles may touch or overlap one another (composite obstacles).

Overlap test (:func:`shapes_overlap`): exact for every pair involving a sphere (sphere-sphere,
sphere-box, sphere-cylinder by the closest point) and for box-box (separating axis theorem).
A cylinder against a box or another cylinder is tested through the cylinder's bounding box
``(2r, 2r, length)``: conservative, so such a pair may be refused when the bounding box
overlaps but the round surface does not (a gap of up to ``r (sqrt(2) - 1)`` at the edges).
Touching (distance 0) is not an overlap; the tolerance is 1e-9 m.

Built-in scene sets (``conf/scene/<name>.yaml``, plain data: ``name``, ``kind`` and the
parameters of that kind)
------------------------------------------------------------------------------------------
* ``grid`` (kind ``grid``): the training set (Sec. 4.2, N = 27): a sphere of ``radius`` at the
  3 x 3 x 3 grid ``linspace(low, high, 3)`` per axis over ``box``. Scene ``grid_ijk`` has the
  i-th x, j-th y and k-th z value; the list order is ``9 i + 3 j + k``.
  Subsets for Fig. 6 (:func:`grid_subset`, nested: N=3 within N=9 within N=27):

  - N = 3: the box diagonal, ``i = j = k`` (low corner, centre, high corner);
  - N = 9: the points with ``i + j + k = 0 (mod 3)``: every x value, every y value and every
    z value three times, and each (x, y), (x, z) and (y, z) pair once (an orthogonal array), so
    the 9 demonstrations cover all heights and the whole box footprint;
  - N = 27: the whole grid.
* ``validation`` (kind ``uniform``): ``count`` = 15 sphere centres uniform in ``box`` (the
  training box), with a ``seed`` used by no training set.
* ``perturbed_0``, ``perturbed_2``, ``perturbed_4`` (kind ``perturbed``, Fig. 7): ``count`` = 30
  grid points drawn with replacement from the 27 (the same ``seed`` in the three files, so the
  same 30 points), each moved by a Gaussian offset of standard deviation ``sigma`` = 0, 0.02,
  0.04 m per axis. The three sets share their random numbers: the offsets of ``perturbed_4`` are
  exactly twice those of ``perturbed_2``, and ``perturbed_0`` is the grid points themselves.
* ``cylinder_train`` / ``cylinder_test`` (kind ``cylinder``, Sec. 4.2 third experiment): a
  cylinder of ``radius`` 0.05 and ``length`` 0.30 centred at ``position`` (0.55, 0, 0.30),
  rotated about its Y axis by ``count`` angles uniform in ``angle: {low, high}`` = [0, pi/2]
  (``rpy = (0, angle, 0)``): upright at 0, lying along x at pi/2. The lowest point is at
  ``0.30 - 0.15 cos a - 0.05 sin a >= 0.30 - sqrt(0.15^2 + 0.05^2) = 0.142`` m for every
  angle. The two sets differ only in their seed (and the scene names). ``draw`` (default
  ``uniform``) can instead put the seed's uniform draws into ``count`` equal strata of
  ``[low, high]`` (``stratified``) or space the angles evenly with both ends included (``grid``,
  which needs no ``seed`` unless it draws an ``offset``). Since session 15 ``cylinder_train`` is
  stratified (seed 101's draws; ``cylinder_train_uniform`` keeps them unstratified) and
  ``cylinder_train_grid`` is the grid design it was compared with on ``cylinder_dev``.
* ``obstacle`` (kind ``obstacle``, Fig. 8b): ``count`` validation-like spheres (uniform in
  ``box``, own seed), each with one box B (``obstacle.size``, default a 6 cm cube) in the hand's
  direct approach path: its centre lies ``obstacle.fraction`` = 0.45 of the way from the target
  to ``obstacle.approach_from`` (the palm centre of the home posture, where every method starts)
  and ``obstacle.side`` = 6 cm to the side (horizontal, across that line), so the straight
  approach of the hand runs into it while a way around remains. B appears in no training set.
* ``file`` (kind ``file``): the scenes of the file at ``path`` (``scene=file scene.path=PATH``).
* ``clutter`` (kind ``list``: the scenes written out under ``scenes:`` in the scene-file format):
  10 targets under lids or shelf boards, beside walls, among boxes, for the global planner
  (:mod:`tric.runs.planning`); the local controllers stop at the clutter in most of them.
  ``clutter_dev`` (kind ``list``): the planner's development set, 10 of the grid's training
  targets each in clutter of its own (the planner's settings were chosen on it); ``clutter_final``
  (kind ``list``): 10 scenes drawn once by ``benchmarks/make_clutter_final.py`` (seed 3003).

Random draws use only ``numpy.random.default_rng(seed).random`` (53-bit doubles from PCG64's bit
stream, which NumPy keeps stable), Gaussians by Box-Muller from those, so the sets do not change
with NumPy's sampling algorithms.

Batched layout (:func:`batch` -> :class:`SceneBatch`, consumed by :mod:`tric.core.geometry`)
-------------------------------------------------------------------------------------
Shape codes ``SPHERE = 0``, ``BOX = 1``, ``CYLINDER = 2`` (``PAD = -1`` marks padding).
Size rows: sphere ``(r, 0, 0)``, box ``(sx, sy, sz)`` full edges, cylinder ``(r, length, 0)``.

* ``target_code`` (B,) int64, ``target_pose`` (B, 4, 4), ``target_size`` (B, 3);
* ``obstacle_code`` (B, O) int64, ``obstacle_pose`` (B, O, 4, 4), ``obstacle_size`` (B, O, 3),
  ``obstacle_valid`` (B, O) bool; O is the largest obstacle count (0 when no scene has one)
  unless ``n_obstacles`` asks for more. Padding entries have code ``PAD``, the identity pose,
  size 0 and ``valid = False``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tric.core.paths import conf_dir

SPHERE = 0
BOX = 1
CYLINDER = 2
PAD = -1
"""Shape code of padding entries in :class:`SceneBatch`."""

SHAPE_CODES = {"sphere": SPHERE, "box": BOX, "cylinder": CYLINDER}
TABLE_Z = 0.0
"""Height of the table top; no part of any object may lie below it."""

TOL = 1e-9
"""Tolerance (m) of the table and overlap checks."""

SCENE_CONF_DIR = conf_dir() / "scene"
"""Where the built-in scene-set configs live (``conf/scene`` of a checkout, ``tric/conf/scene`` of a wheel)."""

# size fields of each shape in the file format, in the order of the size row
_SIZE_FIELDS = {"sphere": ("radius",), "box": ("size",), "cylinder": ("radius", "length")}


class SceneError(ValueError):
    """A scene file or scene-set config that cannot be used: one message naming the source,
    the scene and the field, e.g. ``scenes.yaml: scene 's3': target.radius: missing``."""

    def __init__(self, source, problem: str, *, scene: str | None = None, field: str | None = None):
        self.source = str(source)
        self.problem = problem = " ".join(str(problem).split())  # one line
        self.scene = scene
        self.field = field
        parts = [self.source]
        if scene is not None:
            parts.append(f"scene '{scene}'")
        if field is not None:
            parts.append(field)
        parts.append(problem)
        super().__init__(": ".join(parts))


# ---------------------------------------------------------------------------------- geometry
def rpy_matrix(rpy) -> np.ndarray:
    """Rotation matrix of roll-pitch-yaw angles about the fixed axes X, Y, Z (URDF convention).

    Parameters
    ----------
    rpy : (3,) array_like
        Roll, pitch, yaw in radians.

    Returns
    -------
    (3, 3) ndarray
        ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
    """
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _float_tuple(values, n: int, what: str) -> tuple:
    out = tuple(float(v) for v in values)
    if len(out) != n:
        raise ValueError(f"{what}: expected {n} numbers, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what}: non-finite value in {out}")
    return out


@dataclass(frozen=True)
class Shape:
    """One object of a scene (the target or an obstacle).

    The pose is kept as position and roll-pitch-yaw, the numbers of the file format, so a
    file round trip is exact; :attr:`pose` gives the 4 x 4 matrix.

    Attributes
    ----------
    shape : str
        ``"sphere"``, ``"box"`` or ``"cylinder"``.
    size : tuple of 3 float
        The padded size row: sphere ``(r, 0, 0)``, box ``(sx, sy, sz)`` full edges, cylinder
        ``(r, length, 0)``. Use :meth:`sphere`, :meth:`box`, :meth:`cylinder` to build one.
    position : tuple of 3 float
        Centre in the world frame (m).
    rpy : tuple of 3 float
        Orientation, roll-pitch-yaw about fixed X, Y, Z (rad).
    """

    shape: str
    size: tuple
    position: tuple
    rpy: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if self.shape not in SHAPE_CODES:
            raise ValueError(f"unknown shape {self.shape!r} (expected sphere, box or cylinder)")
        size = _float_tuple(self.size, 3, "size")
        used = {"sphere": 1, "box": 3, "cylinder": 2}[self.shape]
        if any(v <= 0.0 for v in size[:used]) or any(v != 0.0 for v in size[used:]):
            raise ValueError(f"{self.shape} size row {size}: the first {used} entries must be > 0, the rest 0")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "position", _float_tuple(self.position, 3, "position"))
        object.__setattr__(self, "rpy", _float_tuple(self.rpy, 3, "rpy"))

    @classmethod
    def sphere(cls, radius: float, position, rpy=(0.0, 0.0, 0.0)) -> "Shape":
        return cls("sphere", (radius, 0.0, 0.0), position, rpy)

    @classmethod
    def box(cls, size, position, rpy=(0.0, 0.0, 0.0)) -> "Shape":
        return cls("box", tuple(size), position, rpy)

    @classmethod
    def cylinder(cls, radius: float, length: float, position, rpy=(0.0, 0.0, 0.0)) -> "Shape":
        return cls("cylinder", (radius, length, 0.0), position, rpy)

    @property
    def code(self) -> int:
        """Integer shape code (``SPHERE``, ``BOX`` or ``CYLINDER``)."""
        return SHAPE_CODES[self.shape]

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation of the object frame in the world frame."""
        return rpy_matrix(self.rpy)

    @property
    def pose(self) -> np.ndarray:
        """(4, 4) float64 pose of the object frame in the world frame."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.position
        return T

    def half_extents(self) -> np.ndarray:
        """(3,) half edges of the object's bounding box in its own frame (a cylinder's
        bounding box is ``(2r, 2r, length)``)."""
        s = self.size
        if self.shape == "sphere":
            return np.full(3, s[0])
        if self.shape == "box":
            return 0.5 * np.asarray(s)
        return np.array([s[0], s[0], 0.5 * s[1]])

    def lowest_z(self) -> float:
        """World z of the object's lowest point (exact for each shape)."""
        z, R, s = self.position[2], self.rotation, self.size
        if self.shape == "sphere":
            return z - s[0]
        if self.shape == "box":
            return z - 0.5 * float(np.abs(R[2]) @ np.asarray(s))
        c = abs(R[2, 2])  # |cos| of the angle between the cylinder axis and the vertical
        return z - 0.5 * s[1] * c - s[0] * math.sqrt(max(0.0, 1.0 - c * c))

    def to_dict(self) -> dict:
        """The object in the scene file format (plain Python types)."""
        d = {"shape": self.shape}
        if self.shape == "box":
            d["size"] = list(self.size)
        else:
            d["radius"] = self.size[0]
            if self.shape == "cylinder":
                d["length"] = self.size[1]
        d["position"] = list(self.position)
        d["rpy"] = list(self.rpy)
        return d


Obstacle = Shape
"""Obstacles are shapes like the target."""


@dataclass(frozen=True)
class Scene:
    """A grasping scene: one target object and any number of obstacles.

    Attributes
    ----------
    name : str
    target : Shape
    obstacles : tuple of Shape
    """

    name: str
    target: Shape
    obstacles: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "obstacles", tuple(self.obstacles))

    def to_dict(self) -> dict:
        """The scene in the scene file format."""
        d = {"name": self.name, "target": self.target.to_dict()}
        if self.obstacles:
            d["obstacles"] = [o.to_dict() for o in self.obstacles]
        return d


def _sphere_point_distance(shape: Shape, p: np.ndarray) -> float:
    """Distance from world point ``p`` to the solid ``shape`` (0 inside); exact for every shape."""
    local = shape.rotation.T @ (p - np.asarray(shape.position))
    s = shape.size
    if shape.shape == "sphere":
        return max(float(np.linalg.norm(local)) - s[0], 0.0)
    if shape.shape == "box":
        h = 0.5 * np.asarray(s)
        return float(np.linalg.norm(local - np.clip(local, -h, h)))
    radial = max(math.hypot(local[0], local[1]) - s[0], 0.0)
    axial = max(abs(local[2]) - 0.5 * s[1], 0.0)
    return math.hypot(radial, axial)


def _boxes_overlap(ca, Ra, ha, cb, Rb, hb, tol: float) -> bool:
    """Separating-axis test of two oriented boxes (centres, rotations, half extents)."""
    t = cb - ca
    axes = [Ra[:, i] for i in range(3)] + [Rb[:, j] for j in range(3)]
    axes += [np.cross(Ra[:, i], Rb[:, j]) for i in range(3) for j in range(3)]
    for axis in axes:
        n = np.linalg.norm(axis)
        if n < 1e-12:  # parallel edges: covered by the face axes
            continue
        axis = axis / n
        ra = float(ha @ np.abs(Ra.T @ axis))
        rb = float(hb @ np.abs(Rb.T @ axis))
        if abs(float(t @ axis)) > ra + rb - tol:
            return False
    return True


def shapes_overlap(a: Shape, b: Shape, tol: float = TOL) -> bool:
    """Whether two solids interpenetrate by more than ``tol`` (touching is not an overlap).

    Exact when either is a sphere and for box-box; a cylinder against a box or cylinder is
    tested through its bounding box (conservative: may report an overlap that is not there).
    """
    if a.shape != "sphere" and b.shape == "sphere":
        a, b = b, a
    if a.shape == "sphere":
        return _sphere_point_distance(b, np.asarray(a.position)) < a.size[0] - tol
    return _boxes_overlap(np.asarray(a.position), a.rotation, a.half_extents(),
                          np.asarray(b.position), b.rotation, b.half_extents(), tol)


def check_scene(scene: Scene, source="<scene>") -> None:
    """Refuse a scene with a part below the table top or an obstacle overlapping the target.

    Raises
    ------
    SceneError
        Naming ``source``, the scene and the offending object (``target`` or ``obstacles[i]``).
    """
    for where, obj in [("target", scene.target)] + [(f"obstacles[{i}]", o) for i, o in enumerate(scene.obstacles)]:
        low = obj.lowest_z()
        if low < TABLE_Z - TOL:
            raise SceneError(source, f"lowest point at z = {low:.6g} m is below the table top (z = {TABLE_Z})",
                             scene=scene.name, field=where)
    for i, o in enumerate(scene.obstacles):
        if shapes_overlap(scene.target, o):
            raise SceneError(source, "overlaps the target", scene=scene.name, field=f"obstacles[{i}]")


def check_scenes_for_robot(scenes: Sequence[Scene], robot, source="<scenes>") -> None:
    """Refuse scenes the robot cannot be asked to grasp in, from what its URDF says.

    A target whose nearest point is farther from the robot's root frame than
    :attr:`tric.core.robot.Robot.reach` (the sum of the joint offsets to its farthest landmark: no
    posture reaches beyond it), and any object that overlaps a link no joint moves (the arm's
    base, :attr:`tric.core.robot.Robot.static_links`), are refused: such a scene measures nothing.

    Raises
    ------
    SceneError
        Naming ``source``, the scene and the object.
    """
    fixed = []
    prims = [cp for cp in robot.collision_primitives if cp.link in robot.static_links]
    if prims:
        q0 = torch.zeros(1, robot.dof, dtype=torch.float64)
        poses = robot.link_poses(q0, [cp.link for cp in prims])[0].numpy()
        for cp, T in zip(prims, poses):
            W = T @ cp.origin
            R = W[:3, :3]
            rpy = (math.atan2(R[2, 1], R[2, 2]), math.asin(max(-1.0, min(1.0, -R[2, 0]))), math.atan2(R[1, 0], R[0, 0]))
            size = tuple(cp.size) + (0.0,) * (3 - len(cp.size))
            fixed.append((cp.link, Shape(cp.shape, size, tuple(W[:3, 3]), rpy)))
    for s in scenes:
        t = s.target
        near = float(np.linalg.norm(t.position)) - float(np.linalg.norm(t.half_extents()))
        if near > robot.reach:
            raise SceneError(source, f"{near:.3f} m from the robot's base, beyond its reach of {robot.reach:.3f} m "
                                     f"(the joint offsets of {robot.path.name})", scene=s.name, field="target.position")
        for where, obj in [("target", t)] + [(f"obstacles[{i}]", o) for i, o in enumerate(s.obstacles)]:
            for link, shape in fixed:
                if shapes_overlap(obj, shape):
                    raise SceneError(source, f"overlaps the robot's fixed link '{link}'", scene=s.name, field=where)


# ---------------------------------------------------------------------------------- parsing
class _Reader:
    """Checks values of a scene file or set config, raising :class:`SceneError` on the first
    problem with the source, scene and field in the message."""

    def __init__(self, source, scene: str | None = None):
        self.source = source
        self.scene = scene

    def fail(self, field_name, problem):
        raise SceneError(self.source, problem, scene=self.scene, field=field_name)

    def mapping(self, value, where, allowed, required):
        """Check that ``value`` is a mapping with the ``required`` keys and (unless ``allowed``
        is None) no key outside ``allowed``."""
        if not isinstance(value, Mapping):
            self.fail(where or "(top level)", f"expected a mapping, got {type(value).__name__}")
        prefix = f"{where}." if where else ""
        for key in value if allowed is not None else ():
            if key not in allowed:
                self.fail(f"{prefix}{key}", f"unknown field (expected one of {', '.join(allowed)})")
        for key in required:
            if key not in value:
                self.fail(f"{prefix}{key}", "missing")
        return value

    def number(self, value, where, positive=False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(where, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            self.fail(where, f"non-finite value {value}")
        if positive and value <= 0.0:
            self.fail(where, f"must be > 0, got {value}")
        return value

    def vector(self, value, where, n=3, positive=False) -> tuple:
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != n:
            self.fail(where, f"expected a list of {n} numbers, got {value!r}")
        return tuple(self.number(v, f"{where}[{i}]", positive) for i, v in enumerate(value))

    def integer(self, value, where, minimum=0) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(where, f"expected an integer, got {value!r}")
        if value < minimum:
            self.fail(where, f"must be >= {minimum}, got {value}")
        return int(value)

    def shape(self, value, where) -> Shape:
        if not isinstance(value, Mapping):
            self.fail(where, f"expected a mapping, got {type(value).__name__}")
        if "shape" not in value:
            self.fail(f"{where}.shape", "missing")
        kind = value["shape"]
        if kind not in _SIZE_FIELDS:
            self.fail(f"{where}.shape", f"unknown shape {kind!r} (expected sphere, box or cylinder)")
        fields = _SIZE_FIELDS[kind]
        self.mapping(value, where, ("shape",) + fields + ("position", "rpy"), fields + ("position",))
        if kind == "box":
            size = self.vector(value["size"], f"{where}.size", positive=True)
        else:
            size = tuple(self.number(value[f], f"{where}.{f}", positive=True) for f in fields)
            size = size + (0.0,) * (3 - len(size))
        position = self.vector(value["position"], f"{where}.position")
        rpy = self.vector(value["rpy"], f"{where}.rpy") if "rpy" in value else (0.0, 0.0, 0.0)
        from tric.core.limits import limit

        big_size, big_pos = limit("TRIC_MAX_SIZE_M"), limit("TRIC_MAX_COORDINATE_M")
        for name, vals in ((f"{where}.{fields[0]}" if kind != "box" else f"{where}.size", size),):
            if max(vals) > big_size:
                self.fail(name, f"size {max(vals):g} m is above the limit of {big_size:g} m (TRIC_MAX_SIZE_M)")
        if max(abs(v) for v in position) > big_pos:
            self.fail(f"{where}.position", f"{position} is more than {big_pos:g} m from the robot's base "
                                           "(TRIC_MAX_COORDINATE_M)")
        if max(abs(v) for v in rpy) > 100.0:
            self.fail(f"{where}.rpy", f"angles {rpy} rad: expected values within +-100 rad")
        return Shape(kind, size, position, rpy)

    def box(self, value, where):
        self.mapping(value, where, ("low", "high"), ("low", "high"))
        low = np.array(self.vector(value["low"], f"{where}.low"))
        high = np.array(self.vector(value["high"], f"{where}.high"))
        if np.any(high < low):
            self.fail(where, f"high {tuple(high)} is below low {tuple(low)}")
        return low, high


def parse_scenes(data, source="<scenes>") -> list[Scene]:
    """Scenes from the parsed scene file format (a mapping with key ``scenes``).

    Raises
    ------
    SceneError
        On the first problem (see the module docstring for the checks).
    """
    top = _Reader(source)
    top.mapping(data, "", ("scenes",), ("scenes",))
    items = data["scenes"]
    if isinstance(items, (str, bytes)) or not isinstance(items, Sequence) or not items:
        top.fail("scenes", "expected a non-empty list of scenes")
    from tric.core.limits import limit

    if len(items) > limit("TRIC_MAX_SCENES"):
        top.fail("scenes", f"{len(items)} scenes, above the limit of {limit('TRIC_MAX_SCENES')} "
                           "(set TRIC_MAX_SCENES to allow more)")
    scenes, names = [], {}
    for index, item in enumerate(items):
        label = item.get("name") if isinstance(item, Mapping) and isinstance(item.get("name"), str) else f"#{index}"
        r = _Reader(source, label)
        r.mapping(item, "", ("name", "target", "obstacles"), ("name", "target"))
        if not isinstance(item["name"], str) or not item["name"]:
            r.fail("name", f"expected a non-empty string, got {item['name']!r}")
        if label in names:
            r.fail("name", f"duplicate of scene #{names[label]}")
        names[label] = index
        target = r.shape(item["target"], "target")
        obstacles = item.get("obstacles")
        obstacles = [] if obstacles is None else obstacles
        if isinstance(obstacles, (str, bytes)) or not isinstance(obstacles, Sequence):
            r.fail("obstacles", "expected a list")
        if len(obstacles) > limit("TRIC_MAX_OBSTACLES"):
            r.fail("obstacles", f"{len(obstacles)} obstacles, above the limit of {limit('TRIC_MAX_OBSTACLES')} "
                                "per scene (set TRIC_MAX_OBSTACLES to allow more)")
        scene = Scene(label, target, tuple(r.shape(o, f"obstacles[{i}]") for i, o in enumerate(obstacles)))
        check_scene(scene, source)
        scenes.append(scene)
    return scenes


def load_scene_file(path) -> list[Scene]:
    """Read a scene file (format in the module docstring).

    Raises
    ------
    SceneError
        Naming the file, the scene and the field, for anything it cannot use.
    """
    import yaml

    from tric.core.limits import check_file_size, safe_yaml_load

    def fail(problem):
        raise SceneError(path, problem)

    try:
        if not Path(path).is_file():
            fail("cannot read: " + ("no such file" if not Path(path).exists() else "not a regular file"))
        check_file_size(path, "TRIC_MAX_SCENE_FILE_MB", fail)  # before reading (tric.core.limits)
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as exc:
        raise SceneError(path, f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise SceneError(path, f"not a UTF-8 text file (byte {exc.start}): a scene file is YAML text") from None
    try:
        data = safe_yaml_load(text, fail)
    except yaml.YAMLError as exc:
        raise SceneError(path, f"not valid YAML: {' '.join(str(exc).split())}") from None
    return parse_scenes(data, path)


def save_scene_file(scenes: Sequence[Scene], path) -> None:
    """Write scenes in the scene file format; :func:`load_scene_file` reads back equal scenes."""
    import yaml

    names = [s.name for s in scenes]
    if len(set(names)) != len(names):
        raise SceneError(path, "scene names are not unique", field="scenes")
    for s in scenes:
        check_scene(s, path)
    text = yaml.safe_dump({"scenes": [s.to_dict() for s in scenes]}, sort_keys=False, default_flow_style=None)
    Path(path).write_text(text)


# ---------------------------------------------------------------------------------- scene sets
def _normal(rng: np.random.Generator, shape) -> np.ndarray:
    """Standard normal draws by Box-Muller from ``rng.random`` (stable across NumPy versions)."""
    u = rng.random(tuple(shape) + (2,))
    return np.sqrt(-2.0 * np.log1p(-u[..., 0])) * np.cos(2.0 * math.pi * u[..., 1])


def grid_points(low, high) -> np.ndarray:
    """(27, 3) points of the 3 x 3 x 3 grid over a box, row ``9 i + 3 j + k`` = (x_i, y_j, z_k)."""
    axes = [np.linspace(lo, hi, 3) for lo, hi in zip(low, high)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(27, 3)


def grid_indices(n: int) -> list[int]:
    """Indices into the 27 grid scenes of the documented subset of ``n`` = 3, 9 or 27."""
    ijk = [(i, j, k) for i in range(3) for j in range(3) for k in range(3)]
    keep = {3: lambda i, j, k: i == j == k, 9: lambda i, j, k: (i + j + k) % 3 == 0, 27: lambda i, j, k: True}
    if n not in keep:
        raise ValueError(f"grid subsets have N = 3, 9 or 27 scenes, not {n}")
    return [9 * i + 3 * j + k for i, j, k in ijk if keep[n](i, j, k)]


def grid_subset(scenes: Sequence[Scene], n: int) -> list[Scene]:
    """The documented subset of ``n`` = 3, 9 or 27 scenes of the 27-scene ``grid`` set (Fig. 6)."""
    if len(scenes) != 27:
        raise ValueError(f"grid_subset needs the 27 grid scenes, got {len(scenes)}")
    return [scenes[i] for i in grid_indices(n)]


def _spheres(name, positions, radius) -> list[Scene]:
    return [Scene(f"{name}_{k:02d}", Shape.sphere(radius, p)) for k, p in enumerate(positions)]


def _build_grid(cfg, r: _Reader):
    r.mapping(cfg, "", ("name", "kind", "box", "radius"), ("box", "radius"))
    low, high = r.box(cfg["box"], "box")
    radius = r.number(cfg["radius"], "radius", positive=True)
    ijk = [(i, j, k) for i in range(3) for j in range(3) for k in range(3)]
    return [Scene(f"{cfg['name']}_{i}{j}{k}", Shape.sphere(radius, p))
            for (i, j, k), p in zip(ijk, grid_points(low, high))]


_UNIFORM_KEYS = ("box", "radius", "count", "seed")


def _uniform_spheres(cfg, r: _Reader):
    low, high = r.box(cfg["box"], "box")
    radius = r.number(cfg["radius"], "radius", positive=True)
    rng = np.random.default_rng(r.integer(cfg["seed"], "seed"))
    positions = low + (high - low) * rng.random((r.integer(cfg["count"], "count", 1), 3))
    return _spheres(cfg["name"], positions, radius)


def _build_uniform(cfg, r: _Reader):
    r.mapping(cfg, "", ("name", "kind") + _UNIFORM_KEYS, _UNIFORM_KEYS)
    return _uniform_spheres(cfg, r)


def _build_perturbed(cfg, r: _Reader):
    r.mapping(cfg, "", ("name", "kind", "box", "radius", "count", "sigma", "seed"),
              ("box", "radius", "count", "sigma", "seed"))
    low, high = r.box(cfg["box"], "box")
    radius = r.number(cfg["radius"], "radius", positive=True)
    sigma = r.number(cfg["sigma"], "sigma")
    if sigma < 0:
        r.fail("sigma", f"must be >= 0, got {sigma}")
    count = r.integer(cfg["count"], "count", 1)
    rng = np.random.default_rng(r.integer(cfg["seed"], "seed"))
    # grid points first, then offsets: the same points and unit offsets for every sigma
    idx = np.minimum((rng.random(count) * 27).astype(np.int64), 26)
    offsets = _normal(rng, (count, 3))
    return _spheres(cfg["name"], grid_points(low, high)[idx] + sigma * offsets, radius)


CYLINDER_DRAWS = ("uniform", "stratified", "grid")
"""How a cylinder set draws its ``count`` angles in ``[low, high]`` (key ``draw``, default ``uniform``)."""


def _build_cylinder(cfg, r: _Reader):
    grid = cfg.get("draw") == "grid"
    seed_needed = not grid or cfg.get("offset") is not None
    r.mapping(cfg, "", ("name", "kind", "position", "radius", "length", "angle", "count", "seed", "offset", "draw"),
              ("position", "radius", "length", "angle", "count") + (("seed",) if seed_needed else ()))
    position = r.vector(cfg["position"], "position")
    radius = r.number(cfg["radius"], "radius", positive=True)
    length = r.number(cfg["length"], "length", positive=True)
    r.mapping(cfg["angle"], "angle", ("low", "high"), ("low", "high"))
    lo, hi = r.number(cfg["angle"]["low"], "angle.low"), r.number(cfg["angle"]["high"], "angle.high")
    count = r.integer(cfg["count"], "count", 1)
    draw = cfg.get("draw", "uniform")
    if draw not in CYLINDER_DRAWS:
        r.fail("draw", f"expected one of {', '.join(map(repr, CYLINDER_DRAWS))}, got {draw!r}")
    rng = np.random.default_rng(r.integer(cfg["seed"], "seed")) if seed_needed else None
    if draw == "grid":  # `count` evenly spaced angles, both ends included (the seed only draws an offset)
        u = np.linspace(0.0, 1.0, count) if count > 1 else np.full(1, 0.5)
    else:
        u = rng.random(count)
        if draw == "stratified":  # angle k uniform in the k-th of `count` equal bins of [low, high]
            u = (np.arange(count) + u) / count
    angles = lo + (hi - lo) * u
    positions = np.tile(np.asarray(position, dtype=float), (count, 1))
    if cfg.get("offset") is not None:  # moved horizontally by a distance uniform in [low, high], direction uniform
        r.mapping(cfg["offset"], "offset", ("low", "high"), ("low", "high"))
        dlo, dhi = r.number(cfg["offset"]["low"], "offset.low"), r.number(cfg["offset"]["high"], "offset.high")
        if not 0.0 <= dlo <= dhi:
            r.fail("offset", f"need 0 <= low <= high, got {dlo}, {dhi}")
        dist, phi = dlo + (dhi - dlo) * rng.random(count), 2 * math.pi * rng.random(count)
        positions[:, 0] += dist * np.cos(phi)
        positions[:, 1] += dist * np.sin(phi)
    return [Scene(f"{cfg['name']}_{k:02d}", Shape.cylinder(radius, length, tuple(float(v) for v in p), (0.0, float(a), 0.0)))
            for k, (a, p) in enumerate(zip(angles, positions))]


_OBSTACLE_KEYS = ("size", "approach_from", "fraction", "side")


def _build_obstacle(cfg, r: _Reader):
    r.mapping(cfg, "", ("name", "kind", "obstacle", "targets") + _UNIFORM_KEYS,
              ("obstacle", "box", "radius") + (() if cfg.get("targets") == "grid" else ("count", "seed")))
    ob = r.mapping(cfg["obstacle"], "obstacle", _OBSTACLE_KEYS, _OBSTACLE_KEYS)
    size = r.vector(ob["size"], "obstacle.size", positive=True)
    start = np.asarray(r.vector(ob["approach_from"], "obstacle.approach_from"))
    frac = r.number(ob["fraction"], "obstacle.fraction")
    if not 0.0 < frac < 1.0:
        r.fail("obstacle.fraction", f"must be between 0 and 1, got {frac}")
    side = r.number(ob["side"], "obstacle.side")
    targets = cfg.get("targets", "uniform")
    if targets not in ("uniform", "grid"):
        r.fail("targets", f"must be 'uniform' or 'grid', got {targets!r}")
    spheres = _build_grid({k: cfg[k] for k in ("name", "box", "radius")}, r) if targets == "grid" else _uniform_spheres(cfg, r)
    scenes = []
    for s in spheres:
        c = np.asarray(s.target.position)
        d = start - c
        lateral = np.cross(d, [0.0, 0.0, 1.0])
        lateral = lateral / max(np.linalg.norm(lateral), 1e-12)
        yaw = math.atan2(d[1], d[0])  # box edges along and across the approach
        centre = c + frac * d + side * lateral
        scenes.append(Scene(s.name, s.target, (Shape.box(size, centre, (0.0, 0.0, yaw)),)))
    return scenes


def _build_file(cfg, r: _Reader):
    r.mapping(cfg, "", ("name", "kind", "path"), ("path",))
    if not isinstance(cfg["path"], (str, Path)):
        r.fail("path", f"expected a file path, got {cfg['path']!r}")
    return load_scene_file(cfg["path"])


def _build_list(cfg, r: _Reader):
    r.mapping(cfg, "", ("name", "kind", "scenes"), ("scenes",))
    return parse_scenes({"scenes": cfg["scenes"]}, r.source)


_BUILDERS = {"grid": _build_grid, "uniform": _build_uniform, "perturbed": _build_perturbed,
             "cylinder": _build_cylinder, "obstacle": _build_obstacle, "file": _build_file, "list": _build_list}


def available_scene_sets(conf_dir=None) -> list[str]:
    """Names of the built-in scene sets (the files in ``conf/scene``)."""
    return sorted(p.stem for p in Path(conf_dir or SCENE_CONF_DIR).glob("*.yaml"))


def load_scene_set(name_or_cfg, conf_dir=None) -> list[Scene]:
    """Build the scenes of a scene set.

    Parameters
    ----------
    name_or_cfg : str or mapping
        The name of a built-in set (``conf_dir/<name>.yaml``) or its config (a dict or an
        OmegaConf ``DictConfig``, e.g. ``cfg.scene``): ``name``, ``kind`` and the parameters of
        that kind (module docstring).
    conf_dir : str or Path, optional
        Where the built-in set files are (default :data:`SCENE_CONF_DIR`).

    Returns
    -------
    list of Scene
        Every scene checked with :func:`check_scene`.

    Raises
    ------
    SceneError
        For an unknown set, a bad config (naming the set and the field) or a bad scene.
    """
    if isinstance(name_or_cfg, str):
        import yaml

        path = Path(conf_dir or SCENE_CONF_DIR) / f"{name_or_cfg}.yaml"
        if not path.is_file():
            raise SceneError(path, f"no built-in scene set {name_or_cfg!r} "
                                   f"(available: {', '.join(available_scene_sets(conf_dir))})")
        cfg, source = yaml.safe_load(path.read_text()), path
    else:
        from omegaconf import DictConfig, OmegaConf
        from omegaconf.errors import MissingMandatoryValue

        cfg = name_or_cfg
        if isinstance(cfg, DictConfig):
            try:
                cfg = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
            except MissingMandatoryValue as exc:
                raise SceneError(f"scene set '{name_or_cfg.get('name', '?')}'", "missing (give it as an override)",
                                 field=str(exc.full_key)) from None
        source = f"scene set '{cfg.get('name', '?')}'" if isinstance(cfg, Mapping) else "scene set"
    r = _Reader(source)
    r.mapping(cfg, "", None, ("name", "kind"))  # the builder checks the keys of its kind
    if not isinstance(cfg["name"], str) or not cfg["name"]:
        r.fail("name", f"expected a non-empty string, got {cfg['name']!r}")
    if cfg["kind"] not in _BUILDERS:
        r.fail("kind", f"unknown kind {cfg['kind']!r} (expected one of {', '.join(_BUILDERS)})")
    scenes = _BUILDERS[cfg["kind"]](cfg, r)
    if cfg["kind"] not in ("file", "list"):  # files and lists are checked as they are read
        for s in scenes:
            check_scene(s, source)
    return scenes


# ---------------------------------------------------------------------------------- batching
@dataclass(frozen=True)
class SceneBatch:
    """Scenes as padded tensors (layout in the module docstring).

    Attributes
    ----------
    names : tuple of str
        (B,) scene names.
    target_code : (B,) int64 tensor
    target_pose : (B, 4, 4) tensor
    target_size : (B, 3) tensor
    obstacle_code : (B, O) int64 tensor
        ``PAD`` where ``obstacle_valid`` is False.
    obstacle_pose : (B, O, 4, 4) tensor
        Identity where padded.
    obstacle_size : (B, O, 3) tensor
        Zero where padded.
    obstacle_valid : (B, O) bool tensor
    """

    names: tuple
    target_code: torch.Tensor
    target_pose: torch.Tensor
    target_size: torch.Tensor
    obstacle_code: torch.Tensor
    obstacle_pose: torch.Tensor
    obstacle_size: torch.Tensor
    obstacle_valid: torch.Tensor

    _TENSORS = ("target_code", "target_pose", "target_size",
                "obstacle_code", "obstacle_pose", "obstacle_size", "obstacle_valid")

    def __len__(self) -> int:
        return len(self.names)

    @property
    def n_obstacles(self) -> int:
        """O, the padded number of obstacles per scene."""
        return self.obstacle_code.shape[1]

    def __getitem__(self, idx) -> "SceneBatch":
        """The scenes at ``idx`` (an int, slice, index list/tensor or boolean mask) as a batch."""
        sel = torch.arange(len(self))[idx].reshape(-1)
        return SceneBatch(tuple(self.names[i] for i in sel.tolist()),
                          *(getattr(self, t)[sel.to(getattr(self, t).device)] for t in self._TENSORS))

    def to(self, device=None, dtype=None) -> "SceneBatch":
        """Move to ``device`` and cast the pose and size tensors to ``dtype``."""
        def move(name):
            t = getattr(self, name)
            floating = name.endswith(("pose", "size"))
            return t.to(device=device, dtype=dtype if floating else None)

        return SceneBatch(self.names, *(move(t) for t in self._TENSORS))


def batch(scenes: Sequence[Scene], dtype=torch.float64, device=None, n_obstacles: int | None = None) -> SceneBatch:
    """Pad scenes into a :class:`SceneBatch`.

    Parameters
    ----------
    scenes : sequence of Scene
        B scenes.
    dtype : torch.dtype
        Of the pose and size tensors.
    device : torch.device or str, optional
    n_obstacles : int, optional
        Pad to this many obstacles (at least the largest count among the scenes).

    Returns
    -------
    SceneBatch
    """
    B = len(scenes)
    O = max((len(s.obstacles) for s in scenes), default=0)
    if n_obstacles is not None:
        if n_obstacles < O:
            raise ValueError(f"n_obstacles={n_obstacles} is below the largest obstacle count {O}")
        O = n_obstacles
    t_code = np.array([s.target.code for s in scenes], dtype=np.int64)
    t_pose = np.array([s.target.pose for s in scenes]).reshape(B, 4, 4)
    t_size = np.array([s.target.size for s in scenes]).reshape(B, 3)
    o_code = np.full((B, O), PAD, dtype=np.int64)
    o_pose = np.tile(np.eye(4), (B, O, 1, 1))
    o_size = np.zeros((B, O, 3))
    o_valid = np.zeros((B, O), dtype=bool)
    for b, s in enumerate(scenes):
        for o, ob in enumerate(s.obstacles):
            o_code[b, o], o_pose[b, o], o_size[b, o], o_valid[b, o] = ob.code, ob.pose, ob.size, True

    def f(a):
        return torch.as_tensor(a, dtype=dtype, device=device)

    def i(a, kind=torch.int64):
        return torch.as_tensor(a, dtype=kind, device=device)

    return SceneBatch(tuple(s.name for s in scenes), i(t_code), f(t_pose), f(t_size),
                      i(o_code), f(o_pose), f(o_size), i(o_valid, torch.bool))
