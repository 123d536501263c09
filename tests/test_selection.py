"""Restart selection (tric.runs.selection): the task-space imitation error and the restart seeds."""

import numpy as np
import pytest
import torch

from tric.core.control import ControllerConfig
from tric.runs.dataset import DemoSet
from tric.core.features import FeaturePreprocessor, TaskFeatures
from tric.methods.tric.loss import sample_weights
from tric.core.scenes import Scene, Shape
from tric.methods.base import final_features
from tric.runs.selection import imitation_error, restart_seeds
from tric.methods.teacher.controller import home_posture
from tric.core.world import World

f64 = torch.float64


class _Hold:
    """A method without tasks: away from every margin its rollout stays where it starts."""

    name = "hold"

    def __init__(self, robot, pre):
        self.features, self.pre = TaskFeatures(robot), pre

    def tasks_for(self, sb, world):
        return lambda kin, step: []


def _demos(robot):
    """Two demonstrations of different lengths (padded), from perturbed starts; the first ends where it started."""
    g = torch.Generator().manual_seed(3)
    N, T, M, n = 2, 5, 2, robot.dof
    q = robot.clamp(home_posture().expand(N, T + 1, n) + 0.2 * torch.randn(N, T + 1, n, generator=g, dtype=f64))
    lengths = torch.tensor([3, 5])
    q[0, 3] = q[0, 0]
    q[0, 4:] = 0.7  # padding after the end: must not be read
    scenes = [Scene("a", Shape.sphere(0.05, (0.5, 0.0, 0.3))), Scene("b", Shape.sphere(0.05, (0.6, 0.1, 0.4)))]
    tf = TaskFeatures(robot)
    obj = torch.tensor(np.array([s.target.pose for s in scenes]), dtype=f64)
    y = tf(q.reshape(-1, n), obj.repeat_interleave(T + 1, 0)).reshape(N, T + 1, -1)
    qn = q[:, :T].unsqueeze(2) + 0.05 * torch.randn(N, T, M, n, generator=g, dtype=f64)
    yn = tf(qn.reshape(-1, n), obj.repeat_interleave(T * M, 0)).reshape(N, T, M, -1)
    J = torch.zeros(N, T + 1, y.shape[-1], n, dtype=f64)
    ds = DemoSet(q, lengths, y, J, qn, yn, sample_weights(q, qn, lengths), [s.to_dict() for s in scenes], tf.names)
    pre = FeaturePreprocessor.fit(torch.cat([y.reshape(-1, y.shape[-1]), yn.reshape(-1, y.shape[-1])]), tf.names)
    return ds, pre, tf, obj


def test_imitation_error_is_the_final_task_space_distance(robot):
    ds, pre, tf, obj = _demos(robot)
    torch.testing.assert_close(final_features(ds), ds.y[[0, 1], [3, 5]], rtol=0, atol=0)
    err = imitation_error(_Hold(robot, pre), ds, World(robot), ControllerConfig(steps=3))
    assert err.shape == (2,)
    # independent: each demonstration's start posture's preprocessed features against its end (the
    # rollout starts where the demonstration started)
    assert not torch.equal(ds.q[0, 0], ds.q[1, 0]) and not torch.equal(ds.q[0, 0], home_posture())
    y_start = pre.transform(tf(ds.q[:, 0], obj))
    expect = torch.linalg.vector_norm(y_start - pre.transform(ds.y[[0, 1], [3, 5]]), dim=-1)
    torch.testing.assert_close(err, expect, rtol=0, atol=1e-12)
    assert float(err[0]) < 1e-12 < 0.1 < float(err[1])  # demonstration 0 ends where it started


def test_restart_seeds_are_disjoint_across_run_seeds():
    assert restart_seeds(0, 1) == [0] and restart_seeds(5, 1) == [5]
    assert restart_seeds(0, 4) == [0, 1, 2, 3] and restart_seeds(2, 4) == [8, 9, 10, 11]
    runs = [set(restart_seeds(s, 3)) for s in range(7)]
    assert sum(len(r) for r in runs) == len(set().union(*runs)) == 21
    with pytest.raises(ValueError, match="restarts"):
        restart_seeds(0, 0)
