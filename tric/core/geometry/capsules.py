"""Distances between a capsule and a primitive or another capsule (exact or convex line search)."""

from __future__ import annotations

import torch

from tric.core.branches import any_true
from tric.core.geometry._util import BOX, CYLINDER, SPHERE, _Shapes, _as, _boxcyl_sdf_fast, _cross, _dot, _first, _half_dims, _last, _local_sdf, _pose_b, _rotate, _shapes, _sqrt_safe, _to_local, _unit, broadcast_shape, shape_code
from tric.core.geometry.sdf import sdf_plane


def _argmin0(f: torch.Tensor) -> torch.Tensor:
    """Index of the first minimum along dim 0: the smallest index where ``f`` equals its ``amin``, as
    ``argmin(0)`` gives it for finite ``f`` (a row without a minimum, i.e. with a NaN, gets the last index).

    The indices are compared in ``f``'s own floating dtype, where they are exact: on CPU a reduction
    over dim 0 is vectorised for floating tensors and not for int64, which makes ``argmin(0)`` about
    9x and ``amin(0)`` of an int64 tensor about 50x slower than ``amin(0)`` of the floats (5 x 147 x
    15 candidates: 335 us and 266 us against 38 us for this function; 5 x 147 x 1: 22 us against 14 us).
    """
    n = f.shape[0]
    idx = torch.arange(n, dtype=f.dtype, device=f.device).view(-1, *([1] * (f.dim() - 1)))
    return torch.where(f == f.amin(0), idx, n - 1).amin(0).long()


_GRIDS: dict = {}


def _search_grids(points: int, iters: int, dtype, device):
    """Offsets ``j * sp_r`` (points, 1, ...) of every round and the spacings ``sp_r``."""
    key = (points, iters, dtype, torch.device(device))
    if key not in _GRIDS:
        m1 = points - 1
        sps = [(1.0 / m1) * (2.0 / m1) ** r for r in range(iters)]
        base = torch.arange(points, dtype=torch.float64)
        _GRIDS[key] = ([(base * sp).to(dtype=dtype, device=device) for sp in sps], sps)
    return _GRIDS[key]


def _convex_segment_search(a, d, sh: _Shapes, h, points: int, iters: int) -> torch.Tensor:
    """Two candidate minimisers ``t`` in [0, 1] of the convex ``f(t) = sdf(a + t d)`` (no gradient).

    ``a``, ``d``, ``h`` : (3, ...) local-frame tensors, ``sh`` the (...) shapes (boxes and
    cylinders; spheres are searched as cylinders); the grid runs along a new dim 1. The
    bracket of each round is ``[t_(i-1), t_(i+1)]`` around the best grid point ``i``, slid back
    inside [0, 1] where it sticks out (it still contains the minimiser), so the spacing is the
    same for every segment. See the module docstring for the accuracy.

    Returns
    -------
    (2, ...) tensor
        The best grid point of the last round and the parabolic step from it.
    """
    with torch.no_grad():
        a, d, h = a.detach().unsqueeze(1), d.detach().unsqueeze(1), h.detach().unsqueeze(1)
        shape = a.shape[2:]
        grids, sps = _search_grids(points, iters, a.dtype, a.device)
        view = (points,) + (1,) * len(shape)
        lo = torch.zeros(shape, dtype=a.dtype, device=a.device)
        for r in range(iters):
            sp = sps[r]
            t = lo + grids[r].view(view)                                          # (M, ...)
            f = _boxcyl_sdf_fast(torch.addcmul(a, t, d), sh, h)                   # (M, ...)
            fmin = f.amin(0)
            t_best = torch.where(f == fmin, t, 2.0).amin(0)                       # first minimiser
            if r < iters - 1:
                # new bracket [t_(i-1), t_(i+1)], slid inside [0, 1]; it still holds the minimiser
                lo = (t_best - sp).clamp_(0.0, 1.0 - 2.0 * sp)
        # parabolic step through the best point of the last grid and its neighbours
        i = ((t_best - lo) / sp).round_().long().clamp_(0, points - 1).unsqueeze(0)
        fm = f.gather(0, (i - 1).clamp_(min=0)).squeeze(0)
        fp = f.gather(0, (i + 1).clamp_(max=points - 1)).squeeze(0)
        i = i.squeeze(0)
        curv = fm - 2 * fmin + fp
        ok = (i > 0) & (i < points - 1) & (curv > 0)
        delta = (0.5 * sp) * (fm - fp) / torch.where(ok, curv, torch.ones_like(curv))
        t_par = (t_best + torch.where(ok, delta, torch.zeros_like(delta)).clamp_(-sp, sp)).clamp_(0, 1)
    return torch.stack([t_best, t_par])


