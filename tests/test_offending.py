"""Offending samples (tric.methods.tric.offending): rollout states appended to every step as Eq. (14)-weighted samples."""

import numpy as np
import pytest
import torch

from tric.runs.dataset import DemoSet
from tric.core.features import FeaturePreprocessor, TaskFeatures
from tric.methods.tric.loss import sample_weights
from tric.methods.tric.offending import augment, recorded_states
from tric.core.scenes import Scene, Shape

from test_pipeline import robot_world, work  # noqa: F401  (fixtures)

f64 = torch.float64


def _tiny(robot):
    g = torch.Generator().manual_seed(0)
    N, T, M, n = 2, 4, 3, robot.dof
    q = robot.clamp(0.3 * torch.randn(N, T + 1, n, generator=g, dtype=f64))
    qn = q[:, :T].unsqueeze(2) + 0.05 * torch.randn(N, T, M, n, generator=g, dtype=f64)
    scenes = [Scene("a", Shape.sphere(0.05, (0.5, 0.0, 0.3))), Scene("b", Shape.sphere(0.05, (0.6, 0.1, 0.4)))]
    tf = TaskFeatures(robot)
    obj = torch.tensor(np.array([s.target.pose for s in scenes]), dtype=f64)
    y = tf(q.reshape(-1, n), obj.repeat_interleave(T + 1, 0)).reshape(N, T + 1, -1)
    J = torch.zeros(N, T + 1, y.shape[-1], n, dtype=f64)
    yn = tf(qn.reshape(-1, n), obj.repeat_interleave(T * M, 0)).reshape(N, T, M, -1)
    lengths = torch.full((N,), T, dtype=torch.long)
    ds = DemoSet(q, lengths, y, J, qn, yn, sample_weights(q, qn, lengths), [s.to_dict() for s in scenes], tf.names)
    pre = FeaturePreprocessor.fit(torch.cat([y.reshape(-1, y.shape[-1]), yn.reshape(-1, y.shape[-1])]), tf.names)
    return ds, pre, tf, obj


def test_augment_appends_weighted_rollout_states(robot):
    ds, pre, tf, obj = _tiny(robot)
    steps = ds.steps(pre, dtype=f64)
    # rollout states: scene i gets its own demonstration's final state and one far away
    far = robot.clamp(ds.q[:, -1] + 0.5)
    states = torch.stack([ds.q[:, -1], far], 1)  # (N, 2, 14)
    aug = augment(steps, ds, pre, states, tf)
    assert aug.M == steps.M + 2 and aug.S == steps.S
    torch.testing.assert_close(aug.y_noise[:, :steps.M], steps.y_noise)
    expect_y = pre.transform(tf(states.reshape(-1, robot.dof), obj.repeat_interleave(2, 0))).reshape(2, 2, -1)
    torch.testing.assert_close(aug.y_noise[:, steps.M:], expect_y[steps.demo], rtol=0, atol=1e-12)
    T = ds.q.shape[1] - 1
    eps = sample_weights(ds.q, states.unsqueeze(1).expand(-1, T, -1, -1), ds.lengths)
    torch.testing.assert_close(aug.eps[:, steps.M:], eps[steps.demo, steps.t - 1])
    # the demonstration's own final state lies ahead of every step: weight 0; the far state: large
    assert aug.eps[:, steps.M].abs().max() == 0
    assert bool((aug.eps[:, steps.M + 1] > 0.5).all())


