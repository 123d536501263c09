"""Pictures of robot postures in their scenes: grasps, motions, TensorBoard images, and the
final grasps as a glTF scene (:func:`grasp_scene`, :func:`save_glb`).

Everything draws on plain :class:`matplotlib.figure.Figure` objects (no pyplot state, Agg
canvas), so it runs headless and leaves no open figures behind.

What is drawn
-------------
* the robot: every ``<collision>`` primitive of the URDF (:attr:`tric.core.robot.Robot.collision_primitives`),
  meshed with :mod:`trimesh` (cylinders with ``sections`` = 16 sides, boxes), moved to its
  link's world pose and flat-shaded with a light from above the camera; arm links grey, the
  hand (the palm's link and the links below it) dark, each finger tinted with its fingertip's colour;
* the target object in red, obstacles in translucent blue with dark edges, the table top (z = 0) as a
  translucent square of 0.1 m tiles around the workspace;
* optionally the landmark frames (Sec. 4.1) as dots, coloured by their role in the robot
  description: fingertips (large; the first orange, the second green, the third blue, then
  :data:`TIP_COLORS` on), lower digits (small, their fingertip's colour), the palm centre (black).

The projection is orthographic with equal scale on the three axes. Faces that look away from
the camera are dropped (the meshes are closed and convex), and all faces of one picture go
into one :class:`~mpl_toolkits.mplot3d.art3d.Poly3DCollection`, so matplotlib's painter's
sort sees them together. The table is drawn beneath everything, paths on top; landmark dots
are drawn on top too, faded where an opaque face hides them (:func:`occluded`).

Views
-----
``"overview"``: the whole arm, the objects and the table, seen from the front left
(elevation 22, azimuth -58 degrees).
``"close-up"``: a cube of ``closeup_size`` (0.25 m, more for a large target) around the
target, seen from the side of the hand: along ``y - 0.5 x + 0.3 z`` of the palm frame (y runs
across the thumb / finger line, x towards the two fingers, z is the approach axis), so the
thumb and the two fingers lie on either side of the object; mirrored in y when that would look
from below, elevation kept within 12..75 degrees.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tric.core.scenes import BOX, CYLINDER, SPHERE, Scene, SceneBatch

VIEWS = ("overview", "close-up")

ARM_COLOR = (0.70, 0.72, 0.76)
HAND_COLOR = (0.36, 0.38, 0.44)
TARGET_COLOR = (0.84, 0.15, 0.16)
OBSTACLE_COLOR = (0.16, 0.40, 0.78)
OBSTACLE_ALPHA = 0.7
"""Obstacles: a saturated blue, 70 % opaque (the arm behind stays visible), with dark edges."""
OBSTACLE_EDGE = (0.05, 0.15, 0.40, 0.9)
SUCCESS_COLOR, FAILURE_COLOR = "#1a7f37", "#c62828"
TABLE_COLOR = (0.80, 0.72, 0.58)
TABLE_ALPHA = 0.35
TIP_COLORS = ("#ff7f0e", "#2ca02c", "#1f77b4", "#d62728", "#9467bd", "#8c564b")
"""Colour of fingertip k (and of its lower digit and finger links), cycled beyond six."""
PALM_LANDMARK_COLOR = "#000000"


def landmark_color(robot, name: str) -> str:
    """The colour of a landmark by its role (:meth:`tric.core.description.RobotDescription.landmark_role`)."""
    role, k = robot.description.landmark_role(name)
    return PALM_LANDMARK_COLOR if role == "palm" else TIP_COLORS[k % len(TIP_COLORS)]


def landmark_size(robot, name: str) -> int:
    """Dot size of a landmark by its role: fingertips large, lower digits small."""
    return {"tip": 18, "digit": 9, "palm": 12}[robot.description.landmark_role(name)[0]]
PATH_COLOR = "#7b2cbf"
CYLINDER_SECTIONS = 16
SPHERE_SUBDIVISIONS = 2
TABLE_TILE = 0.1

_AMBIENT, _DIFFUSE = 0.35, 0.65


# ---------------------------------------------------------------------------------- meshes
def _primitive_mesh(code: int, size) -> "object":
    """A trimesh of one primitive in its own frame (size row as in :mod:`tric.core.scenes`)."""
    import trimesh

    s = [float(v) for v in size]
    if code == SPHERE:
        return trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=s[0])
    if code == BOX:
        return trimesh.creation.box(extents=s[:3])
    if code == CYLINDER:
        return trimesh.creation.cylinder(radius=s[0], height=s[1], sections=CYLINDER_SECTIONS)
    raise ValueError(f"unknown shape code {code}")


def _triangles(mesh, pose=None) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (F, 3, 3) and unit face normals (F, 3) of ``mesh``, moved by ``pose`` (4, 4)."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    nrm = np.asarray(mesh.face_normals, dtype=np.float64)
    if pose is not None:
        pose = np.asarray(pose, dtype=np.float64)
        tri = tri @ pose[:3, :3].T + pose[:3, 3]
        nrm = nrm @ pose[:3, :3].T
    return tri, nrm


@dataclass(frozen=True)
class _RobotMesh:
    """The robot's primitives in their link frames, stacked: faces of link ``links[face_link[f]]``."""

    links: tuple
    tri: np.ndarray        # (F, 3, 3) in the link frame
    normal: np.ndarray     # (F, 3) in the link frame
    face_link: np.ndarray  # (F,) index into links
    color: np.ndarray      # (F, 3) RGB


