"""``model.contact_margin``: a learned controller's own finger prior in C_prior (Eq. 8).

The run's ``control.contact_margin`` stays the teacher's (its demonstrations are made with it); a
TRIC model with ``model.contact_margin`` set runs every rollout (the evaluator, the restart
selection, the planner's descent) with its own value instead, and keeps it in its checkpoint. Unset
(the default), nothing changes: the same rollouts, the same checkpoint entries.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from test_cylinder_obstacle_settings import _compose

CKPT = Path(__file__).resolve().parent / "data" / "cycle_tric.pt"


@pytest.fixture(scope="module")
def stored():
    from tric.core.robot import Robot
    from tric.core.world import World
    from tric.runs.checkpoint import controller_from_checkpoint

    robot = Robot.load()
    method, ckpt = controller_from_checkpoint(CKPT, robot)
    return robot, World(robot), method, ckpt


def _with_margin(stored, margin):
    """The stored model rebuilt (as from a checkpoint) with ``model.contact_margin`` in its hyper-parameters."""
    from tric.methods.tric.method import rebuild

    robot, _, method, ckpt = stored
    return rebuild(robot, {**ckpt["model"], "contact_margin": margin}, ckpt["state_dict"], method.pre)


def test_default_checkpoint_has_no_margin_and_keeps_the_run_settings(stored):
    from tric.core.control import ControllerConfig
    from tric.methods.base import method_control

    robot, _, method, ckpt = stored
    assert "contact_margin" not in ckpt["model"] and method.contact_margin is None
    ctrl = ControllerConfig(contact_margin=0.017)
    assert method_control(method, ctrl) is ctrl
    assert method_control(object(), ctrl) is ctrl  # a method without control_for (the teacher, DPL)


def test_own_margin_replaces_only_the_contact_margin(stored):
    from tric.core.control import ControllerConfig
    from tric.methods.base import method_control

    m = _with_margin(stored, 0.025)
    ctrl = ControllerConfig(contact_margin=0.024, steps=17)
    got = method_control(m, ctrl)
    assert got.contact_margin == 0.025 and ctrl.contact_margin == 0.024
    assert dataclasses.replace(got, contact_margin=0.024) == ctrl


def test_rollouts_run_with_the_models_margin(stored):
    """run_method with the model's own margin == the plain model under a control group with that margin,
    and differs from the plain model under the run's margin (the prior acts on this scene)."""
    from tric.core.control import ControllerConfig
    from tric.core.scenes import load_scene_set
    from tric.runs.evaluation import run_method

    robot, world, plain, ckpt = stored
    scenes = load_scene_set("validation")[:2]
    run = ControllerConfig(contact_margin=0.005, steps=200)
    own = _with_margin(stored, 0.03)
    ro_own, _ = run_method(own, scenes, world, run)
    ro_ref, _ = run_method(plain, scenes, world, dataclasses.replace(run, contact_margin=0.03))
    ro_run, _ = run_method(plain, scenes, world, run)
    assert torch.equal(ro_own.q, ro_ref.q)
    assert not torch.equal(ro_own.q, ro_run.q)


def test_schema_and_settings_refuse_a_negative_margin():
    from tric.methods.tric.method import TricSettings, _validate
    from tric.runs.schema import ConfigError, validate

    with pytest.raises(ConfigError, match="model.contact_margin"):
        validate(_compose(["model.contact_margin=-0.01"]), "train")
    with pytest.raises(ConfigError, match="model.contact_margin"):
        validate(_compose(["model.contact_margin=abc"]), "train")
    validate(_compose(["model.contact_margin=0.025"]), "train")
    validate(_compose([]), "train")
    with pytest.raises(ValueError, match="model.contact_margin"):
        _validate(TricSettings(contact_margin=-1.0))


@pytest.mark.slow
def test_trained_checkpoint_keeps_its_margin_and_the_demonstrations_keep_the_runs(tmp_path):
    """A small run with ``model.contact_margin``: the checkpoint holds it, evaluate.py's rebuilt
    controller uses it, and the data set (the teacher's demonstrations) is the one without it."""
    from tric.core.robot import Robot
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.jobs import train
    from tric.runs.training_data import data_spec

    ov = ["scene=cylinder_train", "data.N=2", "data.M_build=8", "data.M=8", "train.iterations=5",
          "train.restarts=1", "control.steps=40", "control.record_every=5", f"data.cache_dir={tmp_path / 'cache'}",
          "logger.tensorboard=false", "eval.pictures=false", "eval.physics=false", "eval.success=geometric",
          "eval.scenes=cylinder_train"]
    robot = Robot.load()
    assert data_spec(_compose(ov + ["model.contact_margin=0.02"]), robot)[3] == data_spec(_compose(ov), robot)[3]
    train(_compose(ov + ["model.contact_margin=0.02"]), out_dir=tmp_path / "run", progress=False)
    method, ck = controller_from_checkpoint(tmp_path / "run", robot)
    assert ck["model"]["contact_margin"] == 0.02 and method.contact_margin == 0.02