def test_augment_final_step_weighs_only_the_last_step(robot):
    ds, pre, tf, obj = _tiny(robot)
    ds.lengths[1] = 3  # demonstration 1 ends one step early: its last step is t = 3
    steps = ds.steps(pre, dtype=f64)
    far = robot.clamp(ds.q[:, -1] + 0.5)
    states = far[:, None]  # (N, 1, 14): where each rollout came to rest
    aug = augment(steps, ds, pre, states, tf, at="final_step", weight=10.0)
    assert aug.M == steps.M + 1
    last = steps.t == ds.lengths[steps.demo]
    assert int(last.sum()) == 2
    assert aug.eps[~last, steps.M].abs().max() == 0
    # at t = T_i Eq. (14) is the distance to the demonstration's end, here times the weight
    q_end = ds.q[torch.arange(2), ds.lengths]  # (N, 14)
    expect = 10.0 * torch.linalg.vector_norm(far - q_end, dim=-1)
    torch.testing.assert_close(aug.eps[last, steps.M], expect[steps.demo[last]])
    # the same samples weighed at every step differ only by where the weight sits
    every = augment(steps, ds, pre, states, tf)
    torch.testing.assert_close(aug.y_noise, every.y_noise)
    torch.testing.assert_close(aug.eps[last, steps.M], 10.0 * every.eps[last, steps.M])
    with pytest.raises(ValueError, match="every_step"):
        augment(steps, ds, pre, states, tf, at="goal")


def test_one_recorded_state_is_the_end():
    class _Ro:
        def __init__(self, q):
            self.q = q

        def recorded(self, every):
            return self.q[:, ::every]

    q = torch.arange(2 * 11 * 14, dtype=f64).reshape(2, 11, 14)
    ro = _Ro(q)
    torch.testing.assert_close(recorded_states(ro, 1, 1), q[:, -1:])
    torch.testing.assert_close(recorded_states(ro, 1, 2), q[:, [1, 10]])


def test_end_distance_is_zero_on_the_demonstrated_end(robot):
    """:func:`tric.methods.base.end_distance`, which the restarts and ``train.offending_keep=best`` compare by."""
    from types import SimpleNamespace

    from tric.methods.base import end_distance

    ds, pre, tf, obj = _tiny(robot)
    method = SimpleNamespace(pre=pre, features=tf)
    # a rollout that retraces the demonstrations ends where they end
    torch.testing.assert_close(end_distance(method, ds.q[:, -1], obj, ds), torch.zeros(2, dtype=f64), rtol=0, atol=1e-9)
    far = end_distance(method, ds.q[:, 0], obj, ds)  # one that ends where they start
    y0, yT = pre.transform(ds.y[:, 0]), pre.transform(ds.y[:, -1])
    torch.testing.assert_close(far, torch.linalg.vector_norm(y0 - yT, dim=-1))
    assert bool((far > 0).all())


def test_keep_best_round_is_the_closest_imitation(work, robot_world):  # noqa: F811
    """``train.offending_keep=best``: rounds 0..R are candidates, and the fit kept is the one whose controller ends
    closest to the demonstrations; round 0 is the fit without offending samples, bit for bit."""
    from test_pipeline import _compose, _train_overrides
    from tric.runs.jobs import dataset, fit_method

    robot, world = robot_world
    goal = ["train.restarts=1", "train.offending_states=1", "train.offending_at=final_step",
            "train.offending_weight=10"]
    fits = {}
    for name, extra in {"paper": [], "last": ["train.offending_rounds=1"],
                        "best": ["train.offending_rounds=1", "train.offending_keep=best"]}.items():
        cfg = _compose("config", _train_overrides(work, *goal, *extra))
        ds, used, dcfg = dataset(cfg, robot, world, progress=False)
        _, parts, hist = fit_method(cfg, robot, world, ds.subset(used), dcfg)
        fits[name] = (parts["state_dict"], hist)
    best = fits["best"][1]
    imitation = best["offending_imitation"]
    assert len(imitation) == 2 and best["offending_kept"] == min(range(2), key=imitation.__getitem__)
    assert fits["last"][1]["offending_kept"] == 1 and "offending_imitation" not in fits["last"][1]
    same = fits["paper" if best["offending_kept"] == 0 else "last"][0]
    for k, v in fits["best"][0].items():
        assert torch.equal(v, same[k]), k
