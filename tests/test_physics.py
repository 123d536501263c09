"""The MuJoCo hold test (tric.core.physics) and the evaluator's physical and honest figures."""

from __future__ import annotations


import numpy as np
import pytest
import torch

from tric.core.control import ControllerConfig, Task, rollout
from tric.runs.evaluation import evaluate, summarize
from tric.core.physics import PhysicsConfig, PostureError, assess, check_postures, closing_directions, hold_test
from tric.core.scenes import load_scene_set
from tric.methods.teacher.controller import TeacherMethod
from tric.core.world import World


@pytest.fixture(scope="module")
def world(robot):
    return World(robot)


@pytest.fixture(scope="module")
def teacher_run(robot, world):
    """The teacher on two validation scenes and one tilted cylinder, with the hold test."""
    scenes = load_scene_set("validation")[:2] + load_scene_set("cylinder_test")[3:4]
    res, ro, sb = evaluate(TeacherMethod(robot), scenes, world, ControllerConfig(), PhysicsConfig())
    return res, ro, sb


@pytest.mark.parametrize("criterion", ["geometric", "physics", "both"])
def test_score_tells_the_labels_before_the_rest(teacher_run, world, criterion, monkeypatch):
    """score's on_labels (the run's grasp pictures start there): once, with each row's name, grasp error and
    success as the results have them (the criterion's: the first scene's hold is made to fail), before the
    motion's penetration is computed."""
    import tric.core.physics as ph
    import tric.runs.evaluation as evaluation

    _, ro, sb = teacher_run
    seen = []
    real_pen, real_assess = evaluation.motion_penetration, ph.assess

    def penetration(*a, **k):
        seen.append("penetration")
        return real_pen(*a, **k)

    def assess(*a, **k):
        out = real_assess(*a, **k)
        out[0]["physics_success"] = False
        return out

    monkeypatch.setattr(ph, "assess", assess)
    monkeypatch.setattr(evaluation, "motion_penetration", penetration)
    rows = evaluation.score(ro, sb, world, PhysicsConfig(), criterion, on_labels=seen.append)
    assert len(seen) == 2 and seen[1] == "penetration"
    assert seen[0] == [{k: r[k] for k in ("name", "grasp_error", "success")} for r in rows]
    assert [r["success"] for r in rows] == [criterion == "geometric", True, True]
    monkeypatch.setattr(evaluation, "motion_penetration", real_pen)
    assert rows == evaluation.score(ro, sb, world, PhysicsConfig(), criterion)  # the same rows without it


def test_teacher_grasps_hold(teacher_run):
    res, _, _ = teacher_run
    for row in res["scenes"]:
        assert row["physics_success"], row
        assert row["physics_drift_m"] < PhysicsConfig().hold_radius
        assert row["epsilon"] > 0.0 and row["finger_contacts"] >= 3
    s = res["summary"]
    assert s["physics_success_rate"] == 1.0 and s["epsilon_mean"] > 0.0


def _opened(robot, q):
    """The final posture with every closing joint opened by 0.6 rad (clamped into the limits)."""
    qn = q.numpy().copy()
    d = closing_directions(robot, qn)
    return np.clip(qn - 0.6 * d, robot.lower.numpy(), robot.upper.numpy())


def test_open_hand_next_to_the_object_drops_it(robot, teacher_run):
    _, ro, sb = teacher_run
    q_open = _opened(robot, ro.q[:, -1])
    res = hold_test(robot, q_open, sb)
    for r in res:
        assert not r.holds
        assert r.drift > 0.1  # it falls, not merely shifts
    assert all(row["epsilon"] == 0.0 for row in assess(robot, q_open, sb, physics=False))


def test_the_test_is_deterministic(robot, teacher_run):
    _, ro, sb = teacher_run
    a = hold_test(robot, ro.q[:1, -1], sb[[0]])[0]
    b = hold_test(robot, ro.q[:1, -1], sb[[0]])[0]
    assert a.drift == b.drift and np.array_equal(a.drift_t, b.drift_t)


def test_closing_directions_are_the_finger_flexions(robot, teacher_run):
    _, ro, _ = teacher_run
    d = closing_directions(robot, ro.q[:, -1].numpy())
    names = robot.joint_names
    for row in d:
        for j, name in enumerate(names):
            flexion = name.startswith("sdh_") and name != "sdh_knuckle_joint"
            assert row[j] == (1.0 if flexion else 0.0), (name, row[j])


def test_bad_postures_are_refused_with_a_clear_error(robot, teacher_run):
    _, ro, sb = teacher_run
    q = ro.q[:1, -1].clone()
    q[0, 3] = float("nan")
    with pytest.raises(PostureError, match="non-finite.*arm_4_joint"):
        hold_test(robot, q, sb[[0]])
    q = ro.q[:1, -1].clone()
    q[0, 9] = float(robot.upper[9]) + 0.2
    with pytest.raises(PostureError, match=f"outside the joint limits at {robot.joint_names[9]}"):
        hold_test(robot, q, sb[[0]])
    with pytest.raises(PostureError, match="shape"):
        check_postures(robot, torch.zeros(2, 13))
    with pytest.raises(PostureError, match="2 postures for 1 scenes"):
        hold_test(robot, ro.q[:2, -1], sb[[0]])