def _ancestors(robot, frame: str) -> list:
    """``frame`` and the links above it up to the root."""
    out = [frame]
    while out[-1] in robot.parent_link:
        out.append(robot.parent_link[out[-1]])
    return out


def _link_color(robot, link: str) -> tuple:
    """Arm grey, hand (the palm's link and below) dark; a link above exactly one fingertip
    (that finger's links) tinted with the fingertip's colour."""
    from matplotlib.colors import to_rgb

    desc = robot.description
    palm_link = robot.parent_link.get(desc.palm, desc.palm)
    if palm_link not in _ancestors(robot, link):
        return ARM_COLOR
    above = [k for k, tip in enumerate(desc.tips) if link in _ancestors(robot, tip)[1:]]
    if len(above) == 1:
        return tuple(0.75 * np.asarray(HAND_COLOR) + 0.25 * np.asarray(to_rgb(TIP_COLORS[above[0] % len(TIP_COLORS)])))
    return HAND_COLOR


_ROBOT_MESHES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_SHAPE_CODE = {"sphere": SPHERE, "box": BOX, "cylinder": CYLINDER}


def _robot_mesh(robot) -> _RobotMesh:
    """Meshes of ``robot.collision_primitives`` (built once per robot)."""
    cached = _ROBOT_MESHES.get(robot)
    if cached is not None:
        return cached
    links, tris, nrms, idx, cols = [], [], [], [], []
    for prim in robot.collision_primitives:
        if prim.link not in links:
            links.append(prim.link)
        size = tuple(prim.size) + (0.0,) * (3 - len(prim.size))
        tri, nrm = _triangles(_primitive_mesh(_SHAPE_CODE[prim.shape], size), prim.origin)
        tris.append(tri)
        nrms.append(nrm)
        idx.append(np.full(len(tri), links.index(prim.link)))
        color = _link_color(robot, prim.link)
        cols.append(np.tile(color, (len(tri), 1)))
    if not tris:
        raise ValueError(f"robot {robot.name} has no collision primitives to draw")
    mesh = _RobotMesh(tuple(links), np.concatenate(tris), np.concatenate(nrms), np.concatenate(idx),
                      np.concatenate(cols))
    _ROBOT_MESHES[robot] = mesh
    return mesh


def _as_q(q, dof: int) -> torch.Tensor:
    q = torch.as_tensor(q).detach().to("cpu", torch.float64)
    if q.shape[-1] != dof or q.dim() not in (1, 2):
        raise ValueError(f"q must have shape ({dof},) or (K, {dof}), got {tuple(q.shape)}")
    return q.reshape(-1, dof)


