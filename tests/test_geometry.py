"""Signed distances (tric.core.geometry) against independent references.

* primitive SDFs against trimesh's mesh proximity queries (trimesh's sign is positive INSIDE),
  with tolerances derived from each mesh's resolution;
* capsule-capsule distances against scipy's bounded minimisation over both segment parameters;
* capsule-primitive distances against dense sampling of the segment with trimesh and with a
  10001-point sampling of the exact SDF (the documented accuracy of the search);
* gradients against central finite differences (float64);
* the collision model: capsules contain the URDF primitives, q = 0 is free of self-collision,
  a posture driven into the table has negative table distances bounded by the primitives'
  own surface samples, the target exemptions, and the analytic Jacobian against finite
  differences and autograd.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from tric.core.geometry import (
    BOX,
    CYLINDER,
    SPHERE,
    CollisionScene,
    Primitives,
    RobotCollisionModel,
    capsule_box_distance,
    capsule_capsule_distance,
    capsule_cylinder_distance,
    capsule_plane_distance,
    capsule_primitive_distance,
    capsule_sphere_distance,
    sdf_box,
    sdf_cylinder,
    sdf_plane,
    sdf_primitive,
    sdf_sphere,
    segment_closest_params,
)

F64 = torch.float64
SECTIONS = 256  # cylinder mesh resolution
SUBDIV = 4  # icosphere subdivisions


def _pose(seed: int, centre=(0.0, 0.0, 0.0), spread: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = np.asarray(centre) + spread * rng.standard_normal(3)
    return T


def _mesh(shape: str, T: np.ndarray, size):
    """trimesh mesh of a primitive and the Hausdorff distance between mesh and exact solid."""
    if shape == "box":
        return trimesh.creation.box(extents=size, transform=T), 0.0
    if shape == "cylinder":
        r, L = size[0], size[1]
        m = trimesh.creation.cylinder(radius=r, height=L, sections=SECTIONS, transform=T)
        return m, r * (1 - np.cos(np.pi / SECTIONS))  # inscribed polygon
    r = size[0]
    m = trimesh.creation.icosphere(subdivisions=SUBDIV, radius=r)
    tol = r - np.abs((m.triangles[:, 0] * m.face_normals).sum(1)).min()  # vertices on the sphere
    m.apply_transform(T)
    return m, tol


def _sizes(shape):
    return {"box": [0.12, 0.2, 0.07], "cylinder": [0.05, 0.3, 0.0], "sphere": [0.08, 0.0, 0.0]}[shape]


# ---------------------------------------------------------------------------------- primitive SDFs
@pytest.mark.parametrize("shape", ["box", "cylinder", "sphere"])
def test_primitive_sdf_matches_trimesh(shape):
    T = _pose(1)
    size = _sizes(shape)
    mesh, tol = _mesh(shape, T, size)
    rng = np.random.default_rng(2)
    half = {"box": 0.5 * np.asarray(size), "cylinder": np.array([size[0], size[0], 0.5 * size[1]]),
            "sphere": np.full(3, size[0])}[shape]
    x = T[:3, 3] + (rng.uniform(-1.6, 1.6, (400, 3)) * half) @ T[:3, :3].T  # around the primitive
    ref = -trimesh.proximity.signed_distance(mesh, x)  # trimesh: positive inside
    assert (ref < 0).sum() > 20 and (ref > 0).sum() > 20  # both sides are exercised
    xt, Tt, st = torch.tensor(x), torch.tensor(T), torch.tensor(size, dtype=F64)
    fn = {"box": lambda: sdf_box(xt, Tt, st), "cylinder": lambda: sdf_cylinder(xt, Tt, st[0], st[1]),
          "sphere": lambda: sdf_sphere(xt, Tt, st[0])}[shape]
    d = fn()
    np.testing.assert_allclose(d.numpy(), ref, atol=tol + 1e-9, rtol=0)
    # the generic entry point and float32 agree
    code = {"box": BOX, "cylinder": CYLINDER, "sphere": SPHERE}[shape]
    dg = sdf_primitive(xt, code, Tt, st)
    np.testing.assert_allclose(dg.numpy(), d.numpy(), atol=1e-12, rtol=0)
    d32 = sdf_primitive(xt.float(), code, Tt.float(), st.float())
    assert d32.dtype == torch.float32
    np.testing.assert_allclose(d32.numpy(), d.numpy(), atol=2e-6, rtol=0)


def test_sdf_broadcasts_over_batch_dims():
    """(B, k, 3) points against (B, 1) shapes of mixed type equal the per-shape functions."""
    B, k = 3, 5
    g = torch.Generator().manual_seed(3)
    x = 0.2 * torch.randn(B, k, 3, generator=g, dtype=F64)
    T = torch.stack([torch.tensor(_pose(s)) for s in range(B)]).unsqueeze(1)
    code = torch.tensor([[BOX], [CYLINDER], [SPHERE]])
    size = torch.tensor([[_sizes("box")], [_sizes("cylinder")], [_sizes("sphere")]], dtype=F64)
    d, n = sdf_primitive(x, code.expand(B, k), T, size, return_normal=True)
    assert d.shape == (B, k) and n.shape == (B, k, 3)
    np.testing.assert_allclose(d[0].numpy(), sdf_box(x[0], T[0], size[0]).numpy(), atol=1e-12)
    np.testing.assert_allclose(d[1].numpy(), sdf_cylinder(x[1], T[1], 0.05, 0.3).numpy(), atol=1e-12)
    np.testing.assert_allclose(d[2].numpy(), sdf_sphere(x[2], T[2], 0.08).numpy(), atol=1e-12)


def test_broadcast_shape_is_torchs_without_its_imports():
    """The distance modules' broadcast_shape gives torch.broadcast_shapes' shapes and refuses what it refuses; building
    a World and evaluating distances in a fresh process does not import sympy (torch.broadcast_shapes' first eager
    call does, 0.2-0.4 s)."""
    import subprocess
    import sys

    from tric.core.geometry._util import broadcast_shape

    for shapes in [((3, 1), (1, 4)), ((), (2, 3)), ((5, 1, 3), (4, 1), (3,)), (torch.Size([2, 1]), (2, 7)),
                   ((0, 1), (1, 5))]:
        assert broadcast_shape(*shapes) == tuple(torch.broadcast_shapes(*shapes))
    with pytest.raises(RuntimeError):
        torch.broadcast_shapes((3,), (4,))
    with pytest.raises(ValueError, match="cannot be broadcast"):
        broadcast_shape((3,), (4,))
    code = ("import sys, torch; from tric.core.robot import Robot; from tric.core.world import World; "
            "from tric.core.geometry import sdf_primitive; w = World(Robot.load()); "
            "sdf_primitive(torch.zeros(4, 3, dtype=torch.float64), 'box', torch.eye(4, dtype=torch.float64), "
            "torch.ones(3, dtype=torch.float64)); print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "False"


@pytest.mark.parametrize("shape", ["box", "cylinder", "sphere", "plane"])
def test_sdf_gradient_wrt_points(shape):
    """Autograd gradient = central differences = the analytic normal (float64)."""
    T = torch.tensor(_pose(4))
    size = torch.tensor(_sizes(shape) if shape != "plane" else [0, 0, 0], dtype=F64)
    g = torch.Generator().manual_seed(5)
    x = (T[:3, 3] + 0.2 * torch.randn(64, 3, generator=g, dtype=F64)).requires_grad_(True)
    if shape == "plane":
        nrm = torch.tensor([0.3, -0.2, 1.0], dtype=F64)
        f = lambda y: sdf_plane(y, T[:3, 3], nrm)  # noqa: E731
    else:
        code = {"box": BOX, "cylinder": CYLINDER, "sphere": SPHERE}[shape]
        f = lambda y: sdf_primitive(y, code, T, size)  # noqa: E731
    (grad,) = torch.autograd.grad(f(x).sum(), x)
    h = 1e-6
    fd = torch.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in torch.eye(3, dtype=F64)], -1).detach()
    np.testing.assert_allclose(grad.numpy(), fd.numpy(), atol=1e-7)
    np.testing.assert_allclose(grad.norm(dim=-1).numpy(), 1.0, atol=1e-9)  # an SDF has unit gradient
    if shape != "plane":
        _, n = sdf_primitive(x.detach(), code, T, size, return_normal=True)
        np.testing.assert_allclose(n.numpy(), grad.numpy(), atol=1e-12)


# ---------------------------------------------------------------------------------- capsule-capsule
def _seg_pairs():
    """Random segment pairs plus the hard cases: parallel (overlapping and not), collinear,
    intersecting, zero-length."""
    rng = np.random.default_rng(6)
    P = [rng.normal(0, 0.1, (4, 3)) for _ in range(40)]
    a = np.array([0.0, 0, 0])
    u = np.array([1.0, 0.2, 0]) / np.linalg.norm([1.0, 0.2, 0])
    P += [
        np.array([a, a + 0.3 * u, a + [0, 0, 0.05], a + [0, 0, 0.05] + 0.2 * u]),          # parallel, overlapping
        np.array([a, a + 0.3 * u, a + 0.5 * u + [0, 0.04, 0], a + 0.9 * u + [0, 0.04, 0]]),  # parallel, apart
        np.array([a, a + 0.3 * u, a + 0.1 * u, a + 0.5 * u]),                                # collinear overlap
        np.array([a, a + 0.3 * u, a + 0.5 * u, a + 0.7 * u]),                                # collinear apart
        np.array([[-0.1, 0, 0], [0.1, 0, 0], [0, -0.1, 0], [0, 0.1, 0]]),                    # intersecting
        np.array([a, a, a + [0.1, 0.1, 0], a + [0.1, -0.1, 0.2]]),                           # point vs segment
        np.array([a, a, a + [0.1, 0.1, 0], a + [0.1, 0.1, 0]]),                              # point vs point
        np.array([a, a + 0.3 * u, a + [0, 0, 0.05] + 0.2 * u, a + [0, 0, 0.05] + 0.2 * u * (1 + 1e-9)]),
    ]
    # nearly parallel
    P.append(np.array([a, a + 0.3 * u, a + [0, 0, 0.03], a + [0, 0, 0.03] + 0.3 * u + [0, 1e-7, 0]]))
    return np.stack(P)


def _segment_distance_scipy(p):
    """Bounded L-BFGS-B over both segment parameters, started at the best point of a 41 x 41 grid."""
    a1, b1, a2, b2 = p
    d1, d2 = b1 - a1, b2 - a2

    def f(x):
        v = a1 + x[0] * d1 - a2 - x[1] * d2
        return v @ v, np.array([2 * v @ d1, -2 * v @ d2])

    g = np.linspace(0, 1, 41)
    S, T = np.meshgrid(g, g, indexing="ij")
    V = a1 + S[..., None] * d1 - a2 - T[..., None] * d2
    k = np.unravel_index(np.argmin((V * V).sum(-1)), S.shape)
    r = minimize(f, [S[k], T[k]], jac=True, method="L-BFGS-B", bounds=[(0, 1), (0, 1)],
                 options=dict(ftol=1e-16, gtol=1e-14, maxiter=500))
    return np.sqrt(max(min(r.fun, (V * V).sum(-1).min()), 0.0))


def test_capsule_capsule_exact_against_scipy():
    P = _seg_pairs()
    r1, r2 = 0.02, 0.03
    Pt = torch.tensor(P)
    d = capsule_capsule_distance(Pt[:, 0], Pt[:, 1], r1, Pt[:, 2], Pt[:, 3], r2)
    ref = np.array([_segment_distance_scipy(p) for p in P]) - r1 - r2
    np.testing.assert_allclose(d.numpy(), ref, atol=1e-9, rtol=0)
    # the closest parameters reproduce the distance, and float32 agrees
    s, t = segment_closest_params(Pt[:, 0], Pt[:, 1], Pt[:, 2], Pt[:, 3])
    assert ((s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)).all()
    p1 = Pt[:, 0] + s[:, None] * (Pt[:, 1] - Pt[:, 0])
    p2 = Pt[:, 2] + t[:, None] * (Pt[:, 3] - Pt[:, 2])
    np.testing.assert_allclose((p1 - p2).norm(dim=-1).numpy() - r1 - r2, ref, atol=1e-9)
    d32 = capsule_capsule_distance(*(Pt[:, i].float() for i in (0, 1)), r1, *(Pt[:, i].float() for i in (2, 3)), r2)
    np.testing.assert_allclose(d32.numpy(), ref, atol=2e-6)


def test_capsule_capsule_gradient_and_normal():
    P = torch.tensor(_seg_pairs()[:40]).requires_grad_(True)  # generic random pairs
    f = lambda X: capsule_capsule_distance(X[:, 0], X[:, 1], 0.02, X[:, 2], X[:, 3], 0.03)  # noqa: E731
    (g,) = torch.autograd.grad(f(P).sum(), P)
    h = 1e-6
    fd = torch.zeros_like(P)
    for i in range(4):
        for k in range(3):
            E = torch.zeros_like(P)
            E[:, i, k] = h
            fd[:, i, k] = (f(P + E) - f(P - E)) / (2 * h)
    np.testing.assert_allclose(g.numpy(), fd.detach().numpy(), atol=1e-6)
    # translating capsule 1 by delta changes the distance by n . delta
    _, (_, _, n) = capsule_capsule_distance(P[:, 0], P[:, 1], 0.02, P[:, 2], P[:, 3], 0.03, return_witness=True)
    np.testing.assert_allclose((g[:, 0] + g[:, 1]).numpy(), n.detach().numpy(), atol=1e-9)


# ---------------------------------------------------------------------------------- capsule-primitive
def _segments(seed: int, T: np.ndarray, n: int, through: int):
    """``n`` random segments near the primitive, the first ``through`` of them through its centre."""
    rng = np.random.default_rng(seed)
    c = T[:3, 3]
    a = c + rng.uniform(-0.3, 0.3, (n, 3))
    u = rng.standard_normal((n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    b = a + rng.uniform(0.02, 0.35, (n, 1)) * u
    a[:through] = c + rng.uniform(-0.02, 0.02, (through, 3)) - 0.1 * u[:through]
    b[:through] = a[:through] + 0.2 * u[:through]
    return a, b


@pytest.mark.parametrize("shape,n", [("box", 40), ("cylinder", 8), ("sphere", 8)])
def test_capsule_primitive_against_trimesh_dense(shape, n):
    T = _pose(7)
    size = _sizes(shape)
    mesh, tol = _mesh(shape, T, size)
    a, b = _segments(8, T, n, through=2)
    r = 0.015
    N = 201
    ts = np.linspace(0, 1, N)
    pts = a[:, None] + ts[None, :, None] * (b - a)[:, None]
    ref = -trimesh.proximity.signed_distance(mesh, pts.reshape(-1, 3)).reshape(n, N)
    dense = ref.min(1) - r
    L = np.linalg.norm(b - a, axis=1)
    At, Bt, Tt, St = torch.tensor(a), torch.tensor(b), torch.tensor(T), torch.tensor(size, dtype=F64)
    if shape == "box":
        d, (s, nrm) = capsule_box_distance(At, Bt, r, Tt, St, return_witness=True)
    elif shape == "cylinder":
        d, (s, nrm) = capsule_cylinder_distance(At, Bt, r, Tt, St[0], St[1], return_witness=True)
    else:
        d, (s, nrm) = capsule_sphere_distance(At, Bt, r, Tt, St[0], return_witness=True)
    d = d.numpy()
    assert (d < 0).sum() >= 2 and (d > 0).sum() >= 2
    # never worse than the dense samples, never below what they allow (Lipschitz bound)
    assert np.all(d <= dense + tol + 1e-9)
    assert np.all(d >= dense - L / (2 * (N - 1)) - tol - 1e-9)
    # the value is the primitive's distance at the returned witness point
    at_s = -trimesh.proximity.signed_distance(mesh, s.numpy())
    np.testing.assert_allclose(d + r, at_s, atol=tol + 1e-9)
    np.testing.assert_allclose(nrm.norm(dim=-1).numpy(), 1.0, atol=1e-12)


@pytest.mark.parametrize("shape", [BOX, CYLINDER])
def test_capsule_search_meets_documented_accuracy(shape):
    """Against 10001 samples of the exact SDF: ~exact outside, within L*h/2 when penetrating."""
    g = np.random.default_rng(9)
    n = 200
    T = torch.tensor(np.stack([_pose(100 + i, spread=0.1) for i in range(n)]))
    a = torch.tensor(g.normal(0, 0.15, (n, 3)))
    u = torch.nn.functional.normalize(torch.tensor(g.standard_normal((n, 3))), dim=-1)
    b = a + torch.tensor(g.uniform(0.0, 0.3, (n, 1))) * u
    a[:50] = T[:50, :3, 3] + 0.01 * torch.tensor(g.standard_normal((50, 3))) - 0.15 * u[:50]  # through the body
    b[:50] = a[:50] + 0.3 * u[:50]
    size = torch.tensor(g.uniform(0.02, 0.12, (n, 3)))
    if shape == CYLINDER:
        size[:, 2] = 0
    N = 10001
    ts = torch.linspace(0, 1, N, dtype=F64)
    pts = a[:, None] + ts[None, :, None] * (b - a)[:, None]
    dense = sdf_primitive(pts, shape, T[:, None], size[:, None]).min(1).values
    L = (b - a).norm(dim=-1)
    d = capsule_primitive_distance(a, b, 0.0, shape, T, size)  # defaults: 16 points, 4 rounds
    h = (1 / 15) * (2 / 15) ** 3
    slack = L / (2 * (N - 1))  # how far the dense minimum may sit above the true one
    out = dense > 1e-3
    assert out.sum() > 100 and (~out).sum() > 40
    assert torch.all(d >= dense - slack - 1e-12)  # never below the true distance
    assert torch.all((d - dense)[out] <= 1e-8)
    assert torch.all((d - dense)[~out] <= L[~out] * h / 2 + 1e-12)


def test_capsule_sphere_is_exact_and_plane_matches_surface_samples():
    g = np.random.default_rng(10)
    a, b = torch.tensor(g.normal(0, 0.2, (50, 3))), torch.tensor(g.normal(0, 0.2, (50, 3)))
    c = torch.tensor(g.normal(0, 0.1, (50, 3)))
    T = torch.eye(4, dtype=F64).repeat(50, 1, 1)
    T[:, :3, 3] = c
    d = capsule_sphere_distance(a, b, 0.02, T, 0.05)
    # exact: the projection of the centre, computed here with numpy
    an, bn, cn = a.numpy(), b.numpy(), c.numpy()
    t = np.clip(((cn - an) * (bn - an)).sum(1) / ((bn - an) ** 2).sum(1), 0, 1)
    ref = np.linalg.norm(an + t[:, None] * (bn - an) - cn, axis=1) - 0.07
    np.testing.assert_allclose(d.numpy(), ref, atol=1e-13)
    # plane: the lowest of many points on the capsule surface
    nrm = torch.tensor([0.2, 0.1, 1.0], dtype=F64)
    dp = capsule_plane_distance(a, b, 0.02, [0.0, 0.0, -0.1], nrm)
    un = nrm.numpy() / np.linalg.norm(nrm.numpy())
    s = np.linspace(0, 1, 101)
    axis_pts = an[:, None] + s[None, :, None] * (bn - an)[:, None]
    lowest = ((axis_pts - [0, 0, -0.1]) @ un).min(1) - 0.02  # the sphere swept along the axis
    np.testing.assert_allclose(dp.numpy(), lowest, atol=1e-12)


def test_capsule_primitive_gradients():
    """Autograd w.r.t. endpoints, pose and size vs central differences, for segments outside."""
    g = np.random.default_rng(11)
    n = 30
    T = torch.tensor(np.stack([_pose(200 + i, spread=0.0) for i in range(n)]))
    a = torch.tensor(g.normal(0, 0.2, (n, 3)))
    a = a + 0.25 * torch.nn.functional.normalize(a, dim=-1)  # start outside
    b = a + 0.1 * torch.nn.functional.normalize(torch.tensor(g.standard_normal((n, 3))), dim=-1)
    shape = torch.tensor([BOX, CYLINDER, SPHERE] * (n // 3))
    size = torch.tensor(g.uniform(0.03, 0.1, (n, 3)))
    X = torch.cat([a, b, size], -1).requires_grad_(True)

    def f(X):
        return capsule_primitive_distance(X[:, :3], X[:, 3:6], 0.01, shape, T, X[:, 6:], iters=8)

    assert (f(X) > 0).all()
    (grad,) = torch.autograd.grad(f(X).sum(), X)
    h = 1e-6
    fd = torch.stack([(f(X + h * e) - f(X - h * e)) / (2 * h) for e in torch.eye(9, dtype=F64)], -1)
    np.testing.assert_allclose(grad.numpy(), fd.detach().numpy(), atol=1e-6)
    # d(distance)/d(translation of the capsule) is the witness normal
    _, (_, nrm) = capsule_primitive_distance(a, b, 0.01, shape, T, size, iters=8, return_witness=True)
    np.testing.assert_allclose((grad[:, :3] + grad[:, 3:6]).numpy(), nrm.numpy(), atol=1e-7)


# ---------------------------------------------------------------------------------- collision model
@pytest.fixture(scope="module")
def model(robot):
    return RobotCollisionModel(robot)


def _surface_samples(prim, n: int, seed: int) -> np.ndarray:
    """Points on a URDF primitive's surface (link frame): faces, rims and corners included."""
    rng = np.random.default_rng(seed)
    if prim.shape == "box":
        h = 0.5 * np.asarray(prim.size)
        p = rng.uniform(-1, 1, (n, 3)) * h
        k = rng.integers(0, 3, n)
        p[np.arange(n), k] = np.sign(rng.uniform(-1, 1, n)) * h[k]
        corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * h
        p = np.concatenate([p, corners])
    elif prim.shape == "cylinder":
        r, L = prim.size
        th = rng.uniform(0, 2 * np.pi, n)
        z = rng.uniform(-L / 2, L / 2, n)
        side = np.stack([r * np.cos(th), r * np.sin(th), z], 1)
        rr = r * np.sqrt(rng.uniform(0, 1, n))
        cap = np.stack([rr * np.cos(th), rr * np.sin(th), np.sign(z) * L / 2], 1)
        rim = np.stack([r * np.cos(th), r * np.sin(th), np.sign(z) * L / 2], 1)
        p = np.concatenate([side, cap, rim])
    else:
        u = rng.standard_normal((n, 3))
        p = prim.size[0] * u / np.linalg.norm(u, axis=1, keepdims=True)
    return p @ prim.origin[:3, :3].T + prim.origin[:3, 3]


