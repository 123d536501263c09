"""Signed distances of primitives (sphere, box, cylinder, plane) at points."""

from __future__ import annotations


import torch

from tric.core.geometry._util import _as, _dot, _first, _half_dims, _last, _local_sdf, _pose_b, _rotate, _shapes, _sqrt_safe, _to_local, broadcast_shape, shape_code
def sdf_sphere(x: torch.Tensor, pose: torch.Tensor, radius) -> torch.Tensor:
    """Signed distance to a sphere.

    Parameters
    ----------
    x : (..., 3) tensor
        Query points (world).
    pose : (..., 4, 4) tensor
        World pose of the sphere (its translation is the centre).
    radius : float or (...) tensor

    Returns
    -------
    (...) tensor
    """
    d = x - pose[..., :3, 3]
    return _sqrt_safe(_dot(_first(d), _first(d))) - _as(radius, x)


def sdf_box(x: torch.Tensor, pose: torch.Tensor, size) -> torch.Tensor:
    """Signed distance to a box (exact, also inside).

    Parameters
    ----------
    x : (..., 3) tensor
    pose : (..., 4, 4) tensor
        World pose of the box centre.
    size : (..., 3) tensor or sequence
        Full edge lengths along the box's local x, y, z.

    Returns
    -------
    (...) tensor
    """
    size = _as(size, x)
    batch = broadcast_shape(x.shape[:-1], pose.shape[:-2], size.shape[:-1])
    R, t = _pose_b(pose, batch)
    q = _to_local(_first(x, batch), R, t).abs() - 0.5 * _first(size, batch)
    o = q.clamp(min=0)
    return _sqrt_safe(_dot(o, o)) + q.amax(0).clamp(max=0)


def sdf_cylinder(x: torch.Tensor, pose: torch.Tensor, radius, length) -> torch.Tensor:
    """Signed distance to a solid cylinder whose axis is the pose's local z (exact).

    Parameters
    ----------
    x : (..., 3) tensor
    pose : (..., 4, 4) tensor
        World pose of the cylinder's centre.
    radius, length : float or (...) tensor
        Radius and full length.

    Returns
    -------
    (...) tensor
    """
    batch = broadcast_shape(x.shape[:-1], pose.shape[:-2])
    R, t = _pose_b(pose, batch)
    p = _to_local(_first(x, batch), R, t)
    q1 = _sqrt_safe(p[0] * p[0] + p[1] * p[1]) - _as(radius, x)
    q2 = p[2].abs() - 0.5 * _as(length, x)
    o1, o2 = q1.clamp(min=0), q2.clamp(min=0)
    return _sqrt_safe(o1 * o1 + o2 * o2) + torch.maximum(q1, q2).clamp(max=0)


def sdf_plane(x: torch.Tensor, point, normal) -> torch.Tensor:
    """Signed distance to the half-space behind a plane (positive on the normal's side).

    Parameters
    ----------
    x : (..., 3) tensor
    point : (..., 3) tensor or sequence
        A point on the plane.
    normal : (..., 3) tensor or sequence
        Plane normal (need not be unit). The table is ``point = (0, 0, 0)``, ``normal = (0, 0, 1)``.

    Returns
    -------
    (...) tensor
    """
    n = _as(normal, x)
    n = n / _sqrt_safe((n * n).sum(-1, keepdim=True))
    return ((x - _as(point, x)) * n).sum(-1)


def sdf_primitive(x: torch.Tensor, shape, pose: torch.Tensor, size, return_normal: bool = False):
    """Signed distance to a sphere, box or cylinder selected per element by ``shape``.

    Parameters
    ----------
    x : (..., 3) tensor
    shape : int, str or (...) long tensor of shape codes
    pose : (..., 4, 4) tensor
    size : (..., 3) tensor (see the module conventions)
    return_normal : bool
        Also return the analytic unit gradient of the distance (world frame, outward; not
        differentiable; on a medial set, e.g. a box centre, one of the one-sided gradients).

    Returns
    -------
    d : (...) tensor, and n : (..., 3) tensor when ``return_normal``
    """
    if not isinstance(shape, torch.Tensor):
        shape = torch.tensor(shape_code(shape), device=x.device)
    size = _as(size, x)
    batch = broadcast_shape(x.shape[:-1], pose.shape[:-2], shape.shape, size.shape[:-1])
    R, t = _pose_b(pose, batch)
    p = _to_local(_first(x, batch), R, t)
    sh = _shapes(shape.expand(batch))
    h = _half_dims(sh, _first(size, batch))
    if not return_normal:
        return _local_sdf(p, sh, h)
    f, g = _local_sdf(p, sh, h, with_grad=True)
    return f, _last(_rotate(R, g))


