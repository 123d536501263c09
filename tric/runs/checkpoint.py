"""Checkpoints: plain tensors, strings and numbers, loadable with ``torch.load(weights_only=True)``.

A checkpoint (``checkpoint.pt`` in a training run directory) holds everything needed to
rebuild the controller without the training code's objects:

* ``format``: ``"tric-checkpoint"`` and ``version``;
* ``method``: the registered name of the method (:mod:`tric.methods.registry`: ``"tric"``,
  ``"dpl_mse"``, ``"dpl_howard"``, ...); ``model``: its hyper-parameters (K, D, hidden units,
  controller numbers), which the method's ``rebuild`` reads back;
* ``state_dict``: the cost's or policy's parameters and buffers;
* ``preprocessing``: the fitted :class:`tric.core.features.FeaturePreprocessor` state;
* ``robot``: name, URDF fingerprint, joint names and the raw feature names: a checkpoint from
  another robot or another feature set is refused;
* ``config``: the resolved Hydra config as YAML text; ``metrics``: the training run's results.

It is written atomically (temporary file, then rename), so a failed run never leaves a partial
checkpoint or replaces a good one.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from tric.core.features import FeaturePreprocessor, TaskFeatures
from tric.core.fileio import atomic_torch_save

FORMAT = "tric-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used here (names the file and the problem)."""

    def __init__(self, path, problem):
        super().__init__(f"{path}: {' '.join(str(problem).split())}")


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
                  "feature_names": list(TaskFeatures(robot, joints=TaskFeatures.has_joints(pre.raw_names)).names),
                  "description": robot.description.as_dict()},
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


def robot_description(path):
    """The robot description a checkpoint was made with (:class:`tric.core.description.RobotDescription`),
    or ``None`` for a checkpoint without one. Raises :class:`CheckpointError` for an unreadable file
    or a description that does not parse."""
    from tric.core.description import DescriptionError, RobotDescription

    p = resolve_path(path)
    ckpt = _read(p)
    d = ckpt["robot"].get("description")
    if d is None:
        return None
    try:
        return RobotDescription.from_dict(d, source=f"{p} [robot.description]")
    except DescriptionError as exc:
        raise CheckpointError(p, f"its robot description does not parse: {exc}") from None


def _read(p: Path) -> dict:
    """The checked contents of checkpoint file ``p`` (format, version, structure)."""
    if not p.is_file():
        raise CheckpointError(p, "no such checkpoint (pass a training run directory or its checkpoint.pt)")
    _check_archive(p)
    try:
        ckpt = torch.load(p, weights_only=True, map_location="cpu")
    except Exception as exc:  # noqa: BLE001 - unreadable is one clear error
        # torch's own message may advise weights_only=False, which would run the file's code: never pass it on
        raise CheckpointError(p, f"cannot be read as a tric checkpoint ({type(exc).__name__}: a damaged file, or one "
                                 "holding objects other than tensors and plain data, which tric never loads)") from None
    if not isinstance(ckpt, dict) or not isinstance(ckpt.get("format"), str) or ckpt["format"] != FORMAT:
        raise CheckpointError(p, "not a tric checkpoint")
    version = ckpt.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version != VERSION:
        raise CheckpointError(p, f"checkpoint version {ckpt.get('version')} (this tric reads {VERSION})")
    _check_structure(p, ckpt)
    return ckpt


def trained_control(path, base: dict, given: dict) -> dict:
    """The ``control`` group to evaluate a checkpoint with: the one its training run used
    (``experiment=cylinder`` trains and selects its restart with its own finger contact prior), with
    the keys ``given`` on the command line on top. ``base``: the evaluation config's group (used
    for a checkpoint whose config has none, and for keys this version has that the run's config lacks;
    keys of the run's config that this version no longer has are dropped).

    Raises :class:`CheckpointError` for a config that does not parse.
    """
    import yaml

    p = resolve_path(path)
    try:
        trained = (yaml.safe_load(_read(p).get("config") or "") or {}).get("control")
    except yaml.YAMLError as e:
        raise CheckpointError(p, f"its config does not parse: {e}") from None
    return {**base, **{k: v for k, v in (trained or {}).items() if k in base}, **given}


def load_checkpoint(path, robot) -> dict:
    """Read and check a checkpoint against ``robot``.

    Raises
    ------
    CheckpointError
        Missing file, not a tric checkpoint, another robot (URDF fingerprint or joints) or
        another feature set.
    """
    p = resolve_path(path)
    ckpt = _read(p)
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


