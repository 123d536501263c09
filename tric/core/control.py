"""The motion-rate controller core: one batched, linearised step of Eq. (8) with C_prior.

Every method (the teacher, TRIC's learned cost, the DPL policies) drives the robot through
:func:`rollout`. A method contributes weighted task terms; each step solves

    min_dq  dq' H0 dq + sum_k || sqrt(w_k) (A_k dq - r_k) ||^2 + C_prior(q + dq)

where ``A_k`` is a task Jacobian (B, m, 14), ``r_k`` the change of the task value wanted in
this step and ``w_k`` its precision. With one scalar task ``A = J = d(f o phi)/dq``,
``r = -delta_2`` and ``w = delta_1`` this is the linearisation of Eq. (8); without priors its
solution is the pseudo-inverse step of Eq. (9).

C_prior (linearised the same way, active only inside their margins):

* joint limits: for a joint closer than ``limit_margin`` (at most a quarter of its range) to a limit, a task pushing it back
  to the margin;
* collisions: for every robot-vs-scene and robot-vs-robot distance below
  ``collision_margin``, a task raising it to the margin.

Hard guarantees, independent of the weights: the step is scaled to at most ``max_step`` rad
per joint (velocity limit), the result is clamped into the joint limits, and a batched
backtracking over ``backtrack`` step fractions keeps the largest fraction whose minimum
clearance is not below zero (or, if a start is already in contact, not below its current
value). Fraction 0 is always admissible, so joint limits are never exceeded and a
collision-free start stays collision-free. When no fraction of the step is admissible (a
method pushing through a margin harder than the prior pushes back), the cycle takes the
priors' own step instead, if that is admissible (``recover``), so the robot backs off rather
than freezing in place.

Data flow of one cycle: a single :class:`tric.core.kinematics.Kinematics` result at ``q`` (FK,
joint axes, the distances and their Jacobians) is passed explicitly to the method's task
function (which returns its tasks, or a :class:`Plan` with a state for its merit), the priors,
the merit (which gets the candidates' kinematics, computed once for all step fractions) and the
safety check (which takes the chosen candidate's rows of it). Nothing is cached between calls,
so no result depends on the order of the calls.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Protocol, Sequence

import torch

from tric.core.kinematics import Clearance, Kinematics
from tric.core.progress import bar


@dataclass
class Task:
    """One weighted task term of the linearised Eq. (8).

    Attributes
    ----------
    A : (B, m, n) tensor
        Jacobian of the task variable with respect to q.
    r : (B, m) tensor
        Change of the task variable wanted in this step.
    w : (B, m) or (B, 1) tensor
        Precision (non-negative).
    """

    A: torch.Tensor
    r: torch.Tensor
    w: torch.Tensor


class ClearanceFn(Protocol):
    """Signed distances used by C_prior and the safety check (see :meth:`tric.core.world.World.clearance_fn`)."""

    def __call__(self, kin: Kinematics, index: torch.Tensor | None = None, jacobian: bool = True) -> Clearance:
        """Distances at the configurations of ``kin`` (B' rows) of scenes ``index`` (B',) (None: row i is scene i).

        ``kin`` has the joint axes where ``jacobian`` (:meth:`tric.core.robot.Robot.kinematics`).

        Returns
        -------
        Clearance
            ``d`` (B', P) signed distances (m; ``+inf`` for padded slots); ``J`` (B', P, n) ``dd/dq``
            when ``jacobian``, else None; ``kind`` (P,) :data:`SCENE`, :data:`TARGET`, :data:`SELF`
            or :data:`CONTACT` for each pair (selects its margin).
        """


class Plan(NamedTuple):
    """What a method's task function returns for one cycle: its task terms, and what its merit
    needs of this cycle (e.g. f o phi at q_t, the task targets), handed back to the merit."""

    tasks: Sequence[Task]
    state: object = None


class JointSpace:
    """A system without frames (joint limits only): :func:`rollout` for methods and clearances that
    work on ``q`` alone (``Kinematics.T`` is None).

    Parameters
    ----------
    lower, upper : (n,) tensors
    """

    def __init__(self, lower: torch.Tensor, upper: torch.Tensor):
        self.lower, self.upper = lower, upper

    def kinematics(self, q: torch.Tensor, T=None, axes: bool = True) -> Kinematics:
        return Kinematics(q)


SCENE, TARGET, SELF, CONTACT = 0, 1, 2, 3
"""Kinds of distance pairs: robot vs. table and obstacles, palm/arm vs. target, robot vs. itself,
fingers vs. target (contact allowed up to the world's pad allowance)."""


@dataclass
class ControllerConfig:
    """Numbers of the controller core (``conf/control/default.yaml``)."""

    steps: int = 200                 # control cycles in the 5 s horizon (25 ms each)
    record_every: int = 5            # 200 / 5 = 40 recorded samples, every 125 ms
    damping: float = 0.2             # H0 = damping * I: the step-length term of Eq. (8)
    max_step: float = 0.05           # rad per joint and cycle (2 rad/s velocity limit x 25 ms)
    limit_margin: float = 0.1        # rad
    limit_precision: float = 1e3
    collision_margin: float = 0.03   # m, robot vs. table and obstacles
    target_margin: float = 0.01      # m, palm and arm vs. the target (the fingers may touch it)
    self_margin: float = 0.01        # m, robot vs. itself
    contact_margin: float = 0.005    # m, fingers vs. the target (beyond the pad allowance)
    collision_precision: float = 1e4
    prior_gain: float = 0.5          # fraction of a prior violation removed per step
    backtrack: Sequence[float] = field(default_factory=lambda: (1.0, 0.5, 0.25, 0.1))
    merit_fractions: Sequence[float] = field(default_factory=lambda: (1.0, 0.5, 0.25, 0.1, 0.03, 0.01, 0.003))
    recover: bool = True             # a step cut to 0 by the safety check is replaced by the priors' own step

    @classmethod
    def from_dict(cls, d) -> "ControllerConfig":
        from tric.core.settings import checked_fields

        d = checked_fields(cls, d, "controller", tuples=("backtrack", "merit_fractions"))
        return cls(**d)


@dataclass
class Rollout:
    """Result of :func:`rollout`.

    Attributes
    ----------
    q : (B, steps + 1, n) tensor
        Every control cycle's configuration, the start included.
    min_clearance : (B, steps + 1) tensor
        Smallest signed distance (m) at each cycle.
    limit_margin : (B, steps + 1) tensor
        Smallest distance (rad) of any joint to its limit at each cycle.
    step_fraction : (B, steps) tensor
        The backtracking fraction taken at each cycle.
    safety : (B, steps) bool tensor or None
        Cycles where the hard safety layer acted: the step was clamped into the joint limits,
        or cut by the backtracking (or replaced by the priors' own step) because the full step
        would have lowered the clearance. None where a caller built a Rollout without it.
    """

    q: torch.Tensor
    min_clearance: torch.Tensor
    limit_margin: torch.Tensor
    step_fraction: torch.Tensor
    safety: torch.Tensor | None = None

    def recorded(self, every: int) -> torch.Tensor:
        """(B, steps // every + 1, n): the samples a demonstration keeps (t = 0 included)."""
        return self.q[:, ::every]

    def take(self, rows: torch.Tensor) -> "Rollout":
        """The rollouts of the batch rows ``rows`` (a long index), every field alike."""
        return Rollout(q=self.q[rows], min_clearance=self.min_clearance[rows], limit_margin=self.limit_margin[rows],
                       step_fraction=self.step_fraction[rows], safety=None if self.safety is None else self.safety[rows])


def limit_margin(q: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """(B,) smallest distance of any joint to its limits (negative if outside)."""
    return torch.minimum(q - lower, upper - q).amin(-1)


def solve_step(q: torch.Tensor, tasks: Sequence[Task], lower, upper, clearance=None, cfg=ControllerConfig()):
    """The joint step minimising the linearised Eq. (8) with C_prior.

    Parameters
    ----------
    q : (B, n) tensor
    tasks : list of Task
    lower, upper : (n,) tensors
    clearance : Clearance or tuple (d (B, P), J (B, P, n), kind (P,)) or None
    cfg : ControllerConfig

    Returns
    -------
    (B, n) tensor
    """
    dq, info = _step(q, tasks, _prior_terms(q, lower, upper, clearance, cfg), cfg)
    _check_factorised(bool(info.any()))
    return dq


def _check_factorised(not_factorised: bool) -> None:
    """One clear error where the step's normal equations could not be factorised (any nonzero ``info`` of
    ``cholesky_ex``)."""
    if not_factorised:  # H is damping * I + PSD terms: only non-finite input gets here
        raise FloatingPointError("controller step: the normal equations are not positive definite (non-finite task?)")


def _step(q: torch.Tensor, tasks: Sequence[Task], pr: "_PriorTerms", cfg: ControllerConfig):
    """:func:`solve_step` from the prior terms :func:`_prior_terms` at ``q``: the step (B, n) and
    ``cholesky_ex``'s ``info`` (B,), nonzero where ``H`` is not positive definite (checked by the caller)."""
    B, n = q.shape
    H = torch.diag_embed(q.new_full((B, n), cfg.damping))  # H0 = damping * I
    g = None
    for t in tasks:
        Aw = t.A * t.w.expand_as(t.r).unsqueeze(-1)
        AwT = Aw.transpose(1, 2)
        H = H + torch.bmm(AwT, t.A)
        gt = torch.bmm(AwT, t.r.unsqueeze(-1)).squeeze(-1)
        g = gt if g is None else g + gt
    # joint limits: diagonal tasks pushing joints back inside the margin (H is a fresh tensor here)
    H.diagonal(dim1=1, dim2=2).add_(cfg.limit_precision * pr.active)
    gl = cfg.limit_precision * cfg.prior_gain * pr.limit_gap
    g = gl if g is None else g + gl
    if pr.Jd is not None:
        JwT = (pr.Jd * pr.w.unsqueeze(-1)).transpose(1, 2)
        H = H + torch.bmm(JwT, pr.Jd)
        g = g + torch.bmm(JwT, (cfg.prior_gain * pr.gap).unsqueeze(-1)).squeeze(-1)
    L, info = torch.linalg.cholesky_ex(H)
    dq = torch.cholesky_solve(g.unsqueeze(-1), L).squeeze(-1)
    scale = (dq.abs().amax(-1, keepdim=True) / cfg.max_step).clamp_min(1.0)
    return dq / scale, info


class _PriorTerms(NamedTuple):
    """C_prior's linearised terms at ``q``: the joint-limit rows (diagonal) and the collision rows."""

    active: torch.Tensor       # (B, n) 1 where a joint is inside its limit margin
    limit_gap: torch.Tensor    # (B, n) distance into the margin (+ lower side, - upper side)
    Jd: torch.Tensor | None    # (B, P, n) distance Jacobians (None without clearance)
    w: torch.Tensor | None     # (B, P) collision precision where a pair is inside its margin, else 0
    gap: torch.Tensor | None   # (B, P) distance into the margin


def _prior_terms(q, lower, upper, clearance, cfg: ControllerConfig, margin=None) -> _PriorTerms:
    """The terms at ``q``; ``margin`` is :func:`margins` of the clearance's kinds if the caller has it."""
    m = (0.25 * (upper - lower)).clamp_max(cfg.limit_margin)  # a short range (a gripper's metres) keeps its middle free
    lo_gap = torch.relu(m - (q - lower))
    hi_gap = torch.relu(m - (upper - q))
    active = ((lo_gap > 0) | (hi_gap > 0)).to(q.dtype)
    if clearance is None:
        return _PriorTerms(active, lo_gap - hi_gap, None, None, None)
    d, Jd, kind = clearance
    gap = torch.relu((margins(kind, cfg, d) if margin is None else margin) - d)
    return _PriorTerms(active, lo_gap - hi_gap, Jd, cfg.collision_precision * (gap > 0).to(q.dtype), gap)


def prior_model(fr: torch.Tensor, dq: torch.Tensor, q: torch.Tensor, lower, upper, clearance, cfg: ControllerConfig):
    """(A, B) the C_prior terms of :func:`solve_step`'s quadratic model at step fractions ``fr`` (A,).

    Added to a method's merit, so the fraction search weighs the priors' requests as the step
    did: without them a step that leaves a margin (raising the method's own cost) would be cut
    to 0 and the robot would stay stuck inside the margin.
    """
    return _prior_cost(fr, dq, _prior_terms(q, lower, upper, clearance, cfg), cfg)


def _prior_cost(fr: torch.Tensor, dq: torch.Tensor, pr: _PriorTerms, cfg: ControllerConfig) -> torch.Tensor:
    """:func:`prior_model` from the prior terms :func:`_prior_terms` at ``q``."""
    r = fr.view(-1, 1, 1) * dq.unsqueeze(0) - cfg.prior_gain * pr.limit_gap.unsqueeze(0)
    cost = cfg.limit_precision * (pr.active.unsqueeze(0) * r * r).sum(-1)
    if pr.Jd is not None:
        Jdq = torch.bmm(pr.Jd, dq.unsqueeze(-1)).squeeze(-1)  # (B, P)
        rc = fr.view(-1, 1, 1) * Jdq.unsqueeze(0) - cfg.prior_gain * pr.gap.unsqueeze(0)
        cost = cost + (pr.w.unsqueeze(0) * rc * rc).sum(-1)
    return cost


def margins(kind: torch.Tensor, cfg: ControllerConfig, like: torch.Tensor) -> torch.Tensor:
    """(P,) the margin of each distance pair from its kind."""
    m = torch.tensor([cfg.collision_margin, cfg.target_margin, cfg.self_margin, cfg.contact_margin],
                     dtype=like.dtype, device=like.device)
    return m[kind]


def rollout(tasks_fn: Callable, q0: torch.Tensor, robot, clearance: ClearanceFn | None = None,
            cfg: ControllerConfig = ControllerConfig(), merit: Callable | None = None, trace: bool = False) -> Rollout:
    """Run the controller for ``cfg.steps`` cycles on a batch of scenes.

    Each cycle starts from one :class:`tric.core.kinematics.Kinematics` result at ``q`` (FK, joint
    axes and the distances with their Jacobians), which the method's tasks, its merit and the
    priors share: task terms, the step of :func:`solve_step`, then the safety check. With a
    merit, the FK of the candidate step fractions is computed once and handed to the merit; the
    candidate the cycle takes keeps its rows, so the safety check's distances and the next
    cycle's tasks compute no FK of their own. The full (or merit-chosen) step is tried first; only
    the scenes where it would bring the clearance below zero (or below its current value, if
    already in contact) try the smaller fractions of ``cfg.backtrack``, then 0.

    Parameters
    ----------
    tasks_fn : callable ``(kin: Kinematics, step) -> list[Task] | Plan``
        The method: the teacher's task set, the learned cost's Eq. (8) term, a policy's step.
    q0 : (B, n) tensor
        Start configurations (the home posture, repeated).
    robot : Robot or JointSpace
        The joint limits and ``kinematics(q, T=None, axes=True)`` (:meth:`tric.core.robot.Robot.kinematics`).
    clearance : ClearanceFn or None
        Bound to the batch of scenes.
    cfg : ControllerConfig
    merit : callable ``(cand: Kinematics, kin: Kinematics, state) -> (A, B)`` or None
        The method's own objective (e.g. Eq. (8) evaluated exactly, not linearised) at the
        candidates ``cand`` (A * B rows, fraction-major: row ``a * B + b`` is fraction a of scene
        b; ``cand.q.view(A, B, n)``; no joint axes), given the cycle's kinematics ``kin`` and the
        ``state`` of the cycle's :class:`Plan` (None for a plain task list). When given, each
        cycle first takes the step fraction among ``cfg.merit_fractions`` and 0 with the lowest
        merit plus :func:`prior_model` (the priors' part of the step's quadratic model), then
        applies the safety check to it.
    trace : bool
        Run each cycle up to the safety check as a TorchScript trace recorded on the first cycle
        (:mod:`tric.core.cycle_trace`): the same ATen kernels on the same tensors, so the same
        numbers, with far less Python per cycle. For methods whose tasks and merit do not branch
        on tensor values or on ``step`` (a method says so with ``traceable = True``;
        :func:`tric.runs.evaluation.run_method` passes it). The trace is checked against the
        eager cycle it was recorded from, and the rollout runs eagerly if they differ, if
        recording fails, for rollouts shorter than ``tric.core.cycle_trace.MIN_STEPS`` cycles, or
        with ``TRIC_TRACE=0``.

    Returns
    -------
    Rollout
    """
    qs, dmins, lms, fracs, acted = _cycles(tasks_fn, q0, robot, clearance, cfg, merit, trace)
    # stacked outside inference mode: the caller gets ordinary tensors (usable with autograd, writable)
    return Rollout(torch.stack(qs, 1), torch.stack(dmins, 1), torch.stack(lms, 1), torch.stack(fracs, 1),
                   torch.stack(acted, 1))


class CycleChecks(NamedTuple):
    """What the safety layer reads of a cycle, computed with the cycle (so a traced cycle replays it too).

    All from the cycle's kinematics ``kin`` at ``q``, the step ``dq`` and the candidate ``new`` at
    ``clamp(q + dq)``; one ``flags.tolist()`` per cycle reads both branch conditions at once.
    """

    flags: torch.Tensor      # (2,) bool: any scene's candidate below its clearance floor; any step not factorised
    d_new: torch.Tensor      # (B,) the candidate's minimum clearance (+inf without a clearance)
    bad: torch.Tensor        # (B,) bool: below the floor min(minimum clearance at q, 0) (backtracked)
    clamped: torch.Tensor    # (B,) bool: the clamp into the limits acts on q + dq, or bad
    margin: torch.Tensor     # (B,) limit_margin of the candidate


class _CycleConsts(NamedTuple):
    """What every cycle of one rollout shares: the method, the batch's limits and margins."""

    tasks_fn: Callable
    robot: object
    clearance: ClearanceFn | None
    cfg: ControllerConfig
    merit: Callable | None
    lower: torch.Tensor
    upper: torch.Tensor
    margin: torch.Tensor | None   # (P,) the pairs' margins (fixed for a scene batch)
    fr: torch.Tensor              # (A,) the merit's step fractions, 0 last
    rows: torch.Tensor            # (B,) 0 .. B-1


def _advance(kin: Kinematics, step: int, c: _CycleConsts):
    """A cycle up to the safety check: the method's tasks at ``kin``, the step, the merit's
    fraction, and the candidate's kinematics with its distances.

    Returns ``(dq, checks, new)``: the step taken (B, n) before the clamp, the :class:`CycleChecks`
    of the safety layer (from ``cholesky_ex``'s ``info`` and the clearances) and the
    :class:`Kinematics` of ``clamp(q + dq)`` (with its clearance when the rollout has one). Nothing
    here branches on tensor values, so :mod:`tric.core.cycle_trace` can record it once per rollout.
    """
    q = kin.q
    B, n = q.shape
    plan = c.tasks_fn(kin, step)
    tasks, state = (plan.tasks, plan.state) if isinstance(plan, Plan) else (plan, None)
    # the prior terms, shared by the step and the priors' part of the merit
    pr = _prior_terms(q, c.lower, c.upper, kin.clearance, c.cfg, c.margin)
    dq, info = _step(q, tasks, pr, c.cfg)
    robot = c.robot
    if c.merit is not None:
        fr = c.fr
        trial = torch.clamp(q.unsqueeze(0) + fr.view(-1, 1, 1) * dq.unsqueeze(0), c.lower, c.upper)
        cand_all = robot.kinematics(trial.reshape(-1, n), axes=False)
        best = (c.merit(cand_all, kin, state) + _prior_cost(fr, dq, pr, c.cfg)).argmin(0)
        dq = dq * fr.index_select(0, best).unsqueeze(-1)
        # clamp(q + dq): the chosen candidates themselves, with the FK the merit had
        pick = best * B + c.rows
        cq = cand_all.q.index_select(0, pick)
        new = robot.kinematics(cq, None if cand_all.T is None else cand_all.T.index_select(1, pick))
    else:
        new = robot.kinematics(torch.clamp(q + dq, c.lower, c.upper))
    if c.clearance is not None:
        new = new.with_clearance(c.clearance(new, None, True))
    return dq, _checks(kin, dq, info, new, c), new


def _checks(kin: Kinematics, dq: torch.Tensor, info: torch.Tensor, new: Kinematics, c: _CycleConsts) -> CycleChecks:
    """:class:`CycleChecks` of a cycle. The floor is the minimum clearance at ``q``, which is the
    rollout's current minimum clearance: each cycle's kinematics carry the distances it was admitted with."""
    raw = kin.q + dq
    clamped = ((raw < c.lower) | (raw > c.upper)).any(-1)  # the safety layer's clamp acts on these rows
    if c.clearance is None:
        d_new = torch.full_like(clamped, float("inf"), dtype=dq.dtype)
        bad = torch.zeros_like(clamped)
    else:
        floor = kin.clearance.d.amin(-1).clamp(max=0.0)
        d_new = new.clearance.d.amin(-1)
        bad = d_new < floor
        clamped = clamped | bad  # cut by the backtracking or replaced by the priors' step
    flags = torch.stack([bad.any(), info.ne(0).any()])
    return CycleChecks(flags, d_new, bad, clamped, limit_margin(new.q, c.lower, c.upper))


@torch.inference_mode()  # no autograd bookkeeping on the cycle's ~1,400 operator calls (nothing here needs autograd)
def _cycles(tasks_fn, q0, robot, clearance, cfg: ControllerConfig, merit, trace: bool = False):
    """:func:`rollout`'s loop: the per-cycle lists of configurations, minimum clearances, limit
    margins, step fractions and safety flags (inference tensors: :func:`rollout` stacks them)."""
    from tric.core.cycle_trace import TraceMismatch, traced_advance  # looked up per rollout

    kin, d_now, consts, alphas = _start(tasks_fn, q0, robot, clearance, cfg, merit)
    advance = traced_advance(_advance, kin, consts) if trace else None
    if advance is not None:
        try:
            return _loop(kin, d_now, advance, consts, alphas)
        except TraceMismatch as exc:  # a replayed cycle differed from the eager one: the whole rollout again, eagerly
            warnings.warn(f"{exc}; running the rollout again with the eager cycle", RuntimeWarning)
    return _loop(kin, d_now, None, consts, alphas)


def _start(tasks_fn, q0, robot, clearance, cfg: ControllerConfig, merit):
    """A rollout's start: the kinematics at ``q0`` (with its distances), their minimum clearance,
    the :class:`_CycleConsts` and the backtracking's fractions below 1."""
    lower, upper = robot.lower.to(q0), robot.upper.to(q0)
    q = q0.clone()
    B = q.shape[0]
    rows = torch.arange(B, device=q.device)
    inf = torch.full((B,), float("inf"), dtype=q.dtype, device=q.device)
    kin = robot.kinematics(q)
    if clearance is not None:
        kin = kin.with_clearance(clearance(kin, None, True))
    d_now = kin.clearance.d.amin(-1) if clearance is not None else inf
    margin = margins(kin.clearance.kind, cfg, q) if clearance is not None else None  # fixed for a scene batch
    alphas = [a for a in cfg.backtrack if 0.0 < a < 1.0]
    fr = torch.tensor(tuple(cfg.merit_fractions) + (0.0,), dtype=q.dtype, device=q.device)
    return kin, d_now, _CycleConsts(tasks_fn, robot, clearance, cfg, merit, lower, upper, margin, fr, rows), alphas


def _loop(kin: Kinematics, d_now: torch.Tensor, advance, c: _CycleConsts, alphas):
    """The cycles of :func:`_cycles` from the start kinematics ``kin`` (with its minimum clearance
    ``d_now``), through ``advance(kin, step)`` (a traced cycle) or, if None, :func:`_advance`."""
    q, lower, upper, rows, robot, clearance, cfg = kin.q, c.lower, c.upper, c.rows, c.robot, c.clearance, c.cfg
    B = q.shape[0]
    ones = torch.ones(B, dtype=q.dtype, device=q.device)  # the step fraction where the full step is admissible
    qs, dmins, lms, fracs, acted = [q], [d_now], [limit_margin(q, lower, upper)], [], []
    cycles = bar(cfg.steps, f"rollout ({B} scenes)")
    try:
        for step in range(cfg.steps):
            cycles.update()
            dq, ck, new = _advance(kin, step, c) if advance is None else advance(kin, step)
            any_bad, not_factorised = ck.flags.tolist()  # the cycle's one synchronisation
            _check_factorised(not_factorised)
            clamped, margin = ck.clamped, ck.margin
            frac = ones
            if clearance is not None:
                d_new, bad = ck.d_new, ck.bad
                if any_bad:
                    floor = d_now.clamp(max=0.0)
                    idx = rows[bad]
                    q_fix, f_fix = _backtrack(q[idx], dq[idx], idx, floor[idx], alphas, clearance, lower, upper, robot)
                    stuck = f_fix == 0
                    if cfg.recover and bool(stuck.any()):
                        # no fraction of the method's step is admissible: take the priors' own step
                        # (out of the margins that the method's step pushed through), if that is
                        j = idx[stuck]
                        cl = kin.clearance
                        dq_p = solve_step(q[j], [], lower, upper, (cl.d[j], cl.J[j], cl.kind), cfg)
                        q_rec, _ = _backtrack(q[j], dq_p, j, floor[j], [1.0] + alphas, clearance, lower, upper, robot)
                        q_fix = q_fix.clone()
                        q_fix[stuck] = q_rec
                    frac = frac.clone()
                    frac[idx] = f_fix
                    fix = robot.kinematics(q_fix)
                    new = new.replace_rows(idx, fix.with_clearance(clearance(fix, idx, True)))
                    d_new = new.clearance.d.amin(-1)
                    margin = limit_margin(new.q, lower, upper)
                d_now = d_new
            kin, q = new, new.q
            qs.append(q)
            dmins.append(d_now)
            lms.append(margin)
            fracs.append(frac)
            acted.append(clamped)
    finally:
        cycles.close()
    return qs, dmins, lms, fracs, acted


def _backtrack(q, dq, idx, floor, alphas, clearance, lower, upper, robot):
    """Largest admissible fraction among ``alphas`` (else 0) for the rows ``idx``."""
    n_b = q.shape[0]
    alphas = sorted(alphas, reverse=True)  # the first admissible is the largest
    if not alphas:
        return q, torch.zeros(n_b, dtype=q.dtype, device=q.device)
    a = torch.tensor(alphas, dtype=q.dtype, device=q.device)
    A = a.numel()
    cand = torch.clamp(q.unsqueeze(0) + a.view(A, 1, 1) * dq.unsqueeze(0), lower, upper)  # (A, b, n)
    d = Clearance(*clearance(robot.kinematics(cand.reshape(A * n_b, -1), axes=False), idx.repeat(A), False)).d
    ok = d.min(-1).values.reshape(A, n_b) >= floor.unsqueeze(0)
    first = ok.to(torch.int64).argmax(0)
    take = ok.any(0)
    r = torch.arange(n_b, device=q.device)
    q_new = torch.where(take.unsqueeze(-1), cand[first, r], q)
    return q_new, torch.where(take, a[first], torch.zeros_like(a[first]))
