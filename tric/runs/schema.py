"""The config schema in one place: every key's type and range, checked before any work.

``python train.py`` and ``python evaluate.py`` compose their config with Hydra and hand it to
:func:`validate` (through :func:`tric.runs.guard.main_guard`) before anything is loaded or built. A
wrong type, an out-of-range value or an unknown key is refused with one
:class:`ConfigError` line naming the key and what it expects, e.g.::

    model.K=1.5: expected an integer >= 0
    control.steps='abc': expected an integer >= 1
    train.bogus: unknown key (known train keys: cache, iterations, offending_rounds, ...)

Extending it: a new setting is one line in :data:`SCHEMA` (``"group.key": Key(type, min=...,
max=...)``). The settings of the controller core (``control.*``), the teacher (``teacher.*``)
and the data (``data.*``) also follow their dataclasses (:class:`tric.core.control.ControllerConfig`,
:class:`tric.methods.teacher.controller.TeacherConfig`, :class:`tric.runs.dataset.DataConfig`): a new field there is
type-checked from its annotation without an entry here. A key that a shipped config file
declares (``conf/**.yaml``) but that has no entry is accepted unchecked, so configs added on
other branches keep working; ``tests/test_schema.py`` lists such keys so that they get one. A
key that no config file declares (``+train.bogus=1``, ``+foo=1``) is refused.

Groups that are not closed (``scene.*``: checked by :func:`tric.core.scenes.load_scene_set` for
its kind; ``robot.*`` groups: :class:`tric.core.description.RobotDescription`; ``hydra.*``) and
top-level groups that exist only as ``conf/<group>/`` folders are left to their readers.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from tric.core.paths import conf_dir

CONF_DIR = conf_dir()
"""The shipped config folder (the keys it declares are known): a checkout's or the wheel's (tric.core.paths)."""



def model_keys() -> dict:
    """The ``model.*`` keys each trained method reads (``name`` included): the registry's
    (:mod:`tric.methods.registry`, the fields of each method's settings dataclass)."""
    from tric.methods import registry

    return {n: set(registry.get(n).keys) for n in registry.names(trained=True)}


def _method_field(method: str, key: str):
    """The :class:`Key` of field ``key`` of registered method ``method``'s settings (from its annotation), or None."""
    from tric.methods import registry

    if method not in registry.names(trained=True) or key not in registry.get(method).keys or key == "name":
        return None
    return _key_from_annotation(typing.get_type_hints(registry.get(method).settings).get(key))


def _method_keys() -> dict:
    """``model.name`` and ``evaluate.py``'s ``method``: the registered names (read at each call)."""
    from tric.methods import registry

    return {"method": Key("str", choices=registry.names(trained=False), null=True),   # evaluate.py
            "model.name": Key("str", choices=registry.names(trained=True))}


class ConfigError(ValueError):
    """An unknown or invalid config value (names the key)."""


@dataclass(frozen=True)
class Key:
    """What one config key accepts.

    Attributes
    ----------
    type : str
        ``"int"``, ``"float"`` (an int is accepted), ``"bool"``, ``"str"``, ``"floats"`` (a
        non-empty list of floats), ``"strs"`` (a non-empty list of strings) or ``"any"``.
    min, max : float, optional
        Inclusive bounds (``gt``: ``min`` excluded).
    choices : tuple, optional
        The allowed values.
    null : bool
        Whether ``null`` (None) is allowed.
    """

    type: str
    min: float | None = None
    max: float | None = None
    gt: bool = False
    choices: tuple | None = None
    null: bool = False

    def expects(self) -> str:
        """What the key expects, in words (the second half of the error line)."""
        noun = {"int": "an integer", "float": "a finite number", "bool": "true or false", "str": "a string",
                "floats": "a list of finite numbers", "strs": "a list of strings", "any": "a value"}[self.type]
        if self.choices is not None:
            noun = "one of " + ", ".join(map(str, self.choices))
        bounds = []
        if self.min is not None:
            bounds.append(f"{'>' if self.gt else '>='} {self.min:g}")
        if self.max is not None:
            bounds.append(f"<= {self.max:g}")
        text = noun + (" " + " and ".join(bounds) if bounds else "")
        if self.type in ("floats",) and bounds:
            text = f"a list of finite numbers, each {' and '.join(bounds)}"
        return text + (" (or null)" if self.null else "")

    def check(self, value) -> bool:
        """Whether ``value`` is acceptable."""
        if value is None:
            return self.null
        if self.type == "any":
            return True
        if self.type == "bool":
            return isinstance(value, bool)
        if self.type == "str":
            return isinstance(value, str) and (self.choices is None or value in self.choices)
        if self.type == "strs":
            return isinstance(value, (list, tuple)) and len(value) > 0 and all(isinstance(v, str) for v in value)
        if self.type == "floats":
            return (isinstance(value, (list, tuple)) and len(value) > 0
                    and all(self._number(v, float) for v in value))
        if self.type == "int":
            return self._number(value, int)
        return self._number(value, float)

    def _number(self, v, kind) -> bool:
        if isinstance(v, bool) or not isinstance(v, (int, float) if kind is float else int):
            return False
        if not math.isfinite(v):
            return False
        if self.min is not None and (v <= self.min if self.gt else v < self.min):
            return False
        if self.max is not None and v > self.max:
            return False
        return self.choices is None or v in self.choices


_INT0, _INT1 = Key("int", 0), Key("int", 1)
_POS, _NONNEG = Key("float", 0, gt=True), Key("float", 0)
_FRACTIONS = Key("floats", 0, 1, gt=True)

SCHEMA: dict[str, Key] = {
    # top level
    "seed": _INT0,
    "threads": _INT1,
    "checkpoint": Key("str", null=True),                     # evaluate.py
    # model (conf/model/*.yaml); model.name and which keys each method reads: the registry (model_keys)
    "model.K": _INT0,
    "model.delta1": _POS,
    "model.delta2": _NONNEG,
    "model.contact_margin": Key("float", 0, null=True),
    "model.prune_threshold": Key("float", 0, 1, gt=True),
    "model.range_floor": _NONNEG,
    "model.loss": Key("str", choices=("mse", "howard")),
    "model.hidden": _INT1,
    "model.precision": _POS,
    # loss, Eq. (11)
    "loss.alpha_n": _NONNEG,
    "loss.alpha_g": _NONNEG,
    "loss.alpha_w": _NONNEG,
    "loss.reduction": Key("str", choices=("mean", "sum")),
    # training
    "train.iterations": _INT1,
    "train.restarts": _INT1,
    "train.offending_rounds": _INT0,
    "train.offending_states": _INT1,
    "train.offending_at": Key("str", choices=("every_step", "final_step")),
    "train.offending_weight": _NONNEG,
    "train.offending_keep": Key("str", choices=("last", "best")),
    "train.cache": Key("bool"),
    "train.threads": Key("int", 1, null=True),
    "train.workers": Key("int", 1, null=True),
    # data (tric.runs.dataset.DataConfig)
    "data.M": _INT1,
    "data.M_build": _INT1,
    "data.N": _INT1,
    "data.sigma": _POS,
    "data.single_joint": Key("float", 0, 1),
    "data.seed": _INT0,
    "data.demo_steps": Key("int", 1, null=True),
    "data.max_rounds": _INT1,
    "data.cache_dir": Key("str"),
    "data.demonstrations": Key("str", null=True),
    "data.fingers_only": Key("float", 0, 1),
    "data.fingers_steps": _INT0,
    "data.starts": _INT0,
    "data.start_sigma": _NONNEG,
    "data.holdout": _INT0,
    "data.holdout_fold": _INT0,
    # features (tric.core.features.TaskFeatures)
    "features.joints": Key("bool"),
    # controller core (tric.core.control.ControllerConfig)
    "control.steps": _INT1,
    "control.record_every": _INT1,
    "control.damping": _NONNEG,
    "control.max_step": _POS,
    "control.limit_margin": _NONNEG,
    "control.limit_precision": _NONNEG,
    "control.collision_margin": _NONNEG,
    "control.target_margin": _NONNEG,
    "control.self_margin": _NONNEG,
    "control.contact_margin": _NONNEG,
    "control.collision_precision": _NONNEG,
    "control.prior_gain": Key("float", 0, 1),
    "control.backtrack": _FRACTIONS,
    "control.merit_fractions": _FRACTIONS,
    "control.recover": Key("bool"),
    # teacher (tric.methods.teacher.controller.TeacherConfig): the remaining fields are typed from the dataclass
    "teacher.gain": Key("float", 0, 1, gt=True),
    "teacher.line_search": Key("bool"),
    # evaluation and logging
    "eval.scenes": Key("str"),
    "eval.scenes_file": Key("str", null=True),
    "eval.pictures": Key("bool"),
    "eval.physics": Key("bool"),
    "eval.success": Key("str", choices=("geometric", "physics", "both")),
    "logger.tensorboard": Key("bool"),
    # robot (conf/robot/*.yaml): the groups are checked by tric.core.description.RobotDescription.from_dict
    "robot.name": Key("str"),
    "robot.urdf": Key("str", null=True),
    "robot.dof": _INT1,
    "robot.landmarks": Key("any"),
    "robot.hand": Key("any"),
    "robot.home": Key("any"),
    "robot.collision": Key("any"),
    "robot.teacher": Key("any"),
    "robot.sample_scale": Key("any"),
    "robot.training": Key("any"),
}
"""Every checked key: ``"group.key" -> Key``."""

APP_ONLY = {"method": "evaluate", "checkpoint": "evaluate", "seed": "train", "model": "train", "loss": "train",
            "train": "train", "data": "train", "features": "train"}
"""Top-level keys and groups that only one script reads."""

CLOSED_GROUPS = ("model", "loss", "train", "data", "control", "teacher", "eval", "logger", "robot", "features")
"""Groups whose unknown keys are refused (``scene`` is checked by its reader for its kind)."""

OPEN_TOP = ("hydra", "scene", "experiment")
"""Top-level entries never refused here."""

_DATACLASSES = {"control": ("tric.core.control", "ControllerConfig"), "teacher": ("tric.methods.teacher.controller", "TeacherConfig"),
                "data": ("tric.runs.dataset", "DataConfig")}


def _key_from_annotation(tp) -> Key:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    null = type(None) in args
    args = tuple(a for a in args if a is not type(None))
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        tp = args[0] if len(args) == 1 else tp
        origin = typing.get_origin(tp)
    if tp is bool:
        return Key("bool", null=null)
    if tp is int:
        return Key("int", null=null)
    if tp is float:
        return Key("float", null=null)
    if tp is str:
        return Key("str", null=null)
    if tp is tuple or origin is tuple:  # the dataclasses' tuple fields hold numbers (a posture, fractions)
        return Key("floats", null=null)
    return Key("any", null=null)


def full_schema() -> dict:
    """:data:`SCHEMA`, the registered methods' names (``model.name``, ``method``) and the dataclass
    fields of ``control``, ``teacher`` and ``data`` without an entry."""
    return {**_static_schema(), **_method_keys()}


@lru_cache(maxsize=None)
def _static_schema() -> dict:
    import importlib

    out = dict(SCHEMA)
    for group, (module, name) in _DATACLASSES.items():
        cls = getattr(importlib.import_module(module), name)
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            out.setdefault(f"{group}.{f.name}", _key_from_annotation(hints.get(f.name)))
    return out


def _flatten(d, prefix="") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and key not in SCHEMA:
            out[key] = v  # the group itself
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


@lru_cache(maxsize=None)
def declared_keys(conf_dir: str | None = None) -> frozenset:
    """Dotted keys that the shipped config files declare (``conf/<group>/*.yaml`` under their
    group, ``conf/*.yaml`` and the ``# @package _global_`` experiments at the top level)."""
    import yaml

    root = Path(conf_dir) if conf_dir else CONF_DIR
    keys = set()
    for path in root.rglob("*.yaml"):
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError):
            continue
        if not isinstance(data, dict):
            continue
        rel = path.relative_to(root).parts
        glob = len(rel) == 1 or rel[0] == "experiment" or "@package _global_" in path.read_text()[:200]
        prefix = "" if glob else rel[0] + "."
        data = {k: v for k, v in data.items() if k not in ("defaults", "hydra")}
        keys.update(_flatten(data, prefix))
    return frozenset(keys)


