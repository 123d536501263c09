"""Checkpoints (tric.runs.checkpoint): plain-tensor files loadable with ``weights_only=True``, refused
for another robot or a file that is not a checkpoint, and rebuilt into controllers that compute
exactly what the saved ones computed."""

from __future__ import annotations

import pickle

import pytest
import torch

from tric.runs.checkpoint import (FORMAT, VERSION, CheckpointError, controller_from_checkpoint, load_checkpoint,
                             resolve_path, save_checkpoint)

f64 = torch.float64


@pytest.fixture(scope="module")
def fitted(robot):
    """A FeaturePreprocessor fitted on raw features of 60 random configurations, and test inputs."""
    from tric.core.features import FeaturePreprocessor, TaskFeatures
    from tric.core.scenes import Scene, Shape, batch

    tf = TaskFeatures(robot)
    g = torch.Generator().manual_seed(8)
    q = robot.lower + (robot.upper - robot.lower) * torch.rand(60, robot.dof, generator=g, dtype=f64)
    sb = batch([Scene(f"s{i}", Shape.sphere(0.05, (0.4 + 0.01 * i, 0.0, 0.3))) for i in range(60)])
    pre = FeaturePreprocessor.fit(tf(q, sb.target_pose), tf.names, threshold=0.98)
    q_test = robot.lower + (robot.upper - robot.lower) * torch.rand(4, robot.dof, generator=g, dtype=f64)
    obj = sb.target_pose[:4]
    return pre, q_test, obj


def _tric_checkpoint(path, robot, pre, K=4):
    from tric.methods.tric.cost import Cost

    cost = Cost(pre.dim, K, seed=3)
    cost.normalize_()
    hp = {"K": K, "D": pre.dim, "delta1": 1000.0, "delta2": 0.03}
    save_checkpoint(path, "tric", hp, cost.state_dict(), pre, robot, "model:\n  K: 4\n", {"grasp_error_mean": 0.5})
    return cost


def _dpl_checkpoint(path, robot, pre, method="dpl_mse"):
    from tric.methods.dpl.policy import Policy

    g = torch.Generator().manual_seed(4)
    policy = Policy(pre.dim, robot.dof, hidden=7, seed=5)
    policy.set_normalisation(torch.rand(30, pre.dim, generator=g, dtype=f64),
                             0.01 * torch.randn(30, robot.dof, generator=g, dtype=f64))
    hp = {"D": pre.dim, "hidden": 7, "precision": 1000.0, "record_every": 5}
    save_checkpoint(path, method, hp, policy.state_dict(), pre, robot, "model:\n  name: dpl_mse\n")
    return policy


def test_tric_round_trip(tmp_path, robot, fitted):
    from tric.core.features import FeaturePreprocessor
    from tric.methods.tric.controller import CostController

    pre, q, obj = fitted
    path = tmp_path / "checkpoint.pt"
    cost = _tric_checkpoint(path, robot, pre)
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]  # atomic: no temporary left
    raw = torch.load(path, weights_only=True)  # plain tensors and strings only
    assert raw["format"] == FORMAT and raw["version"] == VERSION and raw["method"] == "tric"
    assert raw["config"] == "model:\n  K: 4\n" and raw["metrics"] == {"grasp_error_mean": 0.5}
    for k, v in cost.state_dict().items():
        torch.testing.assert_close(raw["state_dict"][k], v, rtol=0, atol=0)
    pre2 = FeaturePreprocessor.from_state_dict(raw["preprocessing"])
    assert pre2.names == pre.names and torch.equal(pre2.keep, pre.keep)
    assert load_checkpoint(tmp_path, robot)["robot"]["fingerprint"] == robot.fingerprint  # a run dir works too
    assert resolve_path(tmp_path) == path

    method, ckpt = controller_from_checkpoint(tmp_path, robot)
    assert isinstance(method, CostController) and method.name == "tric"
    assert (method.delta1, method.delta2) == (1000.0, 0.03)
    orig = CostController(robot, cost, pre, 1000.0, 0.03)
    f1, J1 = method.gradient(q, obj)
    f0, J0 = orig.gradient(q, obj)
    torch.testing.assert_close(J1, J0, rtol=0, atol=0)
    torch.testing.assert_close(f1, f0, rtol=0, atol=0)
    assert float(J0.abs().max()) > 0
    torch.testing.assert_close(method.value(q, obj), f0, rtol=1e-12, atol=1e-12)


def test_tric_linear_cost_round_trip(tmp_path, robot, fitted):
    """K = 0 (the linear model: only W3)."""
    pre, q, obj = fitted
    cost = _tric_checkpoint(tmp_path / "c.pt", robot, pre, K=0)
    method, _ = controller_from_checkpoint(tmp_path / "c.pt", robot)
    torch.testing.assert_close(method.cost.W3, cost.W3, rtol=0, atol=0)
    assert method.cost.K == 0