def robot_triangles(robot, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World triangles of the robot's primitives for a batch of postures.

    Parameters
    ----------
    robot : Robot
    q : (K, 14) or (14,) tensor or array

    Returns
    -------
    tri : (K, F, 3, 3) ndarray
        Triangle corners (m).
    normal : (K, F, 3) ndarray
        Outward unit face normals.
    color : (F, 3) ndarray
        Base RGB of every face.
    """
    mesh = _robot_mesh(robot)
    T = robot.link_poses(_as_q(q, robot.dof), list(mesh.links)).numpy()  # (K, L, 4, 4)
    Tf = T[:, mesh.face_link]                                              # (K, F, 4, 4)
    R, t = Tf[..., :3, :3], Tf[..., :3, 3]
    tri = np.einsum("kfij,fvj->kfvi", R, mesh.tri) + t[:, :, None]
    normal = np.einsum("kfij,fj->kfi", R, mesh.normal)
    return tri, normal, mesh.color


# ---------------------------------------------------------------------------------- scenes
@dataclass(frozen=True)
class _Objects:
    """One scene as plain arrays: ``(code, pose (4, 4), size (3,))`` per object."""

    name: str
    target: tuple
    obstacles: tuple


def _scene_list(scenes) -> list[_Objects]:
    """Scenes (a Scene, a sequence of Scene, or a SceneBatch) as :class:`_Objects`."""
    if isinstance(scenes, (Scene, _Objects)):
        scenes = [scenes]
    if isinstance(scenes, SceneBatch):
        out = []
        tc, tp, ts = scenes.target_code.cpu().numpy(), scenes.target_pose.cpu().double().numpy(), \
            scenes.target_size.cpu().double().numpy()
        oc, op, os_, ov = scenes.obstacle_code.cpu().numpy(), scenes.obstacle_pose.cpu().double().numpy(), \
            scenes.obstacle_size.cpu().double().numpy(), scenes.obstacle_valid.cpu().numpy()
        for b, name in enumerate(scenes.names):
            obs = tuple((int(oc[b, o]), op[b, o], os_[b, o]) for o in range(oc.shape[1]) if ov[b, o])
            out.append(_Objects(str(name), (int(tc[b]), tp[b], ts[b]), obs))
        return out
    out = []
    for s in scenes:
        if isinstance(s, _Objects):
            out.append(s)
            continue
        if not isinstance(s, Scene):
            raise TypeError(f"expected Scene objects or a SceneBatch, got {type(s).__name__}")
        out.append(_Objects(s.name, (s.target.code, s.target.pose, np.asarray(s.target.size)),
                            tuple((o.code, o.pose, np.asarray(o.size)) for o in s.obstacles)))
    return out


def _one_scene(scene) -> _Objects:
    objs = _scene_list(scene)
    if len(objs) != 1:
        raise ValueError(f"expected one scene, got {len(objs)}")
    return objs[0]


def _bounding_radius(obj) -> float:
    """Radius of the smallest sphere about the object's centre that holds it."""
    code, _, size = obj
    s = [float(v) for v in size]
    if code == SPHERE:
        return s[0]
    if code == BOX:
        return 0.5 * math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2)
    return math.hypot(s[0], 0.5 * s[1])


def _object_triangles(obj) -> tuple[np.ndarray, np.ndarray]:
    code, pose, size = obj
    return _triangles(_primitive_mesh(code, size), pose)


# ---------------------------------------------------------------------------------- drawing
def view_direction(elev: float, azim: float) -> np.ndarray:
    """(3,) unit vector from the scene towards matplotlib's camera at ``elev``, ``azim`` (degrees)."""
    e, a = math.radians(elev), math.radians(azim)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])


def _light(eye: np.ndarray) -> np.ndarray:
    """Key light: from the camera, raised towards the world's up direction."""
    ell = eye + np.array([0.0, 0.0, 0.8])
    return ell / np.linalg.norm(ell)


def _shade(rgb: np.ndarray, normal: np.ndarray, light: np.ndarray) -> np.ndarray:
    lam = np.clip(normal @ light, 0.0, 1.0)
    return np.clip(rgb * (_AMBIENT + _DIFFUSE * lam)[:, None], 0.0, 1.0)


def _closeup_angles(robot, q: torch.Tensor) -> tuple[float, float]:
    """Camera angles (elev, azim) of the close-up: from the side of the hand (module docstring)."""
    T = robot.link_poses(q[-1:], [robot.description.palm])[0, 0].numpy()
    x, y, z = T[:3, 0], T[:3, 1], T[:3, 2]
    v = y - 0.5 * x + 0.3 * z
    if v[2] < 0:  # look from above the table: mirror across the palm's x-z plane
        v = -y - 0.5 * x + 0.3 * z
    v = v / np.linalg.norm(v)
    elev = math.degrees(math.asin(float(np.clip(v[2], -1.0, 1.0))))
    azim = math.degrees(math.atan2(v[1], v[0]))
    return float(np.clip(elev, 12.0, 75.0)), azim


def occluded(points: np.ndarray, eye: np.ndarray, tri: np.ndarray, eps: float = 1e-3) -> np.ndarray:
    """Which points a triangle hides from an orthographic camera (Moller-Trumbore ray test).

    Parameters
    ----------
    points : (P, 3) ndarray
    eye : (3,) ndarray
        Unit direction from the scene towards the camera.
    tri : (F, 3, 3) ndarray
        Opaque triangles.
    eps : float
        Hits closer than this to the point (m) do not count (the point may lie on a surface).

    Returns
    -------
    (P,) bool ndarray
    """
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]                 # (F, 3)
    h = np.cross(eye, e2)                                                 # (F, 3)
    det = (e1 * h).sum(-1)                                                # (F,)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = points[:, None] - tri[None, :, 0]                                 # (P, F, 3)
    u = (s * h).sum(-1) * inv
    qv = np.cross(s, e1)                                                  # (P, F, 3)
    v = (qv @ eye) * inv
    t = (qv * e2).sum(-1) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > eps)
    return hit.any(-1)


