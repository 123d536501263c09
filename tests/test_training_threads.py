"""``train.threads``: TRIC's L-BFGS on more threads gives the same fit bit for bit, and the setting
resolves to the available cores in a single run (1 in a sweep)."""

from __future__ import annotations

import pytest
import torch

from tric.methods.base import TrainConfig, intra_op_threads
from tric.methods.tric.fit import train_cost
from tric.methods.tric.loss import Steps


def _steps(S=540, M=120, D=60, n=14):
    g = torch.Generator().manual_seed(0)
    y = torch.rand(S, D, generator=g, dtype=torch.float64)
    return Steps(y=y, J=0.1 * torch.randn(S, D, n, generator=g, dtype=torch.float64),
                 dq=0.01 * torch.randn(S, n, generator=g, dtype=torch.float64),
                 y_noise=y.unsqueeze(1) + 0.05 * torch.randn(S, M, D, generator=g, dtype=torch.float64),
                 eps=torch.rand(S, M, generator=g, dtype=torch.float64),
                 demo=torch.arange(S) // 20, t=torch.arange(S) % 20 + 1)


def test_lbfgs_fit_is_the_same_bit_for_bit_on_two_threads():
    steps = _steps()  # S * M = 64,800 samples: the products and sums take their parallel paths
    fits = {}
    for threads in (1, 2):
        with intra_op_threads(threads):
            assert torch.get_num_threads() == threads
            fits[threads] = train_cost(steps, 10, iterations=8, seed=3)
    (a, ha), (b, hb) = fits[1], fits[2]
    for (name, p), q in zip(a.named_parameters(), b.parameters()):
        assert torch.equal(p, q), name
    assert ha["objective"] == hb["objective"]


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

    assert training_threads(TrainConfig()).threads == available_cores()  # a single run (no Hydra sweep here)
    assert training_threads(TrainConfig(threads=1)).threads == 1
    assert training_threads(None) is None
    with pytest.raises(ValueError, match="train.threads"):
        TrainConfig.from_dict({"threads": 0})


def test_threads_are_no_part_of_the_fit_cache_key(tmp_path):
    from hydra import compose, initialize_config_dir

    from tric.core.paths import conf_dir
    from tric.core.robot import Robot
    from tric.runs.fitting import fit_cache_path

    robot = Robot.load()
    paths = []
    for extra in ([], ["train.threads=1"], ["train.threads=2"]):
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            cfg = compose("config", overrides=[f"data.cache_dir={tmp_path}", *extra])
        paths.append(fit_cache_path(cfg, robot))
    assert paths[0] == paths[1] == paths[2]
