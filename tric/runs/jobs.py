"""The jobs behind ``train.py`` and ``evaluate.py``: compose the pieces from a Hydra config.

:func:`train` builds (or loads from the cache) the data set of the training scenes, fits the
feature preprocessing on the training data, trains the method (TRIC or a DPL baseline),
writes the checkpoint, evaluates on the evaluation scenes with the one evaluator, logs to
TensorBoard and prints the result table. :func:`evaluate` scores the teacher or a checkpoint.
Both return the mean grasp error, so a Hydra sweeper can optimise it.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import time
from pathlib import Path

import torch

import tric
from tric.core.control import ControllerConfig
from tric.runs.dataset import DataConfig, build_dataset, cache_key, cached, load_demonstrations
from tric.runs.evaluation import evaluate as run_evaluation
from tric.runs.evaluation import format_table, write_json
from tric.core.features import FeaturePreprocessor, TaskFeatures
from tric.core.fileio import file_lock
from tric.runs.provenance import DATASET_ROOTS, FIT_ROOTS, source_hash
from tric.core.robot import Robot
from tric.core.scenes import grid_subset, load_scene_file, load_scene_set
from tric.methods.teacher.controller import TeacherConfig, TeacherMethod
from tric.core.world import World

from tric.runs.schema import METHODS, MODEL_KEYS, ConfigError  # noqa: F401 - the config schema lives in tric.runs.schema

log = logging.getLogger(__name__)
"""The run's story (Hydra writes it to ``<run dir>/train.log`` / ``evaluate.log`` and the console)."""


def _say(text: str) -> None:
    """Log ``text``; print it too when no logging handler is set up (outside a Hydra app)."""
    log.info(text)
    if not logging.getLogger().handlers:
        print(text, flush=True)


# ------------------------------------------------------------------------------- helpers
def _plain(cfg):
    from omegaconf import OmegaConf

    return OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else cfg


def _output_dir(out_dir=None) -> Path:
    if out_dir is not None:
        return Path(out_dir)
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except Exception:  # noqa: BLE001 - outside a Hydra app
        return Path.cwd()


def setup(cfg):
    """Threads, robot and world from the config."""
    torch.set_num_threads(int(cfg.get("threads", 1)))
    rc = cfg.robot
    robot = Robot.load(rc.urdf or None, landmarks=list(rc.landmarks), dof=int(rc.dof))
    coll = _plain(rc.get("collision", {})) or {}
    world = World(robot, **coll)
    return robot, world


def controller_config(cfg) -> ControllerConfig:
    try:
        return ControllerConfig.from_dict(_plain(cfg.control))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"control: {exc}") from None


def physics_settings(cfg) -> dict:
    """``eval.physics`` and ``eval.success`` as keyword arguments of :func:`tric.runs.evaluation.evaluate`."""
    from tric.runs.evaluation import SUCCESS_CRITERIA
    from tric.core.physics import PhysicsConfig

    e = cfg.get("eval") or {}
    physics = e.get("physics", False)
    if not isinstance(physics, bool):
        raise ConfigError(f"eval.physics must be true or false, got {physics!r}")
    crit = e.get("success", "geometric")
    if crit not in SUCCESS_CRITERIA:
        raise ConfigError(f"eval.success must be one of {list(SUCCESS_CRITERIA)}, got {crit!r}")
    if crit != "geometric" and not physics:
        raise ConfigError(f"eval.success={crit} needs the physics hold test: set eval.physics=true, "
                          f"or eval.success=geometric to score without it")
    return {"physics": PhysicsConfig() if physics else None, "success_criterion": crit}


def teacher_config(cfg) -> TeacherConfig:
    try:
        return TeacherConfig.from_dict(_plain(cfg.teacher))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"teacher: {exc}") from None


def planner_config(cfg):
    """The ``planner`` group (:class:`tric.runs.planning.PlannerConfig`); ``planner: none`` when absent."""
    from tric.runs.planning import PlannerConfig

    try:
        group = cfg.get("planner")
        return PlannerConfig.from_dict(_plain(group) if group is not None else {"name": "none"})
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"planner: {exc}") from None


