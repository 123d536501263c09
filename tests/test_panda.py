"""The Franka Panda as a second robot: description, prismatic fingers, two-finger teacher, metric, physics.

Float64 throughout. The Panda's description is ``conf/robot/panda.yaml``, its URDF
``urdf/panda.urdf`` (urdf/make_panda.py).
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import torch

from tric.core.description import DescriptionError, RobotDescription
from tric.core.errors import RobotModelError
from tric.core.features import TaskFeatures
from tric.core.robot import Robot, frame_jacobians

F64 = torch.float64


@pytest.fixture(scope="module")
def panda():
    return Robot.load(description="panda")


@pytest.fixture(scope="module")
def panda_world(panda):
    from tric.core.world import World

    return World(panda)


def _q(robot, n, seed):
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, robot.dof, generator=g, dtype=F64)
    return robot.lower + (robot.upper - robot.lower) * u


# ------------------------------------------------------------------ the description
def test_panda_description(panda):
    d = panda.description
    assert panda.dof == 8 and d.dof == 8
    assert panda.joint_names[-1] == "panda_finger_joint1"
    assert panda.prismatic == (False,) * 7 + (True, True)  # the mimicked finger is prismatic too
    assert len(d.tips) == 2 and len(d.digits) == 2 and panda.landmarks == d.tips + d.digits + (d.palm,)
    assert panda.upper[-1].item() == pytest.approx(0.04) and panda.lower[-1].item() == 0.0
    assert len(d.home) == 8 and bool(panda.within_limits(torch.tensor([d.home], dtype=F64)))


def _lwa3_dict():
    import yaml

    from tric.core.paths import conf_dir

    return yaml.safe_load((conf_dir() / "robot" / "lwa3_sdh.yaml").read_text())


@pytest.mark.parametrize("edit, key", [
    (lambda d: d.update(bogus=1), "bogus"),
    (lambda d: d["landmarks"].update(tips=["tip_1"]), "landmarks.tips"),
    (lambda d: d["landmarks"].update(digits=["digit_1"]), "landmarks.digits"),
    (lambda d: d.update(home=d["home"][:-1]), "home"),
    (lambda d: d["home"].__setitem__(3, float("nan")), "home[3]"),
    (lambda d: d.update(dof=0), "dof"),
    (lambda d: d["collision"].update(splits={"sdh_palm_link": 0}), "collision.splits.sdh_palm_link"),
    (lambda d: d["collision"]["self_exclusions"].append(["arm_2_link"]), "collision.self_exclusions[5]"),
    (lambda d: d["teacher"]["pre_shapes"].update(cone={"sdh_knuckle_joint": 0.0}), "teacher.pre_shapes.cone"),
    (lambda d: d["teacher"]["pre_shape_precision"].update(sdh_knuckle_joint=-1.0),
     "teacher.pre_shape_precision.sdh_knuckle_joint"),
    (lambda d: d.pop("hand"), "hand"),
    (lambda d: d.update(sample_scale={"sdh_knuckle_joint": 0.0}), "sample_scale.sdh_knuckle_joint"),
    (lambda d: d["collision"].update(pad_allowance=-0.01), "collision.pad_allowance"),
])
def test_description_refuses_bad_values(edit, key):
    d = _lwa3_dict()
    edit(d)
    with pytest.raises(DescriptionError) as exc:
        RobotDescription.from_dict(d, source="edited.yaml")
    assert exc.value.key == key and str(exc.value).startswith(f"edited.yaml: {key}:")


@pytest.mark.parametrize("edit, key, name", [
    (lambda d: d["hand"].update(links=["sdh_finger_11_link", "no_such_link"]), "hand.links", "no_such_link"),
    (lambda d: d["collision"].update(table_exempt=["arm_9_link"]), "collision.table_exempt", "arm_9_link"),
    (lambda d: d["teacher"]["pre_shapes"]["sphere"].update(elbow_joint=1.0), "teacher.pre_shapes.sphere",
     "elbow_joint"),
    (lambda d: d["hand"].update(joints=["arm_0_link"]), "hand.joints", "arm_0_link"),
    (lambda d: d.update(sample_scale={"sdh_finger_21_joint": 0.5}), "sample_scale", "sdh_finger_21_joint"),
])
def test_description_refuses_names_the_urdf_lacks(edit, key, name):
    d = _lwa3_dict()
    edit(d)
    desc = RobotDescription.from_dict(d, source="edited.yaml")
    with pytest.raises(RobotModelError, match=f"edited.yaml: {key}: .*{name}"):
        Robot.load(description=desc)


def test_description_refuses_missing_landmark_frame():
    d = _lwa3_dict()
    d["landmarks"]["palm"] = "palm_centre"
    with pytest.raises(RobotModelError, match=r"missing landmark frame\(s\) \['palm_centre'\]"):
        Robot.load(description=RobotDescription.from_dict(d))


def test_checkpoint_of_the_other_robot_refused(panda, robot, tmp_path, make_tiny_checkpoint):
    from tric.runs.checkpoint import CheckpointError, load_checkpoint

    path = make_tiny_checkpoint(tmp_path / "lwa3.pt", robot)
    with pytest.raises(CheckpointError, match="made for robot 'lwa3_sdh'"):
        load_checkpoint(path, panda)
    assert panda.fingerprint != robot.fingerprint


def test_description_travels_with_the_checkpoint(panda, tmp_path, make_tiny_checkpoint):
    from tric.runs.checkpoint import load_checkpoint, robot_description

    path = make_tiny_checkpoint(tmp_path / "panda.pt", panda)
    desc = robot_description(path)
    assert desc.as_dict() == panda.description.as_dict()
    again = Robot.load(description=desc)
    assert again.fingerprint == panda.fingerprint
    load_checkpoint(path, again)  # accepted


# ------------------------------------------------------------------ kinematics
def test_fk_matches_yourdfpy(panda):
    """Every frame, the mimicked finger included, against yourdfpy's FK (which applies <mimic>)."""
    import yourdfpy

    logging.getLogger("yourdfpy").setLevel(logging.ERROR)
    model = yourdfpy.URDF.load(str(panda.path), load_meshes=False)
    q = _q(panda, 12, seed=3)
    T = panda.forward_kinematics(q)
    frames = sorted(model.link_map)
    for b in range(q.shape[0]):
        model.update_cfg(dict(zip(panda.joint_names, q[b].numpy())))
        for f in frames:
            np.testing.assert_allclose(T[panda.frame_to_idx[f], b].numpy(), model.get_transform(f), atol=1e-12)
    # the fingers open symmetrically, by q_finger each
    p = panda.link_poses(q, panda.description.tips)[..., :3, 3]
    hand = panda.link_poses(q, [panda.description.palm])[:, 0]
    across = ((p[:, 0] - p[:, 1]) * hand[:, :3, 0]).sum(-1).abs()  # palm x: the closing direction
    np.testing.assert_allclose(across.numpy(), 2 * q[:, -1].numpy(), atol=1e-12)


