"""Physics hold test: does a final posture hold the target in MuJoCo?

The project's grasp error (:mod:`tric.core.metrics`) is geometry close to the teacher's objective;
this module asks the physical question instead, with the ``mujoco`` engine (no home-made
simulator). For each final posture ``q`` (B, 14) and its scene:

1. **Scene.** The robot from its URDF (``mujoco.MjSpec.from_file``; the SDH knuckle's
   ``<mimic>`` becomes MuJoCo's joint equality constraint), the table (plane z = 0), the
   obstacles as static geoms and the target as a free body of mass ``object_mass`` (0.2 kg)
   with the scene's shape. Every robot body is gravity-compensated (``gravcomp = 1``), as a real
   arm controller does; the robot is held by position actuators on the 14 actuated joints,
   their torque bounded by the URDF's ``effort`` (arm 9.6-370 N m, fingers 5 N m).
2. **Close** (``close_time``, gravity off): the finger joints that close the hand move their
   targets ``close_extra_deg`` (5 degrees) past the final posture in the closing direction
   (prismatic fingers, e.g. a parallel gripper's: ``close_extra_m`` = 1 cm, servo stiffness
   ``slide_kp`` in N / m, bounded by the URDF's ``effort`` in N).
   A closing joint is one that moves some fingertip along its own pad normal (the tip
   landmark's z axis, the URDF's knowledge): ``s_j = sign(sum_i z_i . dp_i / dq_j)`` with
   ``|z_i . dp_i/dq_j| > 0.5 |dp_i/dq_j|`` for some tip (the knuckle's spread is tangential and
   stays put). With stiffness ``finger_kp`` the 5 degrees squeeze with about
   ``finger_kp * 0.087`` N m per joint when the pads are stopped by the object.
3. **Gravity on** (``settle_time``), the arm held fixed ("turn gravity on" of the issue: the
   targets are in the air, z >= 0.15 m, so this is the same test as lifting the hand).
4. **Disturbances**: a force of ``push_force`` (2 N) on the target's centre along +x, -x, +y,
   -y, +z, -z for ``push_time`` (0.5 s) each, on top of gravity.

The grasp **holds** if the target's centre stays within ``hold_radius`` (2 cm) of where it was
at the start, in the palm frame (the description's palm landmark), at every check (every
``check_every`` s) of the whole test; ``drift`` is the largest such displacement (m). A posture
whose hand geoms (the URDF's boxes, not the capsules) already overlap the target by more than
``max_initial_penetration`` (5 mm, about what the SDH's rubber pads can be indented) is no grasp
and fails: MuJoCo's soft contacts would push the bodies apart with forces no hand exerts, and a
finger embedded in the object can "hold" it with one contact. The test is deterministic (MuJoCo
on one thread, no noise).

Physical parameters (:class:`PhysicsConfig`) are chosen for a real SDH and a light plastic
object, not for any test's outcome: Coulomb friction mu = 0.5 (rubber pads on plastic are 0.5-1;
0.5 is the value the wrench-space quality :mod:`tric.core.grasp_quality` assumes), MuJoCo's default
soft-contact parameters, 1 ms time step, joint armature (reflected rotor inertia) 0.01 kg m^2 on
the arm and 1e-3 kg m^2 on the fingers.
Only the hand (palm and finger links) collides with the target, the table and the obstacles:
the arm's collisions are the geometric figures' business (``max_penetration_m``), and
self-contacts are off (the controller keeps the links apart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import torch

from tric.core import mujoco_scene as mjs

PUSH_DIRECTIONS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


@dataclass
class PhysicsConfig:
    """Numbers of the hold test (``eval.physics=true`` uses these defaults; module docstring for the reasons)."""

    timestep: float = 0.001        # s
    object_mass: float = 0.2       # kg
    friction: float = 0.5          # Coulomb mu, hand vs. target (MuJoCo takes the larger of the pair)
    torsion: float = 0.005         # m, soft-finger torsional friction (condim 4; MuJoCo's default value)
    close_extra_deg: float = 5.0   # the closing joints' targets this far past the final posture
    close_time: float = 0.5        # s, gravity off while the fingers close
    settle_time: float = 0.5       # s, gravity on, no disturbance
    push_force: float = 2.0        # N
    push_time: float = 0.5         # s per direction
    hold_radius: float = 0.02      # m
    finger_kp: float = 20.0        # N m / rad: 5 degrees of squeeze = 1.75 N m per joint
    finger_kv: float = 0.5         # N m s / rad
    close_extra_m: float = 0.01    # m: a prismatic closing joint's target this far past the final posture
    slide_kp: float = 2000.0       # N / m, prismatic finger servos: 1 cm of squeeze = 20 N (a parallel gripper's 20-70 N)
    slide_kv: float = 50.0         # N s / m
    arm_kp: float = 2000.0         # N m / rad
    arm_kv: float = 100.0          # N m s / rad
    arm_armature: float = 0.01     # kg m^2
    finger_armature: float = 1e-3  # kg m^2
    elliptic: bool = True          # elliptic friction cones (MuJoCo's advice for grasping)
    impratio: float = 10.0         # frictional-to-normal impedance ratio (idem: less slip creep)
    max_initial_penetration: float = 0.005  # m: deeper real-geometry overlap of hand and target at the start is no grasp
    check_every: float = 0.01      # s between drift checks (and recorded frames)

    @classmethod
    def from_dict(cls, d) -> "PhysicsConfig":
        from tric.core.settings import checked_fields

        return cls(**checked_fields(cls, d, "physics"))

    @property
    def duration(self) -> float:
        return self.close_time + self.settle_time + len(PUSH_DIRECTIONS) * self.push_time


class PostureError(ValueError):
    """A posture the hold test refuses (NaN, wrong shape, outside the joint limits)."""


def check_postures(robot, q) -> np.ndarray:
    """(B, 14) float64 array of ``q``, or :class:`PostureError` naming the problem."""
    q = torch.as_tensor(q, dtype=torch.float64)
    if q.dim() == 1:
        q = q.unsqueeze(0)
    if q.dim() != 2 or q.shape[1] != robot.dof:
        raise PostureError(f"physics hold test: postures must have shape (B, {robot.dof}), got {tuple(q.shape)}")
    bad = ~torch.isfinite(q)
    if bool(bad.any()):
        b, j = (int(v) for v in bad.nonzero()[0])
        raise PostureError(f"physics hold test: posture {b} has a non-finite value at joint "
                           f"{robot.joint_names[j]} ({float(q[b, j])})")
    lo, hi = robot.lower, robot.upper
    out = (q < lo - 1e-6) | (q > hi + 1e-6)
    if bool(out.any()):
        b, j = (int(v) for v in out.nonzero()[0])
        raise PostureError(f"physics hold test: posture {b} is outside the joint limits at "
                           f"{robot.joint_names[j]}: {float(q[b, j]):.4f} not in "
                           f"[{float(lo[j]):.4f}, {float(hi[j]):.4f}]")
    return q.numpy()


def closing_directions(robot, q: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """(B, 14) in {-1, 0, +1}: the direction each joint closes the hand at ``q`` (module docstring, step 2).

    Central differences of the tip landmarks in float64; arm joints (which move the palm) get 0.
    """
    qt = torch.as_tensor(q, dtype=torch.float64)
    B, n = qt.shape
    tips = robot.description.tips
    k = len(tips)
    names = tips + (robot.description.palm,)
    dq = torch.eye(n, dtype=torch.float64) * eps
    qq = torch.cat([qt.unsqueeze(1) + dq, qt.unsqueeze(1) - dq], 1).reshape(-1, n)  # (B*2n, n)
    T = robot.link_poses(qq, names).reshape(B, 2, n, len(names), 4, 4)
    dp = (T[:, 0, ..., :3, 3] - T[:, 1, ..., :3, 3]) / (2 * eps)  # (B, n, frames, 3)
    z = robot.link_poses(qt, tips)[..., :3, 2]                     # (B, k, 3)
    along = (dp[:, :, :k] * z.unsqueeze(1)).sum(-1)                # (B, n, k)
    norm = torch.linalg.vector_norm(dp[:, :, :k], dim=-1)
    moves_palm = torch.linalg.vector_norm(dp[:, :, k], dim=-1) > 1e-6
    closing = ((along.abs() > 0.5 * norm) & (norm > 1e-6)).any(-1) & ~moves_palm
    sign = torch.sign(along.sum(-1))
    return (sign * closing).numpy()


class HoldModel:
    """The robot's MuJoCo spec, compiled per scene with its target and obstacles."""

    def __init__(self, robot, cfg: PhysicsConfig = PhysicsConfig()):
        self.robot = robot
        self.cfg = cfg
        self.urdf_path = str(robot.path)
        mjs.robot_spec(robot, "physics")  # the file's checks, once, before any scene

    def build(self, target_code: int, target_pose: np.ndarray, target_size: np.ndarray,
              obstacles: Sequence[tuple] = ()):
        """Compile the scene. Returns ``(model, ids)``; ``ids`` names the indices :func:`simulate` uses."""
        import mujoco

        cfg = self.cfg
        spec = mjs.robot_spec(self.robot, "physics")  # static bodies kept: the landmark bodies (palm centre, tips)
        spec.option.timestep = cfg.timestep
        spec.option.gravity = [0.0, 0.0, 0.0]  # switched on after closing
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if cfg.elliptic else mujoco.mjtCone.mjCONE_PYRAMIDAL
        spec.option.impratio = cfg.impratio
        hand = self._hand_bodies(spec)
        palm_frame = self.robot.description.palm
        palm_body = next(b for b in spec.bodies if b.name == palm_frame).parent.name
        for b in spec.bodies:
            if b.name == "world":
                continue
            b.gravcomp = 1.0
        for g in spec.geoms:
            g.friction = [cfg.friction, cfg.torsion, 0.0001]
            g.condim = 4 if cfg.torsion > 0 else 3  # soft pads: torsional friction
            in_hand = g.parent.name in hand
            g.contype = 1 if in_hand else 0
            g.conaffinity = 0  # no self-contacts; the hand meets only what has conaffinity
        world = spec.worldbody
        table = world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2.0, 2.0, 0.01], pos=[0, 0, 0.0])
        table.contype, table.conaffinity, table.name = 0, 1, "table"
        for k, (code, pose, size) in enumerate(obstacles):
            gt, gs = mjs.geom(int(code), np.asarray(size, dtype=float))
            og = world.add_geom(type=gt, size=gs, pos=pose[:3, 3].tolist(), quat=mjs.quat(pose[:3, :3]).tolist())
            og.contype, og.conaffinity, og.name = 0, 1, f"obstacle_{k}"
        gt, gs = mjs.geom(int(target_code), np.asarray(target_size, dtype=float))
        body = world.add_body(name="target", pos=target_pose[:3, 3].tolist(), quat=mjs.quat(target_pose[:3, :3]).tolist())
        body.add_freejoint(name="target_free")
        tg = body.add_geom(type=gt, size=gs, mass=cfg.object_mass, name="target_geom")
        tg.friction = [cfg.friction, cfg.torsion, 0.0001]
        tg.condim = 4 if cfg.torsion > 0 else 3
        tg.contype, tg.conaffinity = 1, 1
        for name in self.robot.joint_names:
            jt = next(x for x in spec.joints if x.name == name)
            finger = jt.parent.name in hand
            jt.armature = cfg.finger_armature if finger else cfg.arm_armature
            kp, kv = (cfg.finger_kp, cfg.finger_kv) if finger else (cfg.arm_kp, cfg.arm_kv)
            if jt.type == mujoco.mjtJoint.mjJNT_SLIDE:  # a prismatic finger: a position servo in N / m
                kp, kv = cfg.slide_kp, cfg.slide_kv
            act = spec.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=kp, kv=kv)
            lim = _effort(self.urdf_path, name)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-lim, lim]
        for jt in spec.joints:  # the mimicked joint is as compliant as the others
            if jt.name not in self.robot.joint_names and jt.name != "target_free":
                jt.armature = cfg.finger_armature
        slides = {jt.name for jt in spec.joints if jt.type == mujoco.mjtJoint.mjJNT_SLIDE}
        for eq in spec.equalities:  # a parallel gripper's coupled fingers: the mimic is rigid, as the gearing
            if eq.type == mujoco.mjtEq.mjEQ_JOINT and {eq.name1, eq.name2} & slides:
                eq.solref = [2 * cfg.timestep, 1.0]
        model = spec.compile()
        ids = {
            "qadr": np.array([model.joint(n).qposadr[0] for n in self.robot.joint_names]),
            "dadr": np.array([model.joint(n).dofadr[0] for n in self.robot.joint_names]),
            "slide": np.array([int(model.joint(n).type[0]) == int(mujoco.mjtJoint.mjJNT_SLIDE) for n in self.robot.joint_names]),
            "target": model.body("target").id,
            "target_qadr": model.joint("target_free").qposadr[0],
            "palm": model.body(palm_frame).id,
            "target_geom": model.geom("target_geom").id,
            "hand_geoms": np.array([g for g in range(model.ngeom) if model.body(model.geom_bodyid[g]).name in hand]),
            "obstacle_geoms": np.array([model.geom(f"obstacle_{k}").id for k in range(len(obstacles))], dtype=int),
            "finger_geoms": np.array([g for g in range(model.ngeom)
                                      if model.body(model.geom_bodyid[g]).name in hand
                                      and model.body(model.geom_bodyid[g]).name != palm_body]),
        }
        return model, ids

    def _hand_bodies(self, spec) -> set:
        """The palm's body and every body below it (the hand)."""
        palm = next(b for b in spec.bodies if b.name == self.robot.description.palm).parent
        out, stack = set(), [palm]
        while stack:
            b = stack.pop()
            out.add(b.name)
            stack.extend(b.bodies)
        return out


