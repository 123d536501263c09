"""The global planner (tric.runs.planning): validity checks, OMPL paths, failures with reasons, planner=none."""

import json
import math

import pytest
import torch

from tric.core.control import ControllerConfig
from tric.runs.evaluation import evaluate
from tric.runs.planning import (JointPlanner, PlannerConfig, StateChecker, densify, evaluate_planned, goal_postures,
                           interpolate, plan_scene)
from tric.core.scenes import Scene, Shape, batch, load_scene_set, parse_scenes
from tric.methods.teacher.controller import TeacherMethod, home_posture
from tric.core.world import World

CTRL = ControllerConfig()
LID = parse_scenes({"scenes": [  # the case: a plate 12 cm above the target
    {"name": "lid", "target": {"shape": "sphere", "radius": 0.05, "position": [0.55, 0.1, 0.25]},
     "obstacles": [{"shape": "box", "size": [0.25, 0.3, 0.02], "position": [0.55, 0.1, 0.37]}]}]})[0]


@pytest.fixture(scope="module")
def world(robot):
    return World(robot)


def _blocked(robot):
    """A start, a goal (the base turned by 2 rad) and a scene with a sphere where the straight motion's palm passes."""
    q0 = home_posture()
    q1 = q0.clone()
    q1[0] += 2.0
    mid = 0.5 * (q0 + q1)
    palm = robot.link_poses(mid.unsqueeze(0), ["palm_center"])[0, 0, :3, 3]
    target = Shape.sphere(0.04, (0.5, -0.4, 0.2))
    return q0, q1, Scene("blocked", target, (Shape.sphere(0.05, tuple(palm.tolist())),))


def test_checker_agrees_with_world_clearance(robot, world):
    g = torch.Generator().manual_seed(3)
    q = home_posture().expand(200, -1) + 0.4 * torch.randn(200, 14, generator=g, dtype=torch.float64)
    q = torch.minimum(torch.maximum(q, robot.lower), robot.upper)
    ch = StateChecker(world, LID, CTRL, margin_fraction=0.0)
    d, _, _ = world.clearance(q, batch([LID]), torch.zeros(200, dtype=torch.long), jacobian=False)
    want = d.amin(-1) >= 0.0
    got = ch.valid(q)
    assert 20 < int(want.sum()) < 180  # both kinds of states are present
    assert torch.equal(got, want)
    # with the margins: every pair at least half its kind's margin, from the world's distances and kinds
    ch2 = StateChecker(world, LID, CTRL, margin_fraction=0.5)
    _, _, kind = world.clearance(q[:1], batch([LID]), None, jacobian=False)
    m = torch.tensor([CTRL.collision_margin, CTRL.target_margin, CTRL.self_margin, CTRL.contact_margin],
                     dtype=torch.float64)[kind]
    assert torch.equal(ch2.valid(q), (d - 0.5 * m).amin(-1) >= 0.0)
    # the float32 checker of the planner agrees except within 1e-5 m of a boundary
    ch32 = StateChecker(world, LID, CTRL, margin_fraction=0.5, dtype=torch.float32)
    slack = (d - 0.5 * m).amin(-1)
    far = slack.abs() > 1e-5
    assert torch.equal(ch32.valid(q)[far], ch2.valid(q)[far])
    # the OMPL state-validity callback says the same as the batched check
    jp = JointPlanner(ch2, PlannerConfig(name="ompl"))
    for i in range(10):
        assert jp._valid(jp._state(q[i])) == bool(ch2.valid(q[i:i + 1])[0])
    # outside the joint limits is invalid
    out = home_posture().clone()
    out[1] = robot.upper[1] + 0.01
    assert not bool(ch.valid(out.unsqueeze(0))[0])


def test_motion_checker_refuses_a_motion_through_an_obstacle(robot, world):
    q0, q1, scene = _blocked(robot)
    ch = StateChecker(world, scene, CTRL, 0.5)
    jp = JointPlanner(ch, PlannerConfig(name="ompl"))
    assert bool(ch.valid(torch.stack([q0, q1])).all())
    assert not jp.motion_valid(q0, q1)
    qs = interpolate(q0, q1, 0.03)
    assert (qs[1:] - qs[:-1]).abs().max() <= 0.03 + 1e-12
    assert torch.equal(qs[0], q0) and torch.equal(qs[-1], q1)


