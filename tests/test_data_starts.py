"""``data.starts``: extra teacher demonstrations from perturbed home postures (an extension beyond
the paper, whose demonstrations all start at home; issue 11's lead).

The starts are valid (within limits, collision-free in their scene, the hand at its home
pre-shape), reproducible from ``data.seed``; the data set puts them after the one-per-scene
demonstrations, so the paper's data sets keep their order and their cache keys; a held-out
scene's extra demonstrations are held out with it; and the restart selection rolls each
demonstration out from its own first posture.
"""

from __future__ import annotations

import json

import pytest
import torch

from tric.runs.dataset import DataConfig, hand_joints

from test_cylinder_obstacle_settings import _compose


@pytest.fixture(scope="module")
def cylinder_setup():
    from tric.runs.jobs import setup

    cfg = _compose(["scene=cylinder_train", "data.N=10"])
    robot, world = setup(cfg)[:2]
    return robot, world, _training_scene_objects(cfg)


def test_start_postures_are_valid_perturbed_homes(cylinder_setup):
    from tric.core.scenes import batch
    from tric.methods.teacher.controller import home_posture
    from tric.runs.training_data import start_postures

    robot, world, scenes = cylinder_setup
    cfg = DataConfig(starts=3, start_sigma=0.3, seed=4)
    owner, q0 = start_postures(robot, world, scenes, cfg)
    assert owner.tolist() == [i for i in range(len(scenes)) for _ in range(3)]
    assert q0.shape == (3 * len(scenes), robot.dof) and q0.dtype == torch.float64
    home = home_posture(torch.float64, robot=robot)
    hand = hand_joints(robot)
    assert torch.equal(q0[:, hand], home[hand].expand(q0.shape[0], -1))   # the hand keeps its pre-shape
    arm_moves = (q0[:, ~hand] - home[~hand]).abs()
    assert bool((arm_moves > 1e-6).all())                                   # every arm joint perturbed
    assert 0.1 < float(arm_moves.std()) < 0.5                               # of the order of start_sigma
    assert bool(robot.within_limits(q0).all())
    assert bool(world.collision_free(q0.float(), batch(scenes, dtype=torch.float32), owner).all())
    again = start_postures(robot, world, scenes, cfg)[1]
    other = start_postures(robot, world, scenes, DataConfig(starts=3, start_sigma=0.3, seed=5))[1]
    assert torch.equal(q0, again) and not torch.equal(q0, other)


def test_data_config_refuses_bad_starts():
    with pytest.raises(ValueError, match="data.starts"):
        DataConfig.from_dict({"starts": -1})
    with pytest.raises(ValueError, match="data.start_sigma"):
        DataConfig.from_dict({"starts": 1, "start_sigma": -0.1})
    with pytest.raises(ValueError, match="data.demonstrations"):
        DataConfig.from_dict({"starts": 2, "demonstrations": "mine.npz"})


def test_schema_refuses_a_negative_start_count():
    from tric.runs.schema import ConfigError, validate

    with pytest.raises(ConfigError, match="data.starts"):
        validate(_compose(["data.starts=-2"]), "train")


def test_paper_data_sets_keep_their_cache_keys():
    """``data.starts=0`` (the default) adds nothing to the key; any other value changes it."""
    from tric.core.robot import Robot
    from tric.runs.dataset import cache_key
    from tric.runs.training_data import data_spec

    robot = Robot.load()
    key = data_spec(_compose([]), robot)[3]
    assert "starts" not in key and "start_sigma" not in key
    on = data_spec(_compose(["data.starts=2"]), robot)[3]
    assert on["starts"] == 2 and cache_key(on) != cache_key(key)
    assert cache_key(data_spec(_compose(["data.starts=2", "data.start_sigma=0.2"]), robot)[3]) != cache_key(on)


def test_run_method_starts_each_scene_at_its_own_posture(cylinder_setup):
    from tric.core.control import ControllerConfig
    from tric.methods import registry
    from tric.methods.teacher.controller import TeacherConfig, home_posture
    from tric.runs.evaluation import run_method

    robot, world, scenes = cylinder_setup
    home = home_posture(torch.float64, robot=robot)
    starts = home.expand(3, -1).clone()
    starts[1, 0] += 0.2
    starts[2, 1] -= 0.1
    teacher = registry.get("teacher").build(robot, TeacherConfig())
    ro, _ = run_method(teacher, scenes[:3], world, ControllerConfig(steps=3), home=starts)
    assert torch.equal(ro.q[:, 0], starts)
    ro1, _ = run_method(teacher, scenes[:3], world, ControllerConfig(steps=3))
    assert torch.equal(ro1.q[:, 0], home.expand(3, -1)) and torch.equal(ro.q[0], ro1.q[0])


@pytest.mark.slow
def test_extra_demonstrations_end_to_end(tmp_path):
    """A small real run: the extra demonstrations of the trained scenes (not of the held-out one) are
    trained on, each starts where its start posture says, and the data set orders them after the
    one-per-scene demonstrations."""
    from tric.methods.teacher.controller import home_posture
    from tric.runs.jobs import setup, train
    from tric.runs.training_data import dataset, start_postures

    ov = ["scene=cylinder_train", "data.N=3", "data.holdout=3", "data.holdout_fold=2", "eval.scenes=heldout",
          "data.starts=2", "data.M_build=8", "data.M=8", "train.iterations=5", "train.restarts=2",
          "train.workers=1", "control.record_every=5", f"data.cache_dir={tmp_path / 'cache'}",
          "logger.tensorboard=false", "eval.pictures=false"]
    cfg = _compose(ov)
    train(cfg, out_dir=tmp_path / "run", progress=False)
    res = json.loads((tmp_path / "run" / "results.json").read_text())
    assert [r["name"] for r in res["scenes"]] == ["cylinder_train_02"]

    robot, world = setup(cfg)[:2]
    ds, used, dcfg = dataset(cfg, robot, world, progress=False)
    from tric.runs.training_data import parse_start_name

    names = [parse_start_name(sc["name"])[0] for sc in ds.scenes]
    scenes = _training_scene_objects(cfg)       # the whole set (10 rotations); data.N=3 trains on the first 3
    S = len(scenes)
    assert names[:S] == [sc.name for sc in scenes] and [sc["name"] for sc in ds.scenes[:S]] == names[:S]
    assert all(sc["name"].startswith(n + "/start") for sc, n in zip(ds.scenes[S:], names[S:]))
    assert S < ds.N <= S + 2 * S
    trained = {"cylinder_train_00", "cylinder_train_01"}       # cylinder_train_02 is held out
    assert used[:2] == [0, 1] and set(used[2:]) == {i for i in range(S, ds.N) if names[i] in trained}
    assert res["training"]["demonstrations"] == len(used) > 2
    home = home_posture(torch.float64, robot=robot)
    assert torch.equal(ds.q[:S, 0], home.expand(S, -1))
    owner, q0 = start_postures(robot, world, scenes, dcfg)
    for i in range(S, ds.N):   # every extra demonstration starts at its own start posture, in its scene
        k = parse_start_name(ds.scenes[i]["name"])[1]
        j = names.index(names[i]) * dcfg.starts + k
        assert scenes[int(owner[j])].name == names[i] and torch.equal(ds.q[i, 0], q0[j])


def _training_scene_objects(cfg):
    from tric.runs.scenesets import training_scenes
    from tric.runs.settings import as_settings

    s = as_settings(cfg, "train")
    return training_scenes(s, s.data)[0]