def _capsule_primitive(a, b, radius, sh: _Shapes, R, tr, h, points, iters):
    """Core of :func:`capsule_primitive_distance`, component-first.

    Parameters
    ----------
    a, b : (3, ...) tensor
    radius : (...) tensor
    sh : _Shapes
        Of the (...) shape codes.
    R : (3, 3, ...) tensor, tr : (3, ...) tensor
    h : (3, ...) tensor
        Sizes from :func:`_half_dims`.

    Returns
    -------
    d : (...) tensor, s : (3, ...) world witness on the segment, n : (3, ...) world normal
    """
    ab_l = _to_local(torch.stack([a, b], 1), R.unsqueeze(2), tr.unsqueeze(1))    # (3, 2, ...)
    a_l = ab_l[:, 0]
    d_l = ab_l[:, 1] - a_l
    if sh.has_sph:
        with torch.no_grad():  # sphere: the exact closest point to the centre (the local origin)
            a0, d0 = a_l.detach(), d_l.detach()
            dd = _dot(d0, d0)
            ok = dd > torch.finfo(dd.dtype).tiny
            t_sph = torch.where(ok, -_dot(a0, d0) / torch.where(ok, dd, torch.ones_like(dd)), torch.zeros_like(dd))
            t_sph = t_sph.clamp_(0, 1)
    if not (sh.has_box or sh.has_cyl):  # only spheres (the training grid): one exact candidate, no search
        f, g = _local_sdf(torch.addcmul(a_l, t_sph, d_l), sh, h, with_grad=True)
        d, t = f - radius, t_sph
    else:
        tc = _convex_segment_search(a_l, d_l, sh, h, points, iters)               # (2, ...)
        if sh.has_sph:
            tc = torch.where(sh.sph, t_sph, tc)
        p = torch.addcmul(a_l.unsqueeze(1), tc, d_l.unsqueeze(1))                   # (3, 2, ...)
        f, g = _local_sdf(p, sh, h.unsqueeze(1), with_grad=True)
        k = f.detach().argmin(0, keepdim=True)
        d = f.gather(0, k).squeeze(0) - radius
        t = tc.gather(0, k)
        g = g.gather(1, k.unsqueeze(0).expand(3, *k.shape)).squeeze(1)
    return d, a + t * (b - a), _rotate(R, g)


def capsule_primitive_distance(a: torch.Tensor, b: torch.Tensor, radius, shape, pose: torch.Tensor, size,
                               points: int = 16, iters: int = 4, return_witness: bool = False):
    """Signed distance between capsules and spheres/boxes/cylinders (selected per element).

    Sphere: exact. Box and cylinder: convex search along the segment, see the module docstring
    (never below the true distance; with the defaults the excess is ~1e-9 m for a segment outside
    the body and at most 7.9e-5 |b - a| when it penetrates).

    Parameters
    ----------
    a, b : (..., 3) tensor
        Segment endpoints (world).
    radius : float or (...) tensor
        Capsule radius.
    shape : int, str or (...) long tensor of shape codes
    pose : (..., 4, 4) tensor
    size : (..., 3) tensor
    points, iters : int
        Grid points per round and number of rounds of the search.
    return_witness : bool
        Also return ``s`` (..., 3), the point on the segment where the distance is attained,
        and ``n`` (..., 3), the primitive's unit outward normal direction at ``s`` (world; it
        points from the primitive toward the capsule, so ``d(distance) = n . ds`` for a motion
        of the capsule).

    Returns
    -------
    d : (...) tensor, and ``(s, n)`` when ``return_witness``
    """
    if not isinstance(shape, torch.Tensor):
        shape = torch.tensor(shape_code(shape), device=a.device)
    size, radius = _as(size, a), _as(radius, a)
    batch = broadcast_shape(a.shape[:-1], b.shape[:-1], radius.shape, shape.shape, pose.shape[:-2], size.shape[:-1])
    R, tr = _pose_b(pose, batch)
    sh = _shapes(shape.expand(batch))
    d, s, n = _capsule_primitive(_first(a, batch), _first(b, batch), radius.expand(batch), sh,
                                 R, tr, _half_dims(sh, _first(size, batch)), points, iters)
    if not return_witness:
        return d
    return d, (_last(s), _last(n))


