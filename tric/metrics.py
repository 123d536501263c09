"""The grasp error: a number in [0, 1] for a final posture (paper Sec. 4.2).

Sec. 4.2 scores a grasp with the errors of the teacher's task variables: all fingertips on the
object surface, opposing each other. With ``s_i`` the signed distance of fingertip i to the
target surface, ``n_i`` the outward surface normal at the fingertip and ``z_i`` the fingertip's
inward pad normal (its landmark z axis):

    e_surface    = mean_i (s_i / sigma)^2                 sigma = 0.015 m
    e_alignment  = mean_i (1 + <n_i, z_i>)                0 when the pad faces the surface
    e_opposition = || z_1 + z_2 + z_3 ||^2 / 9            0 when the pads oppose each other

    grasp_error  = 1 - exp(-(e_surface + e_alignment + e_opposition))

It is 0 for a perfect grasp, grows monotonically with each term and tends to 1. Calibration
(tested in ``tests/test_metrics.py``): fingertips within 5 mm of the surface with pad normals
within 20 degrees of the inward normal score below 0.25; an open hand 5 cm away scores above
0.75. A grasp succeeds when its error is below 0.25 and the whole motion was collision-free
and within the joint limits.
"""

from __future__ import annotations

import torch

TIPS = ("tip_1", "tip_2", "tip_3")
SUCCESS_THRESHOLD = 0.25
SIGMA = 0.015


def grasp_error_terms(tip_sdf: torch.Tensor, tip_normal: torch.Tensor, tip_z: torch.Tensor, sigma: float = SIGMA):
    """The three error terms from fingertip geometry.

    Parameters
    ----------
    tip_sdf : (B, 3) tensor
        Signed distance of each fingertip to the target surface (m).
    tip_normal : (B, 3, 3) tensor
        Unit outward surface normal nearest each fingertip.
    tip_z : (B, 3, 3) tensor
        Each fingertip's pad normal (unit).

    Returns
    -------
    dict of (B,) tensors: ``surface``, ``alignment``, ``opposition``, ``grasp_error``.
    """
    surface = ((tip_sdf / sigma) ** 2).mean(-1)
    alignment = (1.0 + (tip_normal * tip_z).sum(-1)).mean(-1)
    opposition = (tip_z.sum(1) ** 2).sum(-1) / 9.0
    err = 1.0 - torch.exp(-(surface + alignment + opposition))
    return {"surface": surface, "alignment": alignment, "opposition": opposition, "grasp_error": err}


def grasp_error(robot, q: torch.Tensor, target_sdf) -> dict:
    """Grasp error of final postures.

    Parameters
    ----------
    robot : Robot
    q : (B, 14) tensor
        Final postures.
    target_sdf : callable ``(points (B, k, 3)) -> (sdf (B, k), grad (B, k, 3))``
        The batch's target objects (see :func:`tric.geometry.target_sdf`).

    Returns
    -------
    dict of (B,) tensors (see :func:`grasp_error_terms`), plus ``tip_sdf`` (B, 3).
    """
    T = robot.link_poses(q, TIPS)  # (B, 3, 4, 4)
    p, z = T[..., :3, 3], T[..., :3, 2]
    sdf, grad = target_sdf(p)
    normal = grad / torch.linalg.vector_norm(grad, dim=-1, keepdim=True).clamp_min(1e-12)
    out = grasp_error_terms(sdf, normal, z)
    out["tip_sdf"] = sdf
    return out
