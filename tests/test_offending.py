"""Offending samples (tric.methods.tric.offending): rollout states appended to every step as Eq. (14)-weighted samples."""

import numpy as np
import torch

from tric.runs.dataset import DemoSet
from tric.core.features import FeaturePreprocessor, TaskFeatures
from tric.methods.tric.loss import sample_weights
from tric.methods.tric.offending import augment
from tric.core.scenes import Scene, Shape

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
