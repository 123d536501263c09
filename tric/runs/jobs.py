"""The jobs behind ``train.py`` and ``evaluate.py`` (and ``tric-train`` / ``tric-evaluate``).

:func:`train` (:mod:`tric.runs.train_job`) and :func:`evaluate` (:mod:`tric.runs.evaluate_job`)
parse the composed config once into :class:`tric.runs.settings.RunSettings` and pass it down to
the modules that do the work: :mod:`tric.runs.setup` (robot, world, run directory),
:mod:`tric.runs.scenesets` (training and evaluation scenes), :mod:`tric.runs.training_data`
(the cached data set), :mod:`tric.runs.fitting` (training with restarts, the fit cache),
:mod:`tric.runs.artifacts` (``rollout.npz``). Both return the mean grasp error, so a Hydra
sweeper can optimise it. The methods come from :mod:`tric.methods.registry`.

The other names here are those modules' functions under the names this module has always
had (tests, benchmarks and :mod:`tric.reports.compare` import them from here); the ``*_config`` /
``physics_settings`` helpers take a whole composed config and return one group's settings.
"""

from __future__ import annotations

__all__ = ["train", "evaluate", "setup", "dataset", "fit_method", "fit_cache_path", "evaluate_method", "eval_scenes",
           "training_scenes", "teacher_demonstrations", "valid_sample_fn", "controller_config", "teacher_config",
           "planner_config", "physics_settings", "main_guard", "ConfigError", "_after_evaluation", "_load_fit", "_data_spec"]

from tric.runs.artifacts import write_rollout as _after_evaluation
from tric.runs.evaluate_job import evaluate, evaluate_method
from tric.runs.fitting import fit_cache_path, fit_method
from tric.runs.fitting import load_fit as _load_fit
from tric.runs.scenesets import eval_scenes, training_scenes
from tric.runs.schema import ConfigError
from tric.runs.setup import setup
from tric.runs.train_job import train
from tric.runs.training_data import dataset, teacher_demonstrations, valid_sample_fn
from tric.runs.training_data import data_spec as _data_spec


def controller_config(cfg):
    """``cfg.control`` as :class:`tric.core.control.ControllerConfig` (ConfigError naming the key)."""
    from tric.runs.settings import RunSettings, controller_config as parse_control

    return cfg.control if isinstance(cfg, RunSettings) else parse_control(cfg.get("control"))


def teacher_config(cfg):
    """``cfg.teacher`` as :class:`tric.methods.teacher.controller.TeacherConfig`."""
    from tric.runs.settings import RunSettings, teacher_config as parse_teacher

    return cfg.teacher if isinstance(cfg, RunSettings) else parse_teacher(cfg.get("teacher"))


def planner_config(cfg):
    """``cfg.planner`` as :class:`tric.runs.planning.PlannerConfig` (``none`` when absent)."""
    from tric.runs.settings import RunSettings, planner_config as parse_planner

    return cfg.planner if isinstance(cfg, RunSettings) else parse_planner(cfg.get("planner"))


def physics_settings(cfg) -> dict:
    """``eval.physics`` and ``eval.success`` as keyword arguments of :func:`tric.runs.evaluation.evaluate`."""
    from tric.runs.settings import RunSettings, eval_settings

    ev = cfg.eval if isinstance(cfg, RunSettings) else eval_settings(cfg.get("eval") or {})
    return ev.physics_kwargs()


def main_guard(fn, cfg):
    """Validate ``cfg`` and run ``fn(cfg)``: bad input ends in one line and exit code 2 (:func:`tric.runs.guard.main_guard`)."""
    from tric.runs.guard import main_guard as guard

    return guard(fn, cfg)
