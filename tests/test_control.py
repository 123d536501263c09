"""The controller core (tric.core.control): the linearised step of Eq. (8) with C_prior, the step cap,
and the hard guarantees of :func:`tric.core.control.rollout` (joint limits, clearance >= 0, backtracking,
merit).

Closed forms are computed here independently (NumPy least squares, the pseudo-inverse step of
Eq. (9)); the collision guarantees are checked on the real robot against the URDF's own collision
primitives (exact lowest points against the table, sampled surfaces against a wall), not only
against the capsule model the controller uses.
"""

from __future__ import annotations

import math
import numpy as np
import pytest
import torch

from tric.core.control import (SCENE, SELF, TARGET, ControllerConfig, JointSpace, Task, _backtrack, limit_margin,
                               rollout, solve_step)

f64 = torch.float64


def _wide_limits(n):
    return -10.0 * torch.ones(n, dtype=f64), 10.0 * torch.ones(n, dtype=f64)


def _random_tasks(B, n, seed):
    g = torch.Generator().manual_seed(seed)
    t1 = Task(torch.randn(B, 3, n, generator=g, dtype=f64), 0.01 * torch.randn(B, 3, generator=g, dtype=f64),
              torch.rand(B, 3, generator=g, dtype=f64) * 50 + 1)
    t2 = Task(torch.randn(B, 1, n, generator=g, dtype=f64), 0.01 * torch.randn(B, 1, generator=g, dtype=f64),
              torch.rand(B, 1, generator=g, dtype=f64) * 10 + 1)
    return [t1, t2]


def _lstsq_step(tasks, damping, B, n, extra_rows=()):
    """Independent solution: stacked least squares ``[sqrt(h) I; sqrt(w) A] dq = [0; sqrt(w) r]``."""
    out = np.zeros((B, n))
    for b in range(B):
        rows, rhs = [math.sqrt(damping) * np.eye(n)], [np.zeros(n)]
        for t in tasks:
            w = np.broadcast_to(t.w[b].numpy(), t.r[b].shape)
            sw = np.sqrt(w)
            rows.append(sw[:, None] * t.A[b].numpy())
            rhs.append(sw * t.r[b].numpy())
        for A, r, w in extra_rows:
            rows.append(math.sqrt(w) * A[b])
            rhs.append(math.sqrt(w) * r[b])
        out[b] = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    return out


# ------------------------------------------------------------------------------------ solve_step
def test_solve_step_without_priors_is_regularised_least_squares():
    B, n = 4, 6
    lower, upper = _wide_limits(n)
    q = torch.zeros(B, n, dtype=f64)  # 10 rad from every limit: no limit prior
    tasks = _random_tasks(B, n, seed=11)
    cfg = ControllerConfig(max_step=1e9, damping=0.3)
    dq = solve_step(q, tasks, lower, upper, None, cfg)
    ref = _lstsq_step(tasks, 0.3, B, n)
    np.testing.assert_allclose(dq.numpy(), ref, rtol=1e-9, atol=1e-12)


def test_solve_step_scalar_task_large_precision_is_pseudo_inverse_step():
    """Eq. (9): one scalar task J dq = r with precision -> inf gives dq = r J / |J|^2."""
    B, n = 5, 14
    g = torch.Generator().manual_seed(3)
    J = torch.randn(B, 1, n, generator=g, dtype=f64)
    r = torch.full((B, 1), -0.03, dtype=f64)
    lower, upper = _wide_limits(n)
    q = torch.zeros(B, n, dtype=f64)
    cfg = ControllerConfig(max_step=1e9)
    ref = (r * J[:, 0] / (J[:, 0] ** 2).sum(-1, keepdim=True)).numpy()
    # precision 1e6: the damping changes the step by h / (w |J|^2) ~ 1e-8 (relative)
    dq_big = solve_step(q, [Task(J, r, torch.full((B, 1), 1e6, dtype=f64))], lower, upper, None, cfg)
    np.testing.assert_allclose(dq_big.numpy(), ref, rtol=1e-6, atol=1e-12)
    # finite precision: exactly the damped step w r J / (h + w |J|^2) (Sherman-Morrison)
    w = 1000.0
    dq = solve_step(q, [Task(J, r, torch.full((B, 1), w, dtype=f64))], lower, upper, None, cfg)
    JJ = (J[:, 0] ** 2).sum(-1, keepdim=True)
    np.testing.assert_allclose(dq.numpy(), (w * r * J[:, 0] / (cfg.damping + w * JJ)).numpy(), rtol=1e-10)
    # the achieved task change J dq approaches r as the precision grows
    assert torch.allclose((J[:, 0] * dq_big).sum(-1, keepdim=True), r, rtol=1e-6)


