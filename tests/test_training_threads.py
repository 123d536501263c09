"""``train.threads``: one thread by default; null resolves to the available cores in a single run (1 in a
sweep); another thread count can change the fit (its products sum in another order), so it is part of
the fit cache key."""

from __future__ import annotations

import pytest
import torch

from tric.methods.base import TrainConfig, intra_op_threads


def test_intra_op_threads_restores_the_setting():
    before = torch.get_num_threads()
    with intra_op_threads(before + 1):
        assert torch.get_num_threads() == before + 1
    assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError):
        with intra_op_threads(before + 1):
            raise RuntimeError("inside")
    assert torch.get_num_threads() == before
    with intra_op_threads(None):
        assert torch.get_num_threads() == before


def test_train_threads_resolution_and_checks():
    from tric.runs.settings import available_cores, training_threads

    assert TrainConfig().threads == 1 and TrainConfig.from_dict({}).threads == 1
    assert training_threads(TrainConfig(threads=None)).threads == available_cores()  # a single run (no Hydra sweep here)
    assert training_threads(TrainConfig(threads=1)).threads == 1
    assert training_threads(None) is None
    with pytest.raises(ValueError, match="train.threads"):
        TrainConfig.from_dict({"threads": 0})


def test_threads_are_part_of_the_fit_cache_key(tmp_path):
    from hydra import compose, initialize_config_dir

    from tric.core.paths import conf_dir
    from tric.core.robot import Robot
    from tric.runs.fitting import fit_cache_path

    robot = Robot.load()
    paths = []
    for extra in ([], ["train.threads=1"], ["train.threads=2"], ["train.threads=null"]):
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            cfg = compose("config", overrides=[f"data.cache_dir={tmp_path}", *extra])
        assert cfg.train.threads == (1 if not extra else {"1": 1, "2": 2, "null": None}[extra[0].split("=")[1]])
        paths.append(fit_cache_path(cfg, robot))
    assert paths[0] == paths[1]  # the default is one thread
    assert len({paths[1], paths[2], paths[3]}) == 3