def _point_capsule_np(p, a, b, r):
    d = b - a
    dd = d @ d
    t = np.zeros(len(p)) if dd == 0 else np.clip((p - a) @ d / dd, 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1) - r


def test_capsules_contain_urdf_primitives(robot, model, random_q):
    """Surface points of every URDF primitive lie inside its link's capsules, in world poses."""
    q = random_q(robot, 3, 12)
    T = robot.forward_kinematics(q)
    ends, radii = model.capsules(T)
    assert ends.shape == (3, model.num_capsules, 2, 3) and radii.shape == (model.num_capsules,)
    for i, prim in enumerate(robot.collision_primitives):
        pts = _surface_samples(prim, 500, i)
        caps = [c for c, link in enumerate(model.capsule_links) if link == prim.link]
        Tl = T[robot.frame_to_idx[prim.link]].numpy()
        for b in range(q.shape[0]):
            w = pts @ Tl[b, :3, :3].T + Tl[b, :3, 3]
            inside = np.min([_point_capsule_np(w, ends[b, c, 0].numpy(), ends[b, c, 1].numpy(), float(radii[c]))
                             for c in caps], axis=0)
            assert inside.max() <= 1e-9, (prim.link, inside.max())


def _capsule_caps_np(a, b, r, n: int, seed: int) -> np.ndarray:
    """Points on a capsule's two hemispherical caps (its points farthest from anything convex
    inside it lie there: every capsule point is a convex combination of cap points)."""
    rng = np.random.default_rng(seed)
    ax = b - a
    z = ax / np.linalg.norm(ax) if np.linalg.norm(ax) > 0 else np.array([0.0, 0.0, 1.0])
    u = rng.standard_normal((n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.where((u @ z)[:, None] >= 0, b, a) + r * u


def test_reported_overshoot_against_trimesh(robot, model):
    """Each fit's overshoot (farthest capsule point from the primitive) matches trimesh's closest points."""
    prims = {p.link: p for p in robot.collision_primitives}
    checked = 0
    for k, f in enumerate(model.fits):
        if f.link not in ("arm_2_link", "sdh_palm_link", "sdh_finger_11_link", "sdh_finger_12_link",
                          "sdh_finger_13_link"):
            continue
        prim = prims[f.link]
        mesh, tol = _mesh(prim.shape, prim.origin, list(prim.size) if prim.shape == "box" else list(prim.size) + [0])
        pts = _capsule_caps_np(f.a, f.b, f.radius, 4000, k)
        _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
        far = dist.max()  # capsule surface points are outside (or on) the primitive
        assert far <= f.overshoot + tol + 1e-9
        assert far >= f.overshoot - 0.01 * f.radius - tol  # random samples come close to the maximum
        checked += 1
    assert checked == 7


def test_palm_split_keeps_its_face_tight(robot, model):
    """One capsule would inflate the flat palm's top face by >3 cm; the default split by <5 mm."""
    one = RobotCollisionModel(robot, splits={})
    palm = [f for f in model.fits if f.link == "sdh_palm_link"]
    palm1 = [f for f in one.fits if f.link == "sdh_palm_link"]
    assert len(palm) == 3 and len(palm1) == 1
    assert max(f.extent_overshoot[2] for f in palm) < 0.005
    assert palm1[0].extent_overshoot[2] > 0.03


def test_self_collision_exclusions(robot, model):
    q0 = torch.zeros(1, robot.dof, dtype=F64)
    d = model.self_distances(robot.forward_kinematics(q0))[0]
    assert len(d) == len(model.self_pair_links) > 50
    assert d.min() >= 0  # q = 0 is collision-free after the exclusions
    excluded = {(a, b): why for a, b, why in model.self_excluded}
    # every parent/child pair of capsule links is excluded
    for child, parent in robot.parent_link.items():
        if child in model.capsule_links and parent in model.capsule_links:
            assert ("parent/child" in excluded.get((parent, child), "")
                    or "parent/child" in excluded.get((child, parent), ""))
    # the overlap exclusions are exactly the non-adjacent link pairs overlapping at q = 0,
    # checked here by dense sampling of the two segments (an independent upper bound)
    ends, radii = model.capsules(robot.forward_kinematics(q0))
    ends, radii = ends[0].numpy(), radii.numpy()
    s = np.linspace(0, 1, 201)

    def sampled(i, j):
        p = ends[i, 0] + s[:, None] * (ends[i, 1] - ends[i, 0])
        r = ends[j, 0] + s[:, None] * (ends[j, 1] - ends[j, 0])
        return np.linalg.norm(p[:, None] - r[None], axis=-1).min() - radii[i] - radii[j]

    overlap = [(a, b) for (a, b), why in excluded.items() if why.startswith("within")]
    assert ("arm_0_link", "arm_2_link") in overlap  # the base column and the upper arm at the shoulder
    for i, li in enumerate(model.capsule_links):
        for j in range(i + 1, model.num_capsules):
            lj = model.capsule_links[j]
            if li == lj or "parent/child" in excluded.get((li, lj), ""):
                continue
            ds = sampled(i, j)
            if ds < -1e-3:
                assert (li, lj) in overlap
            if (li, lj) not in overlap:
                assert ds >= 0
    # extra exclusions are honoured
    extra = RobotCollisionModel(robot, extra_self_exclusions=[("arm_2_link", "arm_4_link")])
    assert ("arm_2_link", "arm_4_link") in model.self_pair_links
    assert ("arm_2_link", "arm_4_link") not in extra.self_pair_links


def test_table_penetration(robot, model):
    """Shoulder and elbow bent 1.2 rad drive the hand below the table top."""
    q = torch.zeros(2, robot.dof, dtype=F64)
    q[1, robot.joint_names.index("arm_2_joint")] = 1.2
    q[1, robot.joint_names.index("arm_4_joint")] = 1.2
    T = robot.forward_kinematics(q)
    res = model.evaluate(q, CollisionScene())
    dt = res.d[:, res.groups["table"]]
    caps = res.capsule[res.groups["table"]].tolist()
    assert dt[0].min() > 0  # upright: clear of the table
    assert set(model.capsule_links[c] for c in caps).isdisjoint({"arm_0_link", "arm_1_link"})
    # bent: each capsule's table distance is at most the lowest point of its URDF primitive
    # and at least that minus the capsule's overshoot
    prims = {p.link: p for p in robot.collision_primitives}
    fits = model.fits
    for k, c in enumerate(caps):
        link = model.capsule_links[c]
        pts = _surface_samples(prims[link], 2000, c)
        Tl = T[robot.frame_to_idx[link], 1].numpy()
        lowest = (pts @ Tl[:3, :3].T + Tl[:3, 3])[:, 2].min()
        assert float(dt[1, k]) <= lowest + 1e-9
        assert float(dt[1, k]) >= lowest - fits[c].overshoot - 1e-4  # rim sampling error < 1e-4
    palm = [k for k, c in enumerate(caps) if model.capsule_links[c] == "sdh_palm_link"]
    assert (dt[1, palm] < -0.05).all()
    # without exemptions the base column, standing on the table, reaches into it
    free = RobotCollisionModel(robot, table_exempt=())
    d0 = free.table_distances(robot.forward_kinematics(q[:1]))[0]
    assert d0[free.capsule_links.index("arm_0_link")] < 0


def _sphere_at(points: torch.Tensor, r: float) -> Primitives:
    T = torch.eye(4, dtype=F64).repeat(points.shape[0], 1, 1)
    T[:, :3, 3] = points
    return Primitives.single("sphere", T, [r, 0.0, 0.0])


def test_target_exempts_fingers_not_palm(robot, model):
    q = torch.zeros(2, robot.dof, dtype=F64)
    tips = robot.link_poses(q, ["tip_1"])[:, 0, :3, 3]
    palm = robot.link_poses(q, ["sdh_palm_link"])[:, 0, :3, 3]
    centre = torch.stack([tips[0], palm[1] + torch.tensor([0.0, 0.0, 0.06], dtype=F64)])
    scene = CollisionScene(obstacles=_sphere_at(centre, 0.02), target=_sphere_at(centre, 0.02))
    res = model.evaluate(q, scene)
    tgt, obs = res.groups["target"], res.groups["obstacles"]
    tgt_links = {model.capsule_links[c] for c in res.capsule[tgt].tolist()}
    assert not any(("finger" in n or "thumb" in n) for n in tgt_links)
    assert "sdh_palm_link" in tgt_links and "arm_7_link" in tgt_links
    assert set(model.target_exempt_links) == {n for n in robot.frame_to_idx
                                              if n.startswith("sdh_") and ("finger" in n or "thumb" in n)}
    # scene 0: a sphere at fingertip 1 touches the finger (as an obstacle) but not the checked links
    assert res.d[0, obs].min() < 0 and res.d[0, tgt].min() > 0
    # scene 1: a sphere sunk into the palm penetrates as target and as obstacle
    assert res.d[1, tgt].min() < 0 and res.d[1, obs].min() < 0


def _near_scene(robot, q):
    """A box, a cylinder and a sphere 15-20 cm from the palm centre, and a target sphere there."""
    B = q.shape[0]
    pc = robot.link_poses(q, ["palm_center"])[:, 0]
    pose = torch.tensor(np.stack([[_pose(300 + 3 * b + i, spread=0.0) for i in range(3)] for b in range(B)]))
    pose[..., :3, 3] = pc[:, None, :3, 3] + torch.tensor([[0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.18]], dtype=F64)
    obs = Primitives(torch.tensor([[BOX, CYLINDER, SPHERE]] * B), pose,
                     torch.tensor([[[0.1, 0.2, 0.05], [0.05, 0.2, 0.0], [0.06, 0.0, 0.0]]] * B, dtype=F64))
    return CollisionScene(obs, _sphere_at(pc[:, :3, 3], 0.05))


def test_jacobian_against_finite_differences_and_autograd(robot, random_q):
    model = RobotCollisionModel(robot, iters=6)  # a finer search: FD of ~1e-17 m noise
    g = torch.Generator().manual_seed(13)
    q = robot.clamp(0.35 * torch.randn(4, robot.dof, generator=g, dtype=F64))
    scene = _near_scene(robot, q)
    d, J = model.distances_and_jacobian(q, scene)
    P = d.shape[1]
    assert J.shape == (4, P, robot.dof)
    h = 1e-6
    fwd, bwd = torch.empty_like(J), torch.empty_like(J)
    for j in range(robot.dof):
        e = torch.zeros(robot.dof, dtype=F64)
        e[j] = h
        fwd[..., j] = (model.distances(q + e, scene) - d) / h
        bwd[..., j] = (d - model.distances(q - e, scene)) / h
    smooth = ((fwd - bwd).abs() < 1e-4).all(-1)  # leave out pairs whose closest features switch here
    assert smooth.float().mean() > 0.95
    for name, sl in model.layout(scene).items():
        assert smooth[:, sl].any(), name
    np.testing.assert_allclose(J[smooth].numpy(), (0.5 * (fwd + bwd))[smooth].numpy(), atol=1e-7)
    # autograd through pytorch-kinematics' FK gives the same Jacobian (default model)
    model4 = RobotCollisionModel(robot)
    d4, J4 = model4.distances_and_jacobian(q, scene)
    w = torch.rand(d.shape, generator=g, dtype=F64) * smooth  # random weights on the smooth pairs
    qa = q.clone().requires_grad_(True)
    (ga,) = torch.autograd.grad((w * model4.distances(qa, scene)).sum(), qa)
    np.testing.assert_allclose(ga.numpy(), torch.einsum("bp,bpk->bk", w, J4).numpy(), atol=1e-10)
    # float32 agrees with float64
    sc32 = CollisionScene(scene.obstacles.to(torch.float32), scene.target.to(torch.float32))
    d32, J32 = model4.distances_and_jacobian(q.float(), sc32)
    assert d32.dtype == torch.float32 and J32.dtype == torch.float32
    np.testing.assert_allclose(d32.numpy(), d4.numpy(), atol=2e-5)
    np.testing.assert_allclose(J32[smooth].numpy(), J4[smooth].numpy(), atol=2e-3)


def _padded(robot, seed, valid):
    """Three random configurations, a scene near them and the same scene with obstacle slots masked by ``valid``."""
    g = torch.Generator().manual_seed(seed)
    q = robot.clamp(0.3 * torch.randn(3, robot.dof, generator=g, dtype=F64))
    scene = _near_scene(robot, q)
    padded = CollisionScene(Primitives(scene.obstacles.shape, scene.obstacles.pose, scene.obstacles.size, valid),
                            scene.target)
    return q, scene, padded


def test_padding_layout_and_batching(robot, model):
    valid = torch.tensor([[True, False, True], [True, True, True], [False, False, False]])
    q, scene, padded = _padded(robot, 14, valid)
    res = model.evaluate(q, padded)
    lay = model.layout(padded)
    C, Ct, Cg, S = model.num_capsules, len(model.table_capsules), len(model.target_capsules), len(model.self_pairs)
    assert [lay[k].stop - lay[k].start for k in ("table", "obstacles", "target", "self")] == [Ct, 3 * C, Cg, S]
    obs = res.d[:, lay["obstacles"]].reshape(3, C, 3)
    vmask = res.valid[:, lay["obstacles"]].reshape(3, C, 3)
    assert torch.equal(vmask, valid[:, None].expand(3, C, 3))
    assert (obs[~vmask] == model.pad_distance).all()
    assert (res.J[:, lay["obstacles"]].reshape(3, C, 3, -1)[~vmask] == 0).all()
    # valid slots equal the (B, C, O) autograd-friendly path and per-scene evaluation
    full = model.primitive_distances(robot.forward_kinematics(q), scene.obstacles)
    np.testing.assert_allclose(obs[vmask].numpy(), full[vmask].numpy(), atol=1e-12)
    for b in range(3):
        one = CollisionScene(Primitives(*(x[b:b + 1] for x in (padded.obstacles.shape, padded.obstacles.pose,
                                                               padded.obstacles.size, valid))),
                             Primitives(*(x[b:b + 1] for x in (scene.target.shape, scene.target.pose,
                                                               scene.target.size))))
        rb = model.evaluate(q[b:b + 1], one)
        np.testing.assert_allclose(rb.d[0].numpy(), res.d[b].numpy(), atol=1e-12)
        np.testing.assert_allclose(rb.J[0].numpy(), res.J[b].numpy(), atol=1e-12)
    # a scene of batch 1 is shared by every configuration
    shared = CollisionScene(Primitives(*(x[:1] for x in (scene.obstacles.shape, scene.obstacles.pose,
                                                         scene.obstacles.size))), None)
    r1 = model.evaluate(q, shared)
    assert r1.d.shape == (3, lay["target"].start + S)
    np.testing.assert_allclose(r1.d[0].numpy(), model.evaluate(q[:1], shared).d[0].numpy(), atol=1e-12)


def test_prepared_scene_gives_the_same_distances(robot, model):
    """A scene laid out once (:meth:`RobotCollisionModel.prepare`) gives the distances, Jacobians and
    witnesses of evaluating the scene itself, bit for bit, for every configuration batch it serves;
    a mismatched batch is refused."""
    valid = torch.tensor([[True, False, True], [True, True, True], [False, False, True]])
    q, scene, padded = _padded(robot, 15, valid)
    shared = CollisionScene(Primitives(*(x[:1] for x in (scene.obstacles.shape, scene.obstacles.pose,
                                                         scene.obstacles.size))), None)
    for sc in (scene, padded, shared, None):
        prep = model.prepare(sc, 3, F64)
        for qq in (q, robot.clamp(q + 0.05)):
            a, b = model.evaluate(qq, sc), model.evaluate(qq, prep)
            for name in ("d", "J", "valid", "points", "normals"):
                assert torch.equal(getattr(a, name), getattr(b, name)), name
            assert a.groups == b.groups
    assert not model.prepare(padded, 3, F64).all_valid and model.prepare(scene, 3, F64).all_valid
    with pytest.raises(ValueError, match="prepared for 3"):
        model.evaluate(q[:2], model.prepare(scene, 3, F64))


def test_shape_specific_parts_match_the_mixed_formula():
    """The SDF and capsule distances compute the parts of their formula for the shapes present only:
    each shape alone gives, bit for bit, what it gives in a batch mixing all three."""
    g = torch.Generator().manual_seed(16)
    n = 60
    code = torch.tensor([SPHERE, BOX, CYLINDER]).repeat(n // 3)
    pose = torch.tensor(np.stack([_pose(400 + i, spread=0.02) for i in range(n)]))
    size = 0.05 + 0.1 * torch.rand(n, 3, generator=g, dtype=F64)
    x = 0.15 * torch.randn(n, 3, generator=g, dtype=F64)  # inside and outside
    a, b = 0.2 * torch.randn(n, 3, generator=g, dtype=F64), 0.2 * torch.randn(n, 3, generator=g, dtype=F64)
    d, nrm = sdf_primitive(x, code, pose, size, return_normal=True)
    dc, (s, nc) = capsule_primitive_distance(a, b, 0.01, code, pose, size, return_witness=True)
    for c in (SPHERE, BOX, CYLINDER):
        m = code == c
        d1, n1 = sdf_primitive(x[m], code[m], pose[m], size[m], return_normal=True)
        assert torch.equal(d1, d[m]) and torch.equal(n1, nrm[m])
        dc1, (s1, nc1) = capsule_primitive_distance(a[m], b[m], 0.01, code[m], pose[m], size[m], return_witness=True)
        assert torch.equal(dc1, dc[m]) and torch.equal(s1, s[m]) and torch.equal(nc1, nc[m])


@pytest.mark.parametrize("shape", [(5, 147, 1), (5, 147, 15), (5, 3), (1, 4)])
def test_first_minimum_index_is_argmin(shape):
    """``_argmin0`` (the segment search's choice among its 5 candidates) is ``argmin(0)``: the first
    minimum, ties included; a row with a NaN gets a valid index instead of one past the end."""
    from tric.core.geometry.capsules import _argmin0

    g = torch.Generator().manual_seed(3)
    f = torch.randint(0, 3, shape, generator=g).to(torch.float64)  # many ties
    f += torch.rand(shape, generator=g, dtype=torch.float64) * (torch.rand(shape, generator=g) < 0.5)
    got = _argmin0(f)
    assert got.dtype == torch.long and torch.equal(got, f.argmin(0))
    f.view(shape[0], -1)[:, 0] = float("nan")
    assert 0 <= int(_argmin0(f).view(-1)[0]) < shape[0]
