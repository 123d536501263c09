"""The run's settings: the composed Hydra config parsed once, at the entry point, into typed objects.

:func:`parse` turns the config of ``train.py`` or ``evaluate.py`` into one frozen
:class:`RunSettings` (each group into its dataclass: :class:`tric.core.control.ControllerConfig`,
:class:`tric.methods.teacher.controller.TeacherConfig`, :class:`tric.runs.dataset.DataConfig`,
the method's own settings from the registry, ...). :func:`tric.runs.train_job.train` and
:func:`tric.runs.evaluate_job.evaluate` parse it once and pass it down; nothing below them reads
the config again. A bad value is one :class:`tric.runs.schema.ConfigError` naming the group.

The helpers of the jobs (``dataset``, ``fit_method``, ...) also accept a raw config (tests, the
Fig. 7 comparison): :func:`as_settings` parses it there.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from tric.core.control import ControllerConfig
import logging

from tric.core.description import DescriptionError, RobotDescription
from tric.methods.base import LossConfig, Method, TrainConfig
from tric.methods.teacher.controller import TeacherConfig
from tric.runs.dataset import DataConfig
from tric.runs.schema import ConfigError

log = logging.getLogger("tric.runs.jobs")


@dataclass(frozen=True)
class EvalSettings:
    """``conf/eval/default.yaml``."""

    scenes: str = "validation"
    scenes_file: str | None = None
    pictures: bool = True
    physics: Any = None                  # tric.core.physics.PhysicsConfig when eval.physics=true, else None
    success_criterion: str = "geometric"

    def physics_kwargs(self) -> dict:
        """``physics`` and ``success_criterion`` for :func:`tric.runs.evaluation.evaluate`."""
        return {"physics": self.physics, "success_criterion": self.success_criterion}


@dataclass(frozen=True)
class RunSettings:
    """Everything a run reads, typed (see the module docstring).

    ``raw`` is the resolved config as plain data (cache keys hash it; ``config_yaml`` is written
    into checkpoints and TensorBoard).  ``method`` is the registered method of ``model.name``
    (train) or ``method=`` (evaluate of an untrained method); ``model`` its settings.
    """

    app: str
    raw: dict
    config_yaml: str
    threads: int
    robot: RobotDescription   # conf/robot/NAME.yaml, validated (tric.core.description)
    control: ControllerConfig
    teacher: TeacherConfig
    eval: EvalSettings
    planner: Any
    tensorboard: bool
    scene: dict
    seed: int = 0
    data: DataConfig | None = None
    method: Method | None = None
    model: Any = None
    loss: LossConfig | None = None
    train: TrainConfig | None = None
    feature_joints: bool = False
    checkpoint: str | None = None


def plain(cfg) -> dict:
    """A DictConfig (resolved) or a mapping as plain dicts and lists."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return dict(cfg) if cfg is not None else {}


def available_cores() -> int:
    """The CPU cores this process may run on (a SLURM allocation's, not the node's)."""
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity on this platform
        return max(1, os.cpu_count() or 1)


