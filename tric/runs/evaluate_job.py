"""``python evaluate.py``: score an untrained method (the teacher) or a checkpoint on a scene set."""

from __future__ import annotations

import dataclasses

from tric.methods.base import method_control
from tric.runs.evaluation import evaluate as run_evaluation
from tric.runs.evaluation import format_table, write_json
from tric.runs.scenesets import eval_scenes
from tric.runs.settings import as_settings, eval_settings, planner_config
from tric.runs.setup import checkpoint_robot, log, output_dir, say, setup


def evaluate_method(s, method, scenes, world, ctrl, on_labels=None):
    """The one evaluator, through the global planner when ``planner=ompl`` (:mod:`tric.runs.planning`), or through
    several descents when ``planner=starts`` (:mod:`tric.runs.multistart`).

    ``s``: :class:`tric.runs.settings.RunSettings`, or a raw config (its ``planner`` and ``eval`` groups).
    ``on_labels(ro, sb, rows)``: called once the scenes' grasp errors and successes are known: by
    :func:`tric.runs.evaluation.score` (no planner, and the descents, whose scores are final there), or with the
    planner's results (which set ``success`` after the scores).
    """
    from tric.runs.settings import RunSettings

    if isinstance(s, RunSettings):
        pcfg, ev = s.planner, s.eval
    else:
        pcfg, ev = planner_config(s.get("planner")), eval_settings(s.get("eval") or {})
    if pcfg.name == "none":
        return run_evaluation(method, scenes, world, ctrl, **ev.physics_kwargs(), on_labels=on_labels)
    if pcfg.name == "starts":  # several descents, the lowest cost kept (tric.runs.multistart; beyond the paper)
        from tric.runs.multistart import evaluate_multistart

        return evaluate_multistart(method, scenes, world, ctrl, pcfg, **ev.physics_kwargs(), on_labels=on_labels)
    from tric.runs.planning import evaluate_planned

    results, ro, sb = evaluate_planned(method, scenes, world, ctrl, pcfg, **ev.physics_kwargs())
    if on_labels is not None:
        on_labels(ro, sb, results["scenes"])
    return results, ro, sb


def evaluate(cfg, out_dir=None, progress=True) -> float:
    """``python evaluate.py``: score ``method=NAME`` (an untrained registered method) or ``checkpoint=RUN``
    on ``scene`` / ``eval.scenes_file``. Returns the mean grasp error."""
    from tric.core.progress import set_enabled
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.tblog import RunLogger
    from tric.runs.artifacts import write_rollout

    out = output_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    set_enabled(progress)
    log.info("run directory: %s", out)
    s = as_settings(cfg, "evaluate")
    robot, world = setup(s, checkpoint_robot(s))
    if s.checkpoint:
        method, _ = controller_from_checkpoint(s.checkpoint, robot)
        own = method_control(method, s.control)  # e.g. TRIC's model.contact_margin
        run_ctrl = dataclasses.asdict(s.control)
        changed = {k: v for k, v in dataclasses.asdict(own).items() if v != run_ctrl[k]}
        if changed:
            log.info("the checkpoint's controller runs with its own settings instead of the run's control group: %s",
                     ", ".join(f"control.{k}={v}" for k, v in changed.items()))
    else:
        method = s.method.build(robot, s.method.parse(s.raw.get(s.method.group)))
    scenes = eval_scenes(s, default=s.scene, robot=robot)
    log.info("evaluating %s on %d scenes (%d control cycles)", method.name, len(scenes), s.control.steps)
    logger = RunLogger(out, enabled=s.tensorboard, pictures=s.eval.pictures)
    try:
        results, ro, sb = evaluate_method(s, method, scenes, world, s.control,
                                          on_labels=logger.grasp_pictures_hook(robot, scenes, method.name))
        write_json(results, out / "results.json")
        logger.log_config(s.config_yaml)
        write_rollout(method, results, ro, sb, world, scenes, out, logger)
        logger.log_evaluation(method, results, ro, sb, robot, scenes, cfg=s.raw)
    finally:
        logger.close()
    say(format_table(results))
    say(f"run directory: {out}")
    return float(results["summary"]["grasp_error_mean"])