def evaluate_method(cfg, method, scenes, world, ctrl):
    """The one evaluator, through the global planner when ``planner=ompl`` (:mod:`tric.runs.planning`)."""
    pcfg = planner_config(cfg)
    phys = physics_settings(cfg)
    if pcfg.name == "none":
        return run_evaluation(method, scenes, world, ctrl, **phys)
    from tric.runs.planning import evaluate_planned

    return evaluate_planned(method, scenes, world, ctrl, pcfg, **phys)


def eval_scenes(cfg, default=None, robot=None):
    """The evaluation scenes: ``eval.scenes_file``, else ``default`` (a scene config), else ``eval.scenes``.

    With ``robot``, scenes out of its reach or inside its base are refused
    (:func:`tric.core.scenes.check_scenes_for_robot`).
    """
    from tric.core.scenes import check_scenes_for_robot

    e = cfg.eval
    if e.get("scenes_file"):
        scenes, source = load_scene_file(e.scenes_file), e.scenes_file
    elif default is not None:
        scenes, source = load_scene_set(default), f"scene set '{default.get('name', '?')}'"
    elif str(e.scenes) == "heldout":  # the training scenes that data.holdout leaves out (a split of the training set)
        try:
            dcfg = DataConfig.from_dict(_plain(cfg.data))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"data: {exc}") from None
        scenes, source = dcfg.split(training_scenes(cfg, dcfg)[1])[1], "the held-out training scenes"
        if not scenes:
            raise ConfigError("eval.scenes=heldout needs data.holdout >= 2 (the demonstrations left out of training)")
    else:
        scenes, source = load_scene_set(str(e.scenes)), f"scene set '{e.scenes}'"
    if robot is not None:
        check_scenes_for_robot(scenes, robot, source)
    return scenes




def training_scenes(cfg, dcfg: DataConfig):
    """The scenes of ``cfg.scene``, subset to ``data.N`` demonstrations."""
    scenes = load_scene_set(cfg.scene)
    N = int(dcfg.N)
    if cfg.scene.get("kind") == "grid":
        if N not in (3, 9, 27):
            raise ConfigError(f"data.N={N}: the grid's documented subsets are 3, 9 and 27")
        return scenes, grid_subset(scenes, N)
    if N > len(scenes):
        raise ConfigError(f"data.N={N} but scene set '{cfg.scene.name}' has {len(scenes)} scenes")
    return scenes, scenes[:N]


def teacher_demonstrations(robot, world, scenes, tcfg: TeacherConfig, ctrl: ControllerConfig):
    """The teacher's demonstrations, recorded every ``ctrl.record_every`` cycles.

    Returns
    -------
    q : (N, T+1, 14) tensor, lengths : (N,) long tensor, results : dict (the teacher's scores)
    """
    res, ro, _ = run_evaluation(TeacherMethod(robot, tcfg), scenes, world, ctrl)
    q = ro.recorded(ctrl.record_every)
    lengths = torch.full((q.shape[0],), q.shape[1] - 1, dtype=torch.long)
    return q, lengths, res


def valid_sample_fn(robot, world, scenes):
    """``(q, owner) -> bool``: within limits and collision-free in scene ``owner``."""
    from tric.core.scenes import batch

    sb = batch(scenes, dtype=torch.float32)

    def valid(q, owner):  # float32 distances: ~1e-7 m rounding, far below any margin
        out = robot.within_limits(q)
        q32 = q.to(torch.float32)
        for s in range(0, q.shape[0], 16384):  # clearance(...).min(-1) >= 0, far self pairs pruned
            out[s:s + 16384] &= world.collision_free(q32[s:s + 16384], sb, owner[s:s + 16384])
        return out

    return valid