def test_path_found_is_collision_free_at_fine_interpolation(robot, world):
    q0, q1, scene = _blocked(robot)
    cfg = PlannerConfig(name="ompl", time_limit=20.0, seed=1)
    ch = StateChecker(world, scene, CTRL, cfg.margin_fraction, dtype=torch.float32)
    path, reason, _ = JointPlanner(ch, cfg).plan(q0, q1, cfg.time_limit)
    assert path is not None, reason
    assert path.shape[0] >= 3  # not the straight line (refused above)
    assert torch.allclose(path[0], q0) and torch.allclose(path[-1], q1)
    fine = densify(path, 0.002)
    assert (fine[1:] - fine[:-1]).abs().max() <= 0.002 + 1e-12
    d, _, _ = world.clearance(fine, batch([scene]), torch.zeros(fine.shape[0], dtype=torch.long), jacobian=False)
    assert float(d.min()) >= 0.0
    assert bool(robot.within_limits(fine).all())


def test_time_limit_without_a_path_is_a_reason(robot, world):
    q0, q1, scene = _blocked(robot)
    cfg = PlannerConfig(name="ompl", time_limit=1e-6)  # spent before the search's first iteration
    ch = StateChecker(world, scene, CTRL, cfg.margin_fraction, dtype=torch.float32)
    path, reason, _ = JointPlanner(ch, cfg).plan(q0, q1, cfg.time_limit)
    assert path is None and reason.startswith("no path within 0.00 CPU s")
    bad = q1.clone()
    bad[:] = home_posture()
    scene_bad = Scene("home_blocked", scene.target, scene.obstacles + (Shape.sphere(0.1, tuple(
        robot.link_poses(bad.unsqueeze(0), ["palm_center"])[0, 0, :3, 3].tolist())),))
    ch_bad = StateChecker(world, scene_bad, CTRL, cfg.margin_fraction)
    path, reason, _ = JointPlanner(ch_bad, cfg).plan(q0, q1, 1.0)
    assert path is None and reason.startswith("start posture in collision")


def test_scene_without_a_feasible_grasp_fails_with_a_reason(robot, world):
    """A target in a closed box: no descent brings the palm near it; the scene fails, the result says why."""
    c = (0.55, 0.0, 0.3)
    wall, half = 0.04, 0.09
    obs = []
    for axis in range(3):
        for sgn in (-1, 1):
            size = [2 * (half + wall)] * 3
            size[axis] = wall
            pos = list(c)
            pos[axis] += sgn * (half + wall / 2)
            obs.append(Shape.box(tuple(size), tuple(pos)))
    scene = Scene("caged", Shape.sphere(0.05, c), tuple(obs))
    cfg = PlannerConfig(name="ompl", pool=4000, starts=16, descent_steps=20, time_limit=1.0, close_steps=5, settle=1)
    teacher = TeacherMethod(robot)
    p = plan_scene(teacher, scene, world, CTRL, cfg, home_posture())
    assert p.path is None and p.goal is None and p.reason
    res, ro, _ = evaluate_planned(teacher, [scene], world, CTRL, cfg)
    row = res["scenes"][0]
    assert row["success"] is False and row["planning"]["found"] is False and row["planning"]["reason"] == p.reason
    assert torch.allclose(ro.q[0], home_posture().expand_as(ro.q[0]), atol=1e-6)  # the robot stayed at home
    json.dumps(res)  # results.json takes it


