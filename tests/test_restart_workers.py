"""``train.workers``: the restarts trained side by side give the same fits, bit for bit, as one
at a time (issue #15 item 3), and the rollouts' inference mode hands back ordinary tensors."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from test_pipeline import _compose, _train_overrides, robot_world, work  # noqa: F401  (fixtures)


def test_workers_resolution(monkeypatch):
    from tric.methods.base import TrainConfig
    from tric.runs import settings

    monkeypatch.setattr(settings, "available_cores", lambda: 8)
    monkeypatch.setattr(settings, "in_sweep", lambda: False)
    t = TrainConfig(restarts=4)
    assert settings.restart_workers(t, 4) == 4                                   # one per core, at most restarts
    assert settings.restart_workers(dataclasses.replace(t, workers=3), 4) == 3    # explicit
    assert settings.restart_workers(dataclasses.replace(t, workers=9), 4) == 4    # never more than restarts
    assert settings.restart_workers(dataclasses.replace(t, threads=2), 4) == 1    # the optimiser uses the cores
    with pytest.raises(settings.ConfigError, match="train.workers=2 .* needs threads: 1 and train.threads: 1"):
        settings.restart_workers(dataclasses.replace(t, threads=2, workers=2), 4)
    assert settings.restart_workers(dataclasses.replace(t, threads=2, workers=1), 4) == 1
    monkeypatch.setattr(settings, "available_cores", lambda: 2)
    assert settings.restart_workers(t, 4) == 2
    monkeypatch.setattr(settings, "in_sweep", lambda: True)
    assert settings.restart_workers(t, 4) == 1                                   # -m jobs share the cores
    assert settings.restart_workers(dataclasses.replace(t, workers=2), 4) == 2


def test_bad_workers_value_is_refused():
    from tric.methods.base import TrainConfig

    with pytest.raises(ValueError, match="train.workers=0"):
        TrainConfig.from_dict({"workers": 0})


def test_workers_not_in_the_fit_cache_key(work, robot):  # noqa: F811
    from tric.runs.fitting import fit_cache_path

    a = fit_cache_path(_compose("config", _train_overrides(work, "train.workers=1")), robot)
    b = fit_cache_path(_compose("config", _train_overrides(work, "train.workers=2")), robot)
    c = fit_cache_path(_compose("config", _train_overrides(work, "train.threads=2")), robot)
    assert a == b and a != c


@pytest.mark.slow
def test_side_by_side_restarts_equal_one_at_a_time(work, robot_world):  # noqa: F811
    from tric.runs.jobs import dataset, fit_method

    robot, world = robot_world
    fits = {}
    for w in (1, 3):
        cfg = _compose("config", _train_overrides(work, "train.restarts=3", f"train.workers={w}"))
        ds, used, dcfg = dataset(cfg, robot, world, progress=False)
        method, parts, hist = fit_method(cfg, robot, world, ds.subset(used), dcfg)
        fits[w] = (parts, hist)
    (p1, h1), (p3, h3) = fits[1], fits[3]
    assert h1["selected"] == h3["selected"]
    assert [r["seed"] for r in h1["restarts"]] == [r["seed"] for r in h3["restarts"]] == [0, 1, 2]
    assert [(r["final_loss"], r["imitation_error"]) for r in h1["restarts"]] == \
        [(r["final_loss"], r["imitation_error"]) for r in h3["restarts"]]
    assert p1["state_dict"].keys() == p3["state_dict"].keys()
    for k in p1["state_dict"]:
        assert torch.equal(p1["state_dict"][k], p3["state_dict"][k]), k


def test_rollout_returns_ordinary_tensors(robot_world):
    """The loop runs in inference mode; what it returns can enter autograd and be written."""
    from tric.core.control import ControllerConfig
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.runs.evaluation import run_method

    robot, world = robot_world
    ro, _ = run_method(TeacherMethod(robot), load_scene_set("validation")[:1], world, ControllerConfig(steps=3))
    for t in (ro.q, ro.min_clearance, ro.limit_margin, ro.step_fraction, ro.safety):
        assert not t.is_inference()
    q = ro.q[:, -1].clone().requires_grad_(True)
    (q * q).sum().backward()
    ro.q[0, 0, 0] += 0.0


@pytest.mark.slow
def test_a_failing_restart_side_by_side_is_named(work, robot_world):  # noqa: F811
    """A restart that fails while others train beside it stops the fit with that restart's error."""
    from tric.methods.tric.fit import TrainingError
    from tric.runs.jobs import dataset, fit_method
    from tric.runs.settings import parse

    robot, world = robot_world
    cfg = _compose("config", _train_overrides(work, "train.restarts=3", "train.workers=2"))
    s = parse(cfg, "train")
    real = s.method.fit

    def fit(ctx):
        if ctx.seed == 1:
            raise TrainingError("the value of L_n is not finite", iteration=3, term="L_n")
        return real(ctx)

    s = dataclasses.replace(s, method=dataclasses.replace(s.method, fit=fit))
    ds, used, dcfg = dataset(cfg, robot, world, progress=False)
    with pytest.raises(TrainingError, match=r"restart 2/3 \(seed 1\): the value of L_n is not finite"):
        fit_method(s, robot, world, ds.subset(used), dcfg)