def _groups_on_disk(conf_dir: str | None = None) -> set:
    root = Path(conf_dir) if conf_dir else CONF_DIR
    return {p.name for p in root.iterdir() if p.is_dir()} if root.is_dir() else set()


def validate(cfg, app: str = "train") -> None:
    """Refuse a composed config before any work.

    Parameters
    ----------
    cfg : DictConfig or dict
        The composed config of ``train.py`` (``app="train"``) or ``evaluate.py``
        (``app="evaluate"``).

    Raises
    ------
    ConfigError
        One line naming the first bad key and what it expects.
    """
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if isinstance(cfg, DictConfig):
        try:
            plain = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)
        except OmegaConfBaseException as exc:
            raise ConfigError(f"{getattr(exc, 'full_key', '') or 'config'}: cannot resolve: "
                              f"{str(exc).splitlines()[0]}") from None
    else:
        plain = dict(cfg)
    plain = {k: v for k, v in plain.items() if k != "hydra"}
    schema = full_schema()
    declared = declared_keys()
    groups = _groups_on_disk()
    flat = _flatten(plain)
    for key, value in flat.items():
        top = key.split(".")[0]
        if top in OPEN_TOP or (key in schema and schema[key].type == "any"):
            continue
        if any(key.startswith(k + ".") for k, s in schema.items() if s.type == "any"):
            continue
        if key in APP_ONLY and APP_ONLY[key] != app:
            raise ConfigError(f"{key}: not a setting of {app}.py (it is one of {APP_ONLY[key]}.py)")
        if key in schema:
            if isinstance(value, str) and value == "???":
                raise ConfigError(f"{key}: missing (give it as an override, {key}=...)")
            if not schema[key].check(value):
                raise ConfigError(f"{key}={value!r}: expected {schema[key].expects()}")
            continue
        if "." not in key:  # a top-level entry
            if key in CLOSED_GROUPS or key in groups or key in declared:
                continue
            raise ConfigError(f"{key}: unknown key (known top-level keys and groups: "
                              f"{', '.join(sorted(set(CLOSED_GROUPS) | {k for k in schema if '.' not in k}))})")
        if top == "model" and key.count(".") == 1:
            own = _method_field(str((plain.get("model") or {}).get("name")), key.split(".")[1])
            if own is not None:  # a registered method's own key, typed from its settings dataclass
                if not own.check(value):
                    raise ConfigError(f"{key}={value!r}: expected {own.expects()}")
                continue
        if top in CLOSED_GROUPS and key not in declared:
            known = sorted(k.split(".", 1)[1] for k in schema if k.startswith(top + "."))
            raise ConfigError(f"{key}: unknown key (known {top} keys: {', '.join(known)})")
    _cross_checks(plain, app)


