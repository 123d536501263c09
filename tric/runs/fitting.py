"""Training a method with restarts, and the fit cache.

:func:`fit_method` fits the feature preprocessing (Sec. 4.1) on the training data and trains the
configured method (looked up in :mod:`tric.methods.registry`) once per restart seed, keeping the
restart whose controller imitates the demonstrations best (:mod:`tric.runs.selection`).
:func:`fit_cache_path` / :func:`load_fit` are ``train.cache``: an identical earlier fit is reused.
"""

from __future__ import annotations

from pathlib import Path

import torch

from tric.core.features import FeaturePreprocessor
from tric.methods.base import FitContext
from tric.runs.dataset import cache_key
from tric.runs.provenance import FIT_ROOTS, source_hash
from tric.runs.selection import demo_rollout
from tric.runs.settings import as_settings, restart_workers
from tric.runs.setup import log


def _rollout_fn(world, ds, ctrl):
    """``rollout(controller) -> Rollout`` on the demonstrations of ``ds`` (:func:`tric.runs.selection.demo_rollout`;
    :attr:`FitContext.rollout`)."""
    def rollout(controller):
        return demo_rollout(controller, ds, world, ctrl)[0]

    return rollout


def _import_optimiser_machinery() -> None:
    """Import ``torch._dynamo`` on a daemon thread while the preprocessing is fitted, unless it is imported already.

    The first ``torch.optim`` optimiser of a process imports it (``Optimizer.add_param_group`` is wrapped by
    ``torch._disable_dynamo``), about 1 s of Python that holds the interpreter lock, and every restart waits for
    it. :meth:`FeaturePreprocessor.fit` is mostly large tensor products, which release the lock, so the import runs
    beside them (``benchmarks/train_parts.py``: fit and import 1.76-1.80 -> 1.20-1.37 s, BENCHMARKS.md, session 22).
    Nothing else changes: the optimiser finds the module imported, or waits on Python's import lock until it is.
    """
    import sys
    import threading

    if "torch._dynamo" not in sys.modules:
        threading.Thread(target=__import__, args=("torch._dynamo",), name="import-torch._dynamo", daemon=True).start()


def fit_preprocessor(ds, M: int, model) -> FeaturePreprocessor:
    """The feature scaling and pruning every restart shares: :meth:`FeaturePreprocessor.fit` on the data set's
    training features (``M`` noisy samples per step) with ``model.prune_threshold`` and ``model.range_floor``."""
    return FeaturePreprocessor.fit(ds.raw_training_features(M), ds.feature_names, float(model.prune_threshold),
                                   range_floor=float(model.range_floor))