def capsule_sphere_distance(a, b, radius, pose, sphere_radius, return_witness: bool = False):
    """Capsule-sphere signed distance (exact). Shapes as in :func:`capsule_primitive_distance`;
    ``sphere_radius`` : float or (...) tensor."""
    r = _as(sphere_radius, a)
    size = torch.stack([r, torch.zeros_like(r), torch.zeros_like(r)], -1)
    return capsule_primitive_distance(a, b, radius, SPHERE, pose, size, return_witness=return_witness)


def capsule_box_distance(a, b, radius, pose, size, points: int = 16, iters: int = 4, return_witness: bool = False):
    """Capsule-box signed distance (convex search; accuracy in the module docstring).
    ``size`` : (..., 3) full edge lengths."""
    return capsule_primitive_distance(a, b, radius, BOX, pose, size, points, iters, return_witness)


def capsule_cylinder_distance(a, b, radius, pose, cyl_radius, length, points: int = 16, iters: int = 4,
                              return_witness: bool = False):
    """Capsule-cylinder signed distance (convex search; accuracy in the module docstring).
    ``cyl_radius``, ``length`` : float or (...) tensor; the axis is the pose's local z."""
    r, L = torch.broadcast_tensors(_as(cyl_radius, a), _as(length, a))
    size = torch.stack([r, L, torch.zeros_like(r)], -1)
    return capsule_primitive_distance(a, b, radius, CYLINDER, pose, size, points, iters, return_witness)


def capsule_plane_distance(a, b, radius, point, normal, return_witness: bool = False):
    """Capsule-plane signed distance (exact: the lower endpoint decides).

    Parameters
    ----------
    a, b : (..., 3) tensor
    radius : float or (...) tensor
    point, normal : (..., 3) tensor or sequence
    return_witness : bool
        Also return ``(s, n)``: the lower endpoint and the unit plane normal.

    Returns
    -------
    d : (...) tensor, and ``(s, n)`` when ``return_witness``
    """
    da, db = sdf_plane(a, point, normal), sdf_plane(b, point, normal)
    d = torch.minimum(da, db) - _as(radius, a)
    if not return_witness:
        return d
    n = _as(normal, a)
    n = n / _sqrt_safe((n * n).sum(-1, keepdim=True))
    s = torch.where((da <= db).unsqueeze(-1), a, b)
    return d, (s, n.expand_as(s))


def _segment_params(a1, d1, a2, d2):
    """Core of :func:`segment_closest_params`, component-first (3, ...) inputs, no gradient."""
    with torch.no_grad():
        r = a1 - a2
        A, E, Bv, C, F = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2), _dot(d1, r), _dot(d2, r)
        tiny = torch.finfo(A.dtype).tiny
        eps = 64 * torch.finfo(A.dtype).eps
        one, zero = torch.ones_like(A), torch.zeros_like(A)
        iA, iE = 1.0 / torch.where(A > tiny, A, one), 1.0 / torch.where(E > tiny, E, one)
        den = A * E - Bv * Bv
        ok = den > eps * A * E
        s0 = torch.where(ok, (Bv * F - C * E) / torch.where(ok, den, one), zero).clamp_(0, 1)
        t0 = ((Bv * s0 + F) * iE).clamp_(0, 1)
        s0 = ((Bv * t0 - C) * iA).clamp_(0, 1)
        S = torch.stack([s0, zero, one, (-C * iA).clamp_(0, 1), ((Bv - C) * iA).clamp_(0, 1)])
        T = torch.stack([t0, (F * iE).clamp_(0, 1), ((Bv + F) * iE).clamp_(0, 1), zero, one])
        diff = r.unsqueeze(1) + S * d1.unsqueeze(1) - T * d2.unsqueeze(1)      # (3, 5, ...)
        k = _argmin0(_dot(diff, diff)).unsqueeze(0)
        return S.gather(0, k).squeeze(0), T.gather(0, k).squeeze(0)