@pytest.mark.parametrize("name", ["dpl_mse", "dpl_howard"])
def test_dpl_round_trip(tmp_path, robot, fitted, name):
    from tric.methods.dpl.controller import PolicyController

    pre, q, obj = fitted
    path = tmp_path / "checkpoint.pt"
    policy = _dpl_checkpoint(path, robot, pre, name)
    raw = torch.load(path, weights_only=True)
    for k, v in policy.state_dict().items():
        torch.testing.assert_close(raw["state_dict"][k], v, rtol=0, atol=0)
    method, _ = controller_from_checkpoint(path, robot)
    assert isinstance(method, PolicyController) and method.name == name
    assert method.precision == 1000.0 and method.record_every == 5
    orig = PolicyController(robot, policy, pre, 1000.0, 5)
    torch.testing.assert_close(method.step(q, obj), orig.step(q, obj), rtol=0, atol=0)
    assert float(orig.step(q, obj).abs().max()) > 0


def test_checkpoint_from_another_robot_is_refused(tmp_path, robot, urdf_text, fitted):
    from tric.core.robot import Robot

    pre, _, _ = fitted
    assert urdf_text.count('xyz="0 -0.408 0"') == 1
    other_path = tmp_path / "longer_upper_arm.urdf"
    other_path.write_text(urdf_text.replace('xyz="0 -0.408 0"', 'xyz="0 -0.418 0"'))
    other = Robot.load(other_path)
    assert other.joint_names == robot.joint_names and other.fingerprint != robot.fingerprint
    path = tmp_path / "checkpoint.pt"
    _tric_checkpoint(path, robot, pre)
    with pytest.raises(CheckpointError, match="fingerprint") as info:
        load_checkpoint(path, other)
    assert str(path) in str(info.value)
    with pytest.raises(CheckpointError, match="fingerprint"):
        controller_from_checkpoint(path, other)
    load_checkpoint(path, robot)  # the robot it was made for still loads it


def test_checkpoint_with_other_joints_is_refused(tmp_path, robot, fitted):
    pre, _, _ = fitted
    path = tmp_path / "checkpoint.pt"
    _tric_checkpoint(path, robot, pre)
    ck = torch.load(path, weights_only=True)
    ck["robot"]["joint_names"] = list(reversed(ck["robot"]["joint_names"]))
    torch.save(ck, path)
    with pytest.raises(CheckpointError, match="joints"):
        load_checkpoint(path, robot)


@pytest.mark.parametrize("what", ["missing", "garbage", "other_dict", "list", "version", "pickled_object",
                                  "method"])
def test_not_a_checkpoint_is_refused(tmp_path, robot, fitted, what):
    pre, _, _ = fitted
    path = tmp_path / "checkpoint.pt"
    if what == "garbage":
        path.write_bytes(b"\x00\x01 certainly not a zip archive")
    elif what == "other_dict":
        torch.save({"state_dict": {"W3": torch.zeros(3)}}, path)
    elif what == "list":
        torch.save([1, 2, 3], path)
    elif what == "version":
        _tric_checkpoint(path, robot, pre)
        ck = torch.load(path, weights_only=True)
        ck["version"] = VERSION + 1
        torch.save(ck, path)
    elif what == "pickled_object":  # arbitrary code objects are never unpickled
        torch.save({"format": FORMAT, "obj": pickle.PicklingError("x")}, path)
    elif what == "method":
        _tric_checkpoint(path, robot, pre)
        ck = torch.load(path, weights_only=True)
        ck["method"] = "gpt"
        torch.save(ck, path)
    with pytest.raises(CheckpointError) as info:
        controller_from_checkpoint(path if what != "missing" else tmp_path / "nope", robot)
    msg = str(info.value)
    assert msg.startswith(str(tmp_path))
    assert "\n" not in msg and "weights_only=False" not in msg, msg  # one line, and never torch's unsafe advice
    expected = {"missing": "no such checkpoint", "garbage": "cannot be read", "other_dict": "not a tric checkpoint",
                "list": "not a tric checkpoint", "version": "version", "pickled_object": "cannot be read",
                "method": "unknown method"}[what]
    assert expected in msg, msg


def test_inconsistent_hyper_parameters_give_checkpoint_error(tmp_path, robot, fitted):
    pre, _, _ = fitted
    path = tmp_path / "checkpoint.pt"
    _tric_checkpoint(path, robot, pre, K=4)
    ck = torch.load(path, weights_only=True)
    ck["model"]["K"] = 5
    torch.save(ck, path)
    with pytest.raises(CheckpointError):
        controller_from_checkpoint(path, robot)