def test_goal_postures_are_collision_free_and_ranked(robot, world):
    cfg = PlannerConfig(name="ompl", pool=4000, starts=24, descent_steps=40, goals=3)
    teacher = TeacherMethod(robot)
    gs = goal_postures(teacher, LID, world, CTRL, cfg)
    assert gs.q_goal.shape[0] >= 1
    assert bool((gs.cost[1:] >= gs.cost[:-1]).all())
    d, _, _ = world.clearance(gs.q_goal, batch([LID] * gs.q_goal.shape[0]), None, jacobian=False)
    assert float(d.min()) >= 0.0
    ch = StateChecker(world, LID, CTRL, cfg.margin_fraction)
    m, k, n = gs.q_pre.shape
    assert (m, k) == (len(cfg.pre_distance), gs.q_goal.shape[0]) and gs.distances == cfg.pre_distance
    q_pre, owner, dist = gs.candidates()  # nearest distance first, best goal first within each
    assert torch.equal(owner, torch.arange(k).repeat(m)) and torch.equal(q_pre[k:2 * k], gs.q_pre[1])
    assert bool(ch.valid(q_pre[:k]).any())
    palm = robot.link_poses(torch.cat([q_pre, gs.q_goal]), ["palm_center"])[:, 0, :3, 3]
    sdf, _ = World.target_sdf(batch([LID]))(palm.unsqueeze(0))
    pre_sdf, goal_sdf = sdf[0, : m * k], sdf[0, m * k:]
    # a pre-grasp is its descent's last cycle at least its distance out (or the start when it never was)
    started = (gs.pre_index.reshape(-1) == 0)
    assert bool(((pre_sdf >= dist.to(sdf) - 1e-9) | started).all())
    assert bool((goal_sdf < cfg.pre_distance[0]).all())
    # the further pre-grasp comes no later in the descent than the nearer one
    assert bool((gs.pre_index[1] <= gs.pre_index[0]).all())


def test_planner_config_pre_distances():
    assert PlannerConfig(pre_distance=0.1).pre_distance == (0.1,)
    assert PlannerConfig.from_dict({"name": "ompl", "pre_distance": 0.12}).pre_distance == (0.12,)
    assert PlannerConfig.from_dict({"name": "ompl", "pre_distance": [0.08, 0.12]}).pre_distance == (0.08, 0.12)
    for bad in ([0.12, 0.08], [0.0, 0.1], []):
        with pytest.raises(ValueError, match="pre_distance"):
            PlannerConfig.from_dict({"name": "ompl", "pre_distance": bad})
    with pytest.raises(ValueError, match="start_radius"):
        PlannerConfig.from_dict({"name": "ompl", "pre_distance": [0.3]})


def test_ended_stops_each_scene_at_its_own_cycle():
    from tric.core.control import Rollout
    from tric.runs.planning import ended

    B, T, n = 3, 6, 2
    q = torch.arange(B * (T + 1) * n, dtype=torch.float64).reshape(B, T + 1, n)
    ro = Rollout(q=q, min_clearance=q[..., 0], limit_margin=q[..., 1], step_fraction=torch.ones(B, T),
                 safety=torch.ones(B, T, dtype=torch.bool))
    out = ended(ro, torch.tensor([2, 6, 9]))
    assert torch.equal(out.q[0, :3], q[0, :3]) and torch.equal(out.q[0, 3:], q[0, 2].expand(T - 2, n))
    assert torch.equal(out.q[1:], q[1:]) and torch.equal(out.min_clearance[0, 3:], q[0, 2, 0].expand(T - 2))
    assert out.step_fraction[0].tolist() == [1, 1, 0, 0, 0, 0] and bool(out.safety[1:].all())
    assert out.safety[0].tolist() == [True, True, False, False, False, False]


def test_planner_none_reproduces_todays_rollout(robot, world):
    from omegaconf import OmegaConf

    from tric.runs.jobs import ConfigError, evaluate_method, planner_config

    scenes = load_scene_set("validation")[:2]
    ctrl = ControllerConfig(steps=15)
    teacher = TeacherMethod(robot)
    res0, ro0, _ = evaluate(teacher, scenes, world, ctrl)
    for cfg in (OmegaConf.create({"planner": {"name": "none"}}), OmegaConf.create({})):
        res1, ro1, _ = evaluate_method(cfg, TeacherMethod(robot), scenes, world, ctrl)
        assert torch.equal(ro0.q, ro1.q) and torch.equal(ro0.min_clearance, ro1.min_clearance)
        assert res0 == res1
    with pytest.raises(ConfigError, match="algorithm"):
        planner_config(OmegaConf.create({"planner": {"name": "ompl", "algorithm": "Dijkstra"}}))
    with pytest.raises(ConfigError, match="unknown planner setting"):
        planner_config(OmegaConf.create({"planner": {"name": "ompl", "speed": 3}}))
    # a setting of planner=ompl's given to a planner that does not read it (+planner.descent_steps=50 was accepted)
    with pytest.raises(ConfigError, match=r"planner=starts does not read planner\.descent_steps"):
        planner_config(OmegaConf.create({"planner": {"name": "starts", "starts": 4, "descent_steps": 50}}))
    with pytest.raises(ConfigError, match=r"planner=none does not read planner\.starts"):
        planner_config(OmegaConf.create({"planner": {"name": "none", "starts": 4}}))
    assert planner_config(OmegaConf.create({"planner": {"name": "starts", "starts": 4}})).starts == 4