def _tile_edges(a: float, b: float) -> np.ndarray:
    """a, the multiples of TABLE_TILE strictly between a and b, and b."""
    inner = np.arange(math.floor(a / TABLE_TILE), math.ceil(b / TABLE_TILE) + 1) * TABLE_TILE
    return np.concatenate([[a], inner[(inner > a + 1e-9) & (inner < b - 1e-9)], [b]])


def _table_tiles(xlim, ylim) -> np.ndarray:
    """(N, 4, 3) quads at z = 0 covering [xlim] x [ylim], cut on the TABLE_TILE grid."""
    xs, ys = _tile_edges(*xlim), _tile_edges(*ylim)
    x0, y0 = np.meshgrid(xs[:-1], ys[:-1], indexing="ij")
    x1, y1 = np.meshgrid(xs[1:], ys[1:], indexing="ij")
    z = np.zeros_like(x0)
    quads = np.stack([np.stack([x0, y0, z], -1), np.stack([x1, y0, z], -1),
                      np.stack([x1, y1, z], -1), np.stack([x0, y1, z], -1)], -2)
    return quads.reshape(-1, 4, 3)


def render_scene(ax, robot, q, scene, view: str = "overview", landmarks: bool = False, title: str | None = None,
                 elev: float | None = None, azim: float | None = None, closeup_size: float = 0.25,
                 ghosts=None, ghost_alpha: float = 0.22, path_points=None, table: bool = True):
    """Draw one posture of the robot with its scene into a 3D axes.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D
        An empty axes (``fig.add_subplot(projection="3d")``).
    robot : Robot
    q : (14,) tensor or array
        The posture drawn opaque.
    scene : Scene or SceneBatch
        One scene (a batch must hold exactly one).
    view : {"overview", "close-up"}
        The whole arm, or a cube of ``closeup_size`` around the target seen from the hand's side.
    landmarks : bool
        Mark the landmark frames (``robot.landmarks``) of ``q`` with dots.
    title : str, optional
    elev, azim : float, optional
        Camera angles in degrees (default: the view's own; the close-up's follow the palm).
    closeup_size : float
        Edge of the close-up cube (m); widened to the target's bounding sphere plus 5 cm
        all round where that is larger (a 30 cm cylinder gets a 42 cm cube).
    ghosts : (K, 14) tensor or array, optional
        Further postures drawn translucent (``ghost_alpha``), e.g. along a motion.
    path_points : (P, 3) array, optional
        A polyline drawn on top (e.g. the palm-centre path).
    table : bool
        Draw the table top (in the close-up only where the cube reaches z = 0).

    Returns
    -------
    ax
    """
    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    q = _as_q(q, robot.dof)
    if q.shape[0] != 1:
        raise ValueError(f"render_scene draws one posture q (14,), got {tuple(q.shape)}; pass others as ghosts")
    obj = _one_scene(scene)
    if view == "close-up":
        e0, a0 = _closeup_angles(robot, q)
    else:
        e0, a0 = 22.0, -58.0
    elev = e0 if elev is None else float(elev)
    azim = a0 if azim is None else float(azim)
    eye = view_direction(elev, azim)
    light = _light(eye)

    # every face of the picture: (tri (F,3,3), normal (F,3), rgb (F,3), alpha[, edge rgba])
    parts = []
    tri, nrm, rgb = robot_triangles(robot, q)
    parts.append((tri[0], nrm[0], rgb, 1.0))
    if ghosts is not None:
        g = _as_q(ghosts, robot.dof)
        if g.shape[0]:
            gt, gn, _ = robot_triangles(robot, g)
            for k in range(g.shape[0]):
                parts.append((gt[k], gn[k], rgb, ghost_alpha))
    t_tri, t_nrm = _object_triangles(obj.target)
    parts.append((t_tri, t_nrm, np.tile(TARGET_COLOR, (len(t_tri), 1)), 1.0))
    for o in obj.obstacles:
        o_tri, o_nrm = _object_triangles(o)
        parts.append((o_tri, o_nrm, np.tile(OBSTACLE_COLOR, (len(o_tri), 1)), OBSTACLE_ALPHA, OBSTACLE_EDGE))

    # limits
    centre = np.asarray(obj.target[1])[:3, 3]
    if view == "close-up":
        half = max(0.5 * closeup_size, _bounding_radius(obj.target) + 0.05)
        lo, hi = centre - half, centre + half
        table_xy = (lo[0], hi[0]), (lo[1], hi[1])
        show_table = table and lo[2] <= 0.0 <= hi[2]
    else:
        pts = np.concatenate([p[0].reshape(-1, 3) for p in parts])
        if path_points is not None:
            pts = np.concatenate([pts, np.asarray(path_points, dtype=np.float64).reshape(-1, 3)])
        lo, hi = pts.min(0), pts.max(0)
        lo_xy = np.floor((lo[:2] - 0.1) / TABLE_TILE) * TABLE_TILE
        hi_xy = np.ceil((hi[:2] + 0.1) / TABLE_TILE) * TABLE_TILE
        table_xy = (lo_xy[0], hi_xy[0]), (lo_xy[1], hi_xy[1])
        lo = np.array([lo_xy[0], lo_xy[1], min(lo[2], 0.0)])
        hi = np.array([hi_xy[0], hi_xy[1], max(hi[2], 0.0)])
        show_table = table

    # cull faces looking away, shade, one collection for the painter's sort
    verts, face_rgba, edge_rgba = [], [], []
    obstacle_edges, clipped = [], []
    for tri_k, nrm_k, rgb_k, alpha, *edge in parts:
        if edge:  # obstacles: every edge drawn (the back ones too), so that the box reads as a box
            segs = _outline_segments(tri_k)
            if view == "close-up":  # an obstacle reaching out of the cube is cut at its faces
                segs = np.array([c for c in (_clip_polygon(sg, lo, hi) for sg in segs) if len(c) == 2]).reshape(-1, 2, 3)
                front = nrm_k @ eye > 1e-9
                for t, c in zip(tri_k[front], _shade(rgb_k[front], nrm_k[front], light)):
                    poly = _clip_polygon(t, lo, hi)
                    if len(poly) >= 3:
                        clipped.append((poly, (*c, alpha)))
            obstacle_edges.append((segs, edge[0]))
            if view == "close-up":
                continue
        front = nrm_k @ eye > 1e-9
        if view == "close-up":  # faces wholly outside the cube only cost time
            inside = ((tri_k >= lo - 0.05) & (tri_k <= hi + 0.05)).all(-1).any(-1)
            front &= inside
        if not front.any():
            continue
        shaded = _shade(rgb_k[front], nrm_k[front], light)
        a = np.full((len(shaded), 1), alpha)
        verts.append(tri_k[front])
        face_rgba.append(np.hstack([shaded, a]))
        # opaque faces get an edge of their own colour (hides anti-aliasing seams)
        edge_rgba.append(np.hstack([shaded, a if alpha >= 1.0 else np.zeros_like(a)]))

    from matplotlib.colors import to_rgba
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.computed_zorder = False
    if show_table:
        quads = _table_tiles(*table_xy)
        if len(quads):
            tab = Poly3DCollection(quads, facecolors=(*TABLE_COLOR, TABLE_ALPHA),
                                   edgecolors=(*(0.6 * np.asarray(TABLE_COLOR)), 0.5), linewidths=0.4, zorder=0)
            ax.add_collection3d(tab, autolim=False)
    if verts or clipped:
        polys = list(np.concatenate(verts)) if verts else []
        fc = np.concatenate(face_rgba) if verts else np.zeros((0, 4))
        ec = np.concatenate(edge_rgba) if verts else np.zeros((0, 4))
        if clipped:
            polys += [poly for poly, _ in clipped]
            fc = np.vstack([fc, [rgba for _, rgba in clipped]])
            ec = np.vstack([ec, [(*rgba[:3], 0.0) for _, rgba in clipped]])
        # (N, 4) arrays, not lists of rows: matplotlib takes an RGBA array as it is instead of converting row by row
        coll = Poly3DCollection(polys, facecolors=fc, edgecolors=ec, linewidths=0.35, zorder=1)
        ax.add_collection3d(coll, autolim=False)
    for segs, edge in obstacle_edges:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        ax.add_collection3d(Line3DCollection(segs, colors=[edge], linewidths=0.9, zorder=2), autolim=False)
    if path_points is not None:
        p = np.asarray(path_points, dtype=np.float64).reshape(-1, 3)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=PATH_COLOR, lw=1.3, zorder=3)
        ax.scatter(p[[0, -1], 0], p[[0, -1], 1], p[[0, -1], 2], color=PATH_COLOR, s=[10, 6], marker="o",
                   edgecolors="white", linewidths=0.4, zorder=3, depthshade=False)
    if landmarks:
        names = list(robot.landmarks)
        P = robot.link_poses(q, names)[0, :, :3, 3].numpy()
        opaque = [v for v, f in zip(verts, face_rgba) if f[0, 3] >= 1.0]
        hidden = occluded(P, eye, np.concatenate(opaque)) if opaque else np.zeros(len(P), dtype=bool)
        colors = np.array([to_rgba(landmark_color(robot, n)) for n in names])
        colors[hidden, 3] = 0.45
        sizes = np.array([landmark_size(robot, n) for n in names])
        ax.scatter(P[:, 0], P[:, 1], P[:, 2], c=colors, s=sizes, edgecolors=np.where(hidden[:, None], colors, 1.0),
                   linewidths=0.4, depthshade=False, zorder=4)

    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-6)), zoom=1.25 if view == "overview" else 1.15)
    ax.set_proj_type("ortho")
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=8, pad=0)
    return ax