def _data_spec(cfg, robot):
    """What makes the data set: ``(dcfg, scenes, used, key, demonstrations)``.

    ``key`` is the JSON-able dict the cache key is hashed from; ``demonstrations`` is ``(q,
    lengths)`` of a ``data.demonstrations`` file, else None (the teacher demonstrates).
    """
    try:
        dcfg = DataConfig.from_dict(_plain(cfg.data))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"data: {exc}") from None
    demos = None
    if dcfg.demonstrations:
        q, lengths, scenes = load_demonstrations(dcfg.demonstrations, robot)
        from tric.core.scenes import check_scenes_for_robot

        check_scenes_for_robot(scenes, robot, f"{dcfg.demonstrations}[scenes]")
        used = dcfg.split(scenes[: dcfg.N] if dcfg.N < len(scenes) else scenes)[0]
        key = {"demonstrations": hashlib.sha256(Path(dcfg.demonstrations).read_bytes()).hexdigest()}
        demos = (q, lengths)
    else:
        scenes, used = training_scenes(cfg, dcfg)
        used = dcfg.split(used)[0]  # data.holdout: the left-out demonstrations are never trained on
        key = {"scenes": [s.to_dict() for s in scenes], "teacher": _plain(cfg.teacher), "control": _plain(cfg.control)}
    key.update(robot=robot.fingerprint, M_build=dcfg.M_build, sigma=dcfg.sigma, seed=dcfg.seed, single_joint=dcfg.single_joint,
               collision=_plain(cfg.robot.get("collision", {})), source=source_hash(DATASET_ROOTS), version=tric.__version__)
    if dcfg.fingers_only > 0 and dcfg.fingers_steps > 0:  # only when on: the paper's data sets keep their keys
        key.update(fingers_only=dcfg.fingers_only, fingers_steps=dcfg.fingers_steps)
    return dcfg, scenes, used, key, demos


def dataset(cfg, robot, world, progress=True, spec=None):
    """The training data set (cached) for ``cfg.scene`` / ``data.demonstrations``, all scenes of the set.

    ``spec``: :func:`_data_spec` of ``cfg`` if the caller has it already.

    Returns
    -------
    ds : DemoSet (all demonstrations of the set), subset : list of int (the ``data.N`` used)
    """
    dcfg, scenes, used, key, demos = spec if spec is not None else _data_spec(cfg, robot)
    ctrl, tcfg = controller_config(cfg), teacher_config(cfg)

    def build():
        if demos is not None:
            q, lengths = demos
        else:
            log.info("building the data set: teacher demonstrations on %d scenes (%d control cycles), then %d noisy "
                     "samples per step", len(scenes), ctrl.steps, dcfg.M_build)
            q, lengths, _ = teacher_demonstrations(robot, world, scenes, tcfg, ctrl)
        return build_dataset(robot, scenes, q, lengths, valid_sample_fn(robot, world, scenes), dcfg, progress)

    t0 = time.perf_counter()
    ds = cached(key, dcfg.cache_dir, build, progress)
    log.info("data set: %d demonstrations, %d noisy samples per step (%.1f s; cache %s)", ds.N, ds.q_noise.shape[2],
             time.perf_counter() - t0, dcfg.cache_dir)
    names = [s.name for s in scenes]
    return ds, [names.index(s.name) for s in used], dcfg