def test_solve_step_precision_broadcast():
    """A (B, 1) precision is the same as the (B, m) precision with equal entries."""
    B, n = 3, 5
    tasks = _random_tasks(B, n, seed=5)
    lower, upper = _wide_limits(n)
    q = torch.zeros(B, n, dtype=f64)
    cfg = ControllerConfig(max_step=1e9)
    t = Task(tasks[0].A, tasks[0].r, tasks[0].w[:, :1])
    t_full = Task(tasks[0].A, tasks[0].r, tasks[0].w[:, :1].expand(B, 3).clone())
    a = solve_step(q, [t], lower, upper, None, cfg)
    b = solve_step(q, [t_full], lower, upper, None, cfg)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-15)


def test_step_cap():
    B, n = 4, 6
    lower, upper = _wide_limits(n)
    q = torch.zeros(B, n, dtype=f64)
    tasks = _random_tasks(B, n, seed=7)
    big = [Task(t.A, 100.0 * t.r, t.w) for t in tasks]
    free = solve_step(q, big, lower, upper, None, ControllerConfig(max_step=1e9))
    cfg = ControllerConfig(max_step=0.05)
    capped = solve_step(q, big, lower, upper, None, cfg)
    assert bool((free.abs().max(-1).values > 0.05).all()), "the test needs uncapped steps above the cap"
    np.testing.assert_allclose(capped.abs().max(-1).values.numpy(), 0.05, rtol=1e-12)
    # same direction: the whole vector is scaled, not clipped per joint
    np.testing.assert_allclose(capped.numpy(), (free * 0.05 / free.abs().max(-1, keepdim=True).values).numpy(),
                               rtol=1e-12, atol=1e-15)
    # below the cap the step is unchanged
    small = solve_step(q, tasks, lower, upper, None, ControllerConfig(max_step=1e9))
    assert float(small.abs().max()) < 0.05
    torch.testing.assert_close(solve_step(q, tasks, lower, upper, None, cfg), small, rtol=0, atol=0)


def test_joint_limit_prior_inside_margin():
    """A joint 0.06 rad inside the 0.1 margin: the prior asks for gain * gap with precision 1e3."""
    n = 5
    lower, upper = _wide_limits(n)
    q = torch.zeros(1, n, dtype=f64)
    q[0, 1] = lower[1] + 0.04   # gap 0.06 at the lower limit
    q[0, 3] = upper[3] - 0.02   # gap 0.08 at the upper limit
    cfg = ControllerConfig(max_step=1e9)
    dq = solve_step(q, [], lower, upper, None, cfg)
    lp, h, k = cfg.limit_precision, cfg.damping, cfg.prior_gain
    expected = torch.zeros(1, n, dtype=f64)
    expected[0, 1] = lp * k * 0.06 / (h + lp)
    expected[0, 3] = -lp * k * 0.08 / (h + lp)
    torch.testing.assert_close(dq, expected, rtol=1e-9, atol=1e-14)