_EFFORTS: dict = {}


def _effort(path: str, joint: str) -> float:
    """The URDF ``<limit effort>`` of a joint (N m)."""
    if path not in _EFFORTS:
        import xml.etree.ElementTree as ET

        root = ET.parse(path).getroot()
        _EFFORTS[path] = {j.get("name"): float(j.find("limit").get("effort"))
                          for j in root.iter("joint") if j.find("limit") is not None}
    return _EFFORTS[path][joint]


@dataclass
class HoldResult:
    """Outcome of one hold test."""

    holds: bool
    drift: float                  # m, largest displacement of the target in the palm frame
    initial_penetration: float    # m, deepest overlap of the hand's geoms with the target at the start
    t: np.ndarray = field(repr=False)          # (F,) s, time of each recorded frame
    drift_t: np.ndarray = field(repr=False)    # (F,) m
    frames: list | None = field(default=None, repr=False)  # per frame (geom_xpos (G, 3), geom_xmat (G, 9))
    model: object = field(default=None, repr=False)
    ids: dict | None = field(default=None, repr=False)


def initial_data(model, ids, q: np.ndarray):
    """MjData at the posture ``q`` (14,), the mimicked joint set by the equality's polynomial, after mj_forward."""
    import mujoco

    data = mujoco.MjData(model)
    mjs.set_posture(data, ids["qadr"], mjs.mimic_joints(model), q)
    mujoco.mj_forward(model, data)
    return data