def _cross_checks(c: dict, app: str) -> None:
    """Rules between keys."""
    model = c.get("model")
    keys = model_keys()
    if isinstance(model, dict) and model.get("name") in keys:
        extra = sorted(set(model) - keys[model["name"]])
        if extra:
            raise ConfigError(f"model.{extra[0]}: not a setting of model {model['name']} "
                              f"(its keys: {', '.join(sorted(keys[model['name']]))})")
    data = c.get("data")
    if isinstance(data, dict):
        if isinstance(data.get("M"), int) and isinstance(data.get("M_build"), int) and data["M"] > data["M_build"]:
            raise ConfigError(f"data.M={data['M']}: expected an integer between 1 and data.M_build={data['M_build']}")
        scene = c.get("scene")
        if (isinstance(scene, dict) and scene.get("kind") == "grid" and not data.get("demonstrations")
                and data.get("N") not in (3, 9, 27)):
            raise ConfigError(f"data.N={data.get('N')}: expected one of the grid's documented subsets 3, 9 and 27")
    if app == "evaluate":
        if c.get("checkpoint") and c.get("method"):
            raise ConfigError(f"checkpoint={c['checkpoint']!r} and method={c['method']!r}: give one of them, not both")
        from tric.methods import registry

        untrained = registry.names(trained=False)
        if not c.get("checkpoint") and c.get("method") not in untrained:
            raise ConfigError(f"method={c.get('method')!r}: evaluate.py needs checkpoint=RUN_DIR or "
                              f"method={'|'.join(untrained)}")

