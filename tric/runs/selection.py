"""Choosing among training restarts by how well each controller reproduces the demonstrations.

Eq. (11) is not convex in the sigmoid weights: L-BFGS from different initialisations ends in
different local minima, and the training loss does not tell which of them drives the robot to
the demonstrated grasp (over seven seeds on the default data set, the lowest final loss went
with the sixth-best validation error). What does tell is the task the cost is learned for:
started where each *training* demonstration started (the home posture, unless ``data.starts``
or a user's file gives others), in its scene, the controller should end where the
demonstration ended. :func:`imitation_error` measures that in task space, the space the cost is
defined on:

    e_i = || pre(phi(q_T^rollout)) - pre(phi(q_T^demo)) ||_2

the distance between the final preprocessed features of the rollout and of demonstration i
(the pruned features of Eq. (18), scaled by the preprocessing fitted on the training data, so
the same metric for every restart of a run). ``train.restarts = R`` trains R initialisations
and keeps the one with the lowest mean ``e_i`` over the training scenes.

Only the demonstrations enter: no evaluation scene, no grasp metric, no teacher task variable.
The selection applies to every method (TRIC and the DPL baselines alike, through
:func:`tric.runs.fitting.fit_method`).
"""

from __future__ import annotations

import torch

from tric.core.control import ControllerConfig
from tric.methods.base import end_distance


def demo_rollout(method, ds, world, ctrl: ControllerConfig):
    """``method`` rolled out on every demonstration of ``ds``: in its scene, from its first posture
    ``ds.q[:, 0]`` (the home posture, unless ``data.starts`` or a user's file gives others).

    Returns
    -------
    Rollout, SceneBatch
    """
    from tric.runs.evaluation import run_method
    from tric.core.scenes import parse_scenes

    return run_method(method, parse_scenes({"scenes": ds.scenes}), world, ctrl, home=ds.q[:, 0])


def imitation_error(method, ds, world, ctrl: ControllerConfig) -> torch.Tensor:
    """(N,) task-space distance between the method's rollout end and the demonstration end.

    Parameters
    ----------
    method : object with ``tasks_for``, ``features`` (:class:`tric.core.features.TaskFeatures`) and
        ``pre`` (:class:`tric.core.features.FeaturePreprocessor`)
        A trained controller (:class:`tric.methods.tric.controller.CostController`,
        :class:`tric.methods.dpl.controller.PolicyController`).
    ds : tric.runs.dataset.DemoSet
        The demonstrations it was trained on, rolled out by :func:`demo_rollout`.
    world : tric.core.world.World
    ctrl : ControllerConfig

    Returns
    -------
    (N,) float64 tensor
    """
    ro, sb = demo_rollout(method, ds, world, ctrl)
    return end_distance(method, ro.q[:, -1], sb.target_pose, ds)


def restart_seeds(seed: int, restarts: int) -> list[int]:
    """Initialisation seeds of run ``seed``'s restarts: ``seed * R .. seed * R + R - 1``.

    Disjoint across run seeds, so a sweep over ``seed`` compares independent selections; with
    ``R = 1`` the run trains seed ``seed`` itself.
    """
    if restarts < 1:
        raise ValueError(f"restarts must be >= 1, got {restarts}")
    return [int(seed) * int(restarts) + r for r in range(int(restarts))]