def _clip_polygon(poly: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``poly`` (P, 3) cut to the box [lo, hi] (Sutherland-Hodgman; a 2-point polygon is a segment)."""
    pts = [np.asarray(p, dtype=np.float64) for p in poly]
    closed = len(pts) > 2
    for axis in range(3):
        for bound, sign in ((lo[axis], 1.0), (hi[axis], -1.0)):
            out = []
            n = len(pts)
            pairs = [(pts[i], pts[(i + 1) % n]) for i in range(n if closed else n - 1)]
            if not pairs:
                return np.zeros((0, 3))
            for a, b in pairs:
                da, db = sign * (a[axis] - bound), sign * (b[axis] - bound)
                if da >= 0:
                    out.append(a)
                if (da >= 0) != (db >= 0):
                    out.append(a + (b - a) * (da / (da - db)))
                if not closed and db >= 0 and (a is pairs[-1][0]):
                    out.append(b)
            pts = out
            if len(pts) < 2:
                return np.zeros((0, 3))
    return np.array(pts)


def _outline_segments(tri: np.ndarray) -> np.ndarray:
    """(S, 2, 3) the edges of a triangle mesh between faces that are not coplanar (a box's 12 edges)."""
    from collections import defaultdict

    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
    faces_of = defaultdict(list)
    key = np.round(tri, 6)
    for f in range(len(tri)):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            e = tuple(sorted((tuple(key[f, a]), tuple(key[f, b]))))
            faces_of[e].append(f)
    segs = [np.array(e) for e, fs in faces_of.items()
            if len(fs) != 2 or abs(float(normals[fs[0]] @ normals[fs[1]])) < 0.999]
    return np.stack(segs) if segs else np.zeros((0, 2, 3))


# ---------------------------------------------------------------------------------- figures
def _new_figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path, dpi) -> None:
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi)


