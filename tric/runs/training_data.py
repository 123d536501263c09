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
from tric.runs.dataset import build_dataset, cached, draw_noisy_samples, hand_joints, load_demonstrations
from tric.runs.evaluation import evaluate as run_evaluation, run_method
from tric.runs.provenance import DATASET_ROOTS, source_hash
from tric.runs.scenesets import training_scenes
from tric.runs.settings import as_settings
from tric.runs.setup import log


def teacher_demonstrations(robot, world, scenes, tcfg, ctrl: ControllerConfig, home=None, scored: bool = True):
    """The teacher's demonstrations, recorded every ``ctrl.record_every`` cycles.

    ``home``: start postures, (dof,) or one per scene (default: the robot's home posture). ``scored``: score
    the motions too (:func:`tric.runs.evaluation.evaluate`: the grasp metric, the epsilon quality, the penetration
    of every cycle); a data set's build needs only the motions, which are the same either way.

    Returns
    -------
    q : (N, T+1, 14) tensor, lengths : (N,) long tensor, results : dict (the teacher's scores; None unless ``scored``)
    """
    from tric.methods import registry

    teacher = registry.get("teacher").build(robot, tcfg)
    if scored:
        res, ro, _ = run_evaluation(teacher, scenes, world, ctrl, home=home)
    else:
        res, (ro, _) = None, run_method(teacher, scenes, world, ctrl, home=home)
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


def start_postures(robot, world, scenes, dcfg) -> tuple[torch.Tensor, torch.Tensor]:
    """``data.starts`` start postures per scene for extra demonstrations (an extension beyond the paper).

    Each is the home posture with the arm's joints (those that move the palm) perturbed by
    N(0, ``data.start_sigma``^2), redrawn until within the joint limits and collision-free in its
    scene; the hand keeps its home pre-shape. Drawn from their own generator, seeded by
    ``data.seed``, so the noisy samples of Eq. (12) are drawn as without extra starts.

    Returns
    -------
    owner : (S,) long tensor, the scene of each start (scene-major); q0 : (S, dof) float64 tensor
    """
    from tric.methods.teacher.controller import home_posture

    home = home_posture(torch.float64, robot=robot)
    gen = torch.Generator().manual_seed(int(derived_seed(dcfg.seed, "starts")))
    q0 = perturbed_homes(robot, world, scenes, home, dcfg.starts, dcfg.start_sigma, gen, dcfg.max_rounds)
    owner = torch.arange(len(scenes)).repeat_interleave(dcfg.starts)
    return owner, q0.reshape(-1, home.numel())


def perturbed_homes(robot, world, scenes, home: torch.Tensor, count: int, sigma: float, generator: torch.Generator,
                    max_rounds: int = 200) -> torch.Tensor:
    """(N, count, dof) float64: per scene, ``count`` draws of ``home`` with the arm's joints (those that move the palm)
    perturbed by N(0, ``sigma``^2), redrawn until within the limits and collision-free in the scene; the hand keeps
    its pre-shape. :func:`start_postures` (``data.starts``) and ``planner=starts`` (:mod:`tric.runs.multistart`)."""
    s = float(sigma) * (~hand_joints(robot)).to(torch.float64)
    return draw_noisy_samples(home.to(torch.float64).expand(len(scenes), -1), int(count), s, generator,
                              valid_sample_fn(robot, world, scenes), int(max_rounds))


def derived_seed(seed: int, purpose: str) -> int:
    """A 63-bit generator seed derived from ``seed`` and ``purpose`` (independent streams per purpose)."""
    return int(hashlib.sha256(f"{int(seed)}:{purpose}".encode()).hexdigest()[:15], 16)


START_MARK = "/start"   # an extra demonstration's scene is its scene renamed <name>/start<k> (names are unique)


def start_name(scene: str, k: int) -> str:
    return f"{scene}{START_MARK}{k}"


def parse_start_name(name: str) -> tuple[str, int | None]:
    """``(scene, k)`` of an extra demonstration's name (:func:`start_name`); ``(name, None)`` for any other."""
    scene, mark, k = name.rpartition(START_MARK)
    return (scene, int(k)) if mark and k.isdigit() else (name, None)


def extra_demonstrations(robot, world, scenes, tcfg, ctrl: ControllerConfig, dcfg):
    """The teacher from :func:`start_postures`: ``(q, lengths, owner, k)`` of the demonstrations it grasps
    (geometric success; the others are dropped and counted in the log); ``k`` is each one's start index
    within its scene."""
    owner, q0 = start_postures(robot, world, scenes, dcfg)
    index = torch.arange(dcfg.starts).repeat(len(scenes))
    q, lengths, res = teacher_demonstrations(robot, world, [scenes[i] for i in owner.tolist()], tcfg, ctrl, home=q0)
    keep = torch.tensor([r["success"] for r in res["scenes"]], dtype=torch.bool)
    log.info("data.starts: the teacher grasps %d of %d extra starts (sigma %.2f rad); the others are dropped",
             int(keep.sum()), keep.numel(), dcfg.start_sigma)
    return q[keep], lengths[keep], owner[keep], index[keep]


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
    if dcfg.starts:
        key.update(starts=dcfg.starts, start_sigma=dcfg.start_sigma, max_rounds=dcfg.max_rounds)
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
    ds : DemoSet (all demonstrations of the set: one per scene, then ``data.starts``' extra ones),
    subset : list of int (the demonstrations of the ``data.N`` scenes used), dcfg : DataConfig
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
            q, lengths, _ = teacher_demonstrations(robot, world, scenes, s.teacher, ctrl, scored=False)
        demo_scenes = scenes
        if dcfg.starts:
            qx, lx, owner, index = extra_demonstrations(robot, world, scenes, s.teacher, ctrl, dcfg)
            q, lengths = torch.cat([q, qx]), torch.cat([lengths, lx])
            demo_scenes = scenes + [dataclasses.replace(scenes[i], name=start_name(scenes[i].name, k))
                                    for i, k in zip(owner.tolist(), index.tolist())]
        return build_dataset(robot, demo_scenes, q, lengths, valid_sample_fn(robot, world, demo_scenes), dcfg,
                             progress)

    t0 = time.perf_counter()
    ds = cached(key, dcfg.cache_dir, build, progress)
    log.info("data set: %d demonstrations, %d noisy samples per step (%.1f s; cache %s)", ds.N, ds.q_noise.shape[2],
             time.perf_counter() - t0, dcfg.cache_dir)
    names = [sc.name for sc in scenes]
    used_names = {sc.name for sc in used}
    extra = [i for i in range(len(scenes), ds.N) if parse_start_name(ds.scenes[i]["name"])[0] in used_names]  # data.starts
    return ds, [names.index(sc.name) for sc in used] + extra, dcfg
