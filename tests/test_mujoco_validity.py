"""MuJoCo's answer to the planner's validity queries (tric.core.geometry.mujoco_validity) against the torch model's."""

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tric.core.control import ControllerConfig, margins
from tric.core.geometry.mujoco_validity import MujocoValidity, torch_pair_distances
from tric.core.scenes import Scene, Shape, batch, load_scene_set
from tric.core.world import World
from tric.methods.teacher.controller import home_posture
from tric.runs.planning import JointPlanner, PlannerConfig, StateChecker

CTRL = ControllerConfig()
SETS = ("clutter", "cylinder_test", "validation")  # boxes, cylinders, spheres


@pytest.fixture(scope="module")
def world(robot):
    return World(robot)


def _random(robot, n, seed):
    g = torch.Generator().manual_seed(seed)
    return robot.lower + torch.rand(n, robot.dof, generator=g, dtype=torch.float64) * (robot.upper - robot.lower)


def test_capsules_sit_where_the_torch_model_puts_them(robot, world):
    """MuJoCo's FK of the URDF moves every capsule as the project's FK does (an independent FK check)."""
    scene = load_scene_set("clutter")[0]
    mv = MujocoValidity(world, batch([scene]), [0.0] * 4)
    q = _random(robot, 20, 0)
    ends = world.collision.capsules(robot.forward_kinematics(q))[0]                    # (B, C, 2, 3)
    for b in range(q.shape[0]):
        m = torch.from_numpy(mv.capsule_ends(q[b]))
        err = torch.minimum((m - ends[b]).abs().amax((1, 2)), (m.flip(1) - ends[b]).abs().amax((1, 2)))
        assert float(err.max()) < 1e-12


@pytest.mark.parametrize("name", SETS)
def test_pair_distances_agree_with_the_torch_model(robot, world, name):
    """Every pair of the layout, one MuJoCo geom pair each: separated distances equal to 1e-9 m."""
    for scene in load_scene_set(name)[:2]:
        mv = MujocoValidity(world, batch([scene]), [0.0] * 4)
        q = _random(robot, 40, 1)
        d, kind = torch_pair_distances(world, scene, q)
        assert d.shape[1] == mv.num_pairs and np.array_equal(mv.pair_kind, kind.numpy())
        m = mv.pair_distances(q)
        checked = 0
        for b in range(q.shape[0]):
            for p in range(mv.num_pairs):
                want = float(d[b, p])
                if 0.0 < want < 0.1:
                    got = m[b, p]
                    assert abs(got - want) < 1e-9, (scene.name, p, int(kind[p]), got, want)
                    checked += 1
        assert checked > 1000


@pytest.mark.parametrize("name", SETS)
def test_validity_agrees_near_the_boundary(robot, world, name):
    """Random states and states along motions between valid and invalid ones (many within mm of a
    threshold): MuJoCo's valid() equals the torch model's wherever the torch slack is beyond 1e-6 m."""
    frac = 0.5
    q_home = home_posture(robot=robot)
    for scene in load_scene_set(name)[:3]:
        ch = StateChecker(world, scene, CTRL, frac)
        mj = StateChecker(world, scene, CTRL, frac, backend="mujoco")
        q = torch.cat([_random(robot, 150, 2), q_home + 0.3 * torch.randn(150, robot.dof, generator=torch.Generator().manual_seed(4),
                                                                          dtype=torch.float64)])
        q = torch.minimum(torch.maximum(q, robot.lower), robot.upper)
        ok = ch.valid(q)
        assert 0 < int(ok.sum()) < q.shape[0]
        good, bad = q[ok][:10], q[~ok][:10]
        t = torch.linspace(0, 1, 21, dtype=torch.float64).view(1, -1, 1)
        lines = (good.unsqueeze(1) + t * (bad[: good.shape[0]] - good).unsqueeze(1)).reshape(-1, robot.dof)
        q = torch.cat([q, lines])
        d, kind = ch.clearance(q)
        slack = (d - frac * margins(kind, CTRL, d)).amin(-1)
        want, got = ch.valid(q), mj.valid(q)
        clear = slack.abs() > 1e-6
        assert torch.equal(got[clear], want[clear])
        assert int((slack.abs() < 5e-3).sum()) > 10  # the boundary was probed
        assert mj.all_valid(q[want][:5]) and not mj.all_valid(q)


