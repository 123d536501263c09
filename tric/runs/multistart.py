"""``planner=starts``: several descents of the method's cost per scene, the lowest end kept (beyond the paper).

The paper's controller descends f o phi once, from the home posture (Eqs. 8-10), and so ends in the basin of f
that the descent from home falls into. Where the cost has its minimum in another basin (session 16's and 17's
diagnosis of the lying cylinders: f is lower at the teacher's grasp from above, the descent from home stops in the
side grasp's basin, results/discussion/cylinder_obstacle.md), one descent cannot retrieve it. The paper points at
the remedy, "the costs f might be used in a global planner to avoid local minima" (Sec. 4.2); this is the smallest
such planner, local where ``planner=ompl`` (:mod:`tric.runs.planning`) is global:

1. **Candidates.** Per scene, ``planner.starts`` start postures: the home posture itself (candidate 0, the paper's
   descent) and ``starts - 1`` draws of it with the arm's joints (those that move the palm,
   :func:`tric.runs.dataset.hand_joints`) perturbed by N(0, ``planner.start_sigma``^2), redrawn until within the
   limits and collision-free in the scene (:func:`tric.runs.training_data.perturbed_homes`, as ``data.starts``
   draws its starts), from a generator seeded by ``planner.seed``. The hand keeps its pre-shape.
2. **Execution, from home.** The robot starts at home in every candidate. It tracks the straight joint-space line
   to its start at ``planner.track_speed`` rad per cycle, holds it ``planner.settle`` cycles (the tracking of
   :class:`tric.runs.planning.PlannedMethod`; C_prior and the safety check stay on), then the method's own
   controller runs ``control.steps`` cycles, as it does without a planner. Candidate 0 runs the method from the
   first cycle. All candidates of all scenes are one batched rollout.
3. **Selection.** The candidate whose final posture has the lowest cost of the method is kept
   (:func:`tric.runs.planning.method_cost`: f o phi for a learned cost, the task objective for the teacher). Only the
   method's own cost chooses: the grasp metric and the physics judge score the kept motion afterwards, as for every
   method.

A result with ``planner=starts`` is an extension beyond the paper and is labelled so wherever it is reported.
"""

from __future__ import annotations

import dataclasses
import time

import torch

from tric.core.control import ControllerConfig, rollout
from tric.core.scenes import batch
from tric.methods.base import method_control


def start_candidates(robot, world, scenes, cfg, home: torch.Tensor) -> torch.Tensor:
    """(S, N, dof) start postures: ``[0]`` the home posture, ``[1:]`` its valid draws (module docstring, step 1)."""
    from tric.runs.training_data import perturbed_homes

    N, S = len(scenes), int(cfg.starts)
    q_home = home.to(torch.float64).expand(N, -1)
    if S == 1:
        return q_home.unsqueeze(0).clone()
    draws = perturbed_homes(robot, world, scenes, home, S - 1, cfg.start_sigma, torch.Generator().manual_seed(int(cfg.seed)))
    return torch.cat([q_home.unsqueeze(0), draws.transpose(0, 1)])


def _tracking(starts: torch.Tensor, speed: float, settle: int) -> tuple[torch.Tensor, torch.Tensor]:
    """References (S * N, R, dof) of the straight lines home -> start and the switch cycle of each candidate."""
    S, N, n = starts.shape
    home = starts[0]  # (N, n)
    span = (starts - home).abs().amax(-1)  # (S, N): the largest joint change of each line
    cycles = torch.ceil(span / speed).long()  # (S, N), 0 for candidate 0
    R = int(cycles.max()) + 1
    frac = (torch.arange(R, dtype=starts.dtype).view(1, 1, R) / cycles.clamp(min=1).unsqueeze(-1)).clamp(max=1.0)
    refs = home.view(1, N, 1, n) + frac.unsqueeze(-1) * (starts - home).unsqueeze(2)  # (S, N, R, n)
    switch = torch.where(cycles > 0, cycles + int(settle), torch.zeros_like(cycles))
    return refs.reshape(S * N, R, n), switch.reshape(S * N)


def run_multistart(method, scenes, world, ctrl: ControllerConfig, cfg, dtype=torch.float64, home=None):
    """Every candidate of every scene in one rollout, then the lowest-cost end per scene (module docstring).

    Returns
    -------
    Rollout (the kept candidates, one per scene), SceneBatch, dict of per-scene tensors: ``kept`` (N,) long,
    ``costs`` (S, N) the method's cost at each candidate's end
    """
    from tric.methods.teacher.controller import home_posture
    from tric.runs.planning import PlannedMethod, ended, method_cost

    ctrl = method_control(method, ctrl)  # the method's own settings (a learned controller's finger prior)
    q_home = home_posture(dtype, robot=world.robot) if home is None else home.to(dtype)
    starts = start_candidates(world.robot, world, scenes, cfg, q_home).to(dtype)
    S, N, n = starts.shape
    refs, switch = _tracking(starts, float(cfg.track_speed), int(cfg.settle))
    all_scenes = list(scenes) * S  # candidate-major: batch row k * N + i is candidate k of scene i
    sb_all = batch(all_scenes, dtype=dtype)
    pm = PlannedMethod(method, refs, switch, cfg, ctrl.damping)
    steps = int(switch.max()) + int(ctrl.steps)
    ro = rollout(pm.tasks_for(sb_all, world), starts[0].repeat(S, 1), world.robot, world.clearance_fn(sb_all),
                 dataclasses.replace(ctrl, steps=steps), pm.merit_for(sb_all, world))
    ro = ended(ro, switch + int(ctrl.steps))  # every candidate runs the method for control.steps cycles
    with torch.no_grad():
        costs = method_cost(method, sb_all, world)(ro.q[:, -1]).view(S, N)
    kept = costs.argmin(0)  # (N,)
    keep = ro.take(kept * N + torch.arange(N))
    return keep, batch(list(scenes), dtype=dtype), {"kept": kept, "costs": costs}


def evaluate_multistart(method, scenes, world, ctrl: ControllerConfig, cfg, physics=None,
                        success_criterion: str = "geometric", on_labels=None):
    """:func:`tric.runs.evaluation.evaluate` through :func:`run_multistart`: the same scores, plus ``starts`` per
    scene (the kept candidate, 0 being the descent from home, and every candidate's final cost); ``on_labels(ro,
    sb, rows)`` as there."""
    from tric.runs.evaluation import score, summarize

    t0 = time.perf_counter()
    ro, sb, info = run_multistart(method, scenes, world, ctrl, cfg)
    rows = score(ro, sb, world, physics, success_criterion,
                 None if on_labels is None else (lambda labels: on_labels(ro, sb, labels)))
    kept, costs = info["kept"].tolist(), info["costs"].T.tolist()
    for r, k, c in zip(rows, kept, costs):
        r["starts"] = {"kept": int(k), "costs": [float(v) for v in c]}
    summary = summarize(getattr(method, "name", "method"), rows)
    summary["planner"] = {"name": "starts", "starts": int(cfg.starts), "start_sigma": float(cfg.start_sigma),
                          "seed": int(cfg.seed), "kept_other_than_home": sum(k > 0 for k in kept),
                          "seconds": time.perf_counter() - t0}
    return {"summary": summary, "scenes": rows}, ro, sb