# ------------------------------------------------------------------------------- training
def fit_method(cfg, robot, world, ds, dcfg, progress=False, logger=None):
    """Fit preprocessing and the method on the data set, over ``train.restarts`` initialisations.

    Each restart is trained with its own seed (:func:`tric.runs.selection.restart_seeds`); the one
    whose controller ends closest to the demonstrations on the training scenes is kept
    (:func:`tric.runs.selection.imitation_error`). With one restart nothing is rolled out.

    Returns
    -------
    method, ckpt_parts : dict (for :func:`tric.runs.checkpoint.save_checkpoint`), history : dict
        ``history["restarts"]`` lists each restart's seed, final loss and imitation error;
        ``history["selected"]`` is the index kept (:meth:`tric.runs.tblog.RunLogger.log_restarts`
        logs both and the kept restart's iterations).
    logger : tric.runs.tblog.RunLogger, optional
        Gets every restart's iterations live (:meth:`~tric.runs.tblog.RunLogger.restart_callback`).
    """
    from tric.core.progress import bar
    from tric.runs.selection import imitation_error, restart_seeds
    from tric.methods.tric.fit import TrainingError

    m = cfg.model
    name = str(m.name)
    if name not in METHODS:
        raise ConfigError(f"model.name={name!r}: unknown method (expected one of {METHODS})")
    unknown = set(m.keys()) - MODEL_KEYS[name]
    if unknown:
        raise ConfigError(f"model: unknown setting(s) {sorted(unknown)} for {name}; known: {sorted(MODEL_KEYS[name])}")
    restarts = int(cfg.train.get("restarts", 1))
    if restarts < 1:
        raise ConfigError(f"train.restarts={restarts} must be >= 1")
    pre = FeaturePreprocessor.fit(ds.raw_training_features(dcfg.M), ds.feature_names, float(m.prune_threshold),
                                  range_floor=float(m.get("range_floor", 0.0)))
    ctrl = controller_config(cfg)
    best, table = None, []
    iters = int(cfg.train.iterations) if name == "tric" else None
    log.info("training %s: %d restart(s), %d features after preprocessing", name, restarts, pre.dim)
    outer = bar(restarts, "restarts") if restarts > 1 else None
    for r, seed in enumerate(restart_seeds(int(cfg.seed), restarts)):
        inner = bar(iters, f"L-BFGS (seed {seed})") if iters else None
        cb = logger.restart_callback(r, seed, restarts, inner) if logger is not None else (
            (lambda *a, _b=inner: _b.update()) if inner is not None else None)
        try:
            fit = _fit_once(cfg, robot, world, ds, dcfg, pre, ctrl, seed, callback=cb)
        except TrainingError as exc:
            if restarts == 1:
                raise
            raise TrainingError(f"restart {r + 1}/{restarts} (seed {seed}): {exc}", iteration=exc.iteration,
                                term=exc.term, cost=exc.cost, history=exc.history) from None
        finally:
            if inner is not None:
                inner.close()
        err = float(imitation_error(fit[0], ds, world, ctrl).mean()) if restarts > 1 else None
        h = fit[2]
        table.append({"seed": seed, "final_loss": h["total"][-1] if "total" in h else h["final_loss"],
                      "imitation_error": err})
        log.info("restart %d/%d (seed %d): final loss %.6g%s", r + 1, restarts, seed, table[-1]["final_loss"],
                 f", imitation error {err:.4f}" if err is not None else "")
        if outer is not None:
            outer.update()
        if best is None or (err is not None and err < table[best[0]]["imitation_error"]):
            best = (r, fit)
    if outer is not None:
        outer.close()
    r, (method, parts, hist) = best
    if restarts > 1:
        log.info("kept restart %d (seed %d): the lowest imitation error", r + 1, table[r]["seed"])
    if logger is not None:
        logger.mark_kept(r)
    hist["restarts"], hist["selected"] = table, r
    return method, parts, hist