def grasp_figure(robot, qs, scenes, titles: Sequence[str] | None = None, views: Sequence[str] = VIEWS,
                 path=None, errors=None, landmarks: bool = True, ncols: int | None = None,
                 panel_size: float = 2.3, dpi: int = 100, success=None, legend: bool = True):
    """Final postures of a batch of scenes: for each scene an overview and a close-up.

    Parameters
    ----------
    robot : Robot
    qs : (B, 14) tensor or array
        One posture per scene.
    scenes : sequence of Scene, or SceneBatch
        B scenes.
    titles : sequence of str, optional
        One per scene (default: the scene names).
    views : sequence of {"overview", "close-up"}
        The panels of each scene, left to right.
    path : str or Path, optional
        Save a PNG there (at ``dpi``; about 0.4 MB for 15 scenes).
    errors : (B,) array, optional
        Grasp errors, appended to the titles as ``e = 0.123``.
    landmarks : bool
        Landmark dots in the close-ups.
    ncols : int, optional
        Scenes per row (default ``ceil(sqrt(B))``).
    panel_size : float
        Inches per panel.
    dpi : int
    success : (B,) sequence of bool, optional
        Each scene's success (:mod:`tric.runs.evaluation`): "success" (green) or "FAILURE" (red)
        appended to its title, in that colour.
    legend : bool
        A legend under the panels: the fingertip colours and the palm centre,
        target, obstacle.

    Returns
    -------
    matplotlib.figure.Figure
    """
    objs = _scene_list(scenes)
    q = _as_q(qs, robot.dof)
    B = len(objs)
    if q.shape[0] != B:
        raise ValueError(f"{q.shape[0]} postures for {B} scenes")
    if B == 0:
        raise ValueError("no scenes to draw")
    views = tuple(views)
    for v in views:
        if v not in VIEWS:
            raise ValueError(f"views must be among {VIEWS}, got {v!r}")
    names = [o.name for o in objs] if titles is None else [str(t) for t in titles]
    if len(names) != B:
        raise ValueError(f"{len(names)} titles for {B} scenes")
    if errors is not None:
        err = np.asarray(torch.as_tensor(errors).detach().cpu().double()).reshape(-1)
        if len(err) != B:
            raise ValueError(f"{len(err)} errors for {B} scenes")
        names = [f"{n}  e = {e:.3f}" for n, e in zip(names, err)]
    colors = ["black"] * B
    if success is not None:
        ok = [bool(v) for v in (success.tolist() if hasattr(success, "tolist") else success)]
        if len(ok) != B:
            raise ValueError(f"{len(ok)} success flags for {B} scenes")
        names = [f"{n}  {'success' if v else 'FAILURE'}" for n, v in zip(names, ok)]
        colors = [SUCCESS_COLOR if v else FAILURE_COLOR for v in ok]
    nc = ncols or math.ceil(math.sqrt(B))
    nr = math.ceil(B / nc)
    V = len(views)
    strip = 0.42 if legend else 0.0  # inches for the legend row
    fig = _new_figure(nc * V * panel_size, nr * (panel_size + 0.25) + strip)
    ratios = [panel_size + 0.25] * nr + ([strip] if legend else [])
    subs = np.asarray(fig.subfigures(len(ratios), nc, squeeze=False, height_ratios=ratios))[:nr].reshape(-1)
    for b, sub in enumerate(subs):
        if b >= B:
            continue
        sub.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.9, wspace=0.0)
        sub.suptitle(names[b], fontsize=9, y=0.97, color=colors[b])
        for v, view in enumerate(views):
            ax = sub.add_subplot(1, V, v + 1, projection="3d")
            render_scene(ax, robot, q[b], objs[b], view=view,
                         landmarks=landmarks and view == "close-up")
    if legend:
        fig.legend(handles=legend_handles(landmarks, any(o.obstacles for o in objs), robot), loc="lower center",
                   ncols=7, fontsize=8, frameon=False, bbox_to_anchor=(0.5, 0.0))
    _save(fig, path, dpi)
    return fig