def test_collision_prior_closed_form():
    """Distances below their kind's margin become tasks ``J dq = gain * gap`` with the collision precision."""
    B, n, P = 2, 6, 4
    g = torch.Generator().manual_seed(21)
    lower, upper = _wide_limits(n)
    q = torch.zeros(B, n, dtype=f64)
    J = torch.randn(B, P, n, generator=g, dtype=f64)
    kind = torch.tensor([SCENE, TARGET, SELF, SCENE])
    d = torch.tensor([[0.01, 0.02, 0.005, float("inf")], [0.04, 0.0, -0.01, 0.029]], dtype=f64)
    cfg = ControllerConfig(max_step=1e9)
    dq = solve_step(q, [], lower, upper, (d, J, kind), cfg)
    margin = np.array([cfg.collision_margin, cfg.target_margin, cfg.self_margin, cfg.collision_margin])
    gap = np.maximum(margin[None] - d.numpy(), 0.0)
    ref = np.zeros((B, n))
    for b in range(B):
        act = gap[b] > 0
        A = J[b].numpy()[act]
        H = cfg.damping * np.eye(n) + cfg.collision_precision * A.T @ A
        ref[b] = np.linalg.solve(H, cfg.collision_precision * A.T @ (cfg.prior_gain * gap[b][act]))
    assert (gap > 0).sum() == 5  # (0.01 S), (0.005 SELF); (0.0 T), (-0.01 SELF), (0.029 S)
    np.testing.assert_allclose(dq.numpy(), ref, rtol=1e-9, atol=1e-13)


def test_prior_model_is_the_steps_quadratic_model():
    """The priors' part of the merit is the quadratic model the step minimised: with no method
    tasks, ``damping a^2 |dq|^2 + prior_model(a)`` is smallest at a = 1 (zero slope there) and
    decreases from a = 0; at a = 0 it is the priors' cost of standing still."""
    from tric.core.control import margins, prior_model

    B, n, P = 2, 6, 4
    g = torch.Generator().manual_seed(22)
    lower, upper = _wide_limits(n)
    q = torch.zeros(B, n, dtype=f64)
    q[0, 1] = lower[1] + 0.04
    q[1, 3] = upper[3] - 0.02
    J = torch.randn(B, P, n, generator=g, dtype=f64)
    kind = torch.tensor([SCENE, TARGET, SELF, SCENE])
    d = torch.tensor([[0.01, 0.02, 0.005, float("inf")], [0.04, 0.0, -0.01, 0.029]], dtype=f64)
    cfg = ControllerConfig(max_step=1e9)
    dq = solve_step(q, [], lower, upper, (d, J, kind), cfg)
    a = torch.tensor([0.0, 1.0 - 1e-4, 1.0, 1.0 + 1e-4, 0.5], dtype=f64)
    total = cfg.damping * a.view(-1, 1) ** 2 * (dq ** 2).sum(-1) + prior_model(a, dq, q, lower, upper, (d, J, kind), cfg)
    slope = (total[3] - total[1]) / 2e-4
    assert float(slope.abs().max()) < 1e-8 * float(total[0].max())
    assert bool((total[2] < total[4]).all()) and bool((total[4] < total[0]).all())
    gap = torch.relu(margins(kind, cfg, d) - d)
    still = cfg.collision_precision * ((cfg.prior_gain * gap) ** 2).sum(-1)
    still[0] += cfg.limit_precision * (cfg.prior_gain * 0.06) ** 2
    still[1] += cfg.limit_precision * (cfg.prior_gain * 0.08) ** 2
    torch.testing.assert_close(total[0], still, rtol=1e-12, atol=0)


def test_solve_step_refuses_non_finite_tasks():
    n = 4
    lower, upper = _wide_limits(n)
    A = torch.ones(1, 1, n, dtype=f64)
    A[0, 0, 2] = float("nan")
    with pytest.raises(FloatingPointError):
        solve_step(torch.zeros(1, n, dtype=f64), [Task(A, torch.ones(1, 1, dtype=f64), torch.ones(1, 1, dtype=f64))],
                   lower, upper, None, ControllerConfig())


# ------------------------------------------------------------------------------------ backtracking
def _line_clearance(c):
    """Synthetic clearance with one SCENE pair ``d = c[scene] - q[:, 0]`` (dd/dq = -e_0)."""

    def clearance(kin, index=None, jacobian=True):
        q = kin.q
        idx = torch.arange(q.shape[0]) if index is None else index
        d = (c[idx] - q[:, 0]).unsqueeze(-1)
        J = None
        if jacobian:
            J = torch.zeros(q.shape[0], 1, q.shape[1], dtype=q.dtype)
            J[:, 0, 0] = -1.0
        return d, J, torch.tensor([SCENE])

    return clearance