def _fit_once(cfg, robot, world, ds, dcfg, pre, ctrl, seed: int, callback=None):
    """One training of the configured method with initialisation ``seed`` (see :func:`fit_method`).

    ``callback``: :func:`tric.methods.tric.fit.train_cost`'s per-iteration callback (TRIC's first fit).
    """
    m = cfg.model
    name = str(m.name)
    if name == "tric":
        from tric.methods.tric.controller import CostController
        from tric.methods.tric.fit import train_cost

        K = int(m.K)
        if K < 0:
            raise ConfigError(f"model.K={K} must be >= 0")
        steps = ds.steps(pre, dcfg.M, dtype=torch.float64)
        kw = dict(alpha_n=float(cfg.loss.alpha_n), alpha_g=float(cfg.loss.alpha_g), alpha_w=float(cfg.loss.alpha_w),
                  iterations=int(cfg.train.iterations), seed=seed, reduction=str(cfg.loss.get("reduction", "mean")))
        rounds = int(cfg.train.get("offending_rounds", 0))
        cost, hist = train_cost(steps, K, callback=None if rounds else callback, **kw)  # retrained below: replayed
        if rounds:
            import copy

            from tric.runs.offending import augment, rollout_states
            from tric.core.scenes import parse_scenes

            scenes = parse_scenes({"scenes": ds.scenes})
            for _ in range(rounds):  # Eq. (6)'s offending answers from the learned controller (tric.runs.offending)
                probe = copy.deepcopy(cost)
                probe.normalize_()
                states = rollout_states(CostController(robot, probe, pre, float(m.delta1), float(m.delta2)),
                                        scenes, world, ctrl, int(cfg.train.get("offending_states", 10)))
                steps = augment(steps, ds, pre, states, TaskFeatures(robot, joints=TaskFeatures.has_joints(ds.feature_names)))
                cost, hist = train_cost(steps, K, **kw)
            hist["offending_rounds"] = rounds
            hist["samples_per_step"] = steps.M
        scale = cost.normalize_()
        hist["normalisation_divisor"] = scale
        method = CostController(robot, cost, pre, float(m.delta1), float(m.delta2))
        hp = {"K": K, "D": pre.dim, "delta1": float(m.delta1), "delta2": float(m.delta2)}
        return method, {"method": name, "model_hparams": hp, "state_dict": cost.state_dict(), "pre": pre}, hist
    from tric.methods.dpl.policy import train_policy
    from tric.methods.dpl.controller import PolicyController

    N, T1, n = ds.q.shape
    t = torch.arange(T1 - 1)
    valid = t.unsqueeze(0) < ds.lengths.unsqueeze(1)
    ii, tt = torch.nonzero(valid, as_tuple=True)
    y = pre.transform(ds.y[ii, tt].to(torch.float64))
    u = (ds.q[ii, tt + 1] - ds.q[ii, tt]).to(torch.float64)
    policy, hist = train_policy(y, u, loss=str(m.loss), seed=seed, hidden=int(m.hidden))
    method = PolicyController(robot, policy, pre, float(m.precision), ctrl.record_every, name=name)
    hp = {"D": pre.dim, "hidden": int(m.hidden), "precision": float(m.precision), "record_every": ctrl.record_every}
    return method, {"method": name, "model_hparams": hp, "state_dict": policy.state_dict(), "pre": pre}, hist


def fit_cache_path(cfg, robot, dcfg, spec=None) -> Path:
    """Where ``train.cache`` keeps the fit of this config: ``<data.cache_dir>/fit-<key>.pt``.

    The key hashes everything a fit depends on: the data set's cache key, the demonstrations
    used and ``data.M``, the ``model``, ``loss``, ``train`` and ``control`` settings, the seed,
    every source file the training can reach (:data:`tric.runs.provenance.FIT_ROOTS`) and the torch version. Evaluation settings are not part
    of it: sweeps that train the same model and score it on different scenes (Fig. 7) train once.
    ``spec``: :func:`_data_spec` of ``cfg`` if the caller has it already.
    """
    _, _, used, data_key, _ = spec if spec is not None else _data_spec(cfg, robot)
    train_cfg = {k: v for k, v in _plain(cfg.train).items() if k != "cache"}
    parts = {"data": data_key, "used": [s.name for s in used], "M": dcfg.M, "model": _plain(cfg.model),
             "features": _plain(cfg.get("features", {})),
             "loss": _plain(cfg.loss), "train": train_cfg, "control": _plain(cfg.control), "seed": int(cfg.seed),
             "source": source_hash(FIT_ROOTS), "torch": torch.__version__}
    return Path(dcfg.cache_dir) / f"fit-{cache_key(parts)}.pt"


