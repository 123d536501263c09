"""The grasp error (tric.core.metrics): calibration, monotonicity and bounds on constructed fingertip
geometry, and the robot version against fingertip poses from yourdfpy and a NumPy sphere SDF."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tric.core.description import default_description
from tric.core.metrics import SIGMA, SUCCESS_THRESHOLD, grasp_error, grasp_error_terms

TIPS = default_description().tips

f64 = torch.float64


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=f64)


def _random_rotation(g):
    Q, R = torch.linalg.qr(torch.randn(3, 3, generator=g, dtype=f64))
    Q = Q * torch.sign(torch.diagonal(R))
    return Q * torch.sign(torch.det(Q))


def _three_tips(tilt_deg, rotation=None):
    """Outward normals of three contacts 120 degrees apart on a sphere's equator and pad normals
    at ``tilt_deg`` from the inward normals, all turned the same way about the vertical (so the pads
    still oppose: their sum is zero). Returns (normal (1, 3, 3), z (1, 3, 3))."""
    ang = torch.tensor([0.0, 2 * math.pi / 3, 4 * math.pi / 3], dtype=f64)
    n = torch.stack([torch.cos(ang), torch.sin(ang), torch.zeros(3, dtype=f64)], -1)
    z = -n @ _rot_z(math.radians(tilt_deg)).T
    if rotation is not None:
        n, z = n @ rotation.T, z @ rotation.T
    return n.unsqueeze(0), z.unsqueeze(0)


# ------------------------------------------------------------------------------------ calibration
@pytest.mark.parametrize("signs", [(1, 1, 1), (-1, -1, -1), (1, -1, 1), (-1, 1, 1)])
def test_worst_good_grasp_scores_below_threshold(signs):
    """All three tips 5 mm off the surface (outside or inside) and 20 degrees off, pads opposing."""
    g = torch.Generator().manual_seed(4)
    for rot in (None, _random_rotation(g), _random_rotation(g)):
        n, z = _three_tips(20.0, rot)
        torch.testing.assert_close(z.sum(1), torch.zeros(1, 3, dtype=f64), rtol=0, atol=1e-15)
        cos = (n * z).sum(-1)
        torch.testing.assert_close(cos, torch.full((1, 3), -math.cos(math.radians(20)), dtype=f64), rtol=0, atol=1e-15)
        sdf = 0.005 * torch.tensor([signs], dtype=f64)
        out = grasp_error_terms(sdf, n, z)
        ref = 1.0 - math.exp(-((0.005 / SIGMA) ** 2 + (1.0 - math.cos(math.radians(20)))))
        assert float(out["grasp_error"][0]) == pytest.approx(ref, abs=1e-12)
        assert float(out["grasp_error"][0]) < SUCCESS_THRESHOLD
        assert float(out["opposition"][0]) == pytest.approx(0.0, abs=1e-15)
    # the bound is not loose by accident: this in-plane case is ~0.146
    assert ref == pytest.approx(0.1461, abs=1e-3)


@pytest.mark.parametrize("sign", [1, -1])
def test_worst_case_good_grasp_tilted_out_of_plane(sign):
    """The worst case of the calibration: all tips 5 mm off and all pads tilted 20 degrees the same
    way out of their plane, so the pads no longer oppose (the hull sits sin 20 from the origin):
    still below 0.25, and only just (with sigma = 0.015 m it would be 0.2507)."""
    ang = torch.tensor([0.0, 2 * math.pi / 3, 4 * math.pi / 3], dtype=f64)
    n = torch.stack([torch.cos(ang), torch.sin(ang), torch.zeros(3, dtype=f64)], -1)
    t = math.radians(20)
    z = -math.cos(t) * n + sign * math.sin(t) * torch.tensor([0.0, 0.0, 1.0], dtype=f64)
    sdf = torch.full((1, 3), 0.005, dtype=f64)
    out = grasp_error_terms(sdf, n.unsqueeze(0), z.unsqueeze(0))
    total = (0.005 / SIGMA) ** 2 + (1.0 - math.cos(t)) + math.sin(t) ** 2
    assert float(out["grasp_error"][0]) == pytest.approx(1.0 - math.exp(-total), abs=1e-12)
    assert 0.235 < float(out["grasp_error"][0]) < SUCCESS_THRESHOLD
    old = grasp_error_terms(sdf, n.unsqueeze(0), z.unsqueeze(0), sigma=0.015)["grasp_error"]
    assert float(old[0]) > SUCCESS_THRESHOLD


def test_perfect_grasp_scores_zero():
    n, z = _three_tips(0.0)
    out = grasp_error_terms(torch.zeros(1, 3, dtype=f64), n, z)
    for k in ("surface", "alignment", "opposition", "grasp_error"):
        assert float(out[k][0]) == pytest.approx(0.0, abs=1e-15), k


def test_open_hand_far_away_scores_high():
    """Open hand 5 cm from the surface: pads not facing the object (z along the outward normal
    rotated 90 degrees) and all pads pointing the same way."""
    n, _ = _three_tips(0.0)
    z = torch.tensor([0.0, 0.0, -1.0], dtype=f64).expand(1, 3, 3)  # all pads face down, orthogonal to n
    out = grasp_error_terms(torch.full((1, 3), 0.05, dtype=f64), n, z)
    assert float(out["grasp_error"][0]) > 0.75
    # even with perfectly aligned opposing pads, 5 cm away is a failure
    n, z = _three_tips(0.0)
    out = grasp_error_terms(torch.full((1, 3), 0.05, dtype=f64), n, z)
    assert float(out["grasp_error"][0]) > 0.75
    assert float(out["surface"][0]) == pytest.approx((0.05 / SIGMA) ** 2, rel=1e-12)


def _origin_to_hull(Z):
    """Independent distance of the origin to conv{rows of Z (3, 3)}: non-negative least squares on
    the simplex (min |Z^T lam| with lam >= 0 and a heavily weighted row sum(lam) = 1)."""
    from scipy.optimize import nnls

    w = 1e5
    A = np.vstack([Z.T, w * np.ones((1, 3))])
    lam, _ = nnls(A, np.r_[np.zeros(3), w])
    lam = lam / lam.sum()
    return float(np.linalg.norm(Z.T @ lam)), bool((lam > 1e-9).all())


def test_terms_match_formula_on_random_geometry():
    g = torch.Generator().manual_seed(9)
    B = 40
    sdf = 0.03 * torch.randn(B, 3, generator=g, dtype=f64)
    n = torch.nn.functional.normalize(torch.randn(B, 3, 3, generator=g, dtype=f64), dim=-1)
    z = torch.nn.functional.normalize(torch.randn(B, 3, 3, generator=g, dtype=f64), dim=-1)
    z[:5] = -n[:5]  # some near-grasps, where the origin can lie inside the triangle
    out = grasp_error_terms(sdf, n, z)
    s_, n_, z_ = sdf.numpy(), n.numpy(), z.numpy()
    inside = 0
    for b in range(B):
        surf = np.mean((s_[b] / SIGMA) ** 2)
        al = np.mean([1.0 + n_[b, i] @ z_[b, i] for i in range(3)])
        dist, interior = _origin_to_hull(z_[b])
        opp = dist ** 2
        inside += interior
        assert float(out["surface"][b]) == pytest.approx(surf, rel=1e-12)
        assert float(out["alignment"][b]) == pytest.approx(al, rel=1e-12, abs=1e-15)
        assert float(out["opposition"][b]) == pytest.approx(opp, rel=1e-6, abs=1e-9)
        assert float(out["grasp_error"][b]) == pytest.approx(1 - math.exp(-(surf + al + float(out["opposition"][b]))),
                                                             rel=1e-12, abs=1e-15)
    assert 0 < inside < B  # both branches (nearest point inside the triangle / on an edge) are exercised


def test_opposition_centric_and_parallel_grasps():
    """Zero opposition when the pad forces can balance: three pads 120 degrees apart (centric) and
    two fingers side by side against the thumb (parallel); positive when all pads push one way."""
    n, z = _three_tips(0.0)
    assert float(grasp_error_terms(torch.zeros(1, 3, dtype=f64), n, z)["opposition"][0]) == pytest.approx(0, abs=1e-15)
    x = torch.tensor([1.0, 0.0, 0.0], dtype=f64)
    zp = torch.stack([x, x, -x]).unsqueeze(0)
    out = grasp_error_terms(torch.zeros(1, 3, dtype=f64), -zp, zp)
    assert float(out["opposition"][0]) == pytest.approx(0.0, abs=1e-15)
    assert float(out["grasp_error"][0]) == pytest.approx(0.0, abs=1e-15)
    # all three pads tilted 20 degrees the same way (up): the hull is the plane z = sin 20
    ang = torch.tensor([0.0, 2 * math.pi / 3, 4 * math.pi / 3], dtype=f64)
    nn = torch.stack([torch.cos(ang), torch.sin(ang), torch.zeros(3, dtype=f64)], -1)
    t = math.radians(20)
    zu = -math.cos(t) * nn + math.sin(t) * torch.tensor([0.0, 0.0, 1.0], dtype=f64)
    out = grasp_error_terms(torch.zeros(1, 3, dtype=f64), nn.unsqueeze(0), zu.unsqueeze(0))
    assert float(out["opposition"][0]) == pytest.approx(math.sin(t) ** 2, rel=1e-12)
    # the same pads all facing one way (an open hand over the object) score the whole unit distance
    zs = torch.tensor([0.0, 0.0, -1.0], dtype=f64).expand(1, 3, 3)
    assert float(grasp_error_terms(torch.zeros(1, 3, dtype=f64), nn.unsqueeze(0), zs)["opposition"][0]) == \
        pytest.approx(1.0, rel=1e-12)


# ------------------------------------------------------------------------------------ shape of the error
@pytest.mark.parametrize("tilt", [0.0, 20.0, 60.0])
def test_error_grows_monotonically_with_surface_distance(tilt):
    n, z = _three_tips(tilt)
    s = torch.linspace(0.0, 0.1, 201, dtype=f64)
    B = len(s)
    for sign in (1.0, -1.0):
        sdf = sign * s.unsqueeze(-1).expand(B, 3)
        e = grasp_error_terms(sdf, n.expand(B, 3, 3), z.expand(B, 3, 3))["grasp_error"]
        d = e[1:] - e[:-1]
        assert bool((d >= 0).all())
        assert bool((d[: 100] > 0).all())  # strictly while not saturated (first 5 cm)
    # one fingertip alone moving away also raises it
    sdf = torch.zeros(B, 3, dtype=f64)
    sdf[:, 1] = s
    e = grasp_error_terms(sdf, n.expand(B, 3, 3), z.expand(B, 3, 3))["grasp_error"]
    assert bool((e[1:100] > e[:99]).all())


def test_error_grows_with_tilt():
    tilts = np.linspace(0.0, 90.0, 31)
    e = [float(grasp_error_terms(torch.full((1, 3), 0.002, dtype=f64), *_three_tips(t))["grasp_error"][0])
         for t in tilts]
    assert all(b > a for a, b in zip(e, e[1:]))


def test_error_bounded_in_unit_interval():
    g = torch.Generator().manual_seed(13)
    B = 2000
    sdf = torch.randn(B, 3, generator=g, dtype=f64) * torch.tensor([0.001, 0.05, 10.0], dtype=f64)[
        torch.randint(3, (B, 1), generator=g)]
    n = torch.nn.functional.normalize(torch.randn(B, 3, 3, generator=g, dtype=f64), dim=-1)
    z = torch.nn.functional.normalize(torch.randn(B, 3, 3, generator=g, dtype=f64), dim=-1)
    e = grasp_error_terms(sdf, n, z)["grasp_error"]
    assert bool((e >= 0).all()) and bool((e <= 1).all())
    assert float(e.max()) == 1.0  # saturates far away
    # every term is non-negative, so the error cannot leave [0, 1]
    out = grasp_error_terms(sdf, n, z)
    for k in ("surface", "alignment", "opposition"):
        assert bool((out[k] >= -1e-15).all()), k
    assert float(out["alignment"].max()) <= 2.0 + 1e-12 and float(out["opposition"].max()) <= 1.0 + 1e-12


# ------------------------------------------------------------------------------------ with the robot
def _sphere_batch(centres, radius=0.05):
    from tric.core.scenes import Scene, Shape, batch

    return batch([Scene(f"s{i}", Shape.sphere(radius, tuple(float(v) for v in c))) for i, c in enumerate(centres)])


def test_grasp_error_with_robot_against_yourdfpy(robot, yourdfpy_model, yourdfpy_poses, random_q):
    """Fingertip poses from yourdfpy and a NumPy sphere SDF give the same terms."""
    from tric.core.world import World

    q = random_q(robot, 6, seed=31)
    g = np.random.default_rng(31)
    centres = np.c_[g.uniform(0.3, 0.7, 6), g.uniform(-0.3, 0.3, 6), g.uniform(0.1, 0.6, 6)]
    sb = _sphere_batch(centres)
    out = grasp_error(robot, q, World.target_sdf(sb))
    T = yourdfpy_poses(yourdfpy_model, robot.joint_names, q.numpy(), list(TIPS))  # (B, 3, 4, 4)
    p, z = T[..., :3, 3], T[..., :3, 2]
    v = p - centres[:, None]
    dist = np.linalg.norm(v, axis=-1)
    sdf = dist - 0.05
    normal = v / dist[..., None]
    np.testing.assert_allclose(out["tip_sdf"].numpy(), sdf, rtol=0, atol=1e-9)
    ref = grasp_error_terms(torch.from_numpy(sdf), torch.from_numpy(normal), torch.from_numpy(z))
    for k in ("surface", "alignment", "opposition", "grasp_error"):
        np.testing.assert_allclose(out[k].numpy(), ref[k].numpy(), rtol=1e-8, atol=1e-10, err_msg=k)


def test_open_hand_at_home_five_cm_from_a_sphere(robot):
    """A sphere placed in front of the open hand at home so that the nearest fingertip is exactly
    5 cm from its surface: error > 0.75."""
    from tric.methods.teacher.controller import home_posture
    from tric.core.world import World

    q = home_posture().unsqueeze(0)
    T = robot.link_poses(q, ["palm_center"] + list(TIPS))[0].numpy()
    palm, axis, tips = T[0, :3, 3], T[0, :3, 2], T[1:, :3, 3]

    def nearest(t):  # distance of the nearest fingertip to the surface of a sphere at palm + t * axis
        return (np.linalg.norm(tips - (palm + t * axis), axis=-1) - 0.05).min()

    lo = float((tips.mean(0) - palm) @ axis)  # sphere centre among the fingertips: they touch or are inside
    hi = 1.0  # nearest(t) grows with t beyond the fingertips: bisection for 5 cm
    assert nearest(lo) < 0.05 < nearest(hi)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if nearest(mid) < 0.05 else (lo, mid)
    centre = palm + hi * axis
    out = grasp_error(robot, q, World.target_sdf(_sphere_batch([centre])))
    assert float(out["tip_sdf"].min()) == pytest.approx(0.05, abs=1e-9)
    assert float(out["grasp_error"][0]) > 0.75