def _fd(fn, q, h=1e-6):
    cols = []
    for j in range(q.shape[1]):
        e = torch.zeros_like(q)
        e[:, j] = h
        cols.append((fn(q + e) - fn(q - e)) / (2 * h))
    return torch.stack(cols, -1)


def test_frame_jacobians_match_finite_differences(panda):
    q = _q(panda, 5, seed=4)
    names = panda.landmarks + ("panda_leftfinger", "panda_link4")
    p, R, Jv, Jw = frame_jacobians(panda, panda.forward_kinematics(q), names)
    Jv_fd = _fd(lambda qq: panda.link_poses(qq, names)[..., :3, 3], q)
    torch.testing.assert_close(Jv, Jv_fd, rtol=0, atol=1e-8)
    for k in range(3):  # d(R e_k)/dq = Jw x (R e_k)
        dz_fd = _fd(lambda qq: panda.link_poses(qq, names)[..., :3, k], q)
        dz = torch.cross(Jw, R[..., :, k].unsqueeze(-1).expand_as(Jw), dim=-2)
        torch.testing.assert_close(dz, dz_fd, rtol=0, atol=1e-8)
    assert Jv[:, 0, :, -1].abs().max() > 0.5  # a fingertip moves one for one with its finger joint
    assert Jw[:, :, :, -1].abs().max() == 0  # a prismatic joint turns nothing