def in_sweep() -> bool:
    """Whether this job is one of a Hydra multirun (``-m``), whose jobs share the machine's cores."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode
    except ImportError:  # pragma: no cover - hydra is a dependency
        return False
    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def training_threads(train: TrainConfig | None) -> TrainConfig | None:
    """``train.threads: null`` resolved: the available cores in a single run, 1 in a sweep."""
    if train is None or train.threads is not None:
        return train
    return dataclasses.replace(train, threads=1 if in_sweep() else available_cores())


def restart_workers(train: TrainConfig | None, restarts: int) -> int:
    """``train.workers`` resolved: how many of the ``restarts`` train at a time (threads of this process).

    ``null`` (the default): one per available core, at most ``restarts``, in a single run; 1 in a
    sweep (its jobs share the cores) or when torch or the optimiser already uses several threads.
    The restarts are independent and each computes on one thread, so the fits are the same bit for
    bit whatever the number (``tests/test_restart_workers.py``); it is not part of the fit cache key.
    """
    import torch

    n = None if train is None else train.workers
    several = torch.get_num_threads() != 1 or (train is not None and train.threads != 1)
    if n is not None:
        n = max(1, min(int(n), int(restarts)))
        if n > 1 and several:  # the restarts would set and restore the one torch-wide thread count under each other
            raise ConfigError(f"train.workers={train.workers} trains restarts side by side on one thread each and needs "
                              f"threads: 1 and train.threads: 1 (got {torch.get_num_threads()} and {train.threads})")
        return n
    if in_sweep() or several:
        return 1
    return max(1, min(available_cores(), int(restarts)))


def _group(what: str, fn, *args):
    """``fn(*args)``; its TypeError / ValueError as a ConfigError naming the group (unless it names a key of it)."""
    try:
        return fn(*args)
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(f"{what}.") else f"{what}: {msg}") from None


def controller_config(group) -> ControllerConfig:
    """The ``control`` group as :class:`ControllerConfig`."""
    return _group("control", ControllerConfig.from_dict, plain(group))


def teacher_config(group) -> TeacherConfig:
    return _group("teacher", TeacherConfig.from_dict, plain(group))


def data_config(group) -> DataConfig:
    return _group("data", DataConfig.from_dict, plain(group))


def planner_config(group):
    """The ``planner`` group (:class:`tric.runs.planning.PlannerConfig`); ``planner: none`` when absent."""
    from tric.runs.planning import PlannerConfig

    return _group("planner", PlannerConfig.from_dict, plain(group) if group is not None else {"name": "none"})


def eval_settings(group) -> EvalSettings:
    """``eval.*``, with ``eval.physics`` and ``eval.success`` checked together."""
    from tric.core.physics import PhysicsConfig
    from tric.runs.evaluation import SUCCESS_CRITERIA

    e = plain(group)
    physics = e.get("physics", False)
    if not isinstance(physics, bool):
        raise ConfigError(f"eval.physics must be true or false, got {physics!r}")
    crit = e.get("success", "geometric")
    if crit not in SUCCESS_CRITERIA:
        raise ConfigError(f"eval.success must be one of {list(SUCCESS_CRITERIA)}, got {crit!r}")
    if crit != "geometric" and not physics:
        raise ConfigError(f"eval.success={crit} needs the physics hold test: set eval.physics=true, "
                          f"or eval.success=geometric to score without it")
    return EvalSettings(scenes=str(e.get("scenes", "validation")), scenes_file=e.get("scenes_file") or None,
                        pictures=bool(e.get("pictures", True)), physics=PhysicsConfig() if physics else None,
                        success_criterion=crit)


def method_and_model(model_group) -> tuple[Method, Any]:
    """The registered method of ``model.name`` and its settings parsed from ``model.*``."""
    from tric.methods import registry

    m = plain(model_group)
    name = m.get("name")
    trained = registry.names(trained=True)
    if not isinstance(name, str) or name not in trained:
        raise ConfigError(f"model.name={name!r}: unknown method (expected one of {trained})")
    method = registry.get(name)
    unknown = set(m) - method.keys
    if unknown:
        raise ConfigError(f"model: unknown setting(s) {sorted(unknown)} for {name}; known: {sorted(method.keys)}")
    return method, _group("model", method.parse, m)


def robot_settings(group) -> RobotDescription:
    """The ``robot`` group (``conf/robot/NAME.yaml``) as a validated :class:`RobotDescription`."""
    r = plain(group) or {}
    try:
        return RobotDescription.from_dict(r, source=f"conf/robot/{r.get('name', '?')}.yaml (robot=...)")
    except DescriptionError as exc:
        raise ConfigError(f"robot: {exc}") from None


def command_line_keys() -> set:
    """The keys given on the command line (Hydra's task overrides; empty outside a Hydra app)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        task = HydraConfig.get().overrides.task
    except Exception:  # noqa: BLE001 - outside a Hydra app
        return set()
    return {str(o).lstrip("+~").partition("=")[0] for o in task}


def with_robot_training(raw: dict, desc: RobotDescription, given: set) -> dict:
    """``raw`` with the robot description's ``training`` defaults (``features.joints``,
    ``model.prune_threshold``) filled in where the command line did not set the key (``given``)."""
    out = raw
    for key, value in desc.training.items():
        group, name = key.split(".")
        if key in given or not isinstance(raw.get(group), dict) or raw[group].get(name) == value:
            continue
        log.info("%s=%s: the default of robot %s (conf/robot/%s.yaml, training:; was %s)", key, value, desc.name,
                 desc.name, raw[group].get(name))
        out = {**out, group: {**out[group], name: value}}
    return out


def with_trained_control(raw: dict, given: set) -> dict:
    """An ``evaluate.py checkpoint=RUN`` config with the training run's ``control`` group (its horizon,
    margins, ...: the controller the checkpoint was selected with) for the keys the caller left at
    their defaults: not given on the command line (``given``) and equal to
    :class:`tric.core.control.ControllerConfig`'s default (a value set by ``compose(overrides=...)``
    or a config file outside a Hydra app is kept too)."""
    import dataclasses

    from tric.runs.checkpoint import trained_control

    base = dict(raw.get("control") or {})
    ours, default = dataclasses.asdict(controller_config(base)), dataclasses.asdict(ControllerConfig())
    mine = {k: base[k] for k in base if f"control.{k}" in given or ours.get(k) != default.get(k)}
    ctrl = trained_control(raw["checkpoint"], base, mine)
    changed = {k: v for k, v in ctrl.items() if base.get(k) != v}
    if not changed:
        return raw
    log.info("control: %s from the checkpoint's training run (set control.KEY=... to override)",
             ", ".join(f"{k}={v}" for k, v in sorted(changed.items())))
    return {**raw, "control": ctrl}


def parse(cfg, app: str | None = None) -> RunSettings:
    """The typed settings of a composed config (``app``: ``"train"`` or ``"evaluate"``; default: guessed
    from the config: ``model`` present means train)."""
    from omegaconf import OmegaConf

    raw = plain(cfg)
    raw = {k: v for k, v in raw.items() if k != "hydra"}
    app = app or ("train" if "model" in raw else "evaluate")
    robot = robot_settings(raw.get("robot", {}))
    if app == "train":
        filled = with_robot_training(raw, robot, command_line_keys())
    else:
        filled = with_trained_control(raw, command_line_keys()) if raw.get("checkpoint") else raw
    yaml = OmegaConf.to_yaml(cfg, resolve=True) if not isinstance(cfg, dict) and filled is raw \
        else OmegaConf.to_yaml(OmegaConf.create(filled))
    raw = filled
    common = dict(app=app, raw=raw, config_yaml=yaml,
                  threads=int(raw.get("threads", 1)), robot=robot,
                  control=controller_config(raw.get("control")), teacher=teacher_config(raw.get("teacher")),
                  eval=eval_settings(raw.get("eval") or {}), planner=planner_config(raw.get("planner")),
                  tensorboard=bool((raw.get("logger") or {}).get("tensorboard", False)), scene=dict(raw.get("scene") or {}))
    if app == "train":
        method, model = method_and_model(raw.get("model"))
        return RunSettings(**common, seed=int(raw.get("seed", 0)), data=data_config(raw.get("data")),
                           method=method, model=model, loss=_group("loss", LossConfig.from_dict, raw.get("loss")),
                           train=training_threads(_group("train", TrainConfig.from_dict, raw.get("train"))),
                           feature_joints=bool((raw.get("features") or {}).get("joints", False)))
    return RunSettings(**common, checkpoint=raw.get("checkpoint") or None, method=_untrained(raw))


def _untrained(raw: dict) -> Method | None:
    """``method=NAME`` of ``evaluate.py``: a registered untrained method (or None with a checkpoint)."""
    from tric.methods import registry

    name, ckpt = raw.get("method"), raw.get("checkpoint")
    if ckpt and name:
        raise ConfigError(f"checkpoint={ckpt!r} and method={name!r}: give one of them, not both")
    if ckpt:
        return None
    untrained = registry.names(trained=False)
    if name not in untrained:
        raise ConfigError(f"evaluate.py needs checkpoint=RUN_DIR or method={'|'.join(untrained)} (got method={name!r})")
    return registry.get(name)


def as_settings(cfg, app: str | None = None) -> RunSettings:
    """``cfg`` if it is parsed already, else :func:`parse` ``(cfg, app)``."""
    return cfg if isinstance(cfg, RunSettings) else parse(cfg, app)