@pytest.mark.parametrize("recover", [True, False])
def test_stuck_step_recovers_with_the_priors_step(recover):
    """A method pushing into a wall 1 mm away (inside the 3 cm margin) so hard that every fraction
    of the combined step crosses it: with ``recover`` the cycle takes the priors' own step, which
    moves away from the wall by ``prior_gain * gap`` (damped); without it the robot stays put."""
    n = 2
    lower, upper = _wide_limits(n)
    robot = JointSpace(lower, upper)
    c = torch.tensor([0.001], dtype=f64)
    cfg = ControllerConfig(steps=1, max_step=10.0, recover=recover)

    def tasks(kin, step):  # wants q_0 += 1 with a precision far above the collision prior's
        return [Task(torch.eye(n, dtype=f64)[:1].expand(1, 1, n), torch.ones(1, 1, dtype=f64),
                     torch.full((1, 1), 1e9, dtype=f64))]

    ro = rollout(tasks, torch.zeros(1, n, dtype=f64), robot, _line_clearance(c), cfg)
    assert float(ro.step_fraction[0, 0]) == 0.0
    if recover:
        gap = cfg.collision_margin - 0.001
        w = cfg.collision_precision
        expected = -w * cfg.prior_gain * gap / (cfg.damping + w)
        assert float(ro.q[0, 1, 0]) == pytest.approx(expected, rel=1e-12)
        assert float(ro.min_clearance[0, 1]) > 0.001
    else:
        assert float(ro.q[0, 1].abs().max()) == 0.0


def test_backtrack_picks_largest_admissible_fraction():
    n = 3
    lower, upper = _wide_limits(n)
    c = torch.tensor([0.3, 0.6, 0.05, 0.1, 2.0], dtype=f64)  # admissible alpha <= c (dq_0 = 1)
    q = torch.zeros(5, n, dtype=f64)
    dq = torch.zeros(5, n, dtype=f64)
    dq[:, 0] = 1.0
    dq[:, 1] = 0.5
    idx = torch.arange(5)
    q_new, frac = _backtrack(q, dq, idx, torch.zeros(5, dtype=f64), [0.5, 0.25, 0.1], _line_clearance(c), lower, upper, JointSpace(lower, upper))
    expected = torch.tensor([0.25, 0.5, 0.0, 0.1, 0.5], dtype=f64)
    torch.testing.assert_close(frac, expected, rtol=0, atol=0)
    torch.testing.assert_close(q_new, q + expected.unsqueeze(-1) * dq, rtol=0, atol=1e-15)


def test_backtrack_uses_the_scene_index_and_floor():
    """Rows are the scenes ``idx``; a start in contact may not get worse (floor = current distance)."""
    n = 2
    lower, upper = _wide_limits(n)
    c = torch.tensor([9.0, 0.3, -0.2, 0.05], dtype=f64)
    idx = torch.tensor([1, 3, 2])
    q = torch.zeros(3, n, dtype=f64)
    q[2, 0] = -0.1               # scene 2 in contact: d = -0.1
    dq = torch.zeros(3, n, dtype=f64)
    dq[:, 0] = torch.tensor([1.0, 1.0, -0.4])   # row 2 moves out of contact
    floor = torch.tensor([0.0, 0.0, -0.1], dtype=f64)
    _, frac = _backtrack(q, dq, idx, floor, [0.5, 0.25, 0.1], _line_clearance(c), lower, upper, JointSpace(lower, upper))
    # scene 1: c = 0.3 -> 0.25; scene 3: c = 0.05 -> 0; scene 2: moving away is fine -> 0.5
    torch.testing.assert_close(frac, torch.tensor([0.25, 0.0, 0.5], dtype=f64), rtol=0, atol=0)