def _load_fit(path: Path, robot):
    """A cached fit as ``(method, parts, history, seconds)``, or None when absent or unreadable."""
    from tric.runs.checkpoint import CheckpointError, controller_from_checkpoint

    if not path.is_file():
        return None
    try:
        method, ck = controller_from_checkpoint(path, robot)
        hist, seconds = ck["metrics"]["history"], float(ck["metrics"]["seconds"])
    except (CheckpointError, KeyError, TypeError, ValueError):  # a broken entry is refitted, never trusted
        return None
    parts = {"method": ck["method"], "model_hparams": dict(ck["model"]), "state_dict": ck["state_dict"],
             "pre": method.pre}
    return method, parts, hist, seconds


def train(cfg, out_dir=None, progress=True) -> float:
    """``python train.py``: data, training, checkpoint, evaluation, table. Returns the mean grasp error."""
    from omegaconf import OmegaConf

    from tric.runs.checkpoint import save_checkpoint
    from tric.runs.tblog import RunLogger

    t0 = time.perf_counter()
    out = _output_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    robot, world = setup(cfg)
    ctrl = controller_config(cfg)
    scenes_eval = eval_scenes(cfg, robot=robot)  # fail early on a bad scene file
    physics_settings(cfg)  # and on a bad eval.physics / eval.success
    planner_config(cfg)  # and on a bad planner setting
    spec = _data_spec(cfg, robot)
    from tric.core.progress import set_enabled

    set_enabled(progress)
    log.info("run directory: %s", out)
    ds_all, used, dcfg = dataset(cfg, robot, world, progress, spec)
    ds = ds_all.subset(used)
    if bool(cfg.get("features", {}).get("joints", False)):  # features.joints: q appended (tric.core.features.TaskFeatures)
        ds = ds.with_joints(robot.joint_names)
    logger = RunLogger(out, enabled=bool(cfg.logger.tensorboard))
    fit_lock = contextlib.ExitStack()
    try:
        config_yaml = OmegaConf.to_yaml(cfg, resolve=True)
        logger.log_config(config_yaml)
        fit_path = fit_cache_path(cfg, robot, dcfg, spec) if bool(cfg.train.get("cache", False)) else None
        if fit_path is not None:  # identical fits started together train once (tric.core.fileio.file_lock)
            fit_lock.enter_context(file_lock(fit_path.with_name(fit_path.name + ".lock")))
            fit_lock.callback(fit_path.with_name(fit_path.name + ".lock").unlink, missing_ok=True)  # as tric.runs.dataset.cached
        hit = _load_fit(fit_path, robot) if fit_path is not None else None
        if hit is not None:
            method, parts, hist, t_train = hit
            log.info("trained model from the fit cache: %s", fit_path)
        else:
            t_train = time.perf_counter()
            method, parts, hist = fit_method(cfg, robot, world, ds, dcfg, progress, logger=logger)
            t_train = time.perf_counter() - t_train
            log.info("training: %.1f s", t_train)
            if fit_path is not None:
                save_checkpoint(fit_path, parts["method"], parts["model_hparams"], parts["state_dict"], parts["pre"],
                                robot, config_yaml, metrics={"history": hist, "seconds": t_train})
        fit_lock.close()
        logger.log_restarts(hist)
        save_checkpoint(out / "checkpoint.pt", parts["method"], parts["model_hparams"], parts["state_dict"],
                        parts["pre"], robot, config_yaml)
        log.info("evaluating on %d scenes (%d control cycles)", len(scenes_eval), ctrl.steps)
        results, ro, sb = evaluate_method(cfg, method, scenes_eval, world, ctrl)
        _after_evaluation(method, results, ro, sb, world, scenes_eval, out, logger)
        results["training"] = {"seconds": t_train, "demonstrations": ds.N, "M": dcfg.M,
                               "features": parts["pre"].dim, "history": hist, "from_cache": hit is not None}
        results["seconds"] = time.perf_counter() - t0
        try:  # logging adds the feature analysis to the results; they are written even if it fails
            logger.log_run(cfg, method, parts, results, ro, sb, robot, scenes_eval, pictures=bool(cfg.eval.pictures))
        finally:
            write_json(results, out / "results.json")
    finally:
        fit_lock.close()
        logger.close()
    _say(format_table(results))
    _say(f"run directory: {out}")
    return float(results["summary"]["grasp_error_mean"])


