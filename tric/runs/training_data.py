"""The training data set of a run: the teacher's demonstrations (or a user's file), their noisy
samples and features (:func:`tric.runs.dataset.build_dataset`), cached under a key derived from
everything they depend on (:func:`data_spec`)."""

from __future__ import annotations

import dataclasses
import hashlib
import time
from pathlib import Path

import torch

import tric
from tric.core.control import ControllerConfig
from tric.runs.dataset import build_dataset, cached, load_demonstrations
from tric.runs.evaluation import evaluate as run_evaluation
from tric.runs.provenance import DATASET_ROOTS, source_hash
from tric.runs.scenesets import training_scenes
from tric.runs.settings import as_settings
from tric.runs.setup import log


def teacher_demonstrations(robot, world, scenes, tcfg, ctrl: ControllerConfig):
    """The teacher's demonstrations, recorded every ``ctrl.record_every`` cycles.

    Returns
    -------
    q : (N, T+1, 14) tensor, lengths : (N,) long tensor, results : dict (the teacher's scores)
    """
    from tric.methods import registry

    res, ro, _ = run_evaluation(registry.get("teacher").build(robot, tcfg), scenes, world, ctrl)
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


def data_spec(s, robot):
    """What makes the data set of settings ``s``: ``(dcfg, scenes, used, key, demonstrations)``.

    ``key`` is the JSON-able dict the cache key is hashed from; ``demonstrations`` is ``(q,
    lengths)`` of a ``data.demonstrations`` file, else None (the teacher demonstrates).
    """
    s = as_settings(s, "train")
    dcfg, raw = s.data, s.raw
    demos = None
    if dcfg.demonstrations:
        q, lengths, scenes = load_demonstrations(dcfg.demonstrations, robot)
        from tric.core.scenes import check_scenes_for_robot

        check_scenes_for_robot(scenes, robot, f"{dcfg.demonstrations}[scenes]")
        used = dcfg.split(scenes[: dcfg.N] if dcfg.N < len(scenes) else scenes)[0]
        key = {"demonstrations": hashlib.sha256(Path(dcfg.demonstrations).read_bytes()).hexdigest()}
        demos = (q, lengths)
    else:
        scenes, used = training_scenes(s, dcfg)
        used = dcfg.split(used)[0]  # data.holdout: the left-out demonstrations are never trained on
        key = {"scenes": [sc.to_dict() for sc in scenes], "teacher": raw["teacher"],
               "control": {**raw["control"], "steps": demo_control(s).steps}}
    key.update(robot=robot.fingerprint, M_build=dcfg.M_build, sigma=dcfg.sigma, seed=dcfg.seed, single_joint=dcfg.single_joint,
               source=source_hash(DATASET_ROOTS), version=tric.__version__)
    if dcfg.fingers_only > 0 and dcfg.fingers_steps > 0:  # only when on: the paper's data sets keep their keys
        key.update(fingers_only=dcfg.fingers_only, fingers_steps=dcfg.fingers_steps)
    return dcfg, scenes, used, key, demos


def demo_control(s) -> ControllerConfig:
    """The controller settings the teacher's demonstrations are made with: ``control`` with
    ``data.demo_steps`` cycles when set (a longer evaluation horizon keeps the demonstrations)."""
    ctrl = s.control
    return ctrl if s.data.demo_steps is None else dataclasses.replace(ctrl, steps=s.data.demo_steps)


def dataset(s, robot, world, progress=True, spec=None):
    """The training data set (cached) for ``scene`` / ``data.demonstrations``, all scenes of the set.

    ``s``: :class:`tric.runs.settings.RunSettings` (or a raw train config); ``spec``: its
    :func:`data_spec` if the caller has it already.

    Returns
    -------
    ds : DemoSet (all demonstrations of the set), subset : list of int (the ``data.N`` used), dcfg : DataConfig
    """
    s = as_settings(s, "train")
    dcfg, scenes, used, key, demos = spec if spec is not None else data_spec(s, robot)
    ctrl = demo_control(s)

    def build():
        if demos is not None:
            q, lengths = demos
        else:
            log.info("building the data set: teacher demonstrations on %d scenes (%d control cycles), then %d noisy "
                     "samples per step", len(scenes), ctrl.steps, dcfg.M_build)
            q, lengths, _ = teacher_demonstrations(robot, world, scenes, s.teacher, ctrl)
        return build_dataset(robot, scenes, q, lengths, valid_sample_fn(robot, world, scenes), dcfg, progress)

    t0 = time.perf_counter()
    ds = cached(key, dcfg.cache_dir, build, progress)
    log.info("data set: %d demonstrations, %d noisy samples per step (%.1f s; cache %s)", ds.N, ds.q_noise.shape[2],
             time.perf_counter() - t0, dcfg.cache_dir)
    names = [sc.name for sc in scenes]
    return ds, [names.index(sc.name) for sc in used], dcfg