_STRUCTURE = {"method": str, "model": dict, "state_dict": dict, "preprocessing": dict, "robot": dict}
_ROBOT = {"name": str, "fingerprint": str, "joint_names": list, "feature_names": list}
_PRE = {"raw_names": list, "lo": torch.Tensor, "scale": torch.Tensor, "keep": torch.Tensor}


def _check_archive(p: Path) -> None:
    """Bound a checkpoint before torch reads it: file size and its zip members' declared sizes."""
    import zipfile

    from tric.core.limits import max_bytes

    cap = max_bytes("TRIC_MAX_CHECKPOINT_MB")
    size = p.stat().st_size
    if size > cap:
        raise CheckpointError(p, f"file is {size / 2**20:.1f} MB, above the limit of {cap / 2**20:g} MB "
                                 "(TRIC_MAX_CHECKPOINT_MB)")
    try:
        with zipfile.ZipFile(p) as zf:
            total = sum(i.file_size for i in zf.infolist())
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):
        raise CheckpointError(p, "cannot be read as a tric checkpoint (not a torch zip archive, or truncated)") from None
    if total > cap:
        raise CheckpointError(p, f"members hold {total / 2**20:.1f} MB uncompressed, above the limit of "
                                 f"{cap / 2**20:g} MB (TRIC_MAX_CHECKPOINT_MB)")


def _check_structure(p: Path, ckpt: dict) -> None:
    """Every entry tric reads is there, of the right kind, and every tensor is finite."""
    for group, want in (("", _STRUCTURE), ("robot.", _ROBOT), ("preprocessing.", _PRE)):
        d = ckpt if not group else ckpt[group[:-1]]
        for key, kind in want.items():
            if key not in d:
                raise CheckpointError(p, f"entry '{group}{key}' is missing")
            if not isinstance(d[key], kind):
                raise CheckpointError(p, f"entry '{group}{key}' is a {type(d[key]).__name__}, expected {kind.__name__}")
    tensors = [(f"state_dict.{k}", v) for k, v in ckpt["state_dict"].items()]
    tensors += [(f"preprocessing.{k}", ckpt["preprocessing"][k]) for k in ("lo", "scale")]
    for name, t in tensors:
        if not isinstance(t, torch.Tensor):
            raise CheckpointError(p, f"entry '{name}' is a {type(t).__name__}, expected a tensor")
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise CheckpointError(p, f"entry '{name}' holds NaN or inf values")
    for key, v in ckpt["model"].items():
        if isinstance(v, float) and not math.isfinite(v):
            raise CheckpointError(p, f"entry 'model.{key}' is {v}")


def controller_from_checkpoint(path, robot):
    """Rebuild the controller (a method for the evaluator) from a checkpoint.

    Returns
    -------
    method : the controller of the registered method ``ckpt["method"]`` (its ``rebuild``)
    ckpt : dict
    """
    ckpt = load_checkpoint(path, robot)
    try:
        return _rebuild(path, ckpt, robot), ckpt
    except CheckpointError:
        raise
    except (KeyError, ValueError, TypeError, IndexError, RuntimeError) as exc:  # entries that do not fit together
        what = f"entry {exc} is missing" if isinstance(exc, KeyError) else " ".join(str(exc).split())[:300]
        raise CheckpointError(resolve_path(path), f"cannot rebuild the controller: {what}") from None


def _rebuild(path, ckpt, robot):
    """The controller of a checked checkpoint (see :func:`controller_from_checkpoint`)."""
    pre_sd = ckpt["preprocessing"]
    keep, n = pre_sd["keep"], len(pre_sd["raw_names"])
    if keep.dtype not in (torch.int64, torch.int32) or keep.dim() != 1 or (keep.numel() and (keep.min() < 0 or keep.max() >= n)):
        raise CheckpointError(resolve_path(path), f"entry 'preprocessing.keep' is not a list of feature indices below {n}")
    pre = FeaturePreprocessor.from_state_dict(pre_sd)
    from tric.methods import registry

    name = ckpt["method"]
    try:
        method = registry.get(name)
    except KeyError:
        method = None
    if method is None or method.rebuild is None:
        raise CheckpointError(resolve_path(path), f"unknown method {name!r} (trained methods: {', '.join(registry.names(trained=True))})")
    try:
        return method.rebuild(robot, dict(ckpt["model"]), ckpt["state_dict"], pre)
    except (KeyError, ValueError) as exc:
        raise CheckpointError(resolve_path(path), f"{name} parameters do not match the model settings: {exc}") from None
