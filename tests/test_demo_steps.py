"""``data.demo_steps``: the teacher's demonstrations keep their length when the rollouts' horizon
(``control.steps``) is longer (``experiment=cylinder`` evaluates 600 cycles on 200-cycle
demonstrations)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tric.runs.dataset import DataConfig
from tric.runs.training_data import data_spec, demo_control

CONF = Path(__file__).resolve().parents[1] / "conf"


def _compose(overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def test_demo_steps_default_is_the_rollout_horizon():
    from tric.runs.settings import parse

    s = parse(_compose([]), "train")
    assert s.data.demo_steps is None and demo_control(s).steps == s.control.steps == 200
    s = parse(_compose(["control.steps=600", "data.demo_steps=200"]), "train")
    assert demo_control(s).steps == 200 and s.control.steps == 600
    assert demo_control(s).record_every == s.control.record_every   # only the horizon differs


def test_data_key_follows_the_demonstrations_not_the_rollout_horizon(robot):
    key = lambda ov: data_spec(_compose(["scene=cylinder_train", "data.N=10"] + ov), robot)[3]  # noqa: E731
    base = key([])
    assert key(["data.demo_steps=200"]) == base                          # the same demonstrations
    assert key(["control.steps=600", "data.demo_steps=200"]) == base     # a longer evaluation only
    assert key(["control.steps=600"]) != base                            # 600-cycle demonstrations
    assert key(["control.contact_margin=0.024", "data.demo_steps=200"]) != base   # the teacher's prior changed


def test_demo_steps_refuses_nonpositive():
    with pytest.raises(ValueError, match="data.demo_steps=0"):
        DataConfig.from_dict({"demo_steps": 0})


@pytest.mark.slow
def test_demonstrations_have_demo_steps_cycles(tmp_path, robot):
    """A small real data set: 20-cycle demonstrations recorded every 5 cycles have 4 steps while the
    rollouts run 30 cycles."""
    from tric.core.world import World
    from tric.runs.settings import parse
    from tric.runs.training_data import dataset

    ov = ["scene=cylinder_train", "data.N=10", "data.M_build=2", "data.M=2", "control.steps=30",
          "data.demo_steps=20", "control.record_every=5", f"data.cache_dir={tmp_path}"]
    s = parse(_compose(ov), "train")
    ds, used, _ = dataset(s, robot, World(robot), progress=False)
    assert ds.q.shape[1] == 20 // 5 + 1 and int(ds.lengths.max()) == 4


# ------------------------------------------------------------------------ evaluate.py checkpoint=RUN
def _checkpoint_with_control(tmp_path, **control):
    """tests/data/cycle_tric.pt with its config's control group changed (a cylinder-like training run)."""
    import torch
    import yaml

    ck = torch.load(Path(__file__).parent / "data" / "cycle_tric.pt", weights_only=True)
    cfg = yaml.safe_load(ck["config"])
    cfg["control"].update(control)
    ck["config"] = yaml.safe_dump(cfg)
    path = tmp_path / "checkpoint.pt"
    torch.save(ck, path)
    return path


def _evaluate_config(ckpt, overrides=()):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="evaluate", overrides=[f"checkpoint={ckpt}", *overrides])


def test_evaluate_takes_the_checkpoints_control_unless_given(tmp_path):
    from omegaconf import OmegaConf

    from tric.runs.settings import parse, with_trained_control

    ckpt = _checkpoint_with_control(tmp_path, steps=600, contact_margin=0.024)
    s = parse(_evaluate_config(ckpt), "evaluate")
    assert s.control.steps == 600 and s.control.contact_margin == 0.024
    assert "steps: 600" in s.config_yaml            # the run's config.yaml says what was evaluated
    assert s.control.damping == 0.2                   # keys the training run did not change stay
    raw = OmegaConf.to_container(_evaluate_config(ckpt, ["control.steps=50"]), resolve=True)
    out = with_trained_control(raw, {"control.steps", "checkpoint"})   # what the command line gave wins
    assert out["control"]["steps"] == 50 and out["control"]["contact_margin"] == 0.024
    old = _checkpoint_with_control(tmp_path, steps=300, retired_key=1.0)   # a key this version no longer has
    assert parse(_evaluate_config(old), "evaluate").control.steps == 300
    plain = parse(_evaluate_config(Path(__file__).parent / "data" / "cycle_tric.pt"), "evaluate")
    assert plain.control.steps == 200 and plain.control.contact_margin == 0.005   # a default run: unchanged


def test_evaluate_with_a_missing_checkpoint_is_one_error(tmp_path):
    from tric.runs.checkpoint import CheckpointError
    from tric.runs.settings import parse

    with pytest.raises(CheckpointError, match="no such checkpoint"):
        parse(_evaluate_config(tmp_path / "nope"), "evaluate")


def test_evaluate_outside_a_hydra_app_keeps_a_composed_control_value(tmp_path):
    """compose(overrides=[...]) has no command line to read: a value that differs from the default is the caller's."""
    from tric.runs.settings import parse

    ckpt = _checkpoint_with_control(tmp_path, steps=600, contact_margin=0.024)
    s = parse(_evaluate_config(ckpt, ["control.steps=50"]), "evaluate")
    assert s.control.steps == 50 and s.control.contact_margin == 0.024