def _after_evaluation(method, results, ro, sb, world, scenes, out: Path, logger) -> None:
    """What the viewer and TensorBoard need of an evaluation: ``rollout.npz`` and the per-cycle curves.

    ``rollout.npz`` (:func:`tric.viz.viewer.load_run` reads it): ``q`` (B, T+1, 14) float32 every
    control cycle of every scene, ``names`` (B,), ``scenes`` (the scenes in the scene-file
    format), ``grasp_error`` and ``success`` (B,), ``joint_names`` and the curves of
    :func:`tric.runs.tblog.rollout_curves` (``curve_f``, ``curve_target_distance``,
    ``curve_clearance``, (B, T+1)).
    """
    import io

    import numpy as np
    import yaml

    from tric.core.fileio import atomic_write
    from tric.runs.tblog import rollout_curves

    curves = rollout_curves(method, ro, sb, world)
    rows = {r["name"]: r for r in results["scenes"]}
    arrays = {"q": ro.q.detach().cpu().numpy().astype(np.float32), "names": np.array(list(sb.names)),
              "scenes": np.array(yaml.safe_dump({"scenes": [s.to_dict() for s in scenes]}, sort_keys=False)),
              "grasp_error": np.array([rows[n]["grasp_error"] for n in sb.names]),
              "success": np.array([bool(rows[n]["success"]) for n in sb.names]),
              "joint_names": np.array(list(world.robot.joint_names)), "method": np.array(method.name),
              **{f"curve_{k}": v.astype(np.float32) for k, v in curves.items()}}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write(out / "rollout.npz", lambda tmp: Path(tmp).write_bytes(buf.getvalue()))
    logger.log_rollout_curves(curves, list(sb.names))


def evaluate(cfg, out_dir=None, progress=True) -> float:
    """``python evaluate.py``: score the teacher or a checkpoint on ``scene`` / ``eval.scenes_file``."""
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.tblog import RunLogger

    from tric.core.progress import set_enabled

    out = _output_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    set_enabled(progress)
    log.info("run directory: %s", out)
    robot, world = setup(cfg)
    ctrl = controller_config(cfg)
    if cfg.get("checkpoint") and cfg.get("method"):
        raise ConfigError(f"checkpoint={cfg.checkpoint!r} and method={cfg.method!r}: give one of them, not both")
    planner_config(cfg)  # fail early on a bad planner setting
    if cfg.get("checkpoint"):
        method, _ = controller_from_checkpoint(cfg.checkpoint, robot)
    elif cfg.get("method") == "teacher":
        method = TeacherMethod(robot, teacher_config(cfg))
    else:
        raise ConfigError(f"evaluate.py needs checkpoint=RUN_DIR or method=teacher (got method={cfg.get('method')!r})")
    scenes = eval_scenes(cfg, default=cfg.scene, robot=robot)
    log.info("evaluating %s on %d scenes (%d control cycles)", method.name, len(scenes), ctrl.steps)
    results, ro, sb = evaluate_method(cfg, method, scenes, world, ctrl)
    write_json(results, out / "results.json")
    logger = RunLogger(out, enabled=bool(cfg.logger.tensorboard))
    try:
        from omegaconf import OmegaConf

        logger.log_config(OmegaConf.to_yaml(cfg, resolve=True))
        _after_evaluation(method, results, ro, sb, world, scenes, out, logger)
        logger.log_evaluation(method, results, ro, sb, robot, scenes, pictures=bool(cfg.eval.pictures), cfg=cfg)
    finally:
        logger.close()
    _say(format_table(results))
    _say(f"run directory: {out}")
    return float(results["summary"]["grasp_error_mean"])


def main_guard(fn, cfg):
    """Validate ``cfg`` and run ``fn(cfg)``: bad input ends in one line and exit code 2 (:func:`tric.runs.guard.main_guard`)."""
    from tric.runs.guard import main_guard as guard

    return guard(fn, cfg)