def legend_handles(landmarks: bool = True, obstacles: bool = True, robot=None) -> list:
    """Legend entries of the pictures: the fingertip colours (dots), target and obstacle (patches).

    ``robot``: whose fingertips (``None``: the bundled robot's description)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from tric.core.description import default_description

    h = []
    if landmarks:
        tips = (default_description() if robot is None else robot.description).tips
        for k in range(len(tips)):
            h.append(Line2D([], [], ls="none", marker="o", ms=6, color=TIP_COLORS[k % len(TIP_COLORS)],
                            label=f"fingertip {k + 1}"))
        h.append(Line2D([], [], ls="none", marker="o", ms=6, color=PALM_LANDMARK_COLOR, label="palm centre"))
    h.append(Patch(facecolor=TARGET_COLOR, label="target"))
    if obstacles:
        h.append(Patch(facecolor=(*OBSTACLE_COLOR, OBSTACLE_ALPHA), edgecolor=OBSTACLE_EDGE, label="obstacle"))
    return h


def trajectory_figure(robot, q_traj, scene, every: int | None = None, views: Sequence[str] = VIEWS, title=None,
                      path=None, panel_size: float = 3.2, dpi: int = 100, ghost_alpha: float = 0.22):
    """A motion: ghosted postures along it, the final posture opaque and the palm-centre path.

    Parameters
    ----------
    robot : Robot
    q_traj : (T, 14) tensor or array
        The postures of one motion, start first.
    scene : Scene or SceneBatch
        Its scene.
    every : int, optional
        Draw every ``every``-th posture as a ghost (default: about 5 ghosts).
    views : sequence of {"overview", "close-up"}
    title : str, optional
        Figure title (default: the scene name and the number of steps).
    path : str or Path, optional
        Save a PNG there.

    Returns
    -------
    matplotlib.figure.Figure
    """
    q = _as_q(q_traj, robot.dof)
    Tn = q.shape[0]
    obj = _one_scene(scene)
    every = every or max(1, math.ceil((Tn - 1) / 5))
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    ghost_idx = list(range(0, Tn - 1, every))
    palm = robot.link_poses(q, [robot.description.palm])[:, 0, :3, 3].numpy()
    views = tuple(views)
    fig = _new_figure(len(views) * panel_size, panel_size + 0.3)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.9, wspace=0.0)
    fig.suptitle(title if title is not None else f"{obj.name}: {Tn} postures, a ghost every {every}",
                 fontsize=9, y=0.97)
    for v, view in enumerate(views):
        ax = fig.add_subplot(1, len(views), v + 1, projection="3d")
        render_scene(ax, robot, q[-1], obj, view=view, landmarks=view == "close-up",
                     ghosts=q[ghost_idx] if view == "overview" else None, ghost_alpha=ghost_alpha,
                     path_points=palm)
    _save(fig, path, dpi)
    return fig


def _draw(fig) -> np.ndarray:
    """Draw ``fig`` once on an Agg canvas: its (H, W, 4) uint8 RGBA pixels (a view of the canvas)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())


def figure_png(fig) -> tuple[bytes, int, int]:
    """Draw ``fig`` once and encode it: ``(png, height, width)``, ``png`` the bytes ``fig.savefig(path,
    dpi=fig.dpi)`` writes (:func:`figure_to_image`'s encoding). A run's pictures are these bytes, in the PNG
    file beside the event file and, as they are, in TensorBoard (:meth:`tric.runs.tblog.RunLogger.add_pictures`):
    one drawing and one encoding per picture.
    """
    rgba = _draw(fig)
    return _png(rgba, fig.dpi), int(rgba.shape[0]), int(rgba.shape[1])


