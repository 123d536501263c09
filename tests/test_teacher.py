"""The teacher (tric.methods.teacher.controller): its potential, its frame Jacobians and task linearisations against
finite differences, and a batched teacher rollout that grasps (through tric.runs.evaluation.evaluate).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tric.methods.teacher.controller import (Teacher, TeacherConfig, TeacherMethod, axis_jacobian, frame_jacobians,
                          home_posture, potential)

f64 = torch.float64


# ------------------------------------------------------------------------------------ potential
def test_potential_values():
    s = 10.0
    sdf = torch.tensor([0.0, 0.3, 2.0, -0.01, -0.05, -0.1, -0.2, 0.02], dtype=f64)
    phi, _ = potential(sdf, s)
    ref = 1.0 - math.exp(0.5) * torch.exp(-0.5 * (s * sdf + 1.0) ** 2)
    torch.testing.assert_close(phi, ref, rtol=0, atol=1e-15)
    assert float(phi[0]) == pytest.approx(0.0, abs=1e-15)            # zero on the surface
    assert float(phi[2]) == pytest.approx(1.0, abs=1e-15)            # -> 1 far away
    assert bool((phi[3:6] < 0).all())                                # negative inside
    assert float(phi[5]) == pytest.approx(1.0 - math.exp(0.5), abs=1e-15)  # minimum at d = -1
    assert 0.0 < float(phi[7]) < float(phi[1]) < 1.0


def test_potential_monotone_outside_and_scale():
    sdf = torch.linspace(-0.09, 0.6, 500, dtype=f64)
    phi, dphi = potential(sdf)
    assert bool((phi[1:] > phi[:-1]).all())
    assert bool((dphi > 0).all())
    phi5, _ = potential(sdf / 2.0, scale=20.0)  # only s * sdf enters
    torch.testing.assert_close(phi5, phi, rtol=0, atol=1e-15)


@pytest.mark.parametrize("scale", [10.0, 4.0])
def test_potential_derivative_finite_differences(scale):
    sdf = torch.linspace(-0.3, 0.5, 41, dtype=f64)
    h = 1e-6
    _, dphi = potential(sdf, scale)
    fd = (potential(sdf + h, scale)[0] - potential(sdf - h, scale)[0]) / (2 * h)
    torch.testing.assert_close(dphi, fd, rtol=1e-7, atol=1e-7)


# ------------------------------------------------------------------------------------ Jacobians
from tric.core.description import default_description  # noqa: E402

TIPS, DIGITS = default_description().tips, default_description().digits
NAMES = ("palm_center",) + TIPS + DIGITS + ("sdh_finger_21_link", "arm_4_link")


def _fd_frames(robot, q, names, h=1e-6):
    """Central differences of positions and of every axis of the named frames, per actuated joint."""
    B, n = q.shape
    dp = torch.zeros(B, len(names), 3, n, dtype=f64)
    dR = torch.zeros(B, len(names), 3, 3, n, dtype=f64)
    for j in range(n):
        e = torch.zeros(n, dtype=f64)
        e[j] = h
        Tp, Tm = robot.link_poses(q + e, names), robot.link_poses(q - e, names)
        dp[..., j] = (Tp[..., :3, 3] - Tm[..., :3, 3]) / (2 * h)
        dR[..., j] = (Tp[..., :3, :3] - Tm[..., :3, :3]) / (2 * h)
    return dp, dR


@pytest.fixture(scope="module")
def jac_setup(robot):
    g = torch.Generator().manual_seed(2011)
    u = torch.rand(3, robot.dof, generator=g, dtype=f64)
    q = robot.lower + (robot.upper - robot.lower) * u
    T = robot.forward_kinematics(q)
    p, R, Jv, Jw = frame_jacobians(robot, T, NAMES)
    dp, dR = _fd_frames(robot, q, NAMES)
    return q, p, R, Jv, Jw, dp, dR


def test_frame_jacobians_positions(robot, jac_setup):
    q, p, R, Jv, Jw, dp, dR = jac_setup
    Tref = robot.link_poses(q, NAMES)
    torch.testing.assert_close(p, Tref[..., :3, 3], rtol=0, atol=1e-14)
    torch.testing.assert_close(R, Tref[..., :3, :3], rtol=0, atol=1e-14)
    assert Jv.shape == (3, len(NAMES), 3, robot.dof)
    torch.testing.assert_close(Jv, dp, rtol=0, atol=1e-8)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_frame_jacobians_axis_derivatives(jac_setup, axis):
    """d(R e_k)/dq = Jw x (R e_k) (axis_jacobian), z the pad normal the teacher aligns."""
    q, p, R, Jv, Jw, dp, dR = jac_setup
    dz = axis_jacobian(Jw, R[..., :, axis])
    torch.testing.assert_close(dz, dR[..., :, axis, :], rtol=0, atol=1e-8)


def test_frame_jacobians_coupled_knuckle(robot, jac_setup):
    """The knuckle drives two fingers (mimic): finger 2's tip moves with q_knuckle, the thumb's does not."""
    q, p, R, Jv, Jw, dp, dR = jac_setup
    k = robot.joint_names.index("sdh_knuckle_joint")
    tip2, tip3 = NAMES.index("tip_2"), NAMES.index("tip_3")
    assert float(Jv[:, tip2, :, k].abs().max()) > 1e-3
    assert float(Jv[:, tip3, :, k].abs().max()) < 1e-14


# ------------------------------------------------------------------------------------ task terms
def _central_differences(value, q, h=1e-6):
    """(B, m, n) d value / dq by central differences of ``value(q)`` (B, m)."""
    cols = []
    for j in range(q.shape[1]):
        e = torch.zeros(q.shape[1], dtype=q.dtype)
        e[j] = h
        cols.append((value(q + e) - value(q - e)) / (2 * h))
    return torch.stack(cols, -1)


@pytest.fixture(scope="module")
def one_scene():
    from tric.core.scenes import Scene, Shape, batch

    return batch([Scene("s", Shape.sphere(0.05, (0.45, 0.05, 0.35))), Scene("c", Shape.cylinder(
        0.05, 0.3, (0.5, -0.05, 0.3), (0.0, 0.7, 0.0)))])


def test_teacher_task_linearisations(robot, one_scene):
    """Zero-level, opposition and tip-alignment tasks: A = d(value)/dq by finite differences (the
    alignment's surface normal moves with the fingertip), r = gain (target - value); the precisions
    of the task table."""
    from tric.core.world import World

    cfg = TeacherConfig()
    sdf_fn = World.target_sdf(one_scene)
    teacher = Teacher(robot, sdf_fn, cfg)
    g = torch.Generator().manual_seed(7)
    q = home_posture().expand(2, -1) + 0.2 * torch.randn(2, robot.dof, generator=g, dtype=f64)
    q = robot.clamp(q)
    tasks = teacher.tasks(robot.kinematics(q)).tasks
    assert len(tasks) == 6

    def tips(qq):
        T = robot.link_poses(qq, TIPS)
        return T[..., :3, 3], T[..., :3, 2]

    def zero_level(qq):
        p, _ = tips(qq)
        return potential(sdf_fn(p)[0], cfg.scale)[0]

    def opposition(qq):  # the sum of the fingertip z axes (its squared norm is the task's cost)
        _, z = tips(qq)
        return z.sum(1)

    p0, z0 = tips(q)
    sdf0, grad0 = sdf_fn(p0)

    def alignment(qq):
        p, z = tips(qq)
        g = sdf_fn(p)[1]
        return (g / g.norm(dim=-1, keepdim=True) * z).sum(-1)

    for k, f, tol in ((1, opposition, 1e-7), (2, zero_level, 1e-7), (3, alignment, 1e-6)):
        fd = _central_differences(f, q)
        torch.testing.assert_close(tasks[k].A, fd, rtol=0, atol=tol, msg=f"task {k}")
    assert float((tasks[3].A - fd).abs().max()) < 1e-6 < float(fd.abs().max())
    phi_tip = potential(sdf0, cfg.scale)[0]
    torch.testing.assert_close(tasks[2].r, cfg.gain * (0.0 - phi_tip), rtol=0, atol=1e-14)
    torch.testing.assert_close(tasks[1].r, cfg.gain * (0.0 - opposition(q)), rtol=0, atol=1e-14)
    torch.testing.assert_close(tasks[3].r, cfg.gain * (-1.0 - alignment(q)), rtol=0, atol=1e-14)
    near = 1.0 - phi_tip.mean(-1).clamp_min(0)
    torch.testing.assert_close(tasks[2].w.expand(2, 3), (cfg.zero_level * near).unsqueeze(-1).expand(2, 3),
                               rtol=0, atol=1e-10)
    # palm: target y - offset * n with precision palm * max(phi_palm, 0); posture: q -> home with 0.1
    pp = robot.link_poses(q, ["palm_center"])[:, 0, :3, 3]
    sp, gp = sdf_fn(pp.unsqueeze(1))
    np_ = gp[:, 0] / gp[:, 0].norm(dim=-1, keepdim=True)
    torch.testing.assert_close(tasks[0].r, -cfg.gain * cfg.palm_offset * np_, rtol=0, atol=1e-14)
    torch.testing.assert_close(tasks[0].w[:, 0], cfg.palm * potential(sp[:, 0], cfg.scale)[0].clamp_min(0),
                               rtol=0, atol=1e-10)
    torch.testing.assert_close(tasks[5].r, cfg.gain * (home_posture() - q), rtol=0, atol=1e-15)
    assert bool((tasks[5].w == cfg.posture).all())


def test_teacher_cylinder_tasks(robot, one_scene):
    """Cylinders: <axis, palm z> and <axis, palm x> -> 0, and the palm's coordinate along the axis
    -> 0 (the middle of its length); A by finite differences; both off for spheres, and no
    centring task without the centres."""
    from tric.core.world import World

    cfg = TeacherConfig()
    axis = one_scene.target_pose[:, :3, 2] * torch.tensor([[0.0], [1.0]], dtype=f64)  # sphere: none
    centre = one_scene.target_pose[:, :3, 3]
    no_centre = Teacher(robot, World.target_sdf(one_scene), cfg, target_axis=axis)
    assert len(no_centre.tasks(robot.kinematics(home_posture().expand(2, -1))).tasks) == 7
    teacher = Teacher(robot, World.target_sdf(one_scene), cfg, target_axis=axis, target_center=centre)
    g = torch.Generator().manual_seed(8)
    q = robot.clamp(home_posture().expand(2, -1) + 0.2 * torch.randn(2, robot.dof, generator=g, dtype=f64))
    tasks = teacher.tasks(robot.kinematics(q)).tasks
    assert len(tasks) == 8

    def alignment(qq):
        R = robot.link_poses(qq, ["palm_center"])[:, 0, :3, :3]
        return torch.stack([(axis * R[..., 2]).sum(-1), (axis * R[..., 0]).sum(-1)], 1)

    def centring(qq):
        p = robot.link_poses(qq, ["palm_center"])[:, 0, :3, 3]
        return (axis * (p - centre)).sum(-1, keepdim=True)

    for task, value, weight in ((tasks[5], alignment, cfg.axis_alignment), (tasks[6], centring, cfg.axis_centering)):
        torch.testing.assert_close(task.A, _central_differences(value, q), rtol=0, atol=1e-7)
        torch.testing.assert_close(task.r, cfg.gain * (0.0 - value(q)), rtol=0, atol=1e-14)
        assert float(task.w[0].abs().max()) == 0.0 and bool((task.w[1] == weight).all())


def test_teacher_config_refuses_unknown_keys():
    with pytest.raises(ValueError, match="palmm"):
        TeacherConfig.from_dict({"palmm": 1.0})
    assert TeacherConfig.from_dict({"home": [0] * 14}).home == (0.0,) * 14


# ------------------------------------------------------------------------------------ the rollout
@pytest.fixture(scope="module")
def teacher_run(robot):
    """The teacher on the N = 3 grid subset, one batch, default controller (200 cycles)."""
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import evaluate
    from tric.core.scenes import grid_subset, load_scene_set
    from tric.core.world import World

    world = World(robot)
    scenes = grid_subset(load_scene_set("grid"), 3)
    results, ro, sb = evaluate(TeacherMethod(robot), scenes, world, ControllerConfig())
    return world, scenes, results, ro, sb


@pytest.mark.slow
def test_teacher_grasps_grid_subset(robot, teacher_run):
    world, scenes, results, ro, sb = teacher_run
    assert [r["name"] for r in results["scenes"]] == [s.name for s in scenes] == ["grid_000", "grid_111", "grid_222"]
    for r in results["scenes"]:
        assert r["grasp_error"] < 0.25, r
        assert r["clearance_with_pad_allowance_m"] >= 0.0, r
        assert r["within_limits"] and r["success"], r
        assert all(abs(d) < 10.0 for d in r["tip_distance_mm"]), r   # every fingertip within 1 cm of the surface
    s = results["summary"]
    assert s["method"] == "teacher" and s["scenes"] == 3
    assert s["success_rate"] == 1.0 and s["collision_free_with_pad_allowance_rate"] == 1.0
    assert s["grasp_error_mean"] == pytest.approx(np.mean([r["grasp_error"] for r in results["scenes"]]), abs=1e-15)
    # independent of the rollout's bookkeeping: limits and clearance recomputed at every cycle
    assert bool((ro.q >= robot.lower).all()) and bool((ro.q <= robot.upper).all())
    B, T1, n = ro.q.shape
    assert T1 == 201
    d, _, _ = world.clearance(ro.q.reshape(-1, n), sb, torch.arange(B).repeat_interleave(T1), jacobian=False)
    assert float(d.min()) >= 0.0
    # the motion starts at the home posture
    torch.testing.assert_close(ro.q[:, 0], home_posture().expand(B, -1), rtol=0, atol=0)


@pytest.mark.slow
def test_grasp_error_final_versus_home(robot, teacher_run):
    """The metric separates the teacher's final grasp (< 0.25) from the open hand at home (> 0.75)."""
    from tric.core.metrics import grasp_error

    world, scenes, results, ro, sb = teacher_run
    sdf = world.target_sdf(sb)
    final = grasp_error(robot, ro.q[:, -1], sdf)["grasp_error"]
    home = grasp_error(robot, ro.q[:, 0], sdf)["grasp_error"]
    np.testing.assert_allclose(final.numpy(), [r["grasp_error"] for r in results["scenes"]], rtol=0, atol=1e-12)
    assert bool((final < 0.25).all()) and bool((home > 0.75).all())


@pytest.mark.slow
def test_teacher_goes_around_the_obstacle(robot):
    """Without B the teacher's motion runs through it (B is in the direct path); with B it grasps
    collision-free."""
    from tric.core.control import SCENE, ControllerConfig
    from tric.runs.evaluation import evaluate, run_method
    from tric.core.scenes import Scene, batch, load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.core.world import World

    world = World(robot)
    scenes = load_scene_set("obstacle")[:3]
    free = [Scene(s.name, s.target) for s in scenes]
    ro, _ = run_method(TeacherMethod(robot), free, world, ControllerConfig())
    sb = batch(scenes)
    q = ro.q[:, ::4]
    B, T, n = q.shape
    d, _, kind = world.clearance(q.reshape(-1, n), sb, torch.arange(B).repeat_interleave(T), jacobian=False)
    through = d[:, kind == SCENE].min(-1).values.reshape(B, T).min(-1).values
    assert bool((through < -0.02).all()), through  # the unobstructed motion would pass through B
    res, ro_b, _ = evaluate(TeacherMethod(robot), scenes, world, ControllerConfig())
    for row in res["scenes"]:
        assert row["success"] and row["clearance_with_pad_allowance_m"] >= 0.0, row


@pytest.mark.slow
def test_teacher_grasps_rotated_cylinders(robot):
    """The parallel grasp on cylinders across the rotation range (error < 0.25 on most)."""
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import evaluate
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.core.world import World

    res, _, _ = evaluate(TeacherMethod(robot), load_scene_set("cylinder_test"), World(robot), ControllerConfig())
    errs = [r["grasp_error"] for r in res["scenes"]]
    assert res["summary"]["collision_free_with_pad_allowance_rate"] == 1.0
    assert all(e < 0.25 for e in errs), errs


@pytest.mark.slow
def test_teacher_settles_without_chattering(robot, teacher_run):
    """Once the hand has closed the teacher holds still: the last 50 cycles move every joint by
    less than 2 mrad per cycle on average (a linearised step that overshoots flips a joint by the
    full velocity limit, 50 mrad, every cycle)."""
    _, _, _, ro, _ = teacher_run
    dq = (ro.q[:, 151:] - ro.q[:, 150:-1]).abs().mean(1)  # (B, 14)
    assert float(dq.max()) < 2e-3, dq


def test_teacher_merit_matches_its_tasks(robot, one_scene):
    """The line search's objective: at q it is sum_k w_k ||r_k||^2, and its slope along a step dq
    is the linear model's, -2 sum_k w_k r_k . (A_k dq), by finite differences."""
    from tric.core.world import World

    axis = one_scene.target_pose[:, :3, 2] * torch.tensor([[0.0], [1.0]], dtype=f64)
    teacher = Teacher(robot, World.target_sdf(one_scene), TeacherConfig(), posture_target=home_posture().expand(2, -1),
                      target_axis=axis, target_center=one_scene.target_pose[:, :3, 3])
    g = torch.Generator().manual_seed(10)
    q = robot.clamp(home_posture().expand(2, -1) + 0.2 * torch.randn(2, robot.dof, generator=g, dtype=f64))
    dq = 0.01 * torch.randn(2, robot.dof, generator=g, dtype=f64)
    kin = robot.kinematics(q)
    plan = teacher.tasks(kin)
    tasks = plan.tasks
    at_q = sum((t.w.expand_as(t.r) * t.r * t.r).sum(-1) for t in tasks)
    slope = -2.0 * sum((t.w.expand_as(t.r) * t.r * (t.A @ dq.unsqueeze(-1)).squeeze(-1)).sum(-1) for t in tasks)
    h = 1e-5
    cand = torch.cat([q, q + h * dq, q - h * dq])  # fraction-major: (3 * 2, 14)
    m = teacher.merit(robot.kinematics(cand, axes=False), kin, plan.state)  # (3, 2)
    torch.testing.assert_close(m[0], at_q, rtol=1e-12, atol=0)
    torch.testing.assert_close((m[1] - m[2]) / (2 * h), slope, rtol=1e-5, atol=1e-9)


def test_cylinder_tasks_left_out_of_cylinder_free_batches(robot):
    """``TeacherMethod.teacher_for`` leaves the cylinder tasks out of a batch without a cylinder (their precision
    is 0 in every scene there), and the rollout is the one with them, bit for bit, signs of zeros included (three
    obstacle scenes, with the collision priors' rows); a batch with a cylinder keeps them."""
    from tric.core.control import ControllerConfig, rollout
    from tric.core.scenes import batch, load_scene_set
    from tric.core.world import World

    world = World(robot)
    method = TeacherMethod(robot)
    sb = batch(load_scene_set("obstacle")[:3])
    teacher = method.teacher_for(sb, world)
    assert teacher.target_axis is None and teacher.target_center is None
    every = method.teacher_for(sb, world)
    every.target_axis, every.target_center = torch.zeros(3, 3, dtype=f64), sb.target_pose[:, :3, 3]
    q0 = home_posture().expand(3, -1).clone()
    cfg = ControllerConfig(steps=60)
    runs = [rollout(t.tasks, q0, robot, world.clearance_fn(sb), cfg, t.merit) for t in (teacher, every)]
    assert len(teacher.terms(q0)) == len(every.terms(q0)) - 2
    for name in ("q", "min_clearance", "limit_margin", "step_fraction", "safety"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        assert torch.equal(a, b), name
        if a.is_floating_point():
            assert torch.equal(torch.signbit(a), torch.signbit(b)), name
    mixed = batch(load_scene_set("validation")[:1] + load_scene_set("cylinder_test")[:1])
    assert method.teacher_for(mixed, world).target_axis is not None