def target_contacts(data, ids) -> list:
    """The contacts of the target's geom in ``data``: ``(depth m, other geom id)`` each, depth > 0 inside
    (MuJoCo's ``dist`` negated), deepest first."""
    tg = ids["target_geom"]
    return sorted(((-float(c.dist), c.geom2 if c.geom1 == tg else c.geom1)
                   for c in data.contact[:data.ncon] if tg in (c.geom1, c.geom2)), reverse=True)


def simulate(model, ids, q: np.ndarray, close_dir: np.ndarray, cfg: PhysicsConfig, record: bool = False) -> HoldResult:
    """Run the test of the module docstring on one compiled scene.

    Parameters
    ----------
    model : mujoco.MjModel
    ids : dict from :meth:`HoldModel.build`
    q : (14,) final posture
    close_dir : (14,) closing direction of each joint (:func:`closing_directions`)
    cfg : PhysicsConfig
    record : bool
        Keep every check's geom poses (for pictures).
    """
    import mujoco

    data = initial_data(model, ids, q)
    tgt, palm = ids["target"], ids["palm"]

    def rel():
        R = data.xmat[palm].reshape(3, 3)
        return R.T @ (data.xpos[tgt] - data.xpos[palm])

    r0 = rel()
    contacts = target_contacts(data, ids)
    pen0 = max(0.0, contacts[0][0]) if contacts else 0.0
    slide = ids.get("slide", np.zeros(len(q), dtype=bool))
    extra = np.where(slide, cfg.close_extra_m, math.radians(cfg.close_extra_deg)) * close_dir
    lo = model.jnt_range[model.actuator_trnid[:, 0], 0]
    hi = model.jnt_range[model.actuator_trnid[:, 0], 1]
    goal = np.clip(q + extra, lo, hi)
    n_check = max(1, int(round(cfg.check_every / cfg.timestep)))
    phases = [(cfg.close_time, False, None), (cfg.settle_time, True, None)]
    phases += [(cfg.push_time, True, np.asarray(d, dtype=float) * cfg.push_force) for d in PUSH_DIRECTIONS]
    ts, drifts, frames = [0.0], [0.0], []
    if record:
        frames.append((data.geom_xpos.copy(), data.geom_xmat.copy()))
    t = 0.0
    for k, (dur, grav, force) in enumerate(phases):
        model.opt.gravity[:] = (0.0, 0.0, -9.81) if grav else (0.0, 0.0, 0.0)
        data.xfrc_applied[tgt] = 0.0
        if force is not None:
            data.xfrc_applied[tgt, :3] = force
        steps = int(round(dur / cfg.timestep))
        done = 0
        while done < steps:
            m = min(n_check, steps - done)
            if k == 0:  # closing: the targets ramp to the goal over the first half of the phase
                a = min(1.0, (done + m) / (0.5 * steps))
                data.ctrl[:] = q + a * (goal - q)
            else:
                data.ctrl[:] = goal
            mujoco.mj_step(model, data, nstep=m)
            done += m
            t += m * cfg.timestep
            ts.append(t)
            drifts.append(float(np.linalg.norm(rel() - r0)))
            if record:
                frames.append((data.geom_xpos.copy(), data.geom_xmat.copy()))
    if not np.isfinite(data.qpos).all():
        raise FloatingPointError("physics hold test: the simulation diverged")
    drift_t = np.asarray(drifts)
    drift = float(drift_t.max())
    holds = drift <= cfg.hold_radius and pen0 <= cfg.max_initial_penetration
    return HoldResult(bool(holds), drift, pen0, np.asarray(ts), drift_t,
                      frames if record else None, model, ids)