def fit_method(s, robot, world, ds, dcfg=None, progress=False, logger=None):
    """Fit preprocessing and the method on the data set, over ``train.restarts`` initialisations.

    Each restart is trained with its own seed (:func:`tric.runs.selection.restart_seeds`); the one
    whose controller ends closest to the demonstrations on the training scenes is kept
    (:func:`tric.runs.selection.imitation_error`). With one restart nothing is rolled out.

    Parameters
    ----------
    s : RunSettings (or a raw train config)
    ds : DemoSet
        The demonstrations trained on.
    dcfg : DataConfig, optional
        Default ``s.data``.
    logger : tric.runs.tblog.RunLogger, optional
        Gets every restart's iterations live (:meth:`~tric.runs.tblog.RunLogger.restart_callback`).

    Returns
    -------
    method, ckpt_parts : dict (for :func:`tric.runs.checkpoint.save_checkpoint`), history : dict
        ``history["restarts"]`` lists each restart's seed, final loss and imitation error;
        ``history["selected"]`` is the index kept (:meth:`tric.runs.tblog.RunLogger.log_restarts`
        logs both and the kept restart's iterations).
    """
    from tric.core.progress import bar
    from tric.methods.tric.fit import TrainingError
    from tric.runs.selection import imitation_error, restart_seeds

    s = as_settings(s, "train")
    dcfg = dcfg if dcfg is not None else s.data
    spec, m, ctrl, restarts = s.method, s.model, s.control, s.train.restarts
    _import_optimiser_machinery()
    pre = fit_preprocessor(ds, dcfg.M, m)
    best, table = None, []
    iters = spec.iterations(m, s.train) if spec.iterations is not None else None
    log.info("training %s: %d restart(s), %d features after preprocessing", spec.name, restarts, pre.dim)
    outer = bar(restarts, "restarts") if restarts > 1 else None
    rollout = _rollout_fn(world, ds, ctrl)
    seeds = restart_seeds(int(s.seed), restarts)
    workers = restart_workers(s.train, restarts)
    if workers > 1:
        log.info("training the %d restarts %d at a time (train.workers; the same fits as one at a time)",
                 restarts, workers)

    def train_one(r: int, seed: int):
        """Restart ``r``: its fit and imitation error (the progress bar only when restarts run one at a time)."""
        inner = bar(iters, f"L-BFGS (seed {seed})") if iters and workers == 1 else None
        cb = logger.restart_callback(r, seed, restarts, inner) if logger is not None else (
            (lambda *a, _b=inner: _b.update()) if inner is not None else None)
        ctx = FitContext(robot=robot, world=world, ds=ds, pre=pre, M=dcfg.M, settings=m, loss=s.loss, train=s.train,
                         ctrl=ctrl, seed=seed, callback=cb, rollout=rollout)
        try:
            fit = spec.fit(ctx)
        except TrainingError as exc:
            if restarts == 1:
                raise
            raise TrainingError(f"restart {r + 1}/{restarts} (seed {seed}): {exc}", iteration=exc.iteration,
                                term=exc.term, cost=exc.cost, history=exc.history) from None
        finally:
            if inner is not None:
                inner.close()
        return fit, (float(imitation_error(fit.controller, ds, world, ctrl).mean()) if restarts > 1 else None)

    if workers > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="restart") as pool:
            futures = [pool.submit(train_one, r, seed) for r, seed in enumerate(seeds)]
            try:
                results = [f.result() for f in futures]  # in restart order; the first failure is raised
            except BaseException:  # a failure or Ctrl-C: restarts not yet begun are dropped (running ones finish)
                for f in futures:
                    f.cancel()
                raise
    else:
        results = (train_one(r, seed) for r, seed in enumerate(seeds))  # one at a time, each logged as it ends
    for r, (seed, (fit, err)) in enumerate(zip(seeds, results)):
        h = fit.history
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
    r, fit = best
    if restarts > 1:
        log.info("kept restart %d (seed %d): the lowest imitation error", r + 1, table[r]["seed"])
    if logger is not None:
        logger.mark_kept(r)
    hist = fit.history
    hist["restarts"], hist["selected"] = table, r
    parts = {"method": spec.name, "model_hparams": fit.hparams, "state_dict": fit.state_dict, "pre": pre}
    return fit.controller, parts, hist


def fit_cache_path(s, robot, dcfg=None, spec=None) -> Path:
    """Where ``train.cache`` keeps the fit of these settings: ``<data.cache_dir>/fit-<key>.pt``.

    The key hashes everything a fit depends on: the data set's cache key, the demonstrations
    used and ``data.M``, the ``model``, ``features``, ``loss``, ``train`` (``train.threads`` included:
    another thread count can give another fit) and ``control`` settings, the
    seed, every source file the training can reach (:data:`tric.runs.provenance.FIT_ROOTS`) and
    the torch version. Evaluation settings are not part of it: sweeps that train the same model
    and score it on different scenes (Fig. 7) train once. ``spec``: :func:`tric.runs.training_data.data_spec`
    of ``s`` if the caller has it already.
    """
    from tric.runs.training_data import data_spec

    s = as_settings(s, "train")
    dcfg = dcfg if dcfg is not None else s.data
    _, _, used, data_key, _ = spec if spec is not None else data_spec(s, robot)
    raw = s.raw
    # threads stay: they can change the fit; workers do not (tric.runs.settings.restart_workers)
    train_cfg = {k: v for k, v in raw["train"].items() if k not in ("cache", "workers")}
    parts = {"data": data_key, "used": [sc.name for sc in used], "M": dcfg.M, "model": raw["model"],
             "features": raw.get("features", {}),
             "loss": raw["loss"], "train": train_cfg, "control": raw["control"], "seed": int(s.seed),
             "source": source_hash(FIT_ROOTS), "torch": torch.__version__}
    return Path(dcfg.cache_dir) / f"fit-{cache_key(parts)}.pt"


def load_fit(path: Path, robot):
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