def test_feature_jacobian_matches_finite_differences(panda):
    feats = TaskFeatures(panda)
    assert feats.dim == 4 * 6 * 5  # object + 2 tips + 2 digits + palm: 6 landmarks
    assert feats.names[0] == f"x:{panda.description.tips[0]}@object"
    q = _q(panda, 4, seed=5)
    obj = torch.eye(4, dtype=F64).repeat(4, 1, 1)
    obj[:, :3, 3] = torch.tensor([0.5, 0.1, 0.3], dtype=F64)
    y, J = feats.features_and_jacobian(q, obj)
    J_fd = _fd(lambda qq: feats(qq, obj), q)
    torch.testing.assert_close(J, J_fd, rtol=1e-6, atol=1e-8)


def test_collision_jacobian_matches_finite_differences(panda):
    """Distances of the capsules (fingers on the prismatic joints) to a target and the table."""
    from tric.core.geometry import CollisionScene, Primitives, RobotCollisionModel
    from tric.core.scenes import SPHERE

    model = RobotCollisionModel(panda, iters=6)
    q = panda.clamp(torch.tensor([panda.description.home], dtype=F64)
                    + 0.3 * torch.randn(3, panda.dof, generator=torch.Generator().manual_seed(6), dtype=F64))
    q[:, -1] = torch.tensor([0.01, 0.02, 0.035], dtype=F64)
    pc = panda.link_poses(q, [panda.description.palm])[:, 0, :3, 3]
    pose = torch.eye(4, dtype=F64).repeat(3, 1, 1)
    pose[:, :3, 3] = pc + torch.tensor([0.0, 0.0, -0.06], dtype=F64)
    scene = CollisionScene(target=Primitives.single(torch.full((3,), SPHERE), pose,
                                                    torch.tensor([[0.03, 0.0, 0.0]] * 3, dtype=F64)))
    d, J = model.distances_and_jacobian(q, scene)
    J_fd = _fd(lambda qq: model.distances(qq, scene), q)
    smooth = ((_fd(lambda qq: model.distances(qq, scene), q, 1e-5) - J_fd).abs() < 1e-5).all(-1)
    assert smooth.float().mean() > 0.95
    np.testing.assert_allclose(J[smooth].numpy(), J_fd[smooth].numpy(), atol=1e-7)
    assert J[..., -1].abs().max() > 0.5  # the finger joint moves finger capsules one for one


# ------------------------------------------------------------------ metric
def test_two_finger_opposition_is_the_segment_distance():
    from tric.core.metrics import grasp_error_terms, origin_hull_distance

    z = torch.tensor([[[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]],  # antipodal: 0
                      [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]], dtype=F64)  # at right angles: 1 / sqrt(2)
    torch.testing.assert_close(origin_hull_distance(z), torch.tensor([0.0, math.sqrt(0.5)], dtype=F64))
    out = grasp_error_terms(torch.zeros(2, 2, dtype=F64), -z, z)
    torch.testing.assert_close(out["grasp_error"][0], torch.tensor(0.0, dtype=F64))
    assert out["grasp_error"][1] > 0.3


def test_hull_distance_of_four_points_against_a_brute_force_minimum():
    """k = 4: the least norm over a fine grid of convex weights bounds the exact value from above."""
    from tric.core.metrics import origin_hull_distance

    g = torch.Generator().manual_seed(7)
    z = torch.nn.functional.normalize(torch.randn(20, 4, 3, generator=g, dtype=F64), dim=-1)
    d = origin_hull_distance(z)
    s = torch.linspace(0, 1, 41, dtype=F64)
    w = torch.stack(torch.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3)
    w = torch.cat([w, 1 - w.sum(-1, keepdim=True)], -1)
    w = w[w[:, 3] >= 0]
    brute = torch.linalg.vector_norm(torch.einsum("wk,bkc->bwc", w, z), dim=-1).amin(-1)
    assert bool((d <= brute + 1e-12).all()) and bool((brute - d < 0.03).all())
    assert bool((d == 0).any()) and bool((d > 0).any())  # both cases drawn


