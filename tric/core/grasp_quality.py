"""The Ferrari-Canny epsilon quality of a grasp (L1 grasp wrench space).

Ferrari & Canny (1992): each contact i at point ``p_i`` with inward unit normal ``n_i`` can apply
any unit-normal force inside its friction cone, approximated by an ``edges``-edge pyramid
(Coulomb mu = 0.5, 8 edges):

    f_ik = n_i + mu (cos(2 pi k / E) t1_i + sin(2 pi k / E) t2_i)            k = 0 .. E-1
    w_ik = [f_ik ; (p_i - c) x f_ik / lambda]                               (6,)

with ``c`` the object's centre and ``lambda`` its size (the largest distance from the centre
to the surface), so that torques and forces have the same unit. The pads are soft (rubber):
a soft-finger contact also transmits a torsional moment about its normal of at most
``torsion * |f_n|`` (``torsion`` in m, MuJoCo's condim-4 torsional friction of the hold test,
:mod:`tric.core.physics`); its two primitive wrenches are ``[n_i ; ((p_i - c) x n_i +- torsion n_i) / lambda]``.
Without it two contacts can never resist the torque about the line through them (Murray, Li &
Sastry 1994, Sec. 5.4), which is why the antipodal pinch needs it.

The L1 grasp wrench space is the convex hull of all ``w_ik`` (computed by scipy's qhull); the
grasp is force closure iff the origin lies in its interior, and

    epsilon = min over the hull's facets of the origin's distance to the facet   (0 if not closure)

is the radius of the largest ball around the origin inside it: the smallest wrench the grasp
can resist in the worst direction with unit total normal force.

Contacts: every finger link (every body below the palm with a joint above it, the URDF's
collision boxes through MuJoCo's geom distance) within ``contact_distance`` (5 mm) of the
target's surface, on either side (a link more than 5 mm inside the object is no contact: it is
a collision, which the hold test fails), gives one contact at its nearest point on the target,
normal from the target's signed distance (:func:`tric.core.geometry.sdf_primitive`).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from tric.core.geometry import BOX, CYLINDER, sdf_primitive

MU = 0.5
EDGES = 8
TORSION = 0.005   # m, soft-finger torsional friction (MuJoCo's default, used by tric.core.physics)
CONTACT_DISTANCE = 0.005


def _tangents(n: np.ndarray):
    """Two unit tangents (K, 3) orthogonal to unit normals ``n`` (K, 3) and to each other."""
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def primitive_wrenches(points, normals, centre, scale: float, mu: float = MU, edges: int = EDGES,
                       torsion: float = TORSION) -> np.ndarray:
    """The contacts' primitive wrenches (module docstring).

    Parameters
    ----------
    points : (K, 3) contact points
    normals : (K, 3) inward unit normals (the direction a contact pushes the object)
    centre : (3,) object centre
    scale : float
        lambda, the object's size (m).
    torsion : float
        Soft-finger torsional friction (m); 0 for hard-finger contacts.

    Returns
    -------
    (K * (edges + 2 [torsion > 0]), 6) array
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = _tangents(n)
    ang = 2.0 * math.pi * np.arange(edges) / edges
    f = n[:, None] + mu * (np.cos(ang)[None, :, None] * t1[:, None] + np.sin(ang)[None, :, None] * t2[:, None])
    r = (p - np.asarray(centre, dtype=float))[:, None]
    w = [np.concatenate([f, np.cross(r, f) / scale], -1).reshape(-1, 6)]
    if torsion > 0:
        tau = np.cross(r[:, 0], n)
        for s in (1.0, -1.0):
            w.append(np.concatenate([n, (tau + s * torsion * n) / scale], -1))
    return np.concatenate(w, 0)


def epsilon_from_wrenches(w: np.ndarray) -> float:
    """Ferrari-Canny epsilon of the L1 wrench space spanned by primitive wrenches ``w`` (M, 6).

    0 when the hull is not full-dimensional (fewer than 7 affinely independent wrenches, e.g.
    no or too few contacts) or the origin is not strictly inside.
    """
    from scipy.spatial import ConvexHull
    from scipy.spatial import QhullError

    w = np.asarray(w, dtype=float)
    if w.shape[0] < 7 or np.linalg.matrix_rank(w - w.mean(0), tol=1e-9) < 6:
        return 0.0
    try:
        hull = ConvexHull(w)
    except QhullError:
        return 0.0
    # facets: normal . x + offset <= 0 inside; the origin's distance to facet j is -offset_j
    d = -hull.equations[:, -1]
    return float(max(0.0, d.min()))


def object_scale(code: int, size) -> float:
    """lambda: the largest distance from the centre to the surface (m) of a project primitive."""
    s = np.asarray(size, dtype=float)
    if code == BOX:
        return float(np.linalg.norm(s / 2))
    if code == CYLINDER:
        return float(math.hypot(s[0], s[1] / 2))
    return float(s[0])


def grasp_contacts(model, data, finger_geoms, target_geom: int, target_code: int, target_pose, target_size,
                   contact_distance: float = CONTACT_DISTANCE):
    """Contacts of the finger geoms within ``contact_distance`` of the target (module docstring).

    Returns
    -------
    points : (K, 3), normals : (K, 3) inward unit normals, dist : (K,) signed distances (m)
    """
    import mujoco

    pts, dists = [], []
    ft = np.zeros(6)
    for g in finger_geoms:
        dist = mujoco.mj_geomDistance(model, data, int(g), int(target_geom), contact_distance + 0.01, ft)
        if abs(dist) <= contact_distance:  # a link deep inside the target is not at its surface
            pts.append(ft[3:].copy())  # the nearest point on the target
            dists.append(dist)
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    P = torch.tensor(np.array(pts), dtype=torch.float64)
    code = torch.full((len(pts),), int(target_code), dtype=torch.long)
    pose = torch.as_tensor(target_pose, dtype=torch.float64).expand(len(pts), 4, 4)
    size = torch.as_tensor(target_size, dtype=torch.float64).expand(len(pts), 3)
    _, grad = sdf_primitive(P, code, pose, size, return_normal=True)
    n = -(grad / torch.linalg.vector_norm(grad, dim=-1, keepdim=True).clamp_min(1e-12))
    return np.array(pts), n.numpy(), np.array(dists)


def epsilon(points, normals, centre, scale: float, mu: float = MU, edges: int = EDGES, torsion: float = TORSION) -> float:
    """Ferrari-Canny epsilon of contacts (module docstring); 0 without contacts."""
    if len(points) == 0:
        return 0.0
    return epsilon_from_wrenches(primitive_wrenches(points, normals, centre, scale, mu, edges, torsion))
