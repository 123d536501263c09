"""Checkpoints: plain tensors, strings and numbers, loadable with ``torch.load(weights_only=True)``.

A checkpoint (``checkpoint.pt`` in a training run directory) holds everything needed to
rebuild the controller without the training code's objects:

* ``format``: ``"tric-checkpoint"`` and ``version``;
* ``method``: ``"tric"``, ``"dpl_mse"`` or ``"dpl_howard"``; ``model``: its hyper-parameters
  (K, D, hidden units, controller numbers);
* ``state_dict``: the cost's or policy's parameters and buffers;
* ``preprocessing``: the fitted :class:`tric.features.FeaturePreprocessor` state;
* ``robot``: name, URDF fingerprint, joint names and the raw feature names: a checkpoint from
  another robot or another feature set is refused;
* ``config``: the resolved Hydra config as YAML text; ``metrics``: the training run's results.

It is written atomically (temporary file, then rename), so a failed run never leaves a partial
checkpoint or replaces a good one.
"""

from __future__ import annotations

from pathlib import Path

import torch

from tric.features import FeaturePreprocessor, TaskFeatures
from tric.fileio import atomic_torch_save

FORMAT = "tric-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used here (names the file and the problem)."""

    def __init__(self, path, problem):
        super().__init__(f"{path}: {problem}")


def save_checkpoint(path, method: str, model_hparams: dict, state_dict: dict, pre: FeaturePreprocessor, robot,
                    config_yaml: str, metrics: dict | None = None) -> None:
    """Write a checkpoint atomically."""
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "method": method,
        "model": dict(model_hparams),
        "state_dict": {k: v.detach().cpu().clone() for k, v in state_dict.items()},
        "preprocessing": pre.state_dict(),
        "robot": {"name": robot.name, "fingerprint": robot.fingerprint, "joint_names": list(robot.joint_names),
                  "feature_names": list(TaskFeatures(robot, joints=TaskFeatures.has_joints(pre.raw_names)).names)},
        "config": config_yaml,
        "metrics": dict(metrics or {}),
    }
    atomic_torch_save(ckpt, path)


def resolve_path(path) -> Path:
    """A run directory or a checkpoint file -> the checkpoint file."""
    p = Path(path)
    if p.is_dir():
        p = p / "checkpoint.pt"
    return p


def load_checkpoint(path, robot) -> dict:
    """Read and check a checkpoint against ``robot``.

    Raises
    ------
    CheckpointError
        Missing file, not a tric checkpoint, another robot (URDF fingerprint or joints) or
        another feature set.
    """
    p = resolve_path(path)
    if not p.is_file():
        raise CheckpointError(p, "no such checkpoint (pass a training run directory or its checkpoint.pt)")
    try:
        ckpt = torch.load(p, weights_only=True, map_location="cpu")
    except Exception as exc:  # noqa: BLE001 - unreadable is one clear error
        raise CheckpointError(p, f"cannot be read as a tric checkpoint: {type(exc).__name__}: {exc}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(p, "not a tric checkpoint")
    if ckpt.get("version") != VERSION:
        raise CheckpointError(p, f"checkpoint version {ckpt.get('version')} (this tric reads {VERSION})")
    r = ckpt["robot"]
    if list(r["joint_names"]) != list(robot.joint_names):
        raise CheckpointError(p, f"made for robot '{r['name']}' with joints {r['joint_names']}, "
                                 f"not {robot.name} ({robot.path})")
    if r["fingerprint"] != robot.fingerprint:
        raise CheckpointError(p, f"made for another robot model (URDF fingerprint {r['fingerprint']}, "
                                 f"loaded {robot.path} has {robot.fingerprint})")
    if list(r["feature_names"]) != list(TaskFeatures(robot, joints=TaskFeatures.has_joints(r["feature_names"])).names):
        raise CheckpointError(p, "made with another feature set (feature names differ)")
    if list(ckpt["preprocessing"]["raw_names"]) != list(r["feature_names"]):
        raise CheckpointError(p, "preprocessing does not match the feature names")
    return ckpt


def controller_from_checkpoint(path, robot):
    """Rebuild the controller (a method for the evaluator) from a checkpoint.

    Returns
    -------
    method : CostController or PolicyController
    ckpt : dict
    """
    ckpt = load_checkpoint(path, robot)
    pre = FeaturePreprocessor.from_state_dict(ckpt["preprocessing"])
    m = ckpt["model"]
    if ckpt["method"] == "tric":
        from tric.cost import Cost
        from tric.learned import CostController

        try:
            cost = Cost.from_state_dict(ckpt["state_dict"], K=int(m["K"]), D=int(m["D"]))
        except (KeyError, ValueError) as exc:
            raise CheckpointError(resolve_path(path), f"cost parameters do not match the model settings: {exc}") from None
        if cost.D != pre.dim:
            raise CheckpointError(resolve_path(path), f"cost has {cost.D} inputs, preprocessing gives {pre.dim}")
        return CostController(robot, cost, pre, m["delta1"], m["delta2"]), ckpt
    if ckpt["method"] in ("dpl_mse", "dpl_howard"):
        from tric.dpl import Policy
        from tric.dpl_control import PolicyController

        try:
            policy = Policy.from_state_dict(ckpt["state_dict"])
        except (KeyError, ValueError) as exc:
            raise CheckpointError(resolve_path(path), f"policy parameters do not match: {exc}") from None
        return PolicyController(robot, policy, pre, m["precision"], m["record_every"], name=ckpt["method"]), ckpt
    raise CheckpointError(resolve_path(path), f"unknown method {ckpt['method']!r}")
