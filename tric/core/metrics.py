"""The grasp error: a number in [0, 1] for a final posture (paper Sec. 4.2).

Sec. 4.2 scores a grasp with the errors of the teacher's task variables: all fingertips on the
object surface, opposing each other. With ``s_i`` the signed distance of fingertip i (the robot
description's ``landmarks.tips``, two or more) to the target surface, ``n_i`` the outward
surface normal at the fingertip and ``z_i`` the fingertip's inward pad normal (its landmark z
axis):

    e_surface    = mean_i (s_i / sigma)^2                 sigma = 0.016 m
    e_alignment  = mean_i (1 + <n_i, z_i>)                0 when the pad faces the surface
    e_opposition = dist(0, conv{z_1, ..., z_k})^2         0 when the pads oppose each other

    grasp_error  = 1 - exp(-(e_surface + e_alignment + e_opposition))

For two fingertips ``conv{z_1, z_2}`` is a segment (0 for antipodal pads), for three the
triangle spanned by the pad normals: the origin lies in it
exactly when some non-negative pad forces along the normals balance (frictionless
equilibrium), which holds for the centric grasp (three pads 120 degrees apart, the closest
point is the mean normal) as well as for the parallel grasp (two fingers side by side
against the thumb). It is 0 for a perfect grasp, grows monotonically with each term and tends to 1. Calibration
(tested in ``tests/test_metrics.py``): fingertips within 5 mm of the surface with pad normals
within 20 degrees of the inward normal score below 0.25, the worst case included (all three
pads tilted 20 degrees the same way out of their plane: 0.240; sigma = 0.015 m would give
0.2507, which is why sigma is 0.016 m); an open hand 5 cm away scores above 0.75. A grasp succeeds when its error is below 0.25 and the whole motion was collision-free
and within the joint limits.
"""

from __future__ import annotations

import torch

SUCCESS_THRESHOLD = 0.25
SIGMA = 0.016


def _origin_segment_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    d = b - a
    t = (-(a * d).sum(-1) / (d * d).sum(-1).clamp_min(1e-30)).clamp(0.0, 1.0)
    return torch.linalg.vector_norm(a + t.unsqueeze(-1) * d, dim=-1)


def origin_triangle_distance(a: torch.Tensor, b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Distance of the origin to the triangle (a, b, c), batched.

    Parameters
    ----------
    a, b, c : (..., 3) tensors

    Returns
    -------
    (...) tensor
        The projection onto the plane when it falls inside the triangle, else the nearest edge
        (degenerate triangles use the edges).
    """
    n = torch.linalg.cross(b - a, c - a)
    nn = (n * n).sum(-1)
    p = ((a * n).sum(-1) / nn.clamp_min(1e-30)).unsqueeze(-1) * n  # projection of 0 onto the plane
    # barycentric signs: p inside iff it lies on the inner side of every edge
    inside = ((torch.linalg.cross(b - a, p - a) * n).sum(-1) >= 0) & \
             ((torch.linalg.cross(c - b, p - b) * n).sum(-1) >= 0) & \
             ((torch.linalg.cross(a - c, p - c) * n).sum(-1) >= 0) & (nn > 1e-20)
    edges = torch.stack([_origin_segment_distance(a, b), _origin_segment_distance(b, c),
                         _origin_segment_distance(c, a)], -1).min(-1).values
    return torch.where(inside, torch.linalg.vector_norm(p, dim=-1), edges)


def origin_hull_distance(z: torch.Tensor) -> torch.Tensor:
    """Distance of the origin to the convex hull of k >= 2 points, batched.

    Parameters
    ----------
    z : (..., k, 3) tensor

    Returns
    -------
    (...) tensor
        k = 2: the segment; k = 3: :func:`origin_triangle_distance`; k >= 4: the hull is the
        union of the tetrahedra of 4 of the points (Caratheodory), so the distance is 0 inside
        any of them and otherwise the least distance to a triangle of 3 of the points.
    """
    import itertools

    k = z.shape[-2]
    if k < 2:
        raise ValueError(f"the opposition term needs at least 2 fingertips, got {k}")
    if k == 2:
        return _origin_segment_distance(z[..., 0, :], z[..., 1, :])
    tri = [origin_triangle_distance(z[..., a, :], z[..., b, :], z[..., c, :])
           for a, b, c in itertools.combinations(range(k), 3)]
    d = torch.stack(tri, -1).amin(-1)
    for quad in itertools.combinations(range(k), 4):  # inside a tetrahedron: every face sees 0 and the 4th vertex alike
        v = [z[..., i, :] for i in quad]
        inside = torch.ones_like(d, dtype=torch.bool)
        for i in range(4):
            a, b, c = (v[j] for j in range(4) if j != i)
            n = torch.linalg.cross(b - a, c - a)
            s0, s1 = (n * (-a)).sum(-1), (n * (v[i] - a)).sum(-1)
            inside &= (s0 * s1 >= 0) & (s1.abs() > 1e-12)
        d = torch.where(inside, torch.zeros_like(d), d)
    return d


def grasp_error_terms(tip_sdf: torch.Tensor, tip_normal: torch.Tensor, tip_z: torch.Tensor, sigma: float = SIGMA):
    """The three error terms from fingertip geometry.

    Parameters
    ----------
    tip_sdf : (B, k) tensor
        Signed distance of each of the k >= 2 fingertips to the target surface (m).
    tip_normal : (B, k, 3) tensor
        Unit outward surface normal nearest each fingertip.
    tip_z : (B, k, 3) tensor
        Each fingertip's pad normal (unit).

    Returns
    -------
    dict of (B,) tensors: ``surface``, ``alignment``, ``opposition``, ``grasp_error``.
    """
    surface = ((tip_sdf / sigma) ** 2).mean(-1)
    alignment = (1.0 + (tip_normal * tip_z).sum(-1)).mean(-1)
    opposition = origin_hull_distance(tip_z) ** 2
    err = 1.0 - torch.exp(-(surface + alignment + opposition))
    return {"surface": surface, "alignment": alignment, "opposition": opposition, "grasp_error": err}


def grasp_error(robot, q: torch.Tensor, target_sdf) -> dict:
    """Grasp error of final postures.

    Parameters
    ----------
    robot : Robot
    q : (B, dof) tensor
        Final postures.
    target_sdf : callable ``(points (B, k, 3)) -> (sdf (B, k), grad (B, k, 3))``
        The batch's target objects (see :func:`tric.core.geometry.target_sdf`).

    Returns
    -------
    dict of (B,) tensors (see :func:`grasp_error_terms`), plus ``tip_sdf`` (B, k).
    """
    T = robot.link_poses(q, robot.description.tips)  # (B, k, 4, 4)
    p, z = T[..., :3, 3], T[..., :3, 2]
    sdf, grad = target_sdf(p)
    normal = grad / torch.linalg.vector_norm(grad, dim=-1, keepdim=True).clamp_min(1e-12)
    out = grasp_error_terms(sdf, normal, z)
    out["tip_sdf"] = sdf
    return out