def _png(rgba: np.ndarray, dpi) -> bytes:
    """Drawn pixels as PNG bytes: what savefig's ``print_png`` writes for the drawn canvas at ``dpi``."""
    import io

    import matplotlib.image as mimage

    buf = io.BytesIO()
    mimage.imsave(buf, rgba, format="png", dpi=dpi)
    return buf.getvalue()


def figure_to_image(fig, png=None) -> np.ndarray:
    """Render a figure to an RGB array for ``SummaryWriter.add_image(..., dataformats="HWC")``.

    The figure is drawn once. With ``png`` the same pixels are written there as a PNG: the bytes
    ``fig.savefig(png, dpi=fig.dpi)`` writes (``tests/test_viz.py``), without drawing the figure
    a second time (drawing is most of the cost of a run's pictures).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    png : path, optional

    Returns
    -------
    (H, W, 3) uint8 ndarray
    """
    rgba = _draw(fig)
    if png is not None:
        Path(png).write_bytes(_png(rgba, fig.dpi))
    return rgba[..., :3].copy()


# ---------------------------------------------------------------------------------- glTF export
def grasp_scene(robot, qs, scenes, spacing: float = 1.5, ncols: int | None = None):
    """The final postures in their scenes as one :class:`trimesh.Scene` (for a ``.glb`` file).

    Scene ``k`` is laid out on a grid in the xy plane, shifted by ``spacing`` (m) per cell, each
    with the robot's collision primitives at ``qs[k]`` (the colours of the pictures), the
    target, the obstacles and a 1.2 x 1.2 m slab under the table top. Node names are
    ``"<scene>/<link>_<i>"``, ``"<scene>/target"``, ``"<scene>/obstacle_<i>"``, ``"<scene>/table"``.

    Parameters
    ----------
    robot : Robot
    qs : (K, 14) tensor or array
    scenes : sequence of Scene or SceneBatch (K scenes)
    spacing : float
    ncols : int or None
        Grid columns (default: ceil(sqrt(K))).

    Returns
    -------
    trimesh.Scene
    """
    import trimesh

    objs = _scene_list(scenes)
    q = _as_q(qs, robot.dof)
    if q.shape[0] != len(objs):
        raise ValueError(f"{q.shape[0]} postures for {len(objs)} scenes")
    links = sorted({p.link for p in robot.collision_primitives})
    poses = robot.link_poses(q, links).numpy()  # (K, L, 4, 4)
    ncols = ncols or max(1, math.ceil(math.sqrt(len(objs))))
    out = trimesh.Scene()

    def add(mesh, color, alpha, name, pose):
        mesh.visual.face_colors = np.r_[np.asarray(color) * 255, alpha * 255].astype(np.uint8)
        out.add_geometry(mesh, node_name=name, geom_name=name, transform=pose)

    parts, count = [], {}  # (link index, origin, mesh, colour, name suffix) per primitive, meshed once
    for prim in robot.collision_primitives:
        i = count[prim.link] = count.get(prim.link, -1) + 1
        size = tuple(prim.size) + (0.0,) * (3 - len(prim.size))
        parts.append((links.index(prim.link), np.asarray(prim.origin, dtype=np.float64),
                      _primitive_mesh(_SHAPE_CODE[prim.shape], size), _link_color(robot, prim.link), f"{prim.link}_{i}"))
    for k, obj in enumerate(objs):
        shift = np.eye(4)
        shift[:2, 3] = spacing * (k % ncols), -spacing * (k // ncols)
        for link, origin, mesh, color, suffix in parts:
            add(mesh.copy(), color, 1.0, f"{obj.name}/{suffix}", shift @ poses[k, link] @ origin)
        code, pose, size = obj.target
        add(_primitive_mesh(code, size), TARGET_COLOR, 1.0, f"{obj.name}/target", shift @ pose)
        for i, (code, pose, size) in enumerate(obj.obstacles):
            add(_primitive_mesh(code, size), OBSTACLE_COLOR, 0.6, f"{obj.name}/obstacle_{i}", shift @ pose)
        table = shift.copy()
        table[:3, 3] += (0.4, 0.0, -0.01)
        add(trimesh.creation.box(extents=(1.2, 1.2, 0.02)), TABLE_COLOR, 1.0, f"{obj.name}/table", table)
    return out


def save_glb(scene, path) -> None:
    """Write a :class:`trimesh.Scene` as binary glTF, atomically (:func:`tric.core.fileio.atomic_write`)."""
    from tric.core.fileio import atomic_write

    data = glb_bytes(scene)
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def glb_bytes(scene) -> bytes:
    """A :class:`trimesh.Scene` as binary glTF (the bytes :func:`save_glb` writes)."""
    return scene.export(file_type="glb")