def segment_closest_params(a1, b1, a2, b2):
    """Parameters ``(s, t)`` in [0, 1] of the closest points ``a1 + s (b1 - a1)``, ``a2 + t (b2 - a2)``.

    Exact and robust to parallel and zero-length segments: the squared distance is a convex
    quadratic on the unit square, so its minimum is either the interior stationary point or lies
    on one of the four edges, where it is a point-segment projection. All five candidates are
    feasible; the best one is returned (no gradient flows through ``s``, ``t``).

    Parameters
    ----------
    a1, b1, a2, b2 : (..., 3) tensor

    Returns
    -------
    s, t : (...) tensor
    """
    batch = broadcast_shape(a1.shape, b1.shape, a2.shape, b2.shape)[:-1]
    a1, b1, a2, b2 = (_first(x, batch) for x in (a1, b1, a2, b2))
    return _segment_params(a1, b1 - a1, a2, b2 - a2)


def _capsule_capsule(a1, b1, r1, a2, b2, r2, witness: bool):
    """Core of :func:`capsule_capsule_distance`, component-first."""
    d1, d2 = b1 - a1, b2 - a2
    s, t = _segment_params(a1, d1, a2, d2)
    p1, p2 = a1 + s * d1, a2 + t * d2
    diff = p1 - p2
    sq = _dot(diff, diff)
    d = _sqrt_safe(sq) - r1 - r2
    if not witness:
        return d, None, None, None
    with torch.no_grad():
        small = sq <= torch.finfo(sq.dtype).tiny
        # intersecting axes: the common normal, else any normal of segment 1. Where the axes do not meet, _unit
        # keeps diff's own normal, so the fallback is right everywhere (a cycle recording keeps the test as a
        # guard instead: tric.core.branches)
        if any_true(small):
            one, zero = torch.ones_like(sq), torch.zeros_like(sq)
            e = [torch.stack(v) for v in ((one, zero, zero), (zero, one, zero), (zero, zero, one))]
            d1n = d1.detach()
            perp = _unit(_cross(d1n, e[0]), _unit(_cross(d1n, e[1]), e[2]))
            fallback = _unit(_cross(d1n, d2.detach()), perp)
        else:
            fallback = diff.detach()
        n = _unit(diff.detach(), fallback)
    return d, p1, p2, n


def capsule_capsule_distance(a1, b1, r1, a2, b2, r2, return_witness: bool = False):
    """Signed distance between two capsules (exact).

    Parameters
    ----------
    a1, b1 : (..., 3) tensor
        First segment.
    r1 : float or (...) tensor
    a2, b2 : (..., 3) tensor
        Second segment.
    r2 : float or (...) tensor
    return_witness : bool
        Also return ``(p1, p2, n)``: the closest points on the two segments and the unit
        direction ``n = (p1 - p2) / |p1 - p2|`` (from capsule 2 toward capsule 1). Where the
        segments intersect, ``n`` is the unit common normal ``d1 x d2`` (or any unit vector
        orthogonal to segment 1 when that vanishes).

    Returns
    -------
    d : (...) tensor, and ``(p1, p2, n)`` when ``return_witness``
    """
    batch = broadcast_shape(a1.shape[:-1], b1.shape[:-1], a2.shape[:-1], b2.shape[:-1],
                            torch.as_tensor(r1).shape, torch.as_tensor(r2).shape)
    a1, b1, a2, b2 = (_first(x, batch) for x in (a1, b1, a2, b2))
    d, p1, p2, n = _capsule_capsule(a1, b1, _as(r1, a1), a2, b2, _as(r2, a1), return_witness)
    if not return_witness:
        return d
    return d, (_last(p1), _last(p2), _last(n))


