"""The project's capsule collision model of one scene, evaluated by MuJoCo's collision engine.

A planner asks one question many thousands of times per scene: is this configuration at least a
given distance from everything, pair by pair? :meth:`tric.core.world.World.clearance` answers it
in batched torch (about 1,100 ATen calls, ~5 ms for one state: it computes every distance
exactly, with a Jacobian path it does not need here). This module asks MuJoCo instead, with the
**same geometry and the same pairs**: the robot's kinematic tree from its URDF
(``mujoco.MjSpec.from_file``, static bodies kept, the mimicked joint set from its equality),
the collision model's capsules (:class:`tric.core.geometry.RobotCollisionModel`: link, segment
and radius of each) as capsule geoms on their links, the table as the plane z = 0, the scene's
obstacles and target as static geoms, and one explicit MuJoCo ``<pair>`` per pair of the
model's layout (table, obstacles, target, contact, self; the URDF's own geoms collide with
nothing). Each pair has a threshold (its kind's margin times the planner's fraction, minus the
pad allowance for contact pairs, as :meth:`tric.core.world.World._distances` shifts them);
MuJoCo reports every pair closer than its ``margin`` (set just above the threshold) and a
state is valid when no reported contact is below its pair's threshold.

One state costs ``mj_kinematics`` + ``mj_collision`` (tens of microseconds; a bounding-sphere
test discards far pairs before any narrow phase). The answers agree with the torch model's up to
the engines' accuracy: capsule-capsule, -sphere and -plane distances are exact in both,
capsule-box and -cylinder are MuJoCo's convex colliders against the torch model's line search
(``tests/test_mujoco_validity.py`` measures the agreement on random states and along motions
across thresholds, in clutter, cylinder and sphere scenes, random scenes and both bundled robots).
Penetration depths differ: by up to 6e-7 m for a capsule in a cylinder, and by up to centimetres
for a capsule deep in a box (``python benchmarks/mujoco_agreement.py`` measures both). Every obstacle pair has a positive threshold, so both call such a
state invalid; a contact pair (a finger in a *box target* by more than a few millimetres, allowed
up to the pad allowance) is where the two could disagree, and the planner's states keep the palm
8 cm or more from the target. It has no gradient: the controllers keep the torch model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from tric.core import mujoco_scene as mjs
from tric.core.control import CONTACT, SCENE, SELF, TARGET


class MujocoValidity:
    """Validity of joint configurations in one scene, by MuJoCo, with the torch model's pairs and thresholds.

    Parameters
    ----------
    world : tric.core.world.World
        The robot (loaded from a URDF file), its collision model and pad allowance.
    sb : tric.core.scenes.SceneBatch
        One scene (batch 1).
    thresholds : sequence of 4 floats
        The smallest allowed distance of a pair per kind, indexed by
        :data:`tric.core.control.SCENE`, ``TARGET``, ``SELF``, ``CONTACT`` (m, before the pad
        allowance, which is subtracted from contact pairs here).
    """

    def __init__(self, world, sb, thresholds):
        import mujoco

        if len(sb.names) != 1:
            raise ValueError(f"MujocoValidity holds one scene, got a batch of {len(sb.names)}")
        robot = world.robot
        path = Path(str(robot.path))
        self._mj = mujoco
        cm = world.collision
        thr = [float(t) for t in thresholds]
        if len(thr) != 4:
            raise ValueError(f"thresholds: one per pair kind (4), got {len(thr)}")
        thr[CONTACT] -= world.pad_allowance
        fallback = " (planner.checker=torch answers the same queries without MuJoCo)"
        spec = mjs.robot_spec(robot, "MuJoCo validity", hint=fallback)
        for g in spec.geoms:  # the URDF's own geometry: not part of the collision model
            g.contype, g.conaffinity = 0, 0
        ends = cm.ends_local64.numpy()
        radii = cm.radii64.numpy()
        caps = []
        for c, link in enumerate(cm.capsule_links):
            body = spec.body(link)
            if body is None:
                raise ValueError(f"MuJoCo validity: no body for the capsule link {link!r}")
            a, b = ends[c]
            g = body.add_geom(name=f"tric_capsule_{c}", contype=0, conaffinity=0)
            if np.linalg.norm(b - a) > 1e-9:
                g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
                g.fromto = np.concatenate([a, b]).tolist()
                g.size = [float(radii[c]), 0.0, 0.0]
            else:  # a segment of length 0 is a sphere
                g.type = mujoco.mjtGeom.mjGEOM_SPHERE
                g.pos = a.tolist()
                g.size = [float(radii[c]), 0.0, 0.0]
            caps.append(g.name)
        world_body = spec.worldbody
        table = world_body.add_geom(name="tric_table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0],
                                    contype=0, conaffinity=0)
        obstacles = []
        for k, (code, pose, size) in enumerate(mjs.obstacles(sb, 0)):
            gt, gs = mjs.geom(int(code), np.asarray(size, dtype=float))
            world_body.add_geom(name=f"tric_obstacle_{k}", type=gt, size=gs, pos=pose[:3, 3].tolist(),
                                quat=mjs.quat(pose[:3, :3]).tolist(), contype=0, conaffinity=0)
            obstacles.append(f"tric_obstacle_{k}")
        tpose = sb.target_pose[0].detach().double().numpy()
        gt, gs = mjs.geom(int(sb.target_code[0]), sb.target_size[0].detach().double().numpy())
        world_body.add_geom(name="tric_target", type=gt, size=gs, pos=tpose[:3, 3].tolist(),
                            quat=mjs.quat(tpose[:3, :3]).tolist(), contype=0, conaffinity=0)
        pairs = [(caps[int(c)], table.name, SCENE) for c in cm.table_capsules]
        pairs += [(caps[c], o, SCENE) for c in range(len(caps)) for o in obstacles]
        pairs += [(caps[int(c)], "tric_target", TARGET) for c in cm.target_capsules]
        pairs += [(caps[int(c)], "tric_target", CONTACT) for c in cm.contact_capsules]
        pairs += [(caps[int(i)], caps[int(j)], SELF) for i, j in cm.self_pairs]
        eps = 1e-3  # report contacts a little beyond the threshold; the test below is exact
        for g1, g2, kind in pairs:
            spec.add_pair(geomname1=g1, geomname2=g2, margin=max(thr[kind], 0.0) + eps, gap=0.0)
        try:
            self.model = model = spec.compile()
        except Exception as exc:
            raise ValueError(f"MuJoCo validity: the scene's MuJoCo model of {path} does not compile: "
                             f"{mjs.one_line(exc)}{fallback}") from None
        self.data = mujoco.MjData(model)
        G = model.ngeom
        self._thr = np.full((G, G), np.inf)  # threshold of each geom pair (inf: no pair)
        for g1, g2, kind in pairs:
            i, j = model.geom(g1).id, model.geom(g2).id
            self._thr[i, j] = self._thr[j, i] = thr[kind]
        self.num_pairs = len(pairs)
        # (P, 2) geom ids and (P,) kinds in the torch model's layout order (MuJoCo sorts its own pair list)
        self.pair_geoms = np.array([[model.geom(g1).id, model.geom(g2).id] for g1, g2, _ in pairs], dtype=int)
        self.pair_kind = np.array([kind for _, _, kind in pairs], dtype=int)
        self._qadr = np.array([model.joint(n).qposadr[0] for n in robot.joint_names])
        self._mimic = mjs.mimic_joints(model)
        self._capsule_geoms = np.array([model.geom(n).id for n in caps])
        self._full = int(mujoco.mjtWarning.mjWARN_CONTACTFULL)
        self.states = 0

    def _forward(self, q: np.ndarray) -> None:
        mjs.set_posture(self.data, self._qadr, self._mimic, q)
        self._mj.mj_kinematics(self.model, self.data)

    def valid(self, q, first: bool = False) -> np.ndarray:
        """(B,) bool: no pair of configurations ``q`` (B, n) below its threshold (joint limits not checked).

        ``first``: stop at the first invalid state (the later entries are then left True; for
        a motion check that only needs to know whether all are valid).
        """
        q = np.asarray(q, dtype=np.float64).reshape(-1, len(self._qadr))
        out = np.ones(q.shape[0], dtype=bool)
        m, d, thr = self.model, self.data, self._thr
        collide = self._mj.mj_collision
        for b in range(q.shape[0]):  # one C call per state: MuJoCo has no batched collision query
            self._forward(q[b])
            collide(m, d)
            if d.warning[self._full].number:  # contacts were dropped: an answer could be wrong
                raise RuntimeError(f"MuJoCo validity: the contact buffer overflowed ({d.ncon} contacts); "
                                   "use planner.checker=torch")
            self.states += 1
            n = d.ncon
            if n:
                g = d.contact.geom[:n]
                out[b] = bool((d.contact.dist[:n] >= thr[g[:, 0], g[:, 1]]).all())
                if first and not out[b]:
                    break
        return out

    def pair_distances(self, q, distmax: float = 0.2) -> np.ndarray:
        """(B, P) MuJoCo's distance (``mj_geomDistance``) of every pair, in the layout order of
        :attr:`pair_geoms`, at configurations ``q`` (B, n); pairs farther than ``distmax`` read ``distmax``.
        For checking against :func:`torch_pair_distances`; :meth:`valid` is the fast query."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, len(self._qadr))
        out = np.empty((q.shape[0], self.num_pairs))
        distance = self._mj.mj_geomDistance
        for b in range(q.shape[0]):
            self._forward(q[b])
            for p, (g1, g2) in enumerate(self.pair_geoms):
                out[b, p] = distance(self.model, self.data, int(g1), int(g2), distmax, None)
        return out

    def capsule_ends(self, q) -> np.ndarray:
        """(C, 2, 3) world segment ends of the capsules at one configuration ``q`` (n,), from MuJoCo's FK."""
        self._forward(np.asarray(torch.as_tensor(q, dtype=torch.float64).reshape(-1)))
        out = np.empty((len(self._capsule_geoms), 2, 3))
        for k, g in enumerate(self._capsule_geoms):
            p, R = self.data.geom_xpos[g], self.data.geom_xmat[g].reshape(3, 3)
            h = self.model.geom_size[g][1] if self.model.geom_type[g] == self._mj.mjtGeom.mjGEOM_CAPSULE else 0.0
            out[k, 0], out[k, 1] = p - h * R[:, 2], p + h * R[:, 2]
        return out


def torch_pair_distances(world, scene, q: torch.Tensor):
    """The torch model's distances of the pairs a :class:`MujocoValidity` of ``scene`` holds, in the same
    order: (B, P) at configurations ``q`` (B, n), the pad allowance taken off contact pairs (as the
    MuJoCo geoms are the bare capsules), and (P,) their kinds."""
    from tric.core.scenes import batch

    d, _, kind = world.clearance(q, batch([scene] * q.shape[0], dtype=q.dtype), jacobian=False)
    valid = torch.isfinite(d[0])  # the padded slots, +inf by World.clearance's contract, have no MuJoCo pair
    d, kind = d[:, valid], kind[valid]
    return d - world.pad_allowance * (kind == CONTACT).to(d.dtype), kind