def test_a_second_robot_with_a_mimic_finger():
    """The Panda (8 joints, a mimicked finger): the same capsules and answers as its torch model."""
    from tric.core.robot import Robot

    panda = Robot.load(description="panda")
    w = World(panda)
    scene = load_scene_set("clutter")[0]
    ch, mj = StateChecker(w, scene, CTRL, 0.5), StateChecker(w, scene, CTRL, 0.5, backend="mujoco")
    q = _random(panda, 300, 6)
    ends = w.collision.capsules(panda.forward_kinematics(q[:3]))[0]
    d, kind = ch.clearance(q)
    slack = (d - 0.5 * margins(kind, CTRL, d)).amin(-1)
    want, got = ch.valid(q), mj.valid(q)
    assert 0 < int(want.sum()) < q.shape[0]
    assert torch.equal(got[slack.abs() > 1e-6], want[slack.abs() > 1e-6])
    mv = MujocoValidity(w, batch([scene]), [0.0] * 4)
    for b in range(3):
        m = torch.from_numpy(mv.capsule_ends(q[b]))
        err = torch.minimum((m - ends[b]).abs().amax((1, 2)), (m.flip(1) - ends[b]).abs().amax((1, 2)))
        assert float(err.max()) < 1e-12


def test_joint_limits_and_the_ompl_callback(robot, world):
    scene = load_scene_set("clutter")[0]
    mj = StateChecker(world, scene, CTRL, 0.5, backend="mujoco")
    out = home_posture().clone()
    out[1] = robot.upper[1] + 0.01
    assert not bool(mj.valid(out.unsqueeze(0))[0]) and not mj.all_valid(out.unsqueeze(0))
    jp = JointPlanner(mj, PlannerConfig(name="ompl"))
    q = _random(robot, 10, 5)
    for i in range(10):
        assert jp._valid(jp._state(q[i])) == bool(mj.valid(q[i:i + 1])[0])


def test_bad_input_gets_one_clear_error(robot, world):
    scenes = load_scene_set("clutter")[:2]
    with pytest.raises(ValueError, match="one scene"):
        MujocoValidity(world, batch(scenes), [0.0] * 4)
    with pytest.raises(ValueError, match="one per pair kind"):
        MujocoValidity(world, batch(scenes[:1]), [0.0] * 3)
    with pytest.raises(ValueError, match="checker backend 'ode'"):
        StateChecker(world, scenes[0], CTRL, 0.5, backend="ode")
    with pytest.raises(ValueError, match="planner.checker='ode'"):
        PlannerConfig.from_dict({"name": "ompl", "checker": "ode"})


def test_a_urdf_mujoco_cannot_read_gets_one_clear_error(robot, tmp_path):
    """The robot loads (yourdfpy), MuJoCo cannot read its file: one ValueError naming the file and the fallback."""
    import shutil

    from tric.core.robot import Robot

    path = tmp_path / "robot.urdf"
    shutil.copy(robot.path, path)
    r = Robot.load(path)
    w = World(r)
    path.write_text("<robot name='broken'><link name='x'></robot>")  # MuJoCo reads the file when it builds
    with pytest.raises(ValueError, match=r"MuJoCo cannot load .*robot\.urdf.*planner\.checker=torch"):
        MujocoValidity(w, batch(load_scene_set("clutter")[:1]), [0.0] * 4)


_SHAPES = st.sampled_from(["sphere", "box", "cylinder"])
_DIMS = st.tuples(*[st.floats(0.02, 0.25)] * 3)
_POS = st.tuples(st.floats(0.2, 0.8), st.floats(-0.5, 0.5), st.floats(0.05, 0.8))
_RPY = st.tuples(*[st.floats(-math.pi, math.pi)] * 3)


def _shape(kind, dims, pos, rpy):
    if kind == "sphere":
        return Shape.sphere(dims[0], pos, rpy)
    if kind == "box":
        return Shape.box(dims, pos, rpy)
    return Shape.cylinder(dims[0], dims[1], pos, rpy)


@settings(max_examples=15, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(obstacles=st.lists(st.tuples(_SHAPES, _DIMS, _POS, _RPY), min_size=1, max_size=3),
       target=st.tuples(_SHAPES, _DIMS, _POS, _RPY), seed=st.integers(0, 2**16))
def test_random_scenes_agree(robot, world, obstacles, target, seed):
    """Any sphere, box or cylinder, sized and turned at random (the size and pose conventions of the
    conversion): every separated pair distance as the torch model's, validity as the torch model's."""
    scene = Scene("random", _shape(*target), tuple(_shape(*o) for o in obstacles))
    mv = MujocoValidity(world, batch([scene]), [0.0] * 4)
    q = _random(robot, 8, seed)
    d, kind = torch_pair_distances(world, scene, q)
    assert d.shape[1] == mv.num_pairs
    m = mv.pair_distances(q)
    for b in range(q.shape[0]):
        for p in range(mv.num_pairs):
            want = float(d[b, p])
            if 1e-4 < want < 0.1:
                got = m[b, p]
                assert abs(got - want) < 1e-6, (p, int(kind[p]), got, want)
    ch, mj = StateChecker(world, scene, CTRL, 0.5), StateChecker(world, scene, CTRL, 0.5, backend="mujoco")
    dd, kk = ch.clearance(q)
    slack = (dd - 0.5 * margins(kk, CTRL, dd)).amin(-1)
    clear = slack.abs() > 1e-6
    assert torch.equal(mj.valid(q)[clear], ch.valid(q)[clear])
