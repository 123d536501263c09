"""A global planner around a grasp cost: goal postures by batched descent, an OMPL path, then closing.

The paper's obstacle experiment ends (Sec. 4.2): "In more complex cluttered scenes the costs f
might be used in a global planner to avoid local minima." This module is that planner:

1. **Goal postures** (:func:`goal_postures`). A pool of random joint configurations (the arm's
   joints uniform within their limits, the hand at its home pre-shape) is screened for
   collisions (one batched clearance call) and ranked by the method's cost; from the
   ``starts`` best, the method's own controller (:func:`tric.core.control.rollout`: the linearised
   Eq. (8), i.e. descent of f o phi with C_prior, and the core's safety check) runs on all of
   them at once, as one batch of copies of the scene. The final postures are ranked by the
   cost again (f o phi for TRIC, Eq. (19); the teacher's task objective for the teacher) and the
   lowest-cost ones kept. The descent's own trajectory gives each goal a **pre-grasp** posture
   short of it: the last cycle at which the palm centre is still ``pre_distance`` from the
   target surface, one per distance of ``pre_distance`` (nearest first: a pre-grasp further out
   lies in a wider part of a compartment and is easier to reach). From there the method's
   controller reproduces the rest of the descent, so the grasp is closed by the method itself,
   "as today".
2. **A joint-space path** (:class:`JointPlanner`) from the home posture to a pre-grasp with
   OMPL (LBKPIECE1 by default: lazy bi-directional KPIECE, which checks a motion only once it lies
   on a candidate path; any geometric planner by name), the project's collision model
   (:class:`tric.core.world.World`: its capsules, pairs and margins) as the state-validity
   checker and a motion checker (the states interpolated along a motion at ``resolution`` rad,
   every fourth first), then OMPL's path simplification. The validity queries go to MuJoCo's
   collision engine by default (``planner.checker: mujoco``,
   :mod:`tric.core.geometry.mujoco_validity`: the same capsules and pairs as MuJoCo geoms,
   ~0.09 ms a state) or to the batched torch model (``torch``, ~5 ms a state); the two answer
   alike (``tests/test_mujoco_validity.py``).
3. **Execution** (:class:`PlannedMethod`): one rollout of the controller core per scene batch.
   Until a scene's switch cycle the controller tracks the path (a joint-space task towards a
   reference that moves along the densely interpolated path at ``track_speed`` rad per cycle);
   from then on the method's own task terms drive it (f o phi for TRIC, the teacher's tasks).
   C_prior and the safety check stay on throughout, as for every method.

A state is valid when every distance pair is at least ``margin_fraction`` times the
controller's margin of its kind (:func:`tric.core.control.margins`): a path at the full margins
never wakes C_prior, one at half of them wakes it gently. A scene with no path within
``time_limit`` CPU seconds (this process, one core: the figure that other processes' load on a
shared machine changes least) fails with the planner's reason (``planning.reason`` in ``results.json``); the
robot then stays at home.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
import torch

from tric.core.control import CONTACT, SCENE, SELF, TARGET, ControllerConfig, Plan, Rollout, Task, margins, rollout
from tric.core.scenes import batch
from tric.core.treefk import TreeFK
from tric.methods.base import method_control, traceable

CHECKERS = ("mujoco", "torch")  # who answers the planner's validity queries (StateChecker)
PLANNERS = ("RRTConnect", "RRT", "BITstar", "RRTstar", "InformedRRTstar", "PRM", "KPIECE1", "LBKPIECE1", "BKPIECE1")


READ = {"none": ("name",), "ompl": None,
        "starts": ("name", "starts", "start_sigma", "seed", "track_speed", "track_precision", "settle")}
"""The settings each planner reads (``None``: all of :class:`PlannerConfig`'s); another key given to it is an error.
``starts``: :func:`tric.runs.multistart.start_candidates`, its tracking and :class:`PlannedMethod`'s tracking task."""


@dataclass
class PlannerConfig:
    """Settings of the planners (``conf/planner/{none,ompl,starts}.yaml``; ``starts``: :mod:`tric.runs.multistart`)."""

    name: str = "none"             # none: today's local controller; ompl: this module; starts: tric.runs.multistart
    algorithm: str = "LBKPIECE1"   # an OMPL geometric planner (PLANNERS)
    time_limit: float = 10.0       # CPU s (one core) of OMPL search per scene, all goals together
    seed: int = 0                  # the random starts (per scene), OMPL's RNG (effective once per process)
    pool: int = 20000              # random configurations screened for starts
    starts: int = 48               # descents run at once (one batch); planner=starts: candidates per scene, home included
    start_sigma: float = 0.3       # rad: planner=starts, the arm joints' perturbation of the home posture
    descent_steps: int = 80        # control cycles of each descent
    goals: int = 4                 # lowest-cost goals kept (straight lines tried best first, then one search to all)
    pre_distance: tuple = (0.08, 0.12)  # m: pre-grasps = last descent cycles with the palm this far from the target, nearest first
    start_radius: float = 0.25     # m: random starts have the palm centre between pre_distance and this from the target
    margin_fraction: float = 0.5   # valid state: every pair >= this x the controller's margin of its kind
    resolution: float = 0.03       # rad: max joint change between checked states along a motion
    range: float = 0.0             # rad: the planner's longest extension (setRange; 0: OMPL's default, a fifth of the space's extent)
    hand_space: str = "hull"       # hull: the hand's joints sampled between their start and pre-grasp values; limits: within their limits
    checker: str = "mujoco"        # validity queries: mujoco (the collision model's capsules and pairs in MuJoCo) or torch
    simplify: float = 0.5          # s of path simplification (0: none)
    track_speed: float = 0.04      # rad per cycle of the reference along the path (max_step is 0.05)
    track_precision: float = 1e3
    settle: int = 20               # cycles holding the pre-grasp before the method takes over
    close_steps: int = 200         # cycles of the method's own controller after the switch

    def __post_init__(self):
        from tric.core.settings import number_tuple

        pre = self.pre_distance
        if isinstance(pre, (int, float)) and not isinstance(pre, bool):  # one distance given as a number
            pre = (pre,)
        self.pre_distance = number_tuple(pre, "planner.pre_distance")

    @classmethod
    def shipped(cls, name: str = "ompl") -> "PlannerConfig":
        """The settings of ``conf/planner/<name>.yaml`` (a checkout's or the installed wheel's)."""
        import yaml

        from tric.core.paths import conf_dir

        return cls.from_dict(yaml.safe_load((conf_dir() / "planner" / f"{name}.yaml").read_text()))

    @classmethod
    def from_dict(cls, d) -> "PlannerConfig":
        from tric.core.settings import checked_fields

        cfg = cls(**checked_fields(cls, d, "planner"))  # __post_init__ reads pre_distance
        if cfg.name not in READ:
            raise ValueError(f"planner.name={cfg.name!r}: expected 'none', 'ompl' or 'starts'")
        unread = sorted(set(d) - set(READ[cfg.name])) if READ[cfg.name] is not None else []
        if unread:  # e.g. +planner.descent_steps=50 with planner=starts: accepted, and without effect
            reads = ", ".join(f"planner.{k}" for k in READ[cfg.name] if k != "name") or "nothing but planner.name"
            raise ValueError(f"planner={cfg.name} does not read {', '.join(f'planner.{k}' for k in unread)}: it reads "
                             f"{reads} (the others are planner=ompl's)")
        if not cfg.start_sigma >= 0:
            raise ValueError(f"planner.start_sigma={cfg.start_sigma} must be >= 0")
        if cfg.algorithm not in PLANNERS:
            raise ValueError(f"planner.algorithm={cfg.algorithm!r}: expected one of {', '.join(PLANNERS)}")
        for k in ("time_limit", "resolution", "track_speed"):
            if not getattr(cfg, k) > 0:
                raise ValueError(f"planner.{k}={getattr(cfg, k)} must be > 0")
        pre = cfg.pre_distance
        if not pre or any(not v > 0 for v in pre) or any(b <= a for a, b in zip(pre[:-1], pre[1:])):
            raise ValueError(f"planner.pre_distance={list(pre)}: expected one or more distances > 0 (m), "
                             "increasing (nearest first)")
        if cfg.start_radius <= pre[0]:
            raise ValueError(f"planner.start_radius={cfg.start_radius} must exceed the nearest pre_distance {pre[0]}")
        if cfg.range < 0:
            raise ValueError(f"planner.range={cfg.range} must be >= 0 (0: OMPL's default)")
        for k in ("pool", "starts", "goals", "descent_steps"):
            if int(getattr(cfg, k)) < 1:
                raise ValueError(f"planner.{k}={getattr(cfg, k)} must be >= 1")
        if cfg.hand_space not in ("hull", "limits"):
            raise ValueError(f"planner.hand_space={cfg.hand_space!r}: expected 'hull' or 'limits'")
        if cfg.checker not in CHECKERS:
            raise ValueError(f"planner.checker={cfg.checker!r}: expected one of {', '.join(CHECKERS)}")
        if cfg.starts > cfg.pool:
            raise ValueError(f"planner.starts={cfg.starts} exceeds planner.pool={cfg.pool}")
        return cfg


# ------------------------------------------------------------------------------ the costs
def method_cost(method, sb, world):
    """``q (B, 14) -> (B,)``: the cost a method descends, for ranking starts and goals.

    TRIC and other learned costs: f o phi (:meth:`tric.methods.tric.controller.CostController.value`). The
    teacher: its grasp tasks' squared residuals with their configured (constant) precisions,
    ``opposition ||sum z_tip||^2 + zero_level sum phi_tip^2 + tip_alignment sum (1 + <n, z_tip>)^2
    + digit_alignment sum (1 + <n, z_digit>)^2`` (the terms 1-4 of
    :meth:`tric.methods.teacher.controller.Teacher.terms`, whose targets are ``gain`` of the way to these goals).
    Its palm and posture tasks are left out: the palm's asks for a constant 5 cm step along
    the normal everywhere, so it ranks nothing. Zero at a perfect grasp, about
    ``3 zero_level`` far from the target.
    """
    if hasattr(method, "value"):
        obj = sb.target_pose
        return lambda q: method.value(q, obj.expand(q.shape[0], 4, 4) if obj.shape[0] == 1 else obj)
    if hasattr(method, "teacher_for"):
        teacher = method.teacher_for(sb, world)
        tc = teacher.cfg
        weights = (tc.opposition, tc.zero_level, tc.tip_alignment, tc.digit_alignment)

        grasp = 5 if teacher.has_digits else 4  # terms 1-4, or 1-3 for a hand without lower digits

        def cost(q):
            c = q.new_zeros(q.shape[0])
            terms = teacher.terms(q, jacobian=False)
            for (y, _, tgt, _), w in zip(terms[1:grasp], weights):
                r = (tgt - y) / tc.gain  # goal - y
                c = c + w * (r * r).sum(-1)
            return c

        return cost
    raise TypeError(f"method {getattr(method, 'name', method)!r} has no cost to plan with")


# ------------------------------------------------------------------------------ validity
class StateChecker:
    """Batched validity of joint configurations in one scene: every pair >= its margin.

    Parameters
    ----------
    world : tric.core.world.World
    scene : tric.core.scenes.Scene
    ctrl : ControllerConfig
        For the margins of the pair kinds.
    margin_fraction : float
    dtype : torch.dtype
        Of the torch distances (:meth:`clearance`, and :meth:`valid` with ``backend="torch"``).
    backend : {"torch", "mujoco"}
        Who answers :meth:`valid`: the torch collision model (:meth:`tric.core.world.World.clearance`,
        batched), or the same capsules, pairs and thresholds in MuJoCo's collision engine
        (:class:`tric.core.geometry.mujoco_validity.MujocoValidity`, one C call per state, about
        60 times faster for the planner's one-state queries (BENCHMARKS.md); the answers agree, see
        ``tests/test_mujoco_validity.py``). :meth:`clearance` and :meth:`slack` are always torch's.
    """

    def __init__(self, world, scene, ctrl: ControllerConfig, margin_fraction: float, dtype=torch.float64,
                 backend: str = "torch"):
        if backend not in CHECKERS:
            raise ValueError(f"checker backend {backend!r}: expected one of {', '.join(CHECKERS)}")
        self.world, self.scene, self.dtype, self.backend = world, scene, dtype, backend
        self.ctrl, self.fraction = ctrl, float(margin_fraction)
        self.lower, self.upper = world.robot.lower.to(torch.float64), world.robot.upper.to(torch.float64)
        self._lim = (self.lower.numpy() - 1e-12, self.upper.numpy() + 1e-12)  # the MuJoCo path's limit test
        self._fns: dict = {}   # batch size -> the world's clearance bound to that many copies of the scene
        self._mj = None        # the MuJoCo model of the scene, built at the first valid() call
        self.calls = 0         # clearance calls
        self.states = 0        # states checked

    def clearance(self, q: torch.Tensor, jacobian: bool = False):
        """``(d (B, P), kind (P,))`` of configurations ``q`` (B, 14) in the scene."""
        B = q.shape[0]
        if B not in self._fns:
            self._fns[B] = self.world.clearance_fn(batch([self.scene] * B, dtype=self.dtype))
        q = q.to(self.dtype)
        d, _, kind = self._fns[B](self.world.robot.kinematics(q, axes=jacobian), None, jacobian)
        self.calls += 1
        self.states += B
        return d, kind

    def slack(self, q: torch.Tensor) -> torch.Tensor:
        """(B,) the smallest ``d - margin_fraction * margin(kind)`` over pairs (>= 0: valid)."""
        d, kind = self.clearance(q)
        m = self.fraction * margins(kind, self.ctrl, d)
        return (d - m).amin(-1)

    def valid(self, q: torch.Tensor) -> torch.Tensor:
        """(B,) bool: within the joint limits and every pair at least its (fractional) margin."""
        return self._valid(q, first=False)

    def all_valid(self, q: torch.Tensor) -> bool:
        """Whether every configuration of ``q`` (B, 14) is valid (MuJoCo stops at the first that is not)."""
        return bool(self._valid(q, first=True).all())

    def _valid(self, q: torch.Tensor, first: bool) -> torch.Tensor:
        if self.backend == "torch":
            q = q.to(torch.float64)
            inside = ((q >= self.lower - 1e-12) & (q <= self.upper + 1e-12)).all(-1)
            return inside & (self.slack(q) >= 0.0)
        if self._mj is None:
            from tric.core.geometry.mujoco_validity import MujocoValidity

            kinds = torch.tensor([SCENE, TARGET, SELF, CONTACT])  # MujocoValidity's thresholds, indexed by kind
            thr = self.fraction * margins(kinds, self.ctrl, self.lower)
            self._mj = MujocoValidity(self.world, batch([self.scene], dtype=torch.float64), thr.tolist())
        # numpy throughout: one state costs tens of microseconds here, a torch op a few
        qn = q.detach().to(torch.float64).reshape(-1, self.lower.numel()).numpy()
        out = ((qn >= self._lim[0]) & (qn <= self._lim[1])).all(-1)
        self.calls += 1
        if first and not out.all():
            return torch.from_numpy(out)
        idx = np.flatnonzero(out)
        if len(idx):
            n0 = self._mj.states
            out[idx] = self._mj.valid(qn[idx], first)
            self.states += self._mj.states - n0
        return torch.from_numpy(out)


def interpolate(q0: torch.Tensor, q1: torch.Tensor, resolution: float, include_start: bool = True) -> torch.Tensor:
    """(m, n) states from ``q0`` to ``q1`` (n,), no joint changing more than ``resolution`` between two."""
    k = max(1, int(math.ceil(float((q1 - q0).abs().max()) / resolution)))
    t = torch.linspace(0.0, 1.0, k + 1, dtype=q0.dtype)
    if not include_start:
        t = t[1:]
    return q0 + t.unsqueeze(-1) * (q1 - q0)


def densify(path: torch.Tensor, resolution: float) -> torch.Tensor:
    """(m', n) a waypoint path (m, n) with every segment interpolated at ``resolution``."""
    parts = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        parts.append(interpolate(a, b, resolution, include_start=False))
    return torch.cat(parts, 0)


# ------------------------------------------------------------------------------ goals
@dataclass
class GoalSet:
    """The kept goals of :func:`goal_postures`, best (lowest cost) first.

    Attributes
    ----------
    q_goal : (k, n) tensor
        Final descent postures.
    q_pre : (m, k, n) tensor
        Their pre-grasp postures, one per distance of ``distances`` (nearest first).
    cost : (k,) tensor
        The method's cost at ``q_goal``.
    pre_index : (m, k) long tensor
        Descent cycle of each pre-grasp.
    starts : int
        Collision-free random starts the descents ran from.
    seconds, cpu_seconds : float
        Wall clock and CPU time of this process.
    """

    q_goal: torch.Tensor
    q_pre: torch.Tensor
    cost: torch.Tensor
    pre_index: torch.Tensor
    starts: int
    seconds: float
    cpu_seconds: float = math.nan
    distances: tuple = ()

    def candidates(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The pre-grasps in the order the planner tries them: every goal (best first) at the nearest
        distance, then every goal at the next distance, ...

        Returns
        -------
        q : (m k, n) tensor
        goal : (m k,) long tensor
            The goal (index into ``q_goal``) of each.
        distance : (m k,) tensor
            Its pre-grasp distance (m).
        """
        m, k, n = self.q_pre.shape
        goal = torch.arange(k).repeat(m)
        dist = torch.tensor(self.distances, dtype=torch.float64).repeat_interleave(k)
        return self.q_pre.reshape(m * k, n), goal, dist


def palm_positions(robot, q: torch.Tensor, fk=None) -> torch.Tensor:
    """(B, 3) world positions of the description's palm frame for ``q`` (B, n), float64.

    Through :class:`tric.core.treefk.TreeFK` reduced to that one frame (the same FK as
    :meth:`Robot.link_poses` to ~1e-15 m, tens of times faster for the planner's 20,000 screened
    configurations); ``fk`` reuses one built for the robot.
    """
    fk = fk or TreeFK(robot, [robot.description.palm])
    return fk(q.to(torch.float64))[0, :, 3, :].T


def random_starts(robot, checker: StateChecker, cost_fn, target_sdf, cfg: PlannerConfig, generator: torch.Generator,
                  fk=None):
    """(s, n) the ``cfg.starts`` lowest-cost collision-free configurations of a random pool.

    The arm's joints are uniform within their limits shrunk by 0.1 rad, the hand's are the home
    pre-shape; kept are the valid ones (:meth:`StateChecker.valid`) whose palm centre is between
    the nearest ``pre_distance`` and ``start_radius`` from the target surface (``target_sdf``: points (1, k, 3)
    -> (sdf (1, k), normal)). Fewer than ``cfg.starts`` when fewer of the pool qualify.
    """
    from tric.methods.teacher.controller import home_posture

    dt = torch.float64
    lo, hi = robot.lower.to(dt), robot.upper.to(dt)
    home = home_posture(dt, robot=robot)
    arm = ~robot.hand_mask()
    u = torch.rand(cfg.pool, robot.dof, generator=generator, dtype=dt)
    q = home.expand(cfg.pool, -1).clone()
    q[:, arm] = ((lo + 0.1) + u * (hi - lo - 0.2))[:, arm]
    palm = palm_positions(robot, q, fk)
    sdf, _ = target_sdf(palm.unsqueeze(0))
    near = (sdf[0] >= cfg.pre_distance[0]) & (sdf[0] <= cfg.start_radius)
    q = q[near]
    q = q[checker.valid(q)]
    if q.shape[0] == 0:
        return q
    c = cost_fn(q)
    order = torch.argsort(c)[: cfg.starts]
    return q[order]


def goal_postures(method, scene, world, ctrl: ControllerConfig, cfg: PlannerConfig, checker: StateChecker | None = None,
                  generator: torch.Generator | None = None) -> GoalSet:
    """Goal and pre-grasp postures of a method in one scene (module docstring, step 1).

    Returns
    -------
    GoalSet
        Possibly empty (k = 0) when no random start was collision-free or no descent ended
        collision-free with a valid pre-grasp.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    robot = world.robot
    checker = checker or StateChecker(world, scene, ctrl, cfg.margin_fraction)
    if generator is None:
        generator = torch.Generator().manual_seed(int(cfg.seed))
    dt = torch.float64  # the descents run in the evaluation's precision
    sb1 = batch([scene], dtype=dt)
    fk = TreeFK(robot, [robot.description.palm])
    q0 = random_starts(robot, checker, method_cost(method, sb1, world), world.target_sdf(sb1), cfg, generator, fk)
    n = robot.dof
    dists = tuple(cfg.pre_distance)
    m = len(dists)
    if q0.shape[0] == 0:
        return GoalSet(torch.zeros(0, n, dtype=dt), torch.zeros(m, 0, n, dtype=dt), torch.zeros(0, dtype=dt),
                       torch.zeros(m, 0, dtype=torch.long), 0, time.perf_counter() - t0, time.process_time() - c0,
                       dists)
    S = q0.shape[0]
    sb = batch([scene] * S, dtype=dt)
    dctrl = dataclasses.replace(ctrl, steps=int(cfg.descent_steps))
    merit = method.merit_for(sb, world) if hasattr(method, "merit_for") else None
    ro = rollout(method.tasks_for(sb, world), q0, robot, world.clearance_fn(sb), dctrl, merit, trace=traceable(method))
    qT = ro.q[:, -1]
    cost = method_cost(method, sb, world)(qT)
    free = ro.min_clearance.amin(-1) >= 0.0
    cost = torch.where(free, cost, torch.full_like(cost, float("inf")))
    # pre-grasps: per distance, the last cycle with the palm centre at least that far from the target surface
    T1 = ro.q.shape[1]
    palm = palm_positions(robot, ro.q.reshape(-1, n), fk)
    sdf, _ = world.target_sdf(sb)(palm.reshape(S, T1, 3))
    far = sdf.unsqueeze(0) >= torch.tensor(dists, dtype=sdf.dtype).view(m, 1, 1)  # (m, S, T1)
    t_idx = torch.arange(T1).expand(m, S, -1)
    pre = torch.where(far, t_idx, torch.zeros_like(t_idx)).amax(-1)  # (m, S); 0 (the start) when never far
    q_pre = ro.q[torch.arange(S).expand(m, -1), pre]  # (m, S, n)
    reached = sdf[:, -1] < dists[0]  # a goal has the palm nearer than its pre-grasps
    pre_ok = checker.valid(q_pre.reshape(m * S, n)).reshape(m, S).any(0) & reached  # at least one valid pre-grasp
    cost = torch.where(pre_ok, cost, torch.full_like(cost, float("inf")))
    order = torch.argsort(cost)
    keep = order[torch.isfinite(cost[order])][: cfg.goals]
    return GoalSet(qT[keep], q_pre[:, keep], cost[keep], pre[:, keep], S, time.perf_counter() - t0,
                   time.process_time() - c0, dists)


# ------------------------------------------------------------------------------ OMPL
@dataclass
class PlanResult:
    """One scene's plan: ``path`` (m, n) waypoints home -> pre-grasp, or None with ``reason``."""

    path: torch.Tensor | None
    goal: int | None             # index into the GoalSet reached (None: no path)
    reason: str
    planning_seconds: float      # OMPL solve + simplification (wall clock)
    goal_seconds: float          # goal postures (descents, wall clock)
    goal_cost: float | None
    checks: int                  # states checked by the validity and motion checkers
    cpu_seconds: float = math.nan  # this process's CPU time for the whole scene (goals + path): one core
    goal_cpu_seconds: float = math.nan  # of which the goal postures
    pre_distance: float | None = None  # m: the palm distance of the pre-grasp the path ends at

def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:  # pragma: no cover - ompl is a main dependency
        raise ImportError("planner=ompl needs the 'ompl' package (pip install ompl)") from exc
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    return ob, og, ou


class JointPlanner:
    """OMPL in the robot's joint space with the project's collision model.

    Parameters
    ----------
    checker : StateChecker
        State validity; the motion checker interpolates at ``cfg.resolution`` and checks the
        states of a motion in two calls (every fourth state first).
    cfg : PlannerConfig
    lower, upper : (n,) tensors or None
        The sampled joint ranges (default: the joint limits); :func:`search_bounds` narrows the hand's.
    """

    def __init__(self, checker: StateChecker, cfg: PlannerConfig, lower: torch.Tensor | None = None,
                 upper: torch.Tensor | None = None):
        ob, og, ou = _ompl()
        self.ob, self.og, self.ou = ob, og, ou
        self.checker, self.cfg = checker, cfg
        self.motions = 0  # motion checks
        n = checker.lower.numel()
        self.n = n
        self.space = ob.RealVectorStateSpace(n)
        b = ob.RealVectorBounds(n)
        lo = checker.lower if lower is None else lower
        hi = checker.upper if upper is None else upper
        for i in range(n):
            b.setLow(i, float(lo[i]))
            b.setHigh(i, float(hi[i]))
        self.space.setBounds(b)
        self.ss = og.SimpleSetup(self.space)
        self.ss.setStateValidityChecker(self._valid)
        self.si = self.ss.getSpaceInformation()
        self._mv = _motion_validator(ob, self)
        self.si.setMotionValidator(self._mv)

    def _tensor(self, s) -> torch.Tensor:
        return torch.tensor([s[i] for i in range(self.n)], dtype=torch.float64)

    def _valid(self, s) -> bool:
        return bool(self.checker.valid(self._tensor(s).unsqueeze(0))[0])

    def motion_valid(self, q0: torch.Tensor, q1: torch.Tensor) -> bool:
        """Every state interpolated from ``q0`` to ``q1`` (the end included, the start not) valid.

        Checked in two calls: every fourth state first (a motion through an obstacle is usually
        refused there), then the others; the MuJoCo checker stops at the first invalid state.
        """
        self.motions += 1
        qs = interpolate(q0, q1, self.cfg.resolution, include_start=False)
        if qs.shape[0] <= 4:
            return self.checker.all_valid(qs)
        coarse = torch.zeros(qs.shape[0], dtype=torch.bool)
        coarse[3::4] = True
        coarse[-1] = True
        if not self.checker.all_valid(qs[coarse]):
            return False
        return self.checker.all_valid(qs[~coarse])

    def _state(self, q: torch.Tensor):
        s = self.space.allocState()
        for i, v in enumerate(q.tolist()):
            s[i] = float(v)
        return s

    def plan(self, q_start: torch.Tensor, q_goal: torch.Tensor, time_limit: float):
        """A simplified path from ``q_start`` (n,) to one of the goals ``q_goal`` ((n,) or (k, n), best first).

        The straight line to each goal is tried first, in order; then one search with all valid
        goals as OMPL ``GoalStates`` (the bi-directional planners grow a goal tree from each), stopped after
        ``time_limit`` CPU seconds of this process.

        Returns
        -------
        path : (m, n) tensor or None
        reason : str
            Why there is no path, or how it was found.
        seconds : float
            Wall clock.
        """
        t0 = time.perf_counter()
        goals = q_goal.reshape(-1, self.n).to(torch.float64)
        if not bool(self.checker.valid(q_start.unsqueeze(0))[0]):
            return None, "start posture in collision (or within the planning margin)", 0.0
        ok = self.checker.valid(goals)
        if not bool(ok.any()):
            return None, "pre-grasp posture in collision (or within the planning margin)", 0.0
        goals = goals[ok]
        for g in goals:
            if self.motion_valid(q_start, g):  # the straight line is free: no search needed
                return torch.stack([q_start, g]), "exact solution (straight line)", time.perf_counter() - t0
        self.ss.clear()
        self.ss.setStartState(self._state(q_start))
        gs = self.ob.GoalStates(self.si)
        for g in goals:
            gs.addState(self._state(g))
        self.ss.setGoal(gs)
        planner = getattr(self.og, self.cfg.algorithm)(self.si)
        if self.cfg.range > 0 and hasattr(planner, "setRange"):
            planner.setRange(float(self.cfg.range))
        self.ss.setPlanner(planner)
        c0 = time.process_time()  # the limit is CPU time of this process (one core), not the wall clock under load
        status = self.ss.solve(self.ob.PlannerTerminationCondition(lambda: time.process_time() - c0 > time_limit))
        if not self.ss.haveExactSolutionPath():
            return None, f"no path within {time_limit:.2f} CPU s ({status.asString()})", time.perf_counter() - t0
        if self.cfg.simplify > 0:
            self.ss.simplifySolution(float(self.cfg.simplify))
        p = self.ss.getSolutionPath()
        path = torch.stack([self._tensor(p.getState(k)) for k in range(p.getStateCount())])
        return path, "exact solution", time.perf_counter() - t0


def search_bounds(robot, q_start: torch.Tensor, q_goals: torch.Tensor, cfg: PlannerConfig, pad: float = 0.05):
    """``(lower, upper)`` (n,) joint ranges the search samples.

    The arm's joints: their limits. The hand's (the description's ``hand_joints``) with
    ``hand_space: hull``: between the smallest and largest of their values at the start and the
    pre-grasps, ``pad`` rad wider, within the limits. The hand's shape on the way to a pre-grasp
    needs no search; this leaves the seven arm joints to plan and the hand a narrow band around
    its pre-shapes (the search's volume shrinks by orders of magnitude).
    """
    lo, hi = robot.lower.to(torch.float64), robot.upper.to(torch.float64)
    if cfg.hand_space == "limits":
        return lo, hi
    hand = robot.hand_mask()
    q = torch.cat([q_start.reshape(1, -1), q_goals.reshape(-1, q_start.numel())]).to(torch.float64)
    lo = torch.where(hand, torch.maximum(lo, q.amin(0) - pad), lo)
    hi = torch.where(hand, torch.minimum(hi, q.amax(0) + pad), hi)
    return lo, hi


def _motion_validator(ob, planner: "JointPlanner"):
    """An ``ob.MotionValidator`` calling :meth:`JointPlanner.motion_valid` (batched)."""

    class _MV(ob.MotionValidator):
        def __init__(self, si):
            super().__init__(si)

        def checkMotion(self, s1, s2):  # noqa: N802 - OMPL's name
            return bool(planner.motion_valid(planner._tensor(s1), planner._tensor(s2)))

    return _MV(planner.si)


def plan_scene(method, scene, world, ctrl: ControllerConfig, cfg: PlannerConfig, q_start: torch.Tensor) -> PlanResult:
    """Goals by descent, then OMPL to one of their pre-grasps within ``cfg.time_limit`` CPU seconds."""
    c0 = time.process_time()
    res, gs = _plan_scene(method, scene, world, ctrl, cfg, q_start)
    res.cpu_seconds = time.process_time() - c0
    res.goal_cpu_seconds = gs.cpu_seconds
    return res


def _plan_scene(method, scene, world, ctrl, cfg, q_start):
    _, _, ou = _ompl()
    ou.RNG.setSeed(int(cfg.seed) + 1)  # OMPL's seed must be positive
    # checker torch: float32 distances (~1e-7 m rounding, far below any margin)
    checker = StateChecker(world, scene, ctrl, cfg.margin_fraction, dtype=torch.float32, backend=cfg.checker)
    gs = goal_postures(method, scene, world, ctrl, cfg, checker)
    if gs.q_goal.shape[0] == 0:
        why = "no collision-free random start near the target" if gs.starts == 0 else \
            f"no descent ended collision-free with the palm within {cfg.pre_distance[0]} m of the target and a valid pre-grasp"
        return PlanResult(None, None, why, 0.0, gs.seconds, None, checker.states), gs
    q_pre, owner, dist = gs.candidates()
    jp = JointPlanner(checker, cfg, *search_bounds(world.robot, q_start, q_pre, cfg))
    t0 = time.perf_counter()
    path, reason, _ = jp.plan(q_start.to(torch.float64), q_pre, cfg.time_limit)
    if path is None:
        return PlanResult(None, None, reason, time.perf_counter() - t0, gs.seconds, None, checker.states), gs
    c = int((q_pre - path[-1]).abs().amax(-1).argmin())  # the pre-grasp the path ends at
    k = int(owner[c])
    return PlanResult(path, k, reason, time.perf_counter() - t0, gs.seconds, float(gs.cost[k]), checker.states,
                      pre_distance=float(dist[c])), gs


# ------------------------------------------------------------------------------ execution
class PlannedMethod:
    """A method driven along planned paths, then by its own controller (module docstring, step 3).

    Parameters
    ----------
    method : object with ``tasks_for`` (and optionally ``merit_for``)
    refs : (B, R, n) tensor
        Per scene, the reference posture of each tracking cycle (padded with its last state).
    switch : (B,) long tensor
        The cycle at which each scene's method takes over (a huge number: never).
    cfg : PlannerConfig
    damping : float
        The core's step-length weight (in the tracking merit).
    """

    def __init__(self, method, refs: torch.Tensor, switch: torch.Tensor, cfg: PlannerConfig, damping: float):
        self.method, self.refs, self.switch, self.cfg = method, refs, switch, cfg
        self.name = getattr(method, "name", "method")
        self.damping = float(damping)

    def _ref(self, step: int, like):
        return self.refs[:, min(step, self.refs.shape[1] - 1)].to(like)

    def tasks_for(self, sb, world):
        inner = self.method.tasks_for(sb, world)

        def tasks(kin, step):
            q = kin.q
            track = (step < self.switch).to(q.dtype).unsqueeze(-1)  # (B, 1)
            plan = inner(kin, step)
            inner_tasks, state = (plan.tasks, plan.state) if isinstance(plan, Plan) else (plan, None)
            out = []
            for t in inner_tasks:
                out.append(Task(t.A, t.r, t.w.expand_as(t.r) * (1.0 - track)))
            B, n = q.shape
            eye = torch.eye(n, dtype=q.dtype).expand(B, n, n)
            out.append(Task(eye, self._ref(step, q) - q, track * self.cfg.track_precision))
            return Plan(out, (step, state))

        return tasks

    def merit_for(self, sb, world):
        inner = self.method.merit_for(sb, world) if hasattr(self.method, "merit_for") else None

        def merit(cand, kin, state):
            step, inner_state = state  # the cycle's step and the inner method's plan state
            q = kin.q
            q_cand = cand.q.view(-1, *q.shape)
            ref = self._ref(step, q)
            e = q_cand - ref.unsqueeze(0)
            dq = q_cand - q.unsqueeze(0)
            m_track = self.cfg.track_precision * (e * e).sum(-1) + self.damping * (dq * dq).sum(-1)
            if inner is None:
                m_inner = self.damping * (dq * dq).sum(-1)
            else:
                m_inner = inner(cand, kin, inner_state)
            track = (step < self.switch).unsqueeze(0)
            return torch.where(track, m_track, m_inner)

        return merit


def reference(path: torch.Tensor, speed: float) -> torch.Tensor:
    """(R, n) the tracking reference: ``path`` (m, n) interpolated at ``speed`` rad per cycle."""
    return densify(path, speed)


def run_planned(method, scenes, world, ctrl: ControllerConfig, cfg: PlannerConfig, dtype=torch.float64, home=None):
    """Plan every scene, then roll the planned method out on all scenes in one batch.

    Returns
    -------
    Rollout, SceneBatch, list of PlanResult
    """
    from tric.methods.teacher.controller import home_posture

    ctrl = method_control(method, ctrl)  # the method's own settings (a learned controller's finger prior)
    q_home = (home_posture(dtype, robot=world.robot) if home is None else home.to(dtype))
    plans = [plan_scene(method, s, world, ctrl, cfg, q_home) for s in scenes]
    refs = [reference(p.path, cfg.track_speed) if p.path is not None else q_home.unsqueeze(0) for p in plans]
    R = max(r.shape[0] for r in refs) + cfg.settle
    B, n = len(scenes), q_home.numel()
    ref = torch.empty(B, R, n, dtype=dtype)
    never = 10 ** 9
    switch = torch.full((B,), never, dtype=torch.long)
    for i, (r, p) in enumerate(zip(refs, plans)):
        ref[i, : r.shape[0]] = r
        ref[i, r.shape[0]:] = r[-1]
        if p.path is not None:
            switch[i] = r.shape[0] + cfg.settle
    sb = batch(scenes, dtype=dtype)
    pm = PlannedMethod(method, ref, switch, cfg, ctrl.damping)
    steps = (int(switch[switch < never].max()) if bool((switch < never).any()) else R) + int(cfg.close_steps)
    rctrl = dataclasses.replace(ctrl, steps=steps)
    q0 = q_home.expand(B, -1).clone()
    ro = rollout(pm.tasks_for(sb, world), q0, world.robot, world.clearance_fn(sb), rctrl, pm.merit_for(sb, world))
    # every planned scene closes for exactly close_steps cycles, however long the other scenes' paths are
    end = torch.where(switch < never, switch + int(cfg.close_steps), torch.full_like(switch, steps))
    return ended(ro, end), sb, plans


def ended(ro, end: torch.Tensor):
    """The rollout ``ro`` with scene ``i`` stopped after cycle ``end[i]`` (its posture held from there on).

    The scenes of one batched rollout run for the same number of cycles; this gives each its own
    length without a loop over scenes: the states after ``end[i]`` repeat the one at ``end[i]``,
    and its later cycles count no step and no safety intervention.
    """
    B, T1, _ = ro.q.shape
    t = torch.arange(T1)
    idx = torch.minimum(t.unsqueeze(0), end.clamp(max=T1 - 1).unsqueeze(1))  # (B, T1)
    rows = torch.arange(B).unsqueeze(1)
    live = t[:-1].unsqueeze(0) < end.unsqueeze(1)  # (B, T1 - 1): cycles that ran
    return Rollout(q=ro.q[rows, idx], min_clearance=ro.min_clearance[rows, idx], limit_margin=ro.limit_margin[rows, idx],
                   step_fraction=torch.where(live, ro.step_fraction, torch.zeros_like(ro.step_fraction)),
                   safety=None if ro.safety is None else ro.safety & live)


def motion_clearances(world, ro, sb, chunk: int = 4096) -> tuple[torch.Tensor, torch.Tensor]:
    """Two figures of a whole motion with no pad allowance, from one pass of the world's distances.

    Returns
    -------
    arm_palm : (B,) tensor
        The smallest distance over the motion of every pair except the fingers vs. the target
        (robot vs. table, obstacles and itself, palm and arm vs. the target); negative is a
        penetration.
    fingers : (B,) tensor
        The deepest indentation (m, >= 0) of a finger capsule into the target.
    """
    B, T1, n = ro.q.shape
    q = ro.q.reshape(-1, n)
    idx = torch.arange(B).repeat_interleave(T1)
    arm, fing = [], []
    for s in range(0, q.shape[0], chunk):  # chunks of postures (memory), not a loop over scenes
        d, _, kind = world.clearance(q[s:s + chunk], sb, idx[s:s + chunk], jacobian=False)
        arm.append(d[:, kind != CONTACT].amin(-1))
        fing.append((d[:, kind == CONTACT] - world.pad_allowance).amin(-1))
    return (torch.cat(arm).reshape(B, T1).amin(-1),
            torch.relu(-torch.cat(fing).reshape(B, T1).amin(-1)))


def evaluate_planned(method, scenes, world, ctrl: ControllerConfig, cfg: PlannerConfig, physics=None,
                     success_criterion: str = "geometric"):
    """:func:`tric.runs.evaluation.evaluate` with the planner: the same scores plus ``planning`` per scene.

    ``physics``, ``success_criterion``: as for :func:`tric.runs.evaluation.score`.

    A scene without a path fails (``success`` false) with the planner's reason.
    """
    from tric.runs.evaluation import score, summarize

    t0 = time.perf_counter()
    ro, sb, plans = run_planned(method, scenes, world, ctrl, cfg)
    rows = score(ro, sb, world, physics, success_criterion)
    arm, fing = motion_clearances(world, ro, sb)
    for r, p, a, f in zip(rows, plans, arm.tolist(), fing.tolist()):
        r["arm_palm_clearance"] = a
        r["finger_penetration_m"] = f
        r["planning"] = {"found": p.path is not None, "reason": p.reason, "goal": p.goal, "goal_cost": p.goal_cost,
                         "pre_distance": p.pre_distance,
                         "planning_seconds": p.planning_seconds, "goal_seconds": p.goal_seconds,
                         "cpu_seconds": p.cpu_seconds, "goal_cpu_seconds": p.goal_cpu_seconds, "waypoints": 0 if p.path is None else int(p.path.shape[0]),
                         "states_checked": p.checks}
        if p.path is None:
            r["success"] = False
        r["success"] = bool(r["success"] and a >= 0.0)
    summary = summarize(getattr(method, "name", "method"), rows)
    times = sorted(p.planning_seconds + p.goal_seconds for p in plans)
    summary["planner"] = {"algorithm": cfg.algorithm, "time_limit": cfg.time_limit, "seed": cfg.seed,
                          "paths_found": sum(p.path is not None for p in plans),
                          "median_seconds": float(np.median(times)) if times else math.nan,
                          "median_cpu_seconds": float(np.median([p.cpu_seconds for p in plans])),
                          "median_planning_seconds": float(np.median([p.planning_seconds for p in plans])),
                          "median_goal_seconds": float(np.median([p.goal_seconds for p in plans]))}
    summary["seconds"] = time.perf_counter() - t0
    return {"summary": summary, "scenes": rows}, ro, sb