def test_backtrack_largest_fraction_whatever_the_order():
    n = 2
    lower, upper = _wide_limits(n)
    c = torch.tensor([0.6], dtype=f64)
    dq = torch.tensor([[1.0, 0.0]], dtype=f64)
    _, frac = _backtrack(torch.zeros(1, n, dtype=f64), dq, torch.arange(1), torch.zeros(1, dtype=f64),
                         [0.1, 0.5, 0.25], _line_clearance(c), lower, upper, JointSpace(lower, upper))
    assert float(frac[0]) == 0.5


def test_rollout_backtracking_sequence_matches_simulation():
    """A pull along joint 0 towards a wall at ``q_0 = c``: each cycle takes the largest of
    (1, 0.5, 0.25, 0.1, 0) that keeps ``d = c - q_0 >= min(d_now, 0)``; simulated here step by step."""
    n = 3
    lower, upper = _wide_limits(n)
    robot = JointSpace(lower, upper)
    c = torch.tensor([0.12, 0.2013, 0.031, -0.01], dtype=f64)
    B = len(c)
    cfg = ControllerConfig(steps=8, collision_precision=0.0, max_step=0.05)

    def tasks(kin, step):
        q = kin.q
        r = torch.zeros_like(q)
        r[:, 0] = 1.0 - q[:, 0]
        return [Task(torch.eye(n, dtype=f64).expand(B, n, n), r, torch.full((B, 1), 1e3, dtype=f64))]

    ro = rollout(tasks, torch.zeros(B, n, dtype=f64), robot, _line_clearance(c), cfg)
    # independent simulation (the capped step on joint 0 is exactly max_step, the others 0)
    for b in range(B):
        x, d_now = 0.0, float(c[b])
        xs, fr = [0.0], []
        for _ in range(cfg.steps):
            floor = min(d_now, 0.0)
            a = next((a for a in (1.0, 0.5, 0.25, 0.1) if float(c[b]) - (x + a * 0.05) >= floor), 0.0)
            x = x + a * 0.05
            d_now = float(c[b]) - x
            xs.append(x)
            fr.append(a)
        np.testing.assert_allclose(ro.q[b, :, 0].numpy(), xs, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ro.step_fraction[b].numpy(), fr, rtol=0, atol=0)
    torch.testing.assert_close(ro.min_clearance, c.unsqueeze(1) - ro.q[:, :, 0], rtol=0, atol=1e-15)
    assert bool((ro.min_clearance[:3] >= 0).all())
    assert bool((ro.q[3] == 0).all()), "a start in contact must not be pushed further in"
    assert bool((ro.q[:, :, 1:] == 0).all())
    assert ro.q.shape == (B, cfg.steps + 1, n) and ro.step_fraction.shape == (B, cfg.steps)


def test_rollout_merit_picks_the_minimiser_among_fractions():
    n = 3
    lower, upper = _wide_limits(n)
    robot = JointSpace(lower, upper)
    B = 4
    r = torch.tensor([0.04, 0.02, -0.01], dtype=f64)
    w, cfg = 1000.0, ControllerConfig(steps=1, max_step=0.05, merit_fractions=(1.0, 0.5, 0.25, 0.1))
    dq = w * r / (cfg.damping + w)                  # the step of solve_step for this task (uncapped)
    target_frac = torch.tensor([0.3, 0.9, -1.0, 0.07], dtype=f64)
    q_star = target_frac.view(B, 1) * dq             # each row's merit is smallest at its own point
    seen = {}

    def tasks(kin, step):
        return [Task(torch.eye(n, dtype=f64).expand(B, n, n), r.expand(B, n), torch.full((B, 1), w, dtype=f64))]

    def merit(cand, kin, state):
        q_cand = cand.q.view(-1, B, n)
        seen["shape"] = tuple(q_cand.shape)
        seen["cand"] = q_cand.clone()
        return ((q_cand - q_star.unsqueeze(0)) ** 2).sum(-1)

    ro = rollout(tasks, torch.zeros(B, n, dtype=f64), robot, None, cfg, merit=merit)
    fr = torch.tensor(tuple(cfg.merit_fractions) + (0.0,), dtype=f64)
    assert seen["shape"] == (len(fr), B, n)
    torch.testing.assert_close(seen["cand"], fr.view(-1, 1, 1) * dq.view(1, 1, n).expand(1, B, n), rtol=1e-12,
                               atol=1e-15)
    best = torch.tensor([0.25, 1.0, 0.0, 0.1], dtype=f64)  # argmin over {1, .5, .25, .1, 0} by hand
    torch.testing.assert_close(ro.q[:, 1], best.view(B, 1) * dq, rtol=1e-12, atol=1e-15)


