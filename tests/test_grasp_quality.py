"""The Ferrari-Canny epsilon (tric.core.grasp_quality) on grasps whose force closure is known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tric.core.grasp_quality import epsilon, epsilon_from_wrenches, object_scale, primitive_wrenches
from tric.core.geometry import BOX, CYLINDER, SPHERE

R = 0.05
C = np.array([0.3, -0.1, 0.4])


def _sphere_contacts(dirs):
    """Contacts on a sphere (radius R, centre C) at unit directions ``dirs``; inward normals."""
    d = np.asarray(dirs, dtype=float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return C + R * d, -d


def _support_min(w, eps, n_dirs=4000, seed=0):
    """min over random unit directions u of max_k u . w_k: never below epsilon (the ball is inside the hull)."""
    u = np.random.default_rng(seed).normal(size=(n_dirs, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return (u @ w.T).max(1).min()


def test_antipodal_pinch_on_a_sphere_is_force_closure_with_soft_fingers():
    p, n = _sphere_contacts([[1, 0, 0], [-1, 0, 0]])
    eps = epsilon(p, n, C, R)
    assert eps > 0.0
    w = primitive_wrenches(p, n, C, R)
    assert _support_min(w, eps) >= eps - 1e-9


def test_antipodal_pinch_with_hard_fingers_cannot_resist_the_twist_about_its_axis():
    # the classical result (Murray, Li & Sastry, Sec. 5.4): two point contacts with friction leave the
    # torque about the line through them unresisted, so the wrench space is 5-dimensional
    p, n = _sphere_contacts([[1, 0, 0], [-1, 0, 0]])
    assert epsilon(p, n, C, R, torsion=0.0) == 0.0


def test_three_contacts_120_degrees_apart_on_the_equator_are_force_closure():
    a = np.deg2rad([0.0, 120.0, 240.0]) + 0.3
    p, n = _sphere_contacts(np.stack([np.cos(a), np.sin(a), np.zeros(3)], 1))
    eps_hard = epsilon(p, n, C, R, torsion=0.0)
    assert eps_hard > 0.0
    assert epsilon(p, n, C, R) >= eps_hard - 1e-12  # torsional friction only adds wrenches
    assert _support_min(primitive_wrenches(p, n, C, R, torsion=0.0), eps_hard) >= eps_hard - 1e-9


def test_contacts_on_one_hemisphere_give_zero():
    # polar angles <= 45 degrees from the north pole: every inward normal has z <= -cos 45, the
    # friction cone's half-angle is atan 0.5 = 26.6 degrees, so no force can push the object down
    rng = np.random.default_rng(3)
    theta = rng.uniform(0.0, math.radians(45.0), 6)
    phi = rng.uniform(0.0, 2 * math.pi, 6)
    dirs = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], 1)
    p, n = _sphere_contacts(dirs)
    assert epsilon(p, n, C, R) == 0.0
    # and the same contacts mirrored to the other hemisphere close the grasp
    p2, n2 = _sphere_contacts(np.concatenate([dirs, dirs * [1, 1, -1]]))
    assert epsilon(p2, n2, C, R) > 0.0


def test_no_contacts_and_too_few_wrenches_give_zero():
    assert epsilon(np.zeros((0, 3)), np.zeros((0, 3)), C, R) == 0.0
    assert epsilon_from_wrenches(np.eye(6)) == 0.0


@pytest.mark.parametrize("k", [0.5, 3.0])
def test_epsilon_is_invariant_to_the_object_scale(k):
    a = np.deg2rad([0.0, 120.0, 240.0])
    d = np.stack([np.cos(a), np.sin(a), np.full(3, 0.2)], 1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    e1 = epsilon(C + R * d, -d, C, R, torsion=0.0)
    e2 = epsilon(C + k * R * d, -d, C, k * R, torsion=0.0)
    assert e1 > 0 and e2 == pytest.approx(e1, rel=1e-9)


def test_more_friction_never_lowers_epsilon():
    a = np.deg2rad([0.0, 120.0, 240.0])
    p, n = _sphere_contacts(np.stack([np.cos(a), np.sin(a), np.zeros(3)], 1))
    e = [epsilon(p, n, C, R, mu=mu, torsion=0.0) for mu in (0.2, 0.5, 1.0)]
    assert e[0] < e[1] < e[2]


def test_object_scale():
    assert object_scale(SPHERE, [0.05, 0, 0]) == pytest.approx(0.05)
    assert object_scale(CYLINDER, [0.05, 0.3, 0]) == pytest.approx(math.hypot(0.05, 0.15))
    assert object_scale(BOX, [0.06, 0.06, 0.06]) == pytest.approx(math.sqrt(3) * 0.03)