def test_evaluate_config_defaults_to_no_planner():
    from hydra import compose, initialize_config_dir

    from tric.core.scenes import SCENE_CONF_DIR

    with initialize_config_dir(str(SCENE_CONF_DIR.parent), version_base="1.3"):
        cfg = compose("evaluate")
        assert cfg.planner.name == "none"
        cfg = compose("evaluate", overrides=["planner=ompl", "scene=clutter"])
        assert cfg.planner.name == "ompl" and cfg.scene.name == "clutter"
        assert compose("config").planner.name == "none"
    assert len(load_scene_set("clutter")) == 10


@pytest.mark.slow
def test_planner_lets_the_teacher_grasp_under_a_lid(robot, world):
    """The local teacher stops on the lid; with the planner it grasps, without any collision."""
    teacher = TeacherMethod(robot)
    res, _, _ = evaluate(teacher, [LID], world, CTRL)
    assert not res["scenes"][0]["success"]
    cfg = PlannerConfig(name="ompl")
    res, ro, _ = evaluate_planned(teacher, [LID], world, CTRL, cfg)
    row = res["scenes"][0]
    assert row["planning"]["found"], row["planning"]["reason"]
    assert row["success"] and row["arm_palm_clearance"] >= 0.0 and row["clearance_with_pad_allowance_m"] >= 0.0
    assert math.isfinite(row["planning"]["cpu_seconds"])


def test_search_bounds_narrow_the_hand_only(robot):
    from tric.runs.planning import search_bounds

    q0 = home_posture()
    g = torch.Generator().manual_seed(3)
    goals = robot.lower + torch.rand(3, robot.dof, generator=g, dtype=torch.float64) * (robot.upper - robot.lower)
    hand = torch.tensor([j in robot.description.hand_joints for j in robot.joint_names])
    assert 0 < int(hand.sum()) < robot.dof
    lo, hi = search_bounds(robot, q0, goals, PlannerConfig(hand_space="hull"))
    lim_lo, lim_hi = robot.lower.to(lo), robot.upper.to(hi)
    assert torch.equal(lo[~hand], lim_lo[~hand]) and torch.equal(hi[~hand], lim_hi[~hand])
    both = torch.cat([q0.unsqueeze(0), goals])
    assert bool((lo <= both.amin(0) + 1e-12).all() and (hi >= both.amax(0) - 1e-12).all())  # start and goals inside
    assert bool((lo >= lim_lo).all() and (hi <= lim_hi).all())
    assert bool(((hi - lo)[hand] <= (both.amax(0) - both.amin(0))[hand] + 0.1 + 1e-12).all())  # +-0.05 rad
    lo2, hi2 = search_bounds(robot, q0, goals, PlannerConfig(hand_space="limits"))
    assert torch.equal(lo2, lim_lo) and torch.equal(hi2, lim_hi)
    with pytest.raises(ValueError, match="hand_space"):
        PlannerConfig.from_dict({"name": "ompl", "hand_space": "free"})


def test_palm_positions_match_the_reference_fk(robot):
    from tric.runs.planning import palm_positions

    g = torch.Generator().manual_seed(11)
    q = robot.lower + torch.rand(64, robot.dof, generator=g, dtype=torch.float64) * (robot.upper - robot.lower)
    ref = robot.link_poses(q, [robot.description.palm])[:, 0, :3, 3]
    assert torch.allclose(palm_positions(robot, q), ref, atol=1e-12, rtol=0)


def test_every_shipped_planner_config_reads_all_its_keys():
    """conf/planner/*.yaml and the experiments that pick a planner parse (planner.READ names every key they set)."""
    import yaml
    from hydra import compose, initialize_config_dir

    from tric.core.paths import conf_dir
    from tric.runs.settings import planner_config

    for f in sorted((conf_dir() / "planner").glob("*.yaml")):
        assert planner_config(yaml.safe_load(f.read_text())).name == f.stem
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        for f in sorted((conf_dir() / "experiment").glob("*.yaml")):
            cfg = compose("config", overrides=[f"experiment={f.stem}"])
            planner_config(cfg.get("planner"))