def test_rollout_merit_default_fractions_then_safety_check():
    """Default ``merit_fractions``: the argmin over all of them and 0 (brute force here); the safety
    check then cuts the merit's step further where it would cross the wall ``d = c - q_0``."""
    n = 2
    lower, upper = _wide_limits(n)
    robot = JointSpace(lower, upper)
    B = 3
    cfg = ControllerConfig(steps=1, max_step=0.05, collision_precision=0.0)
    r = torch.tensor([0.04, 0.0], dtype=f64)
    w = 1000.0
    dq = w * r / (cfg.damping + w)
    target_frac = torch.tensor([0.025, 0.6, 1.0], dtype=f64)
    c = torch.tensor([1.0, 1.0, 0.6 * float(dq[0])], dtype=f64)  # row 2: only 60 % of the step is free

    def tasks(kin, step):
        return [Task(torch.eye(n, dtype=f64).expand(B, n, n), r.expand(B, n), torch.full((B, 1), w, dtype=f64))]

    def merit(cand, kin, state):
        q_cand = cand.q.view(-1, B, n)
        return ((q_cand - target_frac.view(1, B, 1) * dq) ** 2).sum(-1)

    ro = rollout(tasks, torch.zeros(B, n, dtype=f64), robot, _line_clearance(c), cfg, merit=merit)
    fr = list(cfg.merit_fractions) + [0.0]
    chosen = [min(fr, key=lambda a: abs(a - float(t))) for t in target_frac]
    assert chosen[:2] == [0.03, 0.5]
    expected = torch.tensor(chosen, dtype=f64)
    expected[2] = 0.5  # merit takes 1.0, the safety check takes 0.5 (the largest fraction <= 0.6)
    torch.testing.assert_close(ro.q[:, 1, 0], expected * dq[0], rtol=1e-12, atol=1e-15)
    assert float(ro.step_fraction[2, 0]) == 0.5 and float(ro.step_fraction[0, 0]) == 1.0
    assert bool((ro.min_clearance >= 0).all())


