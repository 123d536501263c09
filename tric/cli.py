"""Console scripts of the installed package (``[project.scripts]`` in ``pyproject.toml``).

    tric-train [overrides]          # = python train.py   (Hydra, configs in the package)
    tric-evaluate [overrides]       # = python evaluate.py
    tric-report SWEEP... [--out D]  # = python -m tric.reports.report

The Hydra mains read the configs from :func:`tric.core.paths.conf_dir` (``tric/conf`` of a wheel,
``conf/`` of a checkout), so they work from any folder; run and sweep directories are made
below the current folder, as with the scripts. They run through :func:`tric.runs.guard.run_app`, as the
scripts do: Hydra's refusals in one line with exit code 2, and the fast exit; and, as the scripts do, with the
garbage collector paused through the imports (:mod:`tric.core.collector`).
"""

from __future__ import annotations

from tric.core.collector import pause


def _apps() -> dict:
    """The two Hydra apps by name (imported here, after :func:`tric.core.collector.pause`, as ``train.py`` does)."""
    import hydra
    from omegaconf import DictConfig

    from tric.core.paths import conf_dir
    from tric.runs.jobs import evaluate, main_guard, train

    conf = str(conf_dir())

    @hydra.main(config_path=conf, config_name="config", version_base="1.3")
    def _train(cfg: DictConfig) -> float:
        return main_guard(train, cfg)

    @hydra.main(config_path=conf, config_name="evaluate", version_base="1.3")
    def _evaluate(cfg: DictConfig) -> float:
        return main_guard(evaluate, cfg)

    return {"train": _train, "evaluate": _evaluate}


def _run(app: str) -> None:
    """Run the Hydra app named ``app`` (:func:`_apps`) as the scripts run theirs: the collector paused through the
    imports."""
    pause()  # no garbage collection through the start-up's imports (tric.core.collector)
    from tric.runs.guard import run_app

    run_app(_apps()[app])


def train_main() -> None:
    """``tric-train``: train a method, evaluate it, print the table (see ``train.py``)."""
    _run("train")


def evaluate_main() -> None:
    """``tric-evaluate``: score the teacher or a checkpoint (see ``evaluate.py``)."""
    _run("evaluate")


def report_main(argv=None) -> None:
    """``tric-report``: RESULTS.md-style tables and figures from sweep folders (:mod:`tric.reports.report`)."""
    from tric.reports.report import main

    main(argv)