def test_honest_penetration_reads_the_capsule_overshoot(teacher_run):
    # the pads rest ~0.6 mm off the surface; the finger capsules reach 6-7 mm past the pads
    res, _, _ = teacher_run
    for row in res["scenes"]:
        assert row["clearance_with_pad_allowance_m"] >= 0.0
        assert 0.003 < row["max_penetration_m"] < 0.03
        assert row["penetration_m"]["obstacles"] == 0.0
        assert isinstance(row["safety_interventions"], int)


def test_penetration_matches_an_independent_capsule_sphere_distance(robot, world, teacher_run):
    # independent check: every capsule end-to-end vs. the sphere in closed form, at the final posture
    _, ro, sb = teacher_run
    q = ro.q[:2, -1]
    pen = world.penetration(q, sb[[0, 1]])["target"]
    ends, radii = world.collision.capsules(robot.forward_kinematics(q))
    c = sb.target_pose[:2, :3, 3]
    r = sb.target_size[:2, 0]
    a, b = ends[..., 0, :], ends[..., 1, :]
    t = (((c[:, None] - a) * (b - a)).sum(-1) / ((b - a) ** 2).sum(-1).clamp_min(1e-30)).clamp(0, 1)
    closest = a + t.unsqueeze(-1) * (b - a)
    d = torch.linalg.vector_norm(closest - c[:, None], dim=-1) - r[:, None] - radii
    torch.testing.assert_close(pen, (-d.amin(-1)).clamp_min(0.0), rtol=0, atol=1e-9)


def test_safety_counter_counts_clamped_cycles(robot):
    # a task pulling joint 0 far past its upper limit: every cycle from reaching it is clamped
    n = robot.dof
    q0 = torch.zeros(1, n, dtype=torch.float64)
    q0[0, 0] = float(robot.upper[0]) - 0.12

    def tasks(kin, step):
        q = kin.q
        A = torch.eye(n, dtype=q.dtype).unsqueeze(0)
        r = torch.zeros(1, n, dtype=q.dtype)
        r[0, 0] = 1.0
        return [Task(A, r, torch.full((1, 1), 1e4, dtype=q.dtype))]

    cfg = ControllerConfig(steps=20, limit_precision=0.0)
    ro = rollout(tasks, q0, robot, None, cfg)
    raw_exceeds = (ro.q[0, :-1, 0] + cfg.max_step > robot.upper[0] + 1e-12)
    assert bool(ro.safety[0].any())
    assert int(ro.safety[0].sum()) == int(raw_exceeds.sum())


def test_summary_reads_old_rows():
    rows = [{"grasp_error": 0.1, "success": True, "min_clearance": 0.01, "within_limits": True}]
    s = summarize("old", rows)
    assert s["collision_free_with_pad_allowance_rate"] == 1.0 and "physics_success_rate" not in s


def _eval_cfg(*overrides):
    from pathlib import Path

    from hydra import compose, initialize_config_dir

    conf = Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return compose(config_name="evaluate", overrides=list(overrides))


def test_eval_physics_settings():
    from tric.runs.jobs import ConfigError, physics_settings

    assert physics_settings(_eval_cfg())["physics"] is not None  # the default: on
    assert physics_settings(_eval_cfg())["success_criterion"] == "both"
    assert physics_settings(_eval_cfg("eval.physics=false", "eval.success=geometric"))["physics"] is None
    with pytest.raises(ConfigError, match="needs the physics hold test"):
        physics_settings(_eval_cfg("eval.physics=false"))
    with pytest.raises(ConfigError, match="eval.success must be one of"):
        physics_settings(_eval_cfg("eval.success=loose"))
    with pytest.raises(ConfigError, match="eval.physics must be true or false"):
        physics_settings(_eval_cfg("eval.physics=maybe"))


def test_filmstrip_of_a_recorded_test(robot, teacher_run, tmp_path):
    from tric.reports.physics_plots import filmstrip

    _, ro, sb = teacher_run
    r = hold_test(robot, ro.q[:1, -1], sb[[0]], record=True)[0]
    assert len(r.frames) == len(r.t) and r.t[-1] == pytest.approx(PhysicsConfig().duration)
    fig = filmstrip([r], ["held"], times=(0.0, 2.0))
    assert len(fig.axes) == 2
    fig.savefig(tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 1000


def test_calibration_tables_count_by_hand():
    from tric.reports.calibration import tables

    def row(src, g, p, e):
        return {"source": src, "set": "s", "geometric_success": g, "physics_success": p, "epsilon": e,
                "grasp_error": 0.1, "physics_drift_m": 0.01, "physics_initial_penetration_m": 0.0}

    rows = [row("a", True, True, 0.1), row("a", True, False, 0.0), row("a", False, False, 0.0),
            row("spoiled 0.1 rad, hand joints", False, True, 0.2)]
    text = tables(rows)
    assert "| a | 3 | 0.67 | 0.33 | 0.33 | 67 % | 100 % | 67 % |" in text
    assert "| all grasps | 4 | 0.50 | 0.50 | 0.50 | 50 % | 100 % | 50 % |" in text
    assert "| geometric success: yes | 1 | 1 |" in text and "| geometric success: no | 1 | 1 |" in text
    assert "| epsilon > 0: yes | 2 | 0 |" in text and "| epsilon > 0: no | 0 | 2 |" in text
