"""Small helpers shared by the distance modules: shape codes, component-first vectors, local signed distances."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

SPHERE, BOX, CYLINDER = 0, 1, 2
"""Shape codes used in :class:`Primitives` (and in ``shape`` arguments)."""

SHAPE_CODES = {"sphere": SPHERE, "box": BOX, "cylinder": CYLINDER}

_BIG = 1.0e6  # a size that never binds (unused q-components of spheres and cylinders)


def broadcast_shape(*shapes) -> tuple:
    """The shape the given shapes broadcast to (``numpy.broadcast_shapes``; a ``ValueError`` naming the two that clash).

    Not ``torch.broadcast_shapes``: in eager mode it is pure Python over ``torch._refs`` (about 13 us a call
    against about 2 here) and its first call imports sympy through ``torch.fx.experimental.symbolic_shapes``
    (0.2-0.4 s of every process that builds a :class:`tric.core.world.World`). The shape is the same.
    """
    return tuple(np.broadcast_shapes(*(tuple(s) for s in shapes)))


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
    """The three components of a (3, ...) tensor (views; one ``unbind``, not three ``select``s)."""
    x, y, z = v.unbind(0)
    return x, y, z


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