# ------------------------------------------------------------------------------------ joint limits
def test_rollout_never_exceeds_joint_limits(robot):
    """A task pulling every joint 1 rad beyond its upper limit, with 10x the limit prior's precision."""
    from tric.methods.teacher.controller import home_posture

    lower, upper = robot.lower, robot.upper
    cfg = ControllerConfig(steps=90)
    B = 2
    q0 = home_posture().expand(B, -1).clone()
    q0[1] = 0.5 * (lower + upper)
    n = robot.dof

    def tasks(kin, step):
        return [Task(torch.eye(n, dtype=f64).expand(B, n, n), (upper + 1.0) - kin.q, torch.full((B, 1), 1e4, dtype=f64))]

    ro = rollout(tasks, q0, robot, None, cfg)
    assert bool((ro.q <= upper).all()) and bool((ro.q >= lower).all())
    # the joints were really driven to their limits: within the margin at the end
    assert bool((ro.q[:, -1] >= upper - cfg.limit_margin).all())
    lm = torch.minimum(ro.q - lower, upper - ro.q).min(-1).values
    torch.testing.assert_close(ro.limit_margin, lm, rtol=0, atol=0)
    assert bool((ro.limit_margin >= 0).all())
    torch.testing.assert_close(limit_margin(ro.q[:, -1], lower, upper), lm[:, -1], rtol=0, atol=0)
    # the step cap holds every cycle
    assert float((ro.q[:, 1:] - ro.q[:, :-1]).abs().max()) <= cfg.max_step + 1e-12
    assert ro.recorded(cfg.record_every).shape == (B, cfg.steps // cfg.record_every + 1, n)


# ------------------------------------------------------------------------------------ collisions
def _primitive_geometry(robot, q):
    """World pose (4x4) of every URDF collision primitive at ``q`` (K, n): list of (link, shape, size, (K, 4, 4))."""
    links = sorted({p.link for p in robot.collision_primitives})
    T = robot.link_poses(q, links).numpy()
    out = []
    for p in robot.collision_primitives:
        out.append((p.link, p.shape, p.size, T[:, links.index(p.link)] @ p.origin))
    return out


def _lowest_z(shape, size, P):
    """Exact lowest world z of a primitive with poses P (K, 4, 4)."""
    c, R = P[:, :3, 3], P[:, :3, :3]
    if shape == "box":
        h = 0.5 * np.asarray(size)
        return c[:, 2] - np.abs(R[:, 2, :]) @ h
    if shape == "cylinder":
        r, L = size
        az = np.abs(R[:, 2, 2])
        return c[:, 2] - 0.5 * L * az - r * np.sqrt(np.clip(1 - az ** 2, 0, None))
    return c[:, 2] - size[0]


def _surface_points(shape, size, P, k=7):
    """(K, S, 3) points on the surface of a primitive (face grids of a box, rims and caps of a cylinder)."""
    if shape == "box":
        h = 0.5 * np.asarray(size)
        u = np.linspace(-1, 1, k)
        a, b = np.meshgrid(u, u, indexing="ij")
        pts = []
        for ax in range(3):
            o1, o2 = [i for i in range(3) if i != ax]
            for s in (-1, 1):
                f = np.zeros((k * k, 3))
                f[:, ax], f[:, o1], f[:, o2] = s, a.ravel(), b.ravel()
                pts.append(f * h)
        local = np.concatenate(pts)
    else:
        r, L = size
        ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        zs = np.linspace(-L / 2, L / 2, k)
        rim = np.stack([r * np.cos(ang)[None].repeat(k, 0), r * np.sin(ang)[None].repeat(k, 0),
                        zs[:, None].repeat(48, 1)], -1).reshape(-1, 3)
        rr = np.linspace(0, r, 4)[:, None]
        cap = np.stack([(rr * np.cos(ang)).ravel(), (rr * np.sin(ang)).ravel(), np.zeros(4 * 48)], -1)
        local = np.concatenate([rim, cap + [0, 0, L / 2], cap - [0, 0, L / 2]])
    return np.einsum("kij,sj->ksi", P[:, :3, :3], local) + P[:, None, :3, 3]


WALL_CENTRE, WALL_SIZE = (0.48, 0.0, 0.5), (0.04, 0.4, 0.4)


@pytest.fixture(scope="module")
def push_rollouts(robot):
    """Rollouts pulling the palm 30 cm into the table (scene 0) and through a wall (scene 1), with the
    collision prior on (default) and off (only the backtracking safety check left)."""
    from tric.core.scenes import Scene, Shape, batch
    from tric.methods.teacher.controller import frame_jacobians, home_posture
    from tric.core.world import World

    world = World(robot)
    scenes = [Scene("table", Shape.sphere(0.05, (-0.3, 0.5, 0.3))),
              Scene("wall", Shape.sphere(0.05, (0.62, 0.0, 0.5)), (Shape.box(WALL_SIZE, WALL_CENTRE),))]
    sb = batch(scenes)
    goal = torch.tensor([[0.45, 0.0, -0.3], [0.75, 0.0, 0.5]], dtype=f64)

    def tasks(kin, step):
        p, _, Jv, _ = frame_jacobians(robot, kin.T, ["palm_center"], (kin.z, kin.o))
        return [Task(Jv[:, 0], 0.2 * (goal - p[:, 0]), torch.full((kin.batch, 1), 1e3, dtype=kin.q.dtype))]

    q0 = home_posture().expand(2, -1).clone()
    out = {}
    for name, cp in (("prior", 1e4), ("no_prior", 0.0)):
        cfg = ControllerConfig(steps=25, collision_precision=cp)
        out[name] = rollout(tasks, q0, robot, world.clearance_fn(sb), cfg)
    return world, sb, out


@pytest.mark.parametrize("mode", ["prior", "no_prior"])
def test_rollout_clearance_never_below_zero(push_rollouts, mode):
    world, sb, ros = push_rollouts
    ro = ros[mode]
    assert bool((ro.min_clearance >= 0).all()), float(ro.min_clearance.min())
    # recompute the distances independently of the rollout's bookkeeping, at every recorded q
    B, T1, n = ro.q.shape
    idx = torch.arange(B).repeat_interleave(T1)
    d, _, _ = world.clearance(ro.q.reshape(-1, n), sb, idx, jacobian=False)
    d_min = d.min(-1).values.reshape(B, T1)
    torch.testing.assert_close(d_min, ro.min_clearance, rtol=0, atol=1e-12)
    assert bool((d_min >= 0).all())


def test_rollout_push_reaches_obstacles_without_prior(push_rollouts):
    """Without the prior the pull really meets table and wall: the safety check had to cut steps."""
    from tric.core.world import collision_scene

    world, sb, ros = push_rollouts
    ro = ros["no_prior"]
    assert bool((ro.step_fraction < 1).any(-1).all()), "each scene needs at least one cut step"
    r = world.collision.evaluate(ro.q[:, -1], collision_scene(sb), jacobian=False)
    table = r.d[0, r.groups["table"]].min()
    wall = r.d[1, r.groups["obstacles"]][r.valid[1, r.groups["obstacles"]]].min()
    assert 0.0 <= float(table) < 0.01
    assert 0.0 <= float(wall) < 0.01


@pytest.mark.parametrize("mode", ["prior", "no_prior"])
def test_rollout_urdf_primitives_stay_out_of_table_and_wall(push_rollouts, robot, mode):
    """Independent geometry: the URDF's own boxes and cylinders (which the capsules contain) never
    go below the table top (exact lowest points) and no sampled surface point enters the wall."""
    world, sb, ros = push_rollouts
    ro = ros[mode]
    exempt = set(world.collision.table_exempt_links)
    c, h = np.asarray(WALL_CENTRE), 0.5 * np.asarray(WALL_SIZE)
    for b in range(2):
        for link, shape, size, P in _primitive_geometry(robot, ro.q[b]):
            if link not in exempt:
                assert _lowest_z(shape, size, P).min() >= -1e-9, (b, link)
            if b == 1:
                pts = _surface_points(shape, size, P)
                inside = (np.abs(pts - c) < h - 1e-9).all(-1)
                assert not inside.any(), (link, mode)


def test_rollout_computes_fk_once_per_cycle(robot, fk_counter):
    """With a merit, the configuration a cycle takes is one of the candidates the merit evaluated:
    the rollout hands their FK rows (in the cycle's :class:`tric.core.kinematics.Kinematics`) to
    the safety check's distances and the next cycle's tasks, so each cycle computes FK once, for
    the merit's candidates, and the result equals the one of fresh FK at every configuration."""
    from tric.core.scenes import batch, load_scene_set
    from tric.methods.teacher.controller import TeacherMethod, home_posture
    from tric.core.world import World

    world = World(robot)
    sb = batch(load_scene_set("validation")[:3])
    cfg = ControllerConfig(steps=6)
    method = TeacherMethod(robot)
    q0 = home_posture().expand(len(sb), -1).clone()
    fk_counter.clear()
    ro = rollout(method.tasks_for(sb, world), q0, robot, world.clearance_fn(sb), cfg, method.merit_for(sb, world))
    assert bool((ro.step_fraction == 1).all())  # no backtracking: the counts below are exact
    A = len(cfg.merit_fractions) + 1
    assert list(fk_counter) == [3] + [A * 3] * cfg.steps  # the start's kinematics, then the merit's candidates
    # the distances from the handed-over FK rows are those of a fresh FK at each configuration
    B, T1, n = ro.q.shape
    d, _, _ = world.clearance(ro.q.reshape(-1, n), sb, torch.arange(B).repeat_interleave(T1), jacobian=False)
    torch.testing.assert_close(d.amin(-1).reshape(B, T1), ro.min_clearance, rtol=0, atol=1e-12)