def hold_test(robot, q, sb, cfg: PhysicsConfig = PhysicsConfig(), record: bool = False,
              holder: HoldModel | None = None) -> list[HoldResult]:
    """The hold test of the module docstring for final postures of a scene batch.

    Parameters
    ----------
    robot : tric.core.robot.Robot
    q : (B, 14) tensor or array
        Final postures; refused (:class:`PostureError`) if non-finite or outside the joint limits.
    sb : tric.core.scenes.SceneBatch
        The B scenes.
    cfg : PhysicsConfig
    record : bool
        Keep the frames (for :func:`tric.reports.physics_plots.filmstrip`).

    Returns
    -------
    list of B :class:`HoldResult`
    """
    qn = check_postures(robot, q)
    if qn.shape[0] != len(sb):
        raise PostureError(f"physics hold test: {qn.shape[0]} postures for {len(sb)} scenes")
    holder = holder or HoldModel(robot, cfg)
    dirs = closing_directions(robot, qn)
    out = []
    for i in range(len(sb)):  # one MuJoCo scene each: scenes differ in their bodies
        model, ids = holder.build(int(sb.target_code[i]), sb.target_pose[i].detach().cpu().double().numpy(),
                                  sb.target_size[i].detach().cpu().double().numpy(), mjs.obstacles(sb, i))
        out.append(simulate(model, ids, qn[i], dirs[i], cfg, record))
    return out

