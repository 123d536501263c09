"""``python train.py``: data, training, checkpoint, evaluation, table.

:func:`train` parses the config once (:func:`tric.runs.settings.parse`), builds (or loads from
the cache) the data set of the training scenes (:mod:`tric.runs.training_data`), trains the
configured method with restarts (:mod:`tric.runs.fitting`), writes the checkpoint, evaluates on
the evaluation scenes with the one evaluator, logs to TensorBoard and prints the result table.
"""

from __future__ import annotations

import contextlib
import time

from tric.core.fileio import file_lock
from tric.runs.evaluate_job import evaluate_method
from tric.runs.evaluation import format_table, write_json
from tric.runs.fitting import fit_cache_path, fit_method, load_fit
from tric.runs.scenesets import eval_scenes
from tric.runs.settings import as_settings
from tric.runs.setup import log, output_dir, say, setup
from tric.runs.training_data import data_spec, dataset


def train(cfg, out_dir=None, progress=True) -> float:
    """``python train.py``: data, training, checkpoint, evaluation, table. Returns the mean grasp error."""
    from tric.core.progress import set_enabled
    from tric.runs.artifacts import write_rollout
    from tric.runs.checkpoint import save_checkpoint
    from tric.runs.tblog import RunLogger

    t0 = time.perf_counter()
    out = output_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = as_settings(cfg, "train")  # every group checked here, before any work
    robot, world = setup(s)
    scenes_eval = eval_scenes(s, robot=robot)  # fail early on a bad scene file
    spec = data_spec(s, robot)
    set_enabled(progress)
    log.info("run directory: %s", out)
    ds_all, used, dcfg = dataset(s, robot, world, progress, spec)
    ds = ds_all.subset(used)
    if s.feature_joints:  # features.joints: q appended (tric.core.features.TaskFeatures)
        ds = ds.with_joints(robot.joint_names)
    logger = RunLogger(out, enabled=s.tensorboard, pictures=s.eval.pictures)
    fit_lock = contextlib.ExitStack()
    try:
        logger.log_config(s.config_yaml)
        fit_path = fit_cache_path(s, robot, dcfg, spec) if s.train.cache else None
        if fit_path is not None:  # identical fits started together train once (tric.core.fileio.file_lock)
            fit_lock.enter_context(file_lock(fit_path.with_name(fit_path.name + ".lock")))
            fit_lock.callback(fit_path.with_name(fit_path.name + ".lock").unlink, missing_ok=True)  # as tric.runs.dataset.cached
        hit = load_fit(fit_path, robot) if fit_path is not None else None
        if hit is not None:
            method, parts, hist, t_train = hit
            log.info("trained model from the fit cache: %s", fit_path)
        else:
            t_train = time.perf_counter()
            method, parts, hist = fit_method(s, robot, world, ds, dcfg, progress, logger=logger)
            t_train = time.perf_counter() - t_train
            log.info("training: %.1f s", t_train)
            if fit_path is not None:
                save_checkpoint(fit_path, parts["method"], parts["model_hparams"], parts["state_dict"], parts["pre"],
                                robot, s.config_yaml, metrics={"history": hist, "seconds": t_train})
        fit_lock.close()
        logger.log_restarts(hist)
        save_checkpoint(out / "checkpoint.pt", parts["method"], parts["model_hparams"], parts["state_dict"],
                        parts["pre"], robot, s.config_yaml)
        logger.start_cost_pictures(method, parts)  # drawn beside the evaluation (tric.runs.background)
        log.info("evaluating on %d scenes (%d control cycles)", len(scenes_eval), s.control.steps)
        results, ro, sb = evaluate_method(s, method, scenes_eval, world, s.control,
                                          on_labels=logger.grasp_pictures_hook(robot, scenes_eval, parts["method"]))
        write_rollout(method, results, ro, sb, world, scenes_eval, out, logger)
        results["training"] = {"seconds": t_train, "demonstrations": ds.N, "M": dcfg.M,
                               "features": parts["pre"].dim, "history": hist, "from_cache": hit is not None}
        results["seconds"] = time.perf_counter() - t0
        try:  # logging adds the feature analysis to the results; they are written even if it fails
            logger.log_run(s.raw, method, parts, results, ro, sb, robot, scenes_eval)
        finally:
            write_json(results, out / "results.json")
    finally:
        fit_lock.close()
        logger.close()
    say(format_table(results))
    say(f"run directory: {out}")
    return float(results["summary"]["grasp_error_mean"])