# ------------------------------------------------------------------ teacher and physics
@pytest.fixture(scope="module")
def teacher_grasps(panda, panda_world):
    from tric.core.control import ControllerConfig
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.runs.evaluation import run_method

    scenes = load_scene_set("panda_validation")[:3]
    ro, sb = run_method(TeacherMethod(panda), scenes, panda_world, ControllerConfig())
    return ro, sb


def test_teacher_grasps_panda_scenes(panda, panda_world, teacher_grasps):
    from tric.core.metrics import SUCCESS_THRESHOLD, grasp_error

    ro, sb = teacher_grasps
    q = ro.q[:, -1]
    g = grasp_error(panda, q, panda_world.target_sdf(sb))
    assert bool((g["grasp_error"] < SUCCESS_THRESHOLD).all()), g["grasp_error"]
    assert bool((ro.min_clearance.amin(-1) >= 0).all())
    assert bool(panda.within_limits(q).all())
    assert bool((g["tip_sdf"].abs() < 0.01).all())  # both pads on the sphere
    assert bool((q[:, -1] > 0.025).all() & (q[:, -1] < 0.035).all())  # closed on a 3 cm radius


def test_physics_holds_the_panda_grasp_and_drops_an_open_one(panda, teacher_grasps):
    from tric.core.physics import PhysicsConfig, hold_test

    ro, sb = teacher_grasps
    q = panda.clamp(ro.q[:1, -1])
    held = hold_test(panda, q, sb[torch.tensor([0])], PhysicsConfig())[0]
    assert held.holds, held.drift
    q_open = q.clone()
    q_open[:, -1] = 0.04
    cfg = PhysicsConfig(close_extra_m=0.0)  # the fingers stay open
    dropped = hold_test(panda, q_open, sb[torch.tensor([0])], cfg)[0]
    assert not dropped.holds and dropped.drift > 0.05


# ------------------------------------------------------------------ experiment=panda and the training defaults
def _parse_as_hydra_app(overrides):
    """Compose ``train.py``'s config with ``overrides`` and parse it as the running Hydra app does (the
    command line's keys read from HydraConfig's task overrides, tric.runs.settings.command_line_keys)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.hydra_config import HydraConfig

    from tric.core.paths import conf_dir
    from tric.runs.settings import parse

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        hydra_cfg = compose("config", overrides=overrides, return_hydra_config=True)
        cfg = compose("config", overrides=overrides)
    HydraConfig.instance().set_config(hydra_cfg)
    try:
        return hydra_cfg, parse(cfg, "train")
    finally:
        HydraConfig.instance().cfg = None


def test_experiment_panda_composes_with_the_robots_training_defaults():
    from tric.core.description import RobotDescription

    desc = RobotDescription.load("panda")
    assert set(desc.training) == {"features.joints", "model.prune_threshold"}
    cfg, s = _parse_as_hydra_app(["experiment=panda"])
    assert s.robot.name == "panda" and cfg.scene.name == "panda_grid" and cfg.eval.scenes == "panda_validation"
    assert [x.strip() for x in str(cfg.hydra.sweeper.params.seed).split(",")] == ["0", "1", "2"]
    assert s.feature_joints is bool(desc.training["features.joints"])
    assert s.model.prune_threshold == pytest.approx(desc.training["model.prune_threshold"])
    # the composed files alone (before the description's defaults) differ from them: the defaults do the work
    assert (cfg.features.joints, cfg.model.prune_threshold) != (desc.training["features.joints"],
                                                                desc.training["model.prune_threshold"])


@pytest.mark.parametrize("joints", [False, True])
def test_command_line_wins_over_the_robots_training_default(joints):
    from tric.core.description import RobotDescription

    desc = RobotDescription.load("panda")
    _, s = _parse_as_hydra_app(["experiment=panda", f"features.joints={str(joints).lower()}",
                                "model.prune_threshold=0.95"])
    assert s.feature_joints is joints
    assert s.model.prune_threshold == pytest.approx(0.95)
    _, s = _parse_as_hydra_app(["experiment=panda", "model.prune_threshold=0.95"])  # the other key: the description's
    assert s.feature_joints is bool(desc.training["features.joints"])