def assess(robot, q, sb, cfg: PhysicsConfig = PhysicsConfig(), physics: bool = True, holder: HoldModel | None = None,
           record: bool = False) -> list[dict]:
    """Per-scene physical figures of final postures: the evaluator's ``results.json`` entries.

    Returns
    -------
    list of B dicts: ``epsilon`` (Ferrari-Canny, :mod:`tric.core.grasp_quality`), ``contacts`` (how
    many finger links are within 5 mm of the target), and with ``physics`` also
    ``physics_success`` and ``physics_drift_m`` (:func:`hold_test`); with ``record`` the
    :class:`HoldResult` under ``"_hold"``.
    """
    from tric.core import grasp_quality as gq

    qn = check_postures(robot, q)
    if qn.shape[0] != len(sb):
        raise PostureError(f"physics hold test: {qn.shape[0]} postures for {len(sb)} scenes")
    holder = holder or HoldModel(robot, cfg)
    dirs = closing_directions(robot, qn) if physics else None
    code = sb.target_code.cpu().numpy()
    pose = sb.target_pose.detach().cpu().double().numpy()
    size = sb.target_size.detach().cpu().double().numpy()
    out = []
    for i in range(len(sb)):  # one MuJoCo scene each: scenes differ in their bodies
        model, ids = holder.build(int(code[i]), pose[i], size[i], mjs.obstacles(sb, i))
        data = initial_data(model, ids, qn[i])
        p, n, _ = gq.grasp_contacts(model, data, ids["finger_geoms"], ids["target_geom"], int(code[i]),
                                    pose[i], size[i])
        eps = gq.epsilon(p, n, pose[i][:3, 3], gq.object_scale(int(code[i]), size[i]), torsion=cfg.torsion)
        row = {"epsilon": eps, "contacts": int(len(p))}
        if physics:
            r = simulate(model, ids, qn[i], dirs[i], cfg, record)
            row.update(physics_success=r.holds, physics_drift_m=r.drift,
                       physics_initial_penetration_m=r.initial_penetration)
            if record:
                row["_hold"] = r
        out.append(row)
    return out
