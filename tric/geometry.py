"""Batched, differentiable signed distances: primitives, capsules and the robot's collision model.

These are the distances behind the collision term of the controllers' prior cost
:math:`C_\\text{prior}(q)` in Eq. (8) and the teacher's "collisions" task.

Conventions
-----------
* A signed distance is negative inside (penetration), positive outside.
* Points are ``(..., 3)`` tensors; every function broadcasts over any leading batch dims and
  works in float32 and float64 (the dtype of its inputs).
* A primitive is given by its world pose ``(..., 4, 4)`` and its size ``(..., 3)`` with the
  URDF conventions of :class:`tric.robot.CollisionPrimitive`: sphere ``(r, -, -)``, box
  ``(sx, sy, sz)`` full edge lengths, cylinder ``(r, length, -)`` with its axis along the
  primitive's local z. Shape codes: :data:`SPHERE`, :data:`BOX`, :data:`CYLINDER`.
* A capsule is a segment ``a -> b`` plus a radius.

Accuracy of the capsule distances
---------------------------------
Capsule-sphere, capsule-plane and capsule-capsule distances are exact (closed form).
Capsule-box and capsule-cylinder distances minimise the primitive's signed distance along the
segment, :math:`f(t) = \\mathrm{sdf}(a + t(b - a))`, which is convex in ``t`` because the signed
distance of a convex body is a convex function. The search is a fixed number of vectorised
steps: ``iters`` rounds of an ``points``-point grid on the current bracket, each shrinking the
bracket around the best grid point to its two neighbours (for a convex ``f`` the minimiser stays
inside), then one parabolic step through the best point and its neighbours. The returned value
is ``f`` *evaluated* at the chosen ``t``, so it is never below the true distance, and it exceeds
it by at most ``L * h / 2`` with ``L = |b - a|`` and final grid spacing
``h = (1 / (points - 1)) * (2 / (points - 1)) ** (iters - 1)``: for the defaults (16 points,
4 rounds) ``h = 1.58e-4``, i.e. at most 7.9e-5 * L (2.4e-5 m for a 0.3 m segment). That bound is
reached only where ``f`` has a kink at its minimum (penetration, where the interior signed
distance is a max of planes); for a segment outside the body ``f`` is continuously
differentiable and the parabolic step brings the error to ~1e-9 m (measured in
``tests/test_geometry.py``). Gradients use the envelope theorem: ``t`` is treated as a
constant, so the gradient is the exact gradient of the distance at the chosen ``t``.

Performance
-----------
The hot path (:meth:`RobotCollisionModel.evaluate`) has no Python loop over capsules, pairs or
obstacles: index tensors are built once per pair layout, a scene's per-pair data once per scene
batch (:meth:`RobotCollisionModel.prepare`), the parts of the primitive formulas are computed
only for the shapes a scene has (:func:`_pick`), vectors are handled component-first
(``(3, ...)``, see the helpers) and the search uses one shared grid spacing per round. On the
2-core development machine under load, with ``torch.set_num_threads(1)``: one scene (3
obstacles + target, 247 pairs, FK given) 1.3-2 ms with the Jacobian; 30 scenes 5-11 ms.
With two intra-op threads small batches were 5-30x slower there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
import torch

SPHERE, BOX, CYLINDER = 0, 1, 2
"""Shape codes used in :class:`Primitives` (and in ``shape`` arguments)."""

SHAPE_CODES = {"sphere": SPHERE, "box": BOX, "cylinder": CYLINDER}

_BIG = 1.0e6  # a size that never binds (unused q-components of spheres and cylinders)


# ====================================================================== small helpers
def shape_code(name) -> int:
    """Shape code of ``"sphere"``, ``"box"`` or ``"cylinder"`` (ints pass through)."""
    if isinstance(name, (int, np.integer)):
        if int(name) not in SHAPE_CODES.values():
            raise ValueError(f"unknown shape code {name}")
        return int(name)
    try:
        return SHAPE_CODES[name]
    except KeyError:
        raise ValueError(f"unknown shape '{name}' (expected one of {sorted(SHAPE_CODES)})") from None


# Internally vectors are "component-first" tensors (3, ...): on CPU, reductions over a trailing
# dim of size 3 cost many times an elementwise op, while sums over the leading dim are cheap, and
# every component v[i] is a contiguous block. Matrices are (3, 3, ...), R[i, k].
def _dot(u, v):
    return (u * v).sum(0)


def _cross(u, v):
    (u0, u1, u2), (v0, v1, v2) = _xyz(u), _xyz(v)
    return torch.stack([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0])


def _xyz(v):
    """The three components of a (3, ...) tensor (views)."""
    return v[0], v[1], v[2]


def _sqrt_safe(sq: torch.Tensor) -> torch.Tensor:
    """``sqrt`` with a finite (zero) gradient at 0."""
    return torch.sqrt(sq.clamp(min=torch.finfo(sq.dtype).tiny))


def _unit(v, fallback):
    """``v / |v|`` for (3, ...) ``v``, or ``fallback`` where ``v`` vanishes."""
    sq = _dot(v, v)
    ok = sq > torch.finfo(sq.dtype).tiny
    return torch.where(ok, v / torch.sqrt(torch.where(ok, sq, torch.ones_like(sq))), fallback)


def _first(v: torch.Tensor, batch=None) -> torch.Tensor:
    """(..., 3) -> (3, ...) view, first broadcast to ``batch + (3,)`` when given."""
    if batch is not None:
        v = v.expand(*batch, v.shape[-1])
    return v.movedim(-1, 0)


def _pose_b(pose: torch.Tensor, batch):
    return _pose0(pose.expand(*batch, 4, 4))


def _last(v: torch.Tensor) -> torch.Tensor:
    """(3, ...) -> (..., 3) view."""
    return v.movedim(0, -1)


def _pose0(pose: torch.Tensor):
    """(..., 4, 4) poses -> rotation (3, 3, ...) and translation (3, ...) views."""
    P = pose.movedim((-2, -1), (0, 1))
    return P[:3, :3], P[:3, 3]


def _to_local(x, R, t):
    """``R^T (x - t)``; ``x`` (3, ...), ``R`` (3, 3, ...), ``t`` (3, ...)."""
    return ((x - t).unsqueeze(1) * R).sum(0)


def _rotate(R, v):
    """``R v``; ``R`` (3, 3, ...), ``v`` (3, ...)."""
    return (R * v.unsqueeze(0)).sum(1)


def _as(t, like: torch.Tensor) -> torch.Tensor:
    return torch.as_tensor(t, dtype=like.dtype, device=like.device)


class _Shapes(NamedTuple):
    """Shape codes with their masks and which shapes occur, for :func:`_pick`.

    Built by :func:`_shapes`; for a scene once, by :meth:`RobotCollisionModel.prepare`. Any code
    other than :data:`BOX` and :data:`CYLINDER` is a sphere (and no codes at all count as spheres).
    """

    code: torch.Tensor  # (...) long
    box: torch.Tensor   # (...) bool: code == BOX
    cyl: torch.Tensor   # (...) bool: code == CYLINDER
    sph: torch.Tensor   # (...) bool: neither (a sphere)
    has_box: bool
    has_cyl: bool
    has_sph: bool


def _shapes(code: torch.Tensor) -> _Shapes:
    """:class:`_Shapes` of a (...) long tensor of shape codes."""
    box, cyl = code == BOX, code == CYLINDER
    sph = ~(box | cyl)
    has_box, has_cyl = bool(box.any()), bool(cyl.any())
    return _Shapes(code, box, cyl, sph, has_box, has_cyl, not (has_box or has_cyl) or bool(sph.any()))


def _pick(sh: _Shapes, box, cyl, sph):
    """``box`` where the shape is a box, ``cyl`` where a cylinder, ``sph`` elsewhere.

    Only the variants of the shapes that occur are read (the others may be None), so a
    formula needs computing only for those; the masks broadcast against the variants.
    """
    out = sph if sh.has_sph else cyl if sh.has_cyl else box
    if sh.has_cyl and out is not cyl:
        out = torch.where(sh.cyl, cyl, out)
    if sh.has_box and out is not box:
        out = torch.where(sh.box, box, out)
    return out


def _half_dims(sh: _Shapes, size: torch.Tensor) -> torch.Tensor:
    """(3, ...) sizes ``h`` of the "q-vector" form used by :func:`_local_sdf`, from (3, ...) sizes.

    box: half edges; cylinder: ``(r, length / 2, BIG)``; sphere: ``(r, BIG, BIG)``.
    """
    big = torch.full_like(size[0], _BIG) if sh.has_cyl or sh.has_sph else None
    cyl = torch.stack([size[0], 0.5 * size[1], big]) if sh.has_cyl else None
    sph = torch.stack([size[0], big, big]) if sh.has_sph else None
    return _pick(sh, 0.5 * size if sh.has_box else None, cyl, sph)


def _local_sdf(p: torch.Tensor, sh: _Shapes, h: torch.Tensor, with_grad: bool = False):
    """Exact signed distance of spheres, boxes and cylinders in their own frame, one formula.

    Each shape is ``q = u(p) - h`` with nonnegative "coordinates" ``u`` whose gradients are
    orthonormal: box ``(|x|, |y|, |z|)``; cylinder ``(|p_xy|, |z|, |z|)`` with ``h_z = BIG``;
    sphere ``(|p|, 0, 0)`` with ``h_y = h_z = BIG``. Then
    ``sdf = |max(q, 0)| + min(max_i q_i, 0)``. The shape-specific parts are computed only for
    the shapes that occur.

    Parameters
    ----------
    p : (3, ...) tensor
    sh : _Shapes
        Of the (...) shape codes (:func:`_shapes`).
    h : (3, ...) tensor from :func:`_half_dims`
    with_grad : bool
        Also return the analytic unit gradient (outward normal, local frame; not differentiable).

    Returns
    -------
    f : (...) tensor, and g : (3, ...) tensor when ``with_grad``
    """
    flat = sh.has_box or sh.has_cyl  # shapes with faces: |x|, |y|, |z| and their signs
    a = p.abs() if flat else None
    px, py, pz = _xyz(p)
    rxy2 = px * px + py * py
    rxy = _sqrt_safe(rxy2) if sh.has_cyl else None
    rn = _sqrt_safe(rxy2 + pz * pz) if sh.has_sph else None
    zero = torch.zeros_like(rxy2)
    u = _pick(sh, a, torch.stack([rxy, a[2], a[2]]) if sh.has_cyl else None,
              torch.stack([rn, zero, zero]) if sh.has_sph else None)
    q = u - h
    qp = q.clamp(min=0)
    out = _sqrt_safe(_dot(qp, qp))
    qmax = q.amax(0)
    f = out + qmax.clamp(max=0)
    if not with_grad:
        return f
    with torch.no_grad():
        outside = qmax > 0
        qx, qy, qz = _xyz(q)
        ix = (qx >= qy) & (qx >= qz)
        iy = ~ix & (qy >= qz)
        onehot = torch.stack([ix, iy, ~ix & ~iy]).to(f.dtype)
        w = torch.where(outside, qp / out, onehot)
        one = torch.ones_like(f)
        sgn = torch.where(p >= 0, 1.0, -1.0).to(f.dtype) if flat else None
        g_cyl = g_sph = None
        if sh.has_cyl:
            ok = rxy2 > 0
            wx, wy, wz = _xyz(w)
            g_cyl = torch.stack([wx * torch.where(ok, px / rxy, one), wx * torch.where(ok, py / rxy, zero),
                                 (wy + wz) * sgn[2]])  # w[2] is 0 for a cylinder (h_z = BIG)
        if sh.has_sph:
            g_sph = w[0] * _unit(p, torch.stack([zero, zero, one]))
        g = _pick(sh, w * sgn if sh.has_box else None, g_cyl, g_sph)
    return f, g


def _boxcyl_sdf_fast(p: torch.Tensor, sh: _Shapes, h: torch.Tensor) -> torch.Tensor:
    """:func:`_local_sdf` for boxes and cylinders only, no gradient (the search's inner loop;
    spheres, whose search result is not used, count as cylinders)."""
    a = p.abs()
    if sh.has_cyl or sh.has_sph:
        rxy = torch.addcmul(p[0] * p[0], p[1], p[1]).sqrt_()
        cyl = torch.stack([rxy, a[2], a[2]])
        q = torch.where(sh.box, a, cyl) if sh.has_box else cyl
    else:
        q = a
    q = q.sub_(h)
    m = q.amax(0).clamp_(max=0)
    q.clamp_(min=0)
    return q.mul_(q).sum(0).sqrt_().add_(m)


# ====================================================================== primitive SDFs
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
    batch = torch.broadcast_shapes(x.shape[:-1], pose.shape[:-2], size.shape[:-1])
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
    batch = torch.broadcast_shapes(x.shape[:-1], pose.shape[:-2])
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
    batch = torch.broadcast_shapes(x.shape[:-1], pose.shape[:-2], shape.shape, size.shape[:-1])
    R, t = _pose_b(pose, batch)
    p = _to_local(_first(x, batch), R, t)
    sh = _shapes(shape.expand(batch))
    h = _half_dims(sh, _first(size, batch))
    if not return_normal:
        return _local_sdf(p, sh, h)
    f, g = _local_sdf(p, sh, h, with_grad=True)
    return f, _last(_rotate(R, g))


# ====================================================================== capsule distances
def _argmin0(f: torch.Tensor) -> torch.Tensor:
    """Index of the first minimum along dim 0 (``amin`` is much cheaper than ``min(0)`` on CPU)."""
    if f.numel() <= 4096:
        return f.argmin(0)
    idx = torch.arange(f.shape[0], device=f.device).view(-1, *([1] * (f.dim() - 1)))
    return torch.where(f == f.amin(0), idx, f.shape[0]).amin(0)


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
    batch = torch.broadcast_shapes(a.shape[:-1], b.shape[:-1], radius.shape, shape.shape, pose.shape[:-2],
                                   size.shape[:-1])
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
    batch = torch.broadcast_shapes(a1.shape, b1.shape, a2.shape, b2.shape)[:-1]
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
        if bool(small.any()):  # intersecting axes: the common normal, else any normal of segment 1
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
    batch = torch.broadcast_shapes(a1.shape[:-1], b1.shape[:-1], a2.shape[:-1], b2.shape[:-1],
                                   torch.as_tensor(r1).shape, torch.as_tensor(r2).shape)
    a1, b1, a2, b2 = (_first(x, batch) for x in (a1, b1, a2, b2))
    d, p1, p2, n = _capsule_capsule(a1, b1, _as(r1, a1), a2, b2, _as(r2, a1), return_witness)
    if not return_witness:
        return d
    return d, (_last(p1), _last(p2), _last(n))


# ====================================================================== scenes
@dataclass(frozen=True)
class Primitives:
    """A padded batch of primitive shapes (obstacles or targets), ``O`` slots per scene.

    Attributes
    ----------
    shape : (B, O) long tensor
        Shape codes (:data:`SPHERE`, :data:`BOX`, :data:`CYLINDER`).
    pose : (B, O, 4, 4) tensor
        World poses.
    size : (B, O, 3) tensor
        Sizes (sphere ``(r, 0, 0)``, box full edges, cylinder ``(r, length, 0)``).
    valid : (B, O) bool tensor or None
        Which slots hold a shape (``None``: all of them).
    """

    shape: torch.Tensor
    pose: torch.Tensor
    size: torch.Tensor
    valid: torch.Tensor | None = None

    def __post_init__(self):
        B, O = self.shape.shape
        if self.pose.shape != (B, O, 4, 4) or self.size.shape != (B, O, 3):
            raise ValueError(f"Primitives: shape {tuple(self.shape.shape)}, pose {tuple(self.pose.shape)}, "
                             f"size {tuple(self.size.shape)} do not agree on (B, O)")
        if self.valid is not None and self.valid.shape != (B, O):
            raise ValueError(f"Primitives: valid has shape {tuple(self.valid.shape)}, expected {(B, O)}")

    @property
    def batch(self) -> int:
        return self.shape.shape[0]

    @property
    def num(self) -> int:
        return self.shape.shape[1]

    def mask(self) -> torch.Tensor:
        """(B, O) bool validity mask."""
        if self.valid is None:
            return torch.ones(self.shape.shape, dtype=torch.bool, device=self.shape.device)
        return self.valid

    @classmethod
    def empty(cls, batch: int, dtype=torch.float64, device="cpu") -> "Primitives":
        """No shapes (O = 0)."""
        return cls(torch.zeros(batch, 0, dtype=torch.long, device=device),
                   torch.zeros(batch, 0, 4, 4, dtype=dtype, device=device),
                   torch.zeros(batch, 0, 3, dtype=dtype, device=device))

    @classmethod
    def single(cls, shape, pose: torch.Tensor, size) -> "Primitives":
        """One shape per scene (O = 1), e.g. the target object.

        Parameters
        ----------
        shape : str, int or (B,) long tensor
        pose : (B, 4, 4) tensor
        size : (B, 3) or (3,) tensor or sequence
        """
        B = pose.shape[0]
        if not isinstance(shape, torch.Tensor):
            shape = torch.full((B,), shape_code(shape), dtype=torch.long, device=pose.device)
        size = _as(size, pose).expand(B, 3)
        return cls(shape.reshape(B, 1).long(), pose.reshape(B, 1, 4, 4), size.reshape(B, 1, 3).contiguous())

    def to(self, dtype=None, device=None) -> "Primitives":
        return Primitives(self.shape.to(device=device), self.pose.to(dtype=dtype, device=device),
                          self.size.to(dtype=dtype, device=device),
                          None if self.valid is None else self.valid.to(device=device))


@dataclass(frozen=True)
class CollisionScene:
    """What the robot must keep away from, for a batch of ``B`` scenes.

    Attributes
    ----------
    obstacles : Primitives or None
        Checked against every robot capsule.
    target : Primitives or None
        The object to grasp, checked against the capsules not in
        :attr:`RobotCollisionModel.target_exempt_links` (the fingers may touch it).
    table_height : float or None
        The table is the plane ``z = table_height`` with normal +z (``None``: no table).
    """

    obstacles: Primitives | None = None
    target: Primitives | None = None
    table_height: float | None = 0.0


@dataclass(frozen=True)
class PreparedScene:
    """A :class:`CollisionScene` laid out per distance pair by :meth:`RobotCollisionModel.prepare`.

    Everything :meth:`RobotCollisionModel.evaluate` needs of the scene that does not depend on
    ``q``, so a caller evaluating one scene batch many times (the controller's clearance, every
    cycle) builds it once. Read-only: it shares tensors with its results.

    Attributes
    ----------
    scene : CollisionScene
    batch : int
        Number of scenes ``B`` (a scene of batch 1 is broadcast to it).
    dtype : torch.dtype
    device : torch.device
    layout : dict
        The model's pair layout (groups, pair indices) for this scene's slot counts.
    shapes : _Shapes or None
        Shape codes, masks and the shapes occurring, of the primitive pairs (P2, B): obstacles,
        target and contact (None: no such pairs).
    R : (3, 3, P2, B) tensor or None
    tr : (3, P2, B) tensor or None
        Rotation and translation of each pair's primitive.
    h : (3, P2, B) tensor or None
        Sizes in the form of :func:`_half_dims`.
    prim_valid : (P2, B) bool tensor or None
        Which primitive pairs are real slots; None when all are.
    valid : (B, P) bool tensor
        Which pairs are real (the ``valid`` of every :class:`CollisionDistances`).
    all_valid : bool
    """

    scene: CollisionScene
    batch: int
    dtype: torch.dtype
    device: torch.device
    layout: dict
    shapes: "_Shapes | None"
    R: torch.Tensor | None
    tr: torch.Tensor | None
    h: torch.Tensor | None
    prim_valid: torch.Tensor | None
    valid: torch.Tensor
    all_valid: bool


@dataclass
class CollisionDistances:
    """Result of :meth:`RobotCollisionModel.evaluate`: ``P`` signed distances per scene.

    Attributes
    ----------
    d : (B, P) tensor
        Signed distances (m). Padded (invalid) slots hold ``pad_distance`` with a zero Jacobian.
    J : (B, P, 14) tensor or None
        ``d(d)/d(q)`` (analytic).
    valid : (B, P) bool tensor
        Which pairs are real slots (the scene's :attr:`PreparedScene.valid`: do not modify it).
    groups : dict of str to slice
        ``"table"``, ``"obstacles"``, ``"target"``, ``"contact"`` (only for a model built with
        ``contact=True``), ``"self"``: where each kind of pair sits in P.
        Obstacle pairs are capsule-major (``p = start + c * O + o`` over the capsules checked),
        likewise target pairs.
    capsule : (P,) long tensor
        Robot capsule of each pair (the first capsule for self pairs).
    other : (P,) long tensor
        Obstacle or target slot, second capsule (self pairs), or -1 (table).
    points : (B, P, 3) tensor
        Witness point on the axis segment of the capsule ``capsule[p]``.
    normals : (B, P, 3) tensor
        Unit direction in which the distance grows fastest when that point moves.
    """

    d: torch.Tensor
    J: torch.Tensor | None
    valid: torch.Tensor
    groups: dict
    capsule: torch.Tensor
    other: torch.Tensor
    points: torch.Tensor
    normals: torch.Tensor


# ====================================================================== robot model
@dataclass(frozen=True)
class CapsuleFit:
    """How one capsule covers (part of) a URDF collision primitive, in the link frame.

    Attributes
    ----------
    link : str
    shape : str
        The URDF primitive it covers.
    part : tuple of int
        ``(i, n)``: capsule ``i`` of the ``n`` that cover the primitive together.
    a, b : (3,) ndarray
        Segment endpoints in the link frame.
    radius : float
    overshoot : float
        Largest distance from a point of this capsule to the primitive (one-sided Hausdorff
        distance): how much free space it gives away at worst.
    extent_overshoot : (3,) ndarray
        How far the capsule reaches beyond the primitive's faces along the primitive's local
        x, y, z (max over both signs of the support-function difference); e.g. for the palm
        cylinder the z entry is the inflation of its top face.
    volume_ratio : float
        Capsule volume / primitive volume (for a split primitive: summed over its capsules,
        overlaps counted twice).
    """

    link: str
    shape: str
    part: tuple
    a: np.ndarray
    b: np.ndarray
    radius: float
    overshoot: float
    extent_overshoot: np.ndarray
    volume_ratio: float


def _min_volume_segment(rho: float, c: float, samples: int = 4001):
    """Half-length ``e`` and radius ``R`` of the smallest-volume capsule containing a box or
    cylinder of half-length ``c`` along the capsule axis and cross-section radius ``rho``.

    A capsule with half-segment ``e <= c`` and ``R = sqrt(rho^2 + (c - e)^2)`` passes exactly
    through the end rims (cylinder) or corners (box); being convex it contains their convex
    hull, the primitive. ``e`` is picked on a grid over [0, c].
    """
    es = np.linspace(0.0, c, samples)
    Rs = np.sqrt(rho ** 2 + (c - es) ** 2)
    i = int(np.argmin(2 * np.pi * Rs ** 2 * es + 4.0 / 3.0 * np.pi * Rs ** 3))
    return float(es[i]), float(Rs[i]) * (1 + 1e-12)  # rounding: corners stay inside


def _fit_capsules(prim, n: int = 1):
    """Capsules (link frame) that together contain ``prim``.

    ``n = 1``: one capsule along the primitive's long axis: cylinders along their axis
    (``rho = r``), boxes along their longest edge (``rho`` = half-diagonal of the
    cross-section), spheres as zero-length capsules; segment length by
    :func:`_min_volume_segment`.

    ``n > 1`` ("slab cover"): the primitive is cut into ``n`` equal slabs and each slab's
    bounding box gets its own full-length capsule whose radius is the box's cross-section
    half-diagonal, so the radius shrinks toward the primitive's half-thickness. Box: capsules
    along the longest edge, slabs stacked across the middle edge. Flat cylinder
    (``2 r > length``): capsules along local x lying in the disc's plane, slabs stacked along
    local y (slab ``i`` spans ``y in [y_i - w, y_i + w]``, ``w = r / n``, and its part of the
    disc fits in ``|x| <= sqrt(r^2 - m_i^2)`` with ``m_i`` the slab's smallest ``|y|``).

    Returns
    -------
    list of (a, b, R) in the link frame, and the volume ratio (sum of capsule volumes over the
    primitive's volume)
    """
    sz = np.asarray(prim.size, dtype=np.float64)
    boxes = []  # (centre (3,), capsule axis (3,), rho, half-length) in the primitive frame
    if prim.shape == "sphere":
        if n != 1:
            raise ValueError(f"{prim.link}: a sphere cannot be split into capsules")
        vol = 4.0 / 3.0 * np.pi * sz[0] ** 3
        parts = [(np.zeros(3), np.zeros(3), float(sz[0]))]
    else:
        if prim.shape == "cylinder":
            r, c = float(sz[0]), 0.5 * float(sz[1])
            vol = np.pi * r * r * 2 * c
            if n == 1:
                boxes.append((np.zeros(3), np.array([0.0, 0.0, 1.0]), r, c))
            else:
                if not 2 * r > 2 * c:
                    raise ValueError(f"{prim.link}: only a flat cylinder (diameter > length) can be split")
                w = r / n
                for i in range(n):
                    y = -r + (2 * i + 1) * w
                    m = 0.0 if abs(y) <= w else abs(y) - w
                    boxes.append((np.array([0.0, y, 0.0]), np.array([1.0, 0.0, 0.0]),
                                  float(np.hypot(w, c)), float(np.sqrt(r * r - m * m))))
        elif prim.shape == "box":
            h = 0.5 * sz
            vol = float(np.prod(sz))
            order = np.argsort(-h, kind="stable")  # longest, middle, thinnest
            k, j, l = (int(v) for v in order)
            w = h[j] / n
            for i in range(n):
                centre = np.zeros(3)
                centre[j] = -h[j] + (2 * i + 1) * w
                boxes.append((centre, np.eye(3)[k], float(np.hypot(w, h[l])), float(h[k])))
        else:  # pragma: no cover - Robot only produces the three shapes
            raise ValueError(f"unknown collision primitive shape '{prim.shape}'")
        parts = []
        for centre, axis, rho, c in boxes:
            # one capsule: smallest volume; a slab cover: full-length segments, so the radius is
            # the slab's cross-section half-diagonal (the point of splitting is a thin radius)
            e, R = _min_volume_segment(rho, c) if n == 1 else (c, rho * (1 + 1e-12))
            parts.append((centre - e * axis, centre + e * axis, R))
    Rm, tm = prim.origin[:3, :3], prim.origin[:3, 3]
    out = [(tm + Rm @ a, tm + Rm @ b, R) for a, b, R in parts]
    cap_vol = sum(np.pi * R * R * np.linalg.norm(b - a) + 4.0 / 3.0 * np.pi * R ** 3 for a, b, R in parts)
    return out, cap_vol / vol


def _extent_overshoot(prim, a, b, R) -> np.ndarray:
    """(3,) support-function excess of the capsule over the primitive along its local +-x, y, z."""
    Rm, tm = prim.origin[:3, :3], prim.origin[:3, 3]
    al, bl = Rm.T @ (a - tm), Rm.T @ (b - tm)
    out = np.zeros(3)
    for i in range(3):
        cap = max(abs(al[i]), abs(bl[i])) + R  # both signs: max |coordinate| + R
        if prim.shape == "sphere":
            ext = prim.size[0]
        elif prim.shape == "box":
            ext = 0.5 * prim.size[i]
        else:
            ext = prim.size[0] if i < 2 else 0.5 * prim.size[1]
        out[i] = cap - ext
    return out


def _overshoots(prims, ends: np.ndarray, radii: np.ndarray, directions: int = 256, steps: int = 20) -> np.ndarray:
    """One-sided Hausdorff distance from each capsule to its primitive (how far it reaches out).

    The distance to a convex body is convex and every capsule point is a convex combination of
    points on the two end spheres, so the maximum lies on one of them: ``max_u sdf(c + R u)``.
    It is found by sampling ``directions`` unit vectors per end sphere, then from the four best
    samples the monotone fixed-point iteration ``u <- n(c + R u)`` (``n`` the outward normal).

    Parameters
    ----------
    prims : list of CollisionPrimitive, one per capsule
    ends : (C, 2, 3) ndarray
    radii : (C,) ndarray

    Returns
    -------
    (C,) ndarray
    """
    C = len(prims)
    i = np.arange(directions) + 0.5
    phi, th = np.arccos(1 - 2 * i / directions), np.pi * (1 + 5 ** 0.5) * i
    u = torch.tensor(np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], -1))
    code = torch.tensor([shape_code(p.shape) for p in prims]).view(C, 1)
    pose = torch.tensor(np.stack([p.origin for p in prims]), dtype=torch.float64).view(C, 1, 4, 4)
    size = torch.tensor([list(p.size) + [0.0] * (3 - len(p.size)) for p in prims], dtype=torch.float64).view(C, 1, 3)
    c = torch.tensor(ends, dtype=torch.float64)                                   # (C, 2, 3)
    R = torch.tensor(radii, dtype=torch.float64).view(C, 1, 1)
    pts = (c.unsqueeze(2) + R.unsqueeze(-1) * u).reshape(C, -1, 3)               # (C, 2K, 3)
    f = sdf_primitive(pts, code, pose, size)
    best = f.topk(4, dim=1).indices                                               # (C, 4)
    uu = u.repeat(2, 1)[best]                                                     # (C, 4, 3)
    cc = c[torch.arange(C).view(C, 1), best // directions]                        # (C, 4, 3)
    # minorise-maximise: the distance is convex, so dist(c + R n) >= dist(x) + R (1 - n . u) >= dist(x)
    # for the outward normal n at x = c + R u; iterating u <- n climbs to a stationary point
    fv = sdf_primitive(cc + R * uu, code, pose, size)
    for _ in range(steps):
        _, n = sdf_primitive(cc + R * uu, code, pose, size, return_normal=True)
        fc = sdf_primitive(cc + R * n, code, pose, size)
        up = fc > fv
        uu, fv = torch.where(up.unsqueeze(-1), n, uu), torch.where(up, fc, fv)
    return torch.maximum(fv.amax(1), f.amax(1)).numpy()


class RobotCollisionModel:
    """Capsule model of the robot and its signed distances to scenes and to itself.

    Every URDF collision primitive (:attr:`tric.robot.Robot.collision_primitives`) is covered
    by capsules that contain it (:func:`_fit_capsules`): one capsule per primitive along its
    long axis (cylinders along their axis, boxes along their longest edge with a radius covering
    the cross-section's diagonal, spheres as zero-length capsules; segment length chosen for the
    smallest volume), or, for the links in ``splits``, several side-by-side capsules.
    :attr:`fits` records per capsule how far it reaches beyond the primitive (``overshoot``,
    the one-sided Hausdorff distance, and ``extent_overshoot`` along the primitive's axes) and
    the volume ratio; :meth:`describe` prints them. For the bundled LWA 3 + SDH: arm modules
    1-4 mm radially and 37-59 mm at their ends (volume x1.3-2.5); the palm, split in three,
    3.9 mm above its face and 26-38 mm at its rim; knuckle boxes 3-12 mm; finger boxes
    6-7 mm beside the pads (a 28 x 30 mm section under a circle of 20.8 mm radius) and
    17 mm past their ends (volume x2.0-2.9).

    Pairs
    -----
    * table: capsules not in ``table_exempt`` vs the plane ``z = table_height``;
    * obstacles: every capsule vs every obstacle slot;
    * target: capsules not in :attr:`target_exempt_links` vs the target;
    * self: capsule pairs not excluded at construction. Excluded are (1) capsules on the same
      link, (2) parent/child links (through links without capsules), (3) every link pair with
      a capsule pair closer than ``self_margin`` at ``q = 0`` (all capsule pairs of those two
      links; this covers overlapping siblings and links one joint apart that overlap near the
      joint), (4) ``extra_self_exclusions``. :attr:`self_excluded` records each excluded
      capsule pair with its reason; :attr:`self_pair_links` names the pairs kept. For the
      bundled robot (default arguments): the 17 parent/child link pairs, and two pairs that
      overlap at ``q = 0``: ``arm_0_link``/``arm_2_link`` (base column and upper arm at the
      shoulder, -20 mm) and ``arm_6_link``/``sdh_palm_link`` (-2.7 mm); 158 capsule pairs are
      kept. The three finger bases on the palm are 15 mm apart at ``q = 0`` and stay apart
      over the knuckle's range, so their pairs are kept.

    Jacobians (:meth:`evaluate`) are analytic. For a witness point ``p`` moving with its link and
    the unit normal ``n`` of the distance at ``p``, ``d(dist)/d(theta_j) = n . (z_j x (p - o_j))``
    for the chain joints ``j`` that move the link (all revolute: :meth:`tric.robot.Robot.load`
    refuses prismatic joints), written as the product of the wrench ``(p x n, n)`` with the joint
    twist ``(z_j, o_j x z_j)``; the chain joints map to the actuated ones by
    ``robot.coupling()``. For a self pair the two links' contributions share the wrench and their
    common ancestors cancel.

    Parameters
    ----------
    robot : tric.robot.Robot
    table_exempt : sequence of str
        Links not checked against the table (default: the base column and shoulder, which
        stand on it).
    target_exempt : sequence of str or None
        Links not checked against the target. ``None``: every ``sdh_*`` link whose name
        contains ``finger`` or ``thumb`` (fingers and knuckles): fingertip contact with the
        target is the goal, while palm and arm must stay out of it.
    contact : bool
        Also give the *contact* pairs: the ``target_exempt`` capsules (the fingers) vs. the target,
        group ``"contact"`` (the caller decides how much indentation counts as contact).
    self_collision : bool
        Include self-collision pairs.
    self_margin : float
        Pairs closer than this at ``q = 0`` are excluded from self-collision.
    extra_self_exclusions : sequence of (str, str)
        More link pairs to exclude.
    points, iters : int
        Capsule-box/cylinder search resolution (module docstring).
    splits : dict of str to int or None
        Cover a link's primitive by that many side-by-side capsules (:func:`_fit_capsules`).
        ``None``: ``{"sdh_palm_link": 3}`` where that link exists: one capsule would inflate the
        flat palm's top face by 32 mm (the target sphere at ``palm_center`` would penetrate
        it), three inflate it by 3.9 mm. ``{}``: one capsule per primitive.
    pad_distance : float
        Distance reported for padded (invalid) obstacle slots.
    """

    def __init__(self, robot, table_exempt: Sequence[str] = ("arm_0_link", "arm_1_link"),
                 target_exempt: Sequence[str] | None = None, self_collision: bool = True,
                 self_margin: float = 0.0, extra_self_exclusions: Sequence[tuple] = (),
                 splits: dict | None = None, points: int = 16, iters: int = 4, pad_distance: float = 10.0,
                 contact: bool = False):
        self.robot = robot
        self.contact = bool(contact)
        prims = list(robot.collision_primitives)
        if not prims:
            raise ValueError(f"{robot.path}: no collision primitives to build a collision model from")
        links = set(robot.frame_to_idx)
        for name, arg in (("table_exempt", table_exempt), ("target_exempt", target_exempt or ()),
                          ("extra_self_exclusions", [x for p in extra_self_exclusions for x in p])):
            bad = sorted(set(arg) - links)
            if bad:
                raise ValueError(f"{name}: unknown link(s) {bad}")
        self.points, self.iters, self.pad_distance = int(points), int(iters), float(pad_distance)
        if self.points < 3 or self.iters < 1:
            raise ValueError("the capsule search needs points >= 3 and iters >= 1")

        if splits is None:
            splits = {k: v for k, v in {"sdh_palm_link": 3}.items() if k in {p.link for p in prims}}
        splits = dict(splits)
        bad = sorted(set(splits) - {p.link for p in prims})
        if bad:
            raise ValueError(f"splits: link(s) {bad} have no collision primitive")
        rows = []  # (primitive, part, n, a, b, R, volume ratio)
        for p in prims:
            n = int(splits.get(p.link, 1))
            parts, vr = _fit_capsules(p, n)
            rows += [(p, i, n, a, b, R, vr) for i, (a, b, R) in enumerate(parts)]
        ends_local = np.stack([np.stack([r[3], r[4]]) for r in rows])
        radii = np.array([r[5] for r in rows])
        over = _overshoots([r[0] for r in rows], ends_local, radii)
        self.fits = [CapsuleFit(p.link, p.shape, (i, n), a, b, R, float(o), _extent_overshoot(p, a, b, R), vr)
                     for (p, i, n, a, b, R, vr), o in zip(rows, over)]
        self.capsule_links = [f.link for f in self.fits]
        self.radii64 = torch.tensor(radii, dtype=torch.float64)
        self.ends_local64 = torch.tensor(np.stack(ends_local), dtype=torch.float64)
        self.capsule_frames = torch.tensor(robot.frame_indices(self.capsule_links), dtype=torch.long)

        C = len(self.capsule_links)
        cap_links = set(self.capsule_links)
        self.table_exempt_links = tuple(table_exempt)
        if target_exempt is None:
            target_exempt = [n for n in robot.frame_to_idx
                             if n.startswith("sdh_") and ("finger" in n or "thumb" in n)]
        self.target_exempt_links = tuple(target_exempt)
        self.table_capsules = torch.tensor([c for c in range(C) if self.capsule_links[c] not in table_exempt],
                                           dtype=torch.long)
        self.target_capsules = torch.tensor([c for c in range(C) if self.capsule_links[c] not in target_exempt],
                                            dtype=torch.long)
        self.contact_capsules = torch.tensor([c for c in range(C) if self.contact and
                                              self.capsule_links[c] in target_exempt], dtype=torch.long)

        # joint masks: which chain joints move each capsule's link
        A = robot.ancestor_mask(torch.float64).to(torch.float64)
        self._cap_joint_mask64 = A[:, self.capsule_frames].T.contiguous()           # (C, n_chain)
        self.self_pairs = torch.zeros(0, 2, dtype=torch.long)
        self._cache = {}

        # self-collision pairs
        def capsule_parent(link):
            p = robot.parent_link.get(link)
            while p is not None and p not in cap_links:
                p = robot.parent_link.get(p)
            return p

        extra = {frozenset(p) for p in extra_self_exclusions}
        self.self_excluded = []
        candidates = []
        for i in range(C):
            for j in range(i + 1, C):
                li, lj = self.capsule_links[i], self.capsule_links[j]
                if li == lj:
                    self.self_excluded.append((li, lj, "same link"))
                elif capsule_parent(li) == lj or capsule_parent(lj) == li:
                    self.self_excluded.append((li, lj, "parent/child"))
                elif frozenset((li, lj)) in extra:
                    self.self_excluded.append((li, lj, "extra"))
                else:
                    candidates.append((i, j))
        pairs = []
        if candidates:
            q0 = torch.zeros(1, robot.dof, dtype=torch.float64)
            ends = self.capsules(robot.forward_kinematics(q0))[0][0]
            ci = torch.tensor(candidates, dtype=torch.long)
            d0 = capsule_capsule_distance(ends[ci[:, 0], 0], ends[ci[:, 0], 1], self.radii64[ci[:, 0]],
                                          ends[ci[:, 1], 0], ends[ci[:, 1], 1], self.radii64[ci[:, 1]])
            closest = {}  # per link pair: the smallest capsule distance at q = 0
            for (i, j), dist in zip(candidates, d0.tolist()):
                key = (self.capsule_links[i], self.capsule_links[j])
                closest[key] = min(dist, closest.get(key, np.inf))
            for (i, j) in candidates:
                key = (self.capsule_links[i], self.capsule_links[j])
                if closest[key] < self_margin:
                    self.self_excluded.append((*key, f"within {self_margin:g} m at q = 0 ({closest[key]:+.4f} m)"))
                else:
                    pairs.append((i, j))
        if not self_collision:
            pairs = []
        self.self_pairs = torch.tensor(pairs, dtype=torch.long).reshape(-1, 2)
        self.self_pair_links = [(self.capsule_links[i], self.capsule_links[j]) for i, j in pairs]
        self._cache = {}  # pairs changed: rebuild the cached index tensors

    # ------------------------------------------------------------------ construction helpers
    def describe(self) -> str:
        """A table of the capsules: radius, segment length, overshoot, per-axis extent overshoot, volume ratio."""
        rows = [f"{'link':22s} {'shape':8s} {'part':4s} {'radius':>7s} {'seg':>7s} {'oversh':>7s} "
                f"{'ext x':>7s} {'ext y':>7s} {'ext z':>7s} {'vol x':>6s}"]
        for f in self.fits:
            ex = f.extent_overshoot
            rows.append(f"{f.link:22s} {f.shape:8s} {f.part[0] + 1}/{f.part[1]:<2d} {f.radius:7.4f} "
                        f"{np.linalg.norm(f.b - f.a):7.4f} {f.overshoot:7.4f} {ex[0]:7.4f} {ex[1]:7.4f} {ex[2]:7.4f} "
                        f"{f.volume_ratio:6.2f}")
        return "\n".join(rows)

    @property
    def num_capsules(self) -> int:
        return len(self.capsule_links)

    def _consts(self, dtype, device):
        key = (dtype, torch.device(device))
        if key not in self._cache:
            self._cache[key] = dict(
                ends_T=self.ends_local64.transpose(1, 2).unsqueeze(1).to(dtype=dtype, device=device),  # (C,1,3,2)
                radii=self.radii64.to(dtype=dtype, device=device),
                frames=self.capsule_frames.to(device),
                table=self.table_capsules.to(device),
                target=self.target_capsules.to(device),
                contact=self.contact_capsules.to(device),
                pairs=self.self_pairs.to(device),
                capmask=self._cap_joint_mask64.to(dtype=dtype, device=device),
                E=self.robot.coupling(dtype, device),
                layouts={},
            )
            k = self._cache[key]
            k["pi"], k["pj"] = (x.contiguous() for x in k["pairs"].unbind(-1))
            r = k["radii"].unsqueeze(-1)                                          # (C, 1)
            k["r_i"], k["r_j"] = r[k["pi"]], r[k["pj"]]
        return self._cache[key]

    # ------------------------------------------------------------------ capsules
    @staticmethod
    def _ends(T: torch.Tensor, k) -> torch.Tensor:
        """(3, 2, C, B) world endpoints (a view): ``[:, 0]`` is ``a``, ``[:, 1]`` is ``b``."""
        Tc = T.index_select(0, k["frames"])                                       # (C, B, 4, 4)
        return (Tc[..., :3, :3] @ k["ends_T"] + Tc[..., :3, 3:]).permute(2, 3, 0, 1)

    def capsules(self, T: torch.Tensor):
        """World capsules from an FK result.

        Parameters
        ----------
        T : (F, B, 4, 4) tensor from ``robot.forward_kinematics(q)``

        Returns
        -------
        ends : (B, C, 2, 3) tensor
            Segment endpoints (world).
        radii : (C,) tensor
            Same order as :attr:`capsule_links`.
        """
        k = self._consts(T.dtype, T.device)
        return self._ends(T, k).permute(3, 2, 1, 0), k["radii"]

    # ------------------------------------------------------------------ distances (autograd-friendly)
    def primitive_distances(self, T: torch.Tensor, prims: Primitives) -> torch.Tensor:
        """Every capsule against every slot of ``prims`` (no exemptions).

        Parameters
        ----------
        T : (F, B, 4, 4) tensor
        prims : Primitives with batch B (or 1)

        Returns
        -------
        (B, C, O) tensor
            Invalid slots hold ``pad_distance``. Differentiable by autograd.
        """
        ends, radii = self.capsules(T)
        B = ends.shape[0]
        prims = self._batch(prims, B, T.dtype, T.device)
        d = capsule_primitive_distance(ends[:, :, None, 0], ends[:, :, None, 1], radii[None, :, None],
                                       prims.shape[:, None], prims.pose[:, None], prims.size[:, None],
                                       self.points, self.iters)
        return torch.where(prims.mask()[:, None], d, torch.full_like(d, self.pad_distance))

    def table_distances(self, T: torch.Tensor, table_height: float = 0.0) -> torch.Tensor:
        """(B, C_t) signed heights above the table of the capsules in :attr:`table_capsules`."""
        k = self._consts(T.dtype, T.device)
        z = self._ends(T, k)[2].index_select(1, k["table"])                      # (2, Ct, B)
        return (z.amin(0) - table_height - k["radii"][k["table"]].unsqueeze(-1)).T

    def self_distances(self, T: torch.Tensor) -> torch.Tensor:
        """(B, S) signed distances of the pairs in :attr:`self_pairs`."""
        k = self._consts(T.dtype, T.device)
        X = self._ends(T, k)
        pi, pj = k["pairs"].unbind(-1)
        r = k["radii"].unsqueeze(-1)
        Xi, Xj = X.index_select(2, pi), X.index_select(2, pj)
        return _capsule_capsule(Xi[:, 0], Xi[:, 1], r[pi], Xj[:, 0], Xj[:, 1], r[pj], False)[0].T

    # ------------------------------------------------------------------ flattened pairs + Jacobian
    @staticmethod
    def _batch(prims: Primitives, B: int, dtype, device) -> Primitives:
        if prims.pose.dtype != dtype or prims.pose.device != device:
            prims = prims.to(dtype=dtype, device=device)
        if prims.batch == B:
            return prims
        if prims.batch != 1:
            raise ValueError(f"scene has batch {prims.batch}, configurations have batch {B}")
        ex = lambda x: None if x is None else x.expand(B, *x.shape[1:])  # noqa: E731
        return Primitives(ex(prims.shape), ex(prims.pose), ex(prims.size), ex(prims.valid))

    def _layout(self, k, n_obs: int, n_tgt: int, table: bool):
        key = (n_obs, n_tgt, table)
        if key not in k["layouts"]:
            dev = k["frames"].device
            C = self.num_capsules
            tab = k["table"] if table else k["table"][:0]
            obs_c = torch.arange(C, device=dev).repeat_interleave(n_obs)
            obs_o = torch.arange(n_obs, device=dev).repeat(C)
            tgt_c = k["target"].repeat_interleave(n_tgt)
            tgt_o = torch.arange(n_tgt, device=dev).repeat(len(k["target"]))
            con_c = k["contact"].repeat_interleave(n_tgt)
            con_o = torch.arange(n_tgt, device=dev).repeat(len(k["contact"]))
            pi, pj = k["pairs"].unbind(-1)
            sizes = [len(tab), len(obs_c), len(tgt_c), len(con_c), len(pi)]
            starts = np.cumsum([0] + sizes)
            groups = {g: slice(int(starts[n]), int(starts[n + 1]))
                      for n, g in enumerate(("table", "obstacles", "target", "contact", "self"))
                      if g != "contact" or self.contact}
            capsule = torch.cat([tab, obs_c, tgt_c, con_c, pi])
            other = torch.cat([torch.full_like(tab, -1), obs_o, tgt_o, con_o, pj])
            cm = k["capmask"]
            jmask = torch.cat([cm[tab], cm[obs_c], cm[tgt_c], cm[con_c], cm[pi] - cm[pj]])  # (P, n_chain)
            prim_c = torch.cat([obs_c, tgt_c, con_c])
            r = k["radii"].unsqueeze(-1)                                          # (C, 1)
            normal = torch.zeros(3, len(tab), 1, dtype=r.dtype, device=dev)
            normal[2] = 1.0  # the table's
            k["layouts"][key] = dict(groups=groups, capsule=capsule, other=other, jmask=jmask, prim_c=prim_c,
                                     prim_o=torch.cat([obs_o, tgt_o + n_obs, con_o + n_obs]), tab=tab,
                                     r_tab=r[tab], r_prim=r[prim_c], table_normal=normal,
                                     num_pairs=int(starts[-1]))
        return k["layouts"][key]

    def prepare(self, scene: CollisionScene | None, batch: int, dtype=torch.float64, device="cpu") -> PreparedScene:
        """The scene's part of :meth:`evaluate`, laid out per pair (pass it to :meth:`evaluate`).

        Parameters
        ----------
        scene : CollisionScene or None
            ``None``: table at z = 0 and self-collision only.
        batch : int
            Number of configurations ``B`` it will be evaluated for (the scene's batch, or any
            for a scene of batch 1).
        dtype, device
            Those of the configurations.

        Returns
        -------
        PreparedScene
        """
        scene = CollisionScene() if scene is None else scene
        B, device = int(batch), torch.device(device)
        k = self._consts(dtype, device)
        obs = scene.obstacles if scene.obstacles is not None else Primitives.empty(B, dtype, device)
        tgt = scene.target if scene.target is not None else Primitives.empty(B, dtype, device)
        obs, tgt = self._batch(obs, B, dtype, device), self._batch(tgt, B, dtype, device)
        lay = self._layout(k, obs.num, tgt.num, scene.table_height is not None)
        shapes = R = tr = h = prim_valid = None
        vs = [torch.ones(len(lay["tab"]), B, dtype=torch.bool, device=device)]
        po = lay["prim_o"]
        if len(po):
            code = torch.cat([obs.shape, tgt.shape], 1).T.index_select(0, po)     # (P2, B)
            pose = torch.cat([obs.pose, tgt.pose], 1).permute(2, 3, 1, 0).index_select(2, po)  # (4, 4, P2, B)
            size = torch.cat([obs.size, tgt.size], 1).permute(2, 1, 0).index_select(1, po)     # (3, P2, B)
            valid = torch.cat([obs.mask(), tgt.mask()], 1).T.index_select(0, po)
            shapes = _shapes(code)
            R, tr, h = pose[:3, :3], pose[:3, 3], _half_dims(shapes, size)
            prim_valid = None if bool(valid.all()) else valid
            vs.append(valid)
        vs.append(torch.ones(len(k["pi"]), B, dtype=torch.bool, device=device))
        valid = torch.cat(vs, 0).T.contiguous()                                   # (B, P)
        return PreparedScene(scene, B, dtype, device, lay, shapes, R, tr, h, prim_valid, valid, bool(valid.all()))

    def evaluate(self, q: torch.Tensor, scene: CollisionScene | PreparedScene | None = None,
                 T: torch.Tensor | None = None, jacobian: bool = True) -> CollisionDistances:
        """All signed distances robot-vs-scene and self, flattened to ``P`` pairs, with ``d/dq``.

        Parameters
        ----------
        q : (B, 14) tensor
        scene : CollisionScene, PreparedScene or None
            ``None``: table at z = 0 and self-collision only. A :class:`PreparedScene` (from
            :meth:`prepare`, for ``B`` configurations in ``q``'s dtype and device) saves
            laying the scene out again.
        T : (F, B, 4, 4) tensor or None
            ``robot.forward_kinematics(q)`` if already computed.
        jacobian : bool
            Compute the analytic Jacobian.

        Returns
        -------
        CollisionDistances
            ``d`` is differentiable by autograd as well (through FK).
        """
        if T is None:
            T = self.robot.forward_kinematics(q)  # before any reshape: FK memoises on the tensor itself
        q = self.robot.check_q(q)
        B = q.shape[0]
        prep = scene if isinstance(scene, PreparedScene) else self.prepare(scene, B, T.dtype, T.device)
        if prep.batch != B or prep.dtype != T.dtype or prep.device != T.device:
            raise ValueError(f"scene prepared for {prep.batch} configurations ({prep.dtype}, {prep.device}), "
                             f"got {B} ({T.dtype}, {T.device})")
        k = self._consts(T.dtype, T.device)
        lay = prep.layout
        X = self._ends(T, k)                                                      # (3, 2, C, B)

        ds, ss, ns = [], [], []
        # table: the lower endpoint decides (exact)
        tab = lay["tab"]
        if len(tab):
            Xt = X.index_select(2, tab)                                           # (3, 2, Ct, B)
            za, zb = Xt[2].unbind(0)
            low = za <= zb
            ds.append(torch.minimum(za, zb) - prep.scene.table_height - lay["r_tab"])
            ss.append(torch.where(low, Xt[:, 0], Xt[:, 1]))
            ns.append(lay["table_normal"].expand(3, len(tab), B))
        # obstacles and target: one batched capsule-primitive call, pairs first
        pc = lay["prim_c"]
        if len(pc):
            Xp = X.index_select(2, pc)
            d, s, n = _capsule_primitive(Xp[:, 0], Xp[:, 1], lay["r_prim"], prep.shapes, prep.R, prep.tr, prep.h,
                                         self.points, self.iters)
            ds.append(d if prep.prim_valid is None else torch.where(prep.prim_valid, d, self.pad_distance))
            ss.append(s)
            ns.append(n)
        # self
        pi, pj = k["pi"], k["pj"]
        if len(pi):
            Xi, Xj = X.index_select(2, pi), X.index_select(2, pj)
            d, p1, _, n = _capsule_capsule(Xi[:, 0], Xi[:, 1], k["r_i"], Xj[:, 0], Xj[:, 1], k["r_j"], True)
            ds.append(d)
            ss.append(p1)
            ns.append(n)
        if ds:
            d = torch.cat(ds, 0)                                                  # (P, B)
            s, n = torch.cat(ss, 1), torch.cat(ns, 1)                              # (3, P, B)
        else:
            d = T.new_zeros(0, B)
            s = n = T.new_zeros(3, 0, B)
        J = None
        if jacobian:
            J = self._jacobian(T, s, n, lay["jmask"], k)                          # (B, P, 14)
            if not prep.all_valid:
                J = J * prep.valid.unsqueeze(-1)
        return CollisionDistances(d.T.contiguous(), J, prep.valid, lay["groups"], lay["capsule"],
                                  lay["other"], s.permute(2, 1, 0), n.permute(2, 1, 0))

    def _jacobian(self, T, s, n, jmask, k):
        """(B, P, 14) from witness points ``s`` and normals ``n`` ((3, P, B) tensors)."""
        z, o = self.robot.joint_axes_world(T)                                     # (n_chain, B, 3)
        twist = torch.cat([z, torch.linalg.cross(o, z)], -1)  # revolute joints (Robot.load refuses prismatic ones)
        s, n = s.detach(), n.detach()
        wrench = torch.cat([_cross(s, n), n], 0).permute(2, 1, 0)                 # (B, P, 6)
        Jc = torch.bmm(wrench.contiguous(), twist.permute(1, 2, 0).contiguous())  # (B, P, n_chain)
        B, P, nc = Jc.shape
        return torch.mm((Jc * jmask).view(B * P, nc), k["E"]).view(B, P, -1)    # what `@` folds to

    def distances_and_jacobian(self, q: torch.Tensor, scene: CollisionScene | None = None,
                               T: torch.Tensor | None = None):
        """Signed distances and their analytic Jacobian.

        Parameters
        ----------
        q : (B, 14) tensor
        scene : CollisionScene or None
        T : (F, B, 4, 4) tensor or None

        Returns
        -------
        d : (B, P) tensor
        J : (B, P, 14) tensor
            Pair layout in :meth:`layout`; padded slots hold ``pad_distance`` and zero rows.
        """
        r = self.evaluate(q, scene, T, jacobian=True)
        return r.d, r.J

    def distances(self, q: torch.Tensor, scene: CollisionScene | None = None, T: torch.Tensor | None = None):
        """(B, P) signed distances (no Jacobian; differentiable by autograd)."""
        return self.evaluate(q, scene, T, jacobian=False).d

    def layout(self, scene: CollisionScene | None = None) -> dict:
        """Where each group of pairs sits in ``P`` for ``scene`` (dict of str to slice)."""
        scene = CollisionScene() if scene is None else scene
        k = self._consts(torch.float64, "cpu")
        n_obs = 0 if scene.obstacles is None else scene.obstacles.num
        n_tgt = 0 if scene.target is None else scene.target.num
        return dict(self._layout(k, n_obs, n_tgt, scene.table_height is not None)["groups"])
