"""``planner=starts`` (tric.runs.multistart): candidate starts, their tracked lines from home, and the selection by the
method's own cost; with one candidate it is the evaluator without a planner."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from test_pipeline import robot_world, work  # noqa: F401  (fixtures)

f64 = torch.float64


def _cfg(**kw):
    from tric.runs.planning import PlannerConfig

    return dataclasses.replace(PlannerConfig.shipped("starts"), **kw)


def _scenes(work):  # noqa: F811
    from tric.core.scenes import load_scene_file

    return load_scene_file(work / "scenes.yaml")


def test_shipped_config_and_bad_values():
    from tric.runs.planning import PlannerConfig

    cfg = PlannerConfig.shipped("starts")
    assert cfg.name == "starts" and cfg.starts == 8 and cfg.start_sigma == 0.3
    with pytest.raises(ValueError, match="start_sigma"):
        PlannerConfig.from_dict({"name": "starts", "start_sigma": -0.1})
    with pytest.raises(ValueError, match="'none', 'ompl' or 'starts'"):
        PlannerConfig.from_dict({"name": "restarts"})


def test_candidates_are_home_and_valid_arm_draws(work, robot_world):  # noqa: F811
    from tric.methods.teacher.controller import home_posture
    from tric.runs.dataset import hand_joints
    from tric.runs.multistart import start_candidates
    from tric.runs.training_data import valid_sample_fn

    robot, world = robot_world
    scenes = _scenes(work)
    home = home_posture(f64, robot=robot)
    c = start_candidates(robot, world, scenes, _cfg(starts=5, start_sigma=0.3), home)
    assert c.shape == (5, len(scenes), robot.dof)
    assert torch.equal(c[0], home.expand(len(scenes), -1))
    hand = hand_joints(robot)
    assert torch.equal(c[1:, :, hand], home[hand].expand(4, len(scenes), -1))  # the hand keeps its pre-shape
    moved = (c[1:, :, ~hand] - home[~hand]).abs()
    assert bool((moved.amax(-1) > 0.05).all())  # every draw moves the arm
    owner = torch.arange(len(scenes)).repeat(4)
    assert bool(valid_sample_fn(robot, world, scenes)(c[1:].reshape(-1, robot.dof), owner).all())
    again = start_candidates(robot, world, scenes, _cfg(starts=5, start_sigma=0.3), home)
    other = start_candidates(robot, world, scenes, _cfg(starts=5, start_sigma=0.3, seed=1), home)
    assert torch.equal(c, again) and not torch.equal(c, other)
    assert torch.equal(start_candidates(robot, world, scenes, _cfg(starts=1), home), c[:1])


def test_tracking_lines_reach_the_starts_within_the_speed():
    from tric.runs.multistart import _tracking

    g = torch.Generator().manual_seed(0)
    home = torch.zeros(3, 4, dtype=f64)
    starts = torch.stack([home, home + 0.3 * torch.randn(3, 4, generator=g, dtype=f64),
                          home + 0.1 * torch.randn(3, 4, generator=g, dtype=f64)])  # (S=3, N=3, 4)
    refs, switch = _tracking(starts, speed=0.04, settle=20)
    assert refs.shape[0] == 9 and torch.equal(refs[:, 0], home.repeat(3, 1))
    torch.testing.assert_close(refs[:, -1], starts.reshape(9, 4), rtol=0, atol=1e-15)  # each line ends at its start
    assert float((refs[:, 1:] - refs[:, :-1]).abs().max()) <= 0.04 + 1e-12
    assert torch.equal(switch[:3], torch.zeros(3, dtype=torch.long))  # candidate 0: the method from the first cycle
    span = (starts[1:] - home).abs().amax(-1).reshape(-1)
    assert torch.equal(switch[3:], torch.ceil(span / 0.04).long() + 20)


@pytest.mark.slow
def test_one_candidate_is_the_evaluator_and_the_lowest_cost_is_kept(work, robot_world):  # noqa: F811
    from tric.core.control import ControllerConfig
    from tric.methods.teacher.controller import TeacherConfig, TeacherMethod
    from tric.runs.evaluation import evaluate
    from tric.runs.multistart import evaluate_multistart, run_multistart
    from tric.runs.planning import method_cost

    robot, world = robot_world
    scenes = _scenes(work)
    teacher = TeacherMethod(robot, TeacherConfig())
    ctrl = ControllerConfig(steps=40)
    plain, ro_plain, _ = evaluate(teacher, scenes, world, ctrl)
    one, ro_one, _ = evaluate_multistart(teacher, scenes, world, ctrl, _cfg(starts=1))
    torch.testing.assert_close(ro_one.q, ro_plain.q, rtol=0, atol=1e-9)
    for a, b in zip(one["scenes"], plain["scenes"]):
        assert a["grasp_error"] == pytest.approx(b["grasp_error"], abs=1e-9) and a["starts"]["kept"] == 0
    ro, sb, info = run_multistart(teacher, scenes, world, ctrl, _cfg(starts=3))
    costs, kept = info["costs"], info["kept"]
    assert costs.shape == (3, len(scenes)) and torch.equal(kept, costs.argmin(0))
    torch.testing.assert_close(method_cost(teacher, sb, world)(ro.q[:, -1]), costs.min(0).values)
    assert torch.equal(ro.q[:, 0], ro_plain.q[:, 0])  # every kept motion starts at home
