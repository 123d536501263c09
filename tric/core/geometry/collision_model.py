"""The robot's collision model: capsules fitted to the URDF primitives, self and world pairs, batched distances."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from tric.core.geometry._util import _cross, _half_dims, _shapes, shape_code
from tric.core.geometry.capsules import _capsule_capsule, _capsule_primitive, capsule_capsule_distance, capsule_primitive_distance
from tric.core.geometry.scene import CollisionDistances, CollisionScene, PreparedScene, Primitives
from tric.core.geometry.sdf import sdf_primitive
from tric.core.robot import masked_to_actuated


@dataclass(frozen=True)
class CapsuleFit:
    """How one capsule covers (part of) a URDF collision primitive, in the link frame.

    Attributes
    ----------
    link : str
    shape : str
        The URDF primitive it covers.
    part : tuple of int
        ``(i, n)``: capsule ``i`` of the ``n`` that cover the primitive together.
    a, b : (3,) ndarray
        Segment endpoints in the link frame.
    radius : float
    overshoot : float
        Largest distance from a point of this capsule to the primitive (one-sided Hausdorff
        distance): how much free space it gives away at worst.
    extent_overshoot : (3,) ndarray
        How far the capsule reaches beyond the primitive's faces along the primitive's local
        x, y, z (max over both signs of the support-function difference); e.g. for the palm
        cylinder the z entry is the inflation of its top face.
    volume_ratio : float
        Capsule volume / primitive volume (for a split primitive: summed over its capsules,
        overlaps counted twice).
    """

    link: str
    shape: str
    part: tuple
    a: np.ndarray
    b: np.ndarray
    radius: float
    overshoot: float
    extent_overshoot: np.ndarray
    volume_ratio: float


def _min_volume_segment(rho: float, c: float, samples: int = 4001):
    """Half-length ``e`` and radius ``R`` of the smallest-volume capsule containing a box or
    cylinder of half-length ``c`` along the capsule axis and cross-section radius ``rho``.

    A capsule with half-segment ``e <= c`` and ``R = sqrt(rho^2 + (c - e)^2)`` passes exactly
    through the end rims (cylinder) or corners (box); being convex it contains their convex
    hull, the primitive. ``e`` is picked on a grid over [0, c].
    """
    es = np.linspace(0.0, c, samples)
    Rs = np.sqrt(rho ** 2 + (c - es) ** 2)
    i = int(np.argmin(2 * np.pi * Rs ** 2 * es + 4.0 / 3.0 * np.pi * Rs ** 3))
    return float(es[i]), float(Rs[i]) * (1 + 1e-12)  # rounding: corners stay inside


def _fit_capsules(prim, n: int = 1):
    """Capsules (link frame) that together contain ``prim``.

    ``n = 1``: one capsule along the primitive's long axis: cylinders along their axis
    (``rho = r``), boxes along their longest edge (``rho`` = half-diagonal of the
    cross-section), spheres as zero-length capsules; segment length by
    :func:`_min_volume_segment`.

    ``n > 1`` ("slab cover"): the primitive is cut into ``n`` equal slabs and each slab's
    bounding box gets its own full-length capsule whose radius is the box's cross-section
    half-diagonal, so the radius shrinks toward the primitive's half-thickness. Box: capsules
    along the longest edge, slabs stacked across the middle edge. Flat cylinder
    (``2 r > length``): capsules along local x lying in the disc's plane, slabs stacked along
    local y (slab ``i`` spans ``y in [y_i - w, y_i + w]``, ``w = r / n``, and its part of the
    disc fits in ``|x| <= sqrt(r^2 - m_i^2)`` with ``m_i`` the slab's smallest ``|y|``).

    Returns
    -------
    list of (a, b, R) in the link frame, and the volume ratio (sum of capsule volumes over the
    primitive's volume)
    """
    sz = np.asarray(prim.size, dtype=np.float64)
    boxes = []  # (centre (3,), capsule axis (3,), rho, half-length) in the primitive frame
    if prim.shape == "sphere":
        if n != 1:
            raise ValueError(f"{prim.link}: a sphere cannot be split into capsules")
        vol = 4.0 / 3.0 * np.pi * sz[0] ** 3
        parts = [(np.zeros(3), np.zeros(3), float(sz[0]))]
    else:
        if prim.shape == "cylinder":
            r, c = float(sz[0]), 0.5 * float(sz[1])
            vol = np.pi * r * r * 2 * c
            if n == 1:
                boxes.append((np.zeros(3), np.array([0.0, 0.0, 1.0]), r, c))
            else:
                if not 2 * r > 2 * c:
                    raise ValueError(f"{prim.link}: only a flat cylinder (diameter > length) can be split")
                w = r / n
                for i in range(n):
                    y = -r + (2 * i + 1) * w
                    m = 0.0 if abs(y) <= w else abs(y) - w
                    boxes.append((np.array([0.0, y, 0.0]), np.array([1.0, 0.0, 0.0]),
                                  float(np.hypot(w, c)), float(np.sqrt(r * r - m * m))))
        elif prim.shape == "box":
            h = 0.5 * sz
            vol = float(np.prod(sz))
            order = np.argsort(-h, kind="stable")  # longest, middle, thinnest
            k, j, l = (int(v) for v in order)
            w = h[j] / n
            for i in range(n):
                centre = np.zeros(3)
                centre[j] = -h[j] + (2 * i + 1) * w
                boxes.append((centre, np.eye(3)[k], float(np.hypot(w, h[l])), float(h[k])))
        else:  # pragma: no cover - Robot only produces the three shapes
            raise ValueError(f"unknown collision primitive shape '{prim.shape}'")
        parts = []
        for centre, axis, rho, c in boxes:
            # one capsule: smallest volume; a slab cover: full-length segments, so the radius is
            # the slab's cross-section half-diagonal (the point of splitting is a thin radius)
            e, R = _min_volume_segment(rho, c) if n == 1 else (c, rho * (1 + 1e-12))
            parts.append((centre - e * axis, centre + e * axis, R))
    Rm, tm = prim.origin[:3, :3], prim.origin[:3, 3]
    out = [(tm + Rm @ a, tm + Rm @ b, R) for a, b, R in parts]
    cap_vol = sum(np.pi * R * R * np.linalg.norm(b - a) + 4.0 / 3.0 * np.pi * R ** 3 for a, b, R in parts)
    return out, cap_vol / vol


def _extent_overshoot(prim, a, b, R) -> np.ndarray:
    """(3,) support-function excess of the capsule over the primitive along its local +-x, y, z."""
    Rm, tm = prim.origin[:3, :3], prim.origin[:3, 3]
    al, bl = Rm.T @ (a - tm), Rm.T @ (b - tm)
    out = np.zeros(3)
    for i in range(3):
        cap = max(abs(al[i]), abs(bl[i])) + R  # both signs: max |coordinate| + R
        if prim.shape == "sphere":
            ext = prim.size[0]
        elif prim.shape == "box":
            ext = 0.5 * prim.size[i]
        else:
            ext = prim.size[0] if i < 2 else 0.5 * prim.size[1]
        out[i] = cap - ext
    return out


def _overshoots(prims, ends: np.ndarray, radii: np.ndarray, directions: int = 256, steps: int = 20) -> np.ndarray:
    """One-sided Hausdorff distance from each capsule to its primitive (how far it reaches out).

    The distance to a convex body is convex and every capsule point is a convex combination of
    points on the two end spheres, so the maximum lies on one of them: ``max_u sdf(c + R u)``.
    It is found by sampling ``directions`` unit vectors per end sphere, then from the four best
    samples the monotone fixed-point iteration ``u <- n(c + R u)`` (``n`` the outward normal).

    Parameters
    ----------
    prims : list of CollisionPrimitive, one per capsule
    ends : (C, 2, 3) ndarray
    radii : (C,) ndarray

    Returns
    -------
    (C,) ndarray
    """
    C = len(prims)
    i = np.arange(directions) + 0.5
    phi, th = np.arccos(1 - 2 * i / directions), np.pi * (1 + 5 ** 0.5) * i
    u = torch.tensor(np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], -1))
    code = torch.tensor([shape_code(p.shape) for p in prims]).view(C, 1)
    pose = torch.tensor(np.stack([p.origin for p in prims]), dtype=torch.float64).view(C, 1, 4, 4)
    size = torch.tensor([list(p.size) + [0.0] * (3 - len(p.size)) for p in prims], dtype=torch.float64).view(C, 1, 3)
    c = torch.tensor(ends, dtype=torch.float64)                                   # (C, 2, 3)
    R = torch.tensor(radii, dtype=torch.float64).view(C, 1, 1)
    pts = (c.unsqueeze(2) + R.unsqueeze(-1) * u).reshape(C, -1, 3)               # (C, 2K, 3)
    f = sdf_primitive(pts, code, pose, size)
    best = f.topk(4, dim=1).indices                                               # (C, 4)
    uu = u.repeat(2, 1)[best]                                                     # (C, 4, 3)
    cc = c[torch.arange(C).view(C, 1), best // directions]                        # (C, 4, 3)
    # minorise-maximise: the distance is convex, so dist(c + R n) >= dist(x) + R (1 - n . u) >= dist(x)
    # for the outward normal n at x = c + R u; iterating u <- n climbs to a stationary point
    fv = sdf_primitive(cc + R * uu, code, pose, size)
    for _ in range(steps):
        _, n = sdf_primitive(cc + R * uu, code, pose, size, return_normal=True)
        fc = sdf_primitive(cc + R * n, code, pose, size)
        up = fc > fv
        uu, fv = torch.where(up.unsqueeze(-1), n, uu), torch.where(up, fc, fv)
    return torch.maximum(fv.amax(1), f.amax(1)).numpy()


class RobotCollisionModel:
    """Capsule model of the robot and its signed distances to scenes and to itself.

    Every URDF collision primitive (:attr:`tric.core.robot.Robot.collision_primitives`) is covered
    by capsules that contain it (:func:`_fit_capsules`): one capsule per primitive along its
    long axis (cylinders along their axis, boxes along their longest edge with a radius covering
    the cross-section's diagonal, spheres as zero-length capsules; segment length chosen for the
    smallest volume), or, for the links in ``splits``, several side-by-side capsules.
    :attr:`fits` records per capsule how far it reaches beyond the primitive (``overshoot``,
    the one-sided Hausdorff distance, and ``extent_overshoot`` along the primitive's axes) and
    the volume ratio; :meth:`describe` prints them. For the bundled robot (the Schunk arm and hand): arm modules
    1-4 mm radially and 37-59 mm at their ends (volume x1.3-2.5); the palm, split in three,
    3.9 mm above its face and 26-38 mm at its rim; knuckle boxes 3-12 mm; finger boxes
    6-7 mm beside the pads (a 28 x 30 mm section under a circle of 20.8 mm radius) and
    17 mm past their ends (volume x2.0-2.9).

    Pairs
    -----
    * table: capsules not in ``table_exempt`` vs the plane ``z = table_height``;
    * obstacles: every capsule vs every obstacle slot;
    * target: capsules not in :attr:`target_exempt_links` vs the target;
    * self: capsule pairs not excluded at construction. Excluded are (1) capsules on the same
      link, (2) parent/child links (through links without capsules), (3) every link pair with
      a capsule pair closer than ``self_margin`` at ``q = 0`` (all capsule pairs of those two
      links; this covers overlapping siblings and links one joint apart that overlap near the
      joint), (4) ``extra_self_exclusions``. :attr:`self_excluded` records each excluded
      capsule pair with its reason; :attr:`self_pair_links` names the pairs kept. For the
      bundled robot (default arguments): the 17 parent/child link pairs, and two pairs that
      overlap at ``q = 0``: the base column and the upper arm at the shoulder (-20 mm) and the
      wrist link and the palm (-2.7 mm); 158 capsule pairs are kept. The three finger bases on the palm are 15 mm apart at ``q = 0`` and stay apart
      over the knuckle's range, so their pairs are kept.

    Jacobians (:meth:`evaluate`) are analytic. For a witness point ``p`` moving with its link and
    the unit normal ``n`` of the distance at ``p``, ``d(dist)/d(theta_j) = n . (z_j x (p - o_j))``
    for the revolute chain joints ``j`` that move the link and ``n . z_j`` for the prismatic ones,
    written as the product of the wrench ``(p x n, n)`` with the joint twist ``(z_j, o_j x z_j)``
    (revolute) or ``(0, z_j)`` (prismatic); the chain joints map to the actuated ones by
    ``robot.coupling()``. For a self pair the two links' contributions share the wrench and their
    common ancestors cancel.

    Parameters
    ----------
    robot : tric.core.robot.Robot
    table_exempt : sequence of str or None
        Links not checked against the table (``None``: the description's
        ``collision.table_exempt``, the links that stand on it).
    target_exempt : sequence of str or None
        Links not checked against the target. ``None``: the description's ``hand.links``
        (fingers and knuckles): fingertip contact with the target is the goal, while palm and
        arm must stay out of it.
    contact : bool
        Also give the *contact* pairs: the ``target_exempt`` capsules (the fingers) vs. the target,
        group ``"contact"`` (the caller decides how much indentation counts as contact).
    self_collision : bool
        Include self-collision pairs.
    self_margin : float
        Pairs closer than this at ``q = 0`` are excluded from self-collision.
    extra_self_exclusions : sequence of (str, str)
        More link pairs to exclude.
    points, iters : int
        Capsule-box/cylinder search resolution (module docstring).
    splits : dict of str to int or None
        Cover a link's primitive by that many side-by-side capsules (:func:`_fit_capsules`).
        ``None``: the description's ``collision.splits`` (the bundled robot's palm in three: one
        capsule would inflate the flat palm's top face by 32 mm and the target sphere at the
        palm centre would penetrate it; three inflate it by 3.9 mm). ``{}``: one capsule per
        primitive.
    pad_distance : float
        Distance reported for padded (invalid) obstacle slots.
    """

    def __init__(self, robot, table_exempt: Sequence[str] | None = None,
                 target_exempt: Sequence[str] | None = None, self_collision: bool = True,
                 self_margin: float = 0.0, extra_self_exclusions: Sequence[tuple] = (),
                 splits: dict | None = None, points: int = 16, iters: int = 4, pad_distance: float = 10.0,
                 contact: bool = False):
        self.robot = robot
        self.contact = bool(contact)
        desc = robot.description
        if table_exempt is None:
            table_exempt = desc.table_exempt
        if target_exempt is None:
            target_exempt = desc.hand_links
        prims = list(robot.collision_primitives)
        if not prims:
            raise ValueError(f"{robot.path}: no collision primitives to build a collision model from")
        links = set(robot.frame_to_idx)
        for name, arg in (("table_exempt", table_exempt), ("target_exempt", target_exempt or ()),
                          ("extra_self_exclusions", [x for p in extra_self_exclusions for x in p])):
            bad = sorted(set(arg) - links)
            if bad:
                raise ValueError(f"{name}: unknown link(s) {bad}")
        self.points, self.iters, self.pad_distance = int(points), int(iters), float(pad_distance)
        if self.points < 3 or self.iters < 1:
            raise ValueError("the capsule search needs points >= 3 and iters >= 1")

        if splits is None:
            splits = {k: v for k, v in desc.splits.items() if k in {p.link for p in prims}}
        splits = dict(splits)
        bad = sorted(set(splits) - {p.link for p in prims})
        if bad:
            raise ValueError(f"splits: link(s) {bad} have no collision primitive")
        rows = []  # (primitive, part, n, a, b, R, volume ratio)
        for p in prims:
            n = int(splits.get(p.link, 1))
            parts, vr = _fit_capsules(p, n)
            rows += [(p, i, n, a, b, R, vr) for i, (a, b, R) in enumerate(parts)]
        ends_local = np.stack([np.stack([r[3], r[4]]) for r in rows])
        radii = np.array([r[5] for r in rows])
        over = _overshoots([r[0] for r in rows], ends_local, radii)
        self.fits = [CapsuleFit(p.link, p.shape, (i, n), a, b, R, float(o), _extent_overshoot(p, a, b, R), vr)
                     for (p, i, n, a, b, R, vr), o in zip(rows, over)]
        self.capsule_links = [f.link for f in self.fits]
        self.radii64 = torch.tensor(radii, dtype=torch.float64)
        self.ends_local64 = torch.tensor(np.stack(ends_local), dtype=torch.float64)
        self.capsule_frames = torch.tensor(robot.frame_indices(self.capsule_links), dtype=torch.long)

        C = len(self.capsule_links)
        cap_links = set(self.capsule_links)
        self.table_exempt_links = tuple(table_exempt)
        self.target_exempt_links = tuple(target_exempt)
        self.table_capsules = torch.tensor([c for c in range(C) if self.capsule_links[c] not in table_exempt],
                                           dtype=torch.long)
        self.target_capsules = torch.tensor([c for c in range(C) if self.capsule_links[c] not in target_exempt],
                                            dtype=torch.long)
        self.contact_capsules = torch.tensor([c for c in range(C) if self.contact and
                                              self.capsule_links[c] in target_exempt], dtype=torch.long)

        # joint masks: which chain joints move each capsule's link
        A = robot.ancestor_mask(torch.float64).to(torch.float64)
        self._cap_joint_mask64 = A[:, self.capsule_frames].T.contiguous()           # (C, n_chain)
        self.self_pairs = torch.zeros(0, 2, dtype=torch.long)
        self._cache = {}

        # self-collision pairs
        def capsule_parent(link):
            p = robot.parent_link.get(link)
            while p is not None and p not in cap_links:
                p = robot.parent_link.get(p)
            return p

        extra = {frozenset(p) for p in extra_self_exclusions}
        self.self_excluded = []
        candidates = []
        for i in range(C):
            for j in range(i + 1, C):
                li, lj = self.capsule_links[i], self.capsule_links[j]
                if li == lj:
                    self.self_excluded.append((li, lj, "same link"))
                elif capsule_parent(li) == lj or capsule_parent(lj) == li:
                    self.self_excluded.append((li, lj, "parent/child"))
                elif frozenset((li, lj)) in extra:
                    self.self_excluded.append((li, lj, "extra"))
                else:
                    candidates.append((i, j))
        pairs = []
        if candidates:
            q0 = torch.zeros(1, robot.dof, dtype=torch.float64)
            ends = self.capsules(robot.forward_kinematics(q0))[0][0]
            ci = torch.tensor(candidates, dtype=torch.long)
            d0 = capsule_capsule_distance(ends[ci[:, 0], 0], ends[ci[:, 0], 1], self.radii64[ci[:, 0]],
                                          ends[ci[:, 1], 0], ends[ci[:, 1], 1], self.radii64[ci[:, 1]])
            closest = {}  # per link pair: the smallest capsule distance at q = 0
            for (i, j), dist in zip(candidates, d0.tolist()):
                key = (self.capsule_links[i], self.capsule_links[j])
                closest[key] = min(dist, closest.get(key, np.inf))
            for (i, j) in candidates:
                key = (self.capsule_links[i], self.capsule_links[j])
                if closest[key] < self_margin:
                    self.self_excluded.append((*key, f"within {self_margin:g} m at q = 0 ({closest[key]:+.4f} m)"))
                else:
                    pairs.append((i, j))
        if not self_collision:
            pairs = []
        self.self_pairs = torch.tensor(pairs, dtype=torch.long).reshape(-1, 2)
        self.self_pair_links = [(self.capsule_links[i], self.capsule_links[j]) for i, j in pairs]
        self._cache = {}  # pairs changed: rebuild the cached index tensors

    # ------------------------------------------------------------------ construction helpers
    def describe(self) -> str:
        """A table of the capsules: radius, segment length, overshoot, per-axis extent overshoot, volume ratio."""
        rows = [f"{'link':22s} {'shape':8s} {'part':4s} {'radius':>7s} {'seg':>7s} {'oversh':>7s} "
                f"{'ext x':>7s} {'ext y':>7s} {'ext z':>7s} {'vol x':>6s}"]
        for f in self.fits:
            ex = f.extent_overshoot
            rows.append(f"{f.link:22s} {f.shape:8s} {f.part[0] + 1}/{f.part[1]:<2d} {f.radius:7.4f} "
                        f"{np.linalg.norm(f.b - f.a):7.4f} {f.overshoot:7.4f} {ex[0]:7.4f} {ex[1]:7.4f} {ex[2]:7.4f} "
                        f"{f.volume_ratio:6.2f}")
        return "\n".join(rows)

    @property
    def num_capsules(self) -> int:
        return len(self.capsule_links)

    def _consts(self, dtype, device):
        key = (dtype, torch.device(device))
        if key not in self._cache:
            self._cache[key] = dict(
                ends_T=self.ends_local64.transpose(1, 2).unsqueeze(1).to(dtype=dtype, device=device),  # (C,1,3,2)
                radii=self.radii64.to(dtype=dtype, device=device),
                frames=self.capsule_frames.to(device),
                table=self.table_capsules.to(device),
                target=self.target_capsules.to(device),
                contact=self.contact_capsules.to(device),
                pairs=self.self_pairs.to(device),
                capmask=self._cap_joint_mask64.to(dtype=dtype, device=device),
                E=self.robot.coupling(dtype, device),
                layouts={},
            )
            k = self._cache[key]
            k["pi"], k["pj"] = (x.contiguous() for x in k["pairs"].unbind(-1))
            r = k["radii"].unsqueeze(-1)                                          # (C, 1)
            k["r_i"], k["r_j"] = r[k["pi"]], r[k["pj"]]
            k["half"] = (0.5 * torch.linalg.vector_norm(self.ends_local64[:, 1] - self.ends_local64[:, 0], dim=-1)).to(
                dtype=dtype, device=device)                                       # (C,) half lengths
        return self._cache[key]

    # ------------------------------------------------------------------ capsules
    @staticmethod
    def _ends(T: torch.Tensor, k) -> torch.Tensor:
        """(3, 2, C, B) world endpoints (a view): ``[:, 0]`` is ``a``, ``[:, 1]`` is ``b``."""
        Tc = T.index_select(0, k["frames"])                                       # (C, B, 4, 4)
        return (Tc[..., :3, :3] @ k["ends_T"] + Tc[..., :3, 3:]).permute(2, 3, 0, 1)

    def capsules(self, T: torch.Tensor):
        """World capsules from an FK result.

        Parameters
        ----------
        T : (F, B, 4, 4) tensor from ``robot.forward_kinematics(q)``

        Returns
        -------
        ends : (B, C, 2, 3) tensor
            Segment endpoints (world).
        radii : (C,) tensor
            Same order as :attr:`capsule_links`.
        """
        k = self._consts(T.dtype, T.device)
        return self._ends(T, k).permute(3, 2, 1, 0), k["radii"]

    # ------------------------------------------------------------------ distances (autograd-friendly)
    def primitive_distances(self, T: torch.Tensor, prims: Primitives) -> torch.Tensor:
        """Every capsule against every slot of ``prims`` (no exemptions).

        Parameters
        ----------
        T : (F, B, 4, 4) tensor
        prims : Primitives with batch B (or 1)

        Returns
        -------
        (B, C, O) tensor
            Invalid slots hold ``pad_distance``. Differentiable by autograd.
        """
        ends, radii = self.capsules(T)
        B = ends.shape[0]
        prims = self._batch(prims, B, T.dtype, T.device)
        d = capsule_primitive_distance(ends[:, :, None, 0], ends[:, :, None, 1], radii[None, :, None],
                                       prims.shape[:, None], prims.pose[:, None], prims.size[:, None],
                                       self.points, self.iters)
        return torch.where(prims.mask()[:, None], d, torch.full_like(d, self.pad_distance))

    def table_distances(self, T: torch.Tensor, table_height: float = 0.0) -> torch.Tensor:
        """(B, C_t) signed heights above the table of the capsules in :attr:`table_capsules`."""
        k = self._consts(T.dtype, T.device)
        z = self._ends(T, k)[2].index_select(1, k["table"])                      # (2, Ct, B)
        return (z.amin(0) - table_height - k["radii"][k["table"]].unsqueeze(-1)).T

    def self_distances(self, T: torch.Tensor) -> torch.Tensor:
        """(B, S) signed distances of the pairs in :attr:`self_pairs`."""
        k = self._consts(T.dtype, T.device)
        X = self._ends(T, k)
        pi, pj = k["pairs"].unbind(-1)
        r = k["radii"].unsqueeze(-1)
        Xi, Xj = X.index_select(2, pi), X.index_select(2, pj)
        return _capsule_capsule(Xi[:, 0], Xi[:, 1], r[pi], Xj[:, 0], Xj[:, 1], r[pj], False)[0].T

    # ------------------------------------------------------------------ flattened pairs + Jacobian
    @staticmethod
    def _batch(prims: Primitives, B: int, dtype, device) -> Primitives:
        if prims.pose.dtype != dtype or prims.pose.device != device:
            prims = prims.to(dtype=dtype, device=device)
        if prims.batch == B:
            return prims
        if prims.batch != 1:
            raise ValueError(f"scene has batch {prims.batch}, configurations have batch {B}")
        ex = lambda x: None if x is None else x.expand(B, *x.shape[1:])  # noqa: E731
        return Primitives(ex(prims.shape), ex(prims.pose), ex(prims.size), ex(prims.valid))

    def _layout(self, k, n_obs: int, n_tgt: int, table: bool):
        key = (n_obs, n_tgt, table)
        if key not in k["layouts"]:
            dev = k["frames"].device
            C = self.num_capsules
            tab = k["table"] if table else k["table"][:0]
            obs_c = torch.arange(C, device=dev).repeat_interleave(n_obs)
            obs_o = torch.arange(n_obs, device=dev).repeat(C)
            tgt_c = k["target"].repeat_interleave(n_tgt)
            tgt_o = torch.arange(n_tgt, device=dev).repeat(len(k["target"]))
            con_c = k["contact"].repeat_interleave(n_tgt)
            con_o = torch.arange(n_tgt, device=dev).repeat(len(k["contact"]))
            pi, pj = k["pairs"].unbind(-1)
            sizes = [len(tab), len(obs_c), len(tgt_c), len(con_c), len(pi)]
            starts = np.cumsum([0] + sizes)
            groups = {g: slice(int(starts[n]), int(starts[n + 1]))
                      for n, g in enumerate(("table", "obstacles", "target", "contact", "self"))
                      if g != "contact" or self.contact}
            capsule = torch.cat([tab, obs_c, tgt_c, con_c, pi])
            other = torch.cat([torch.full_like(tab, -1), obs_o, tgt_o, con_o, pj])
            cm = k["capmask"]
            jmask = torch.cat([cm[tab], cm[obs_c], cm[tgt_c], cm[con_c], cm[pi] - cm[pj]])  # (P, n_chain)
            prim_c = torch.cat([obs_c, tgt_c, con_c])
            r = k["radii"].unsqueeze(-1)                                          # (C, 1)
            normal = torch.zeros(3, len(tab), 1, dtype=r.dtype, device=dev)
            normal[2] = 1.0  # the table's
            k["layouts"][key] = dict(groups=groups, capsule=capsule, other=other, jmask=jmask, prim_c=prim_c,
                                     prim_o=torch.cat([obs_o, tgt_o + n_obs, con_o + n_obs]), tab=tab,
                                     r_tab=r[tab], r_prim=r[prim_c], table_normal=normal,
                                     num_pairs=int(starts[-1]))
        return k["layouts"][key]

    def prepare(self, scene: CollisionScene | None, batch: int, dtype=torch.float64, device="cpu") -> PreparedScene:
        """The scene's part of :meth:`evaluate`, laid out per pair (pass it to :meth:`evaluate`).

        Parameters
        ----------
        scene : CollisionScene or None
            ``None``: table at z = 0 and self-collision only.
        batch : int
            Number of configurations ``B`` it will be evaluated for (the scene's batch, or any
            for a scene of batch 1).
        dtype, device
            Those of the configurations.

        Returns
        -------
        PreparedScene
        """
        scene = CollisionScene() if scene is None else scene
        B, device = int(batch), torch.device(device)
        k = self._consts(dtype, device)
        obs = scene.obstacles if scene.obstacles is not None else Primitives.empty(B, dtype, device)
        tgt = scene.target if scene.target is not None else Primitives.empty(B, dtype, device)
        obs, tgt = self._batch(obs, B, dtype, device), self._batch(tgt, B, dtype, device)
        lay = self._layout(k, obs.num, tgt.num, scene.table_height is not None)
        shapes = R = tr = h = prim_valid = None
        vs = [torch.ones(len(lay["tab"]), B, dtype=torch.bool, device=device)]
        po = lay["prim_o"]
        if len(po):
            code = torch.cat([obs.shape, tgt.shape], 1).T.index_select(0, po)     # (P2, B)
            pose = torch.cat([obs.pose, tgt.pose], 1).permute(2, 3, 1, 0).index_select(2, po)  # (4, 4, P2, B)
            size = torch.cat([obs.size, tgt.size], 1).permute(2, 1, 0).index_select(1, po)     # (3, P2, B)
            valid = torch.cat([obs.mask(), tgt.mask()], 1).T.index_select(0, po)
            shapes = _shapes(code)
            R, tr, h = pose[:3, :3], pose[:3, 3], _half_dims(shapes, size)
            prim_valid = None if bool(valid.all()) else valid
            vs.append(valid)
        vs.append(torch.ones(len(k["pi"]), B, dtype=torch.bool, device=device))
        valid = torch.cat(vs, 0).T.contiguous()                                   # (B, P)
        return PreparedScene(scene, B, dtype, device, lay, shapes, R, tr, h, prim_valid, valid, bool(valid.all()))

    def evaluate(self, q: torch.Tensor, scene: CollisionScene | PreparedScene | None = None,
                 T: torch.Tensor | None = None, jacobian: bool = True, axes=None) -> CollisionDistances:
        """All signed distances robot-vs-scene and self, flattened to ``P`` pairs, with ``d/dq``.

        Parameters
        ----------
        q : (B, 14) tensor
        scene : CollisionScene, PreparedScene or None
            ``None``: table at z = 0 and self-collision only. A :class:`PreparedScene` (from
            :meth:`prepare`, for ``B`` configurations in ``q``'s dtype and device) saves
            laying the scene out again.
        T : (F, B, 4, 4) tensor or None
            ``robot.forward_kinematics(q)`` if already computed.
        jacobian : bool
            Compute the analytic Jacobian.
        axes : (z, o) tensors or None
            ``robot.joint_axes_world(T)`` if already computed (a :class:`tric.core.kinematics.Kinematics`
            has them).

        Returns
        -------
        CollisionDistances
            ``d`` is differentiable by autograd as well (through FK).
        """
        q = self.robot.check_q(q)
        if T is None:
            T = self.robot.forward_kinematics(q)
        B = q.shape[0]
        prep = scene if isinstance(scene, PreparedScene) else self.prepare(scene, B, T.dtype, T.device)
        _check_prepared(prep, B, T)
        k = self._consts(T.dtype, T.device)
        lay = prep.layout
        X = self._ends(T, k)                                                      # (3, 2, C, B)

        ds, ss, ns = [], [], []
        # table: the lower endpoint decides (exact)
        tab = lay["tab"]
        if len(tab):
            Xt = X.index_select(2, tab)                                           # (3, 2, Ct, B)
            za, zb = Xt[2].unbind(0)
            low = za <= zb
            ds.append(torch.minimum(za, zb) - prep.scene.table_height - lay["r_tab"])
            ss.append(torch.where(low, Xt[:, 0], Xt[:, 1]))
            ns.append(lay["table_normal"].expand(3, len(tab), B))
        # obstacles and target: one batched capsule-primitive call, pairs first
        pc = lay["prim_c"]
        if len(pc):
            Xp = X.index_select(2, pc)
            d, s, n = _capsule_primitive(Xp[:, 0], Xp[:, 1], lay["r_prim"], prep.shapes, prep.R, prep.tr, prep.h,
                                         self.points, self.iters)
            ds.append(d if prep.prim_valid is None else torch.where(prep.prim_valid, d, self.pad_distance))
            ss.append(s)
            ns.append(n)
        # self
        pi, pj = k["pi"], k["pj"]
        if len(pi):
            Xi, Xj = X.index_select(2, pi), X.index_select(2, pj)
            d, p1, _, n = _capsule_capsule(Xi[:, 0], Xi[:, 1], k["r_i"], Xj[:, 0], Xj[:, 1], k["r_j"], True)
            ds.append(d)
            ss.append(p1)
            ns.append(n)
        if ds:
            d = torch.cat(ds, 0)                                                  # (P, B)
            s, n = torch.cat(ss, 1), torch.cat(ns, 1)                              # (3, P, B)
        else:
            d = T.new_zeros(0, B)
            s = n = T.new_zeros(3, 0, B)
        J = None
        if jacobian:
            J = self._jacobian(T, s, n, lay["jmask"], k, axes)                    # (B, P, 14)
            if not prep.all_valid:
                J = J * prep.valid.unsqueeze(-1)
        return CollisionDistances(d.T.contiguous(), J, prep.valid, lay["groups"], lay["capsule"],
                                  lay["other"], s.permute(2, 1, 0), n.permute(2, 1, 0))

    def clear(self, q: torch.Tensor, scene: PreparedScene, shift: torch.Tensor, margin: float = 1e-4) -> torch.Tensor:
        """Whether every pair of :meth:`evaluate` is clear: ``(d + shift).min(-1) >= 0`` per row.

        The same answer as ``(evaluate(q, scene, jacobian=False).d + shift).min(-1).values >= 0``
        (the test that drawn noisy samples are collision-free), computed with self pairs pruned:
        a capsule's points lie within its half length ``h`` of its midpoint ``m``, so the capsule
        distance is at least ``|m_i - m_j| - h_i - h_j - r_i - r_j``. Only entries (pair, row)
        whose bound plus ``shift`` is at most ``margin`` get the exact distance, elementwise by
        the same code on the gathered entries; the others are clear by more than ``margin``,
        far above the rounding of either computation. Table and primitive pairs are exact.

        Parameters
        ----------
        q : (B, 14) tensor
        scene : PreparedScene
            From :meth:`prepare` for ``B`` configurations in ``q``'s dtype and device.
        shift : (P,) or (B, P) tensor
            Added to every pair's distance (``+inf`` ignores a pair).
        margin : float
            Bound above which a self pair is not computed exactly (m).

        Returns
        -------
        (B,) bool tensor
        """
        T = self.robot.kinematics(q, axes=False).T  # checks q; LevelFK: the library's poses, bit for bit, faster
        B = T.shape[1]
        _check_prepared(scene, B, T)
        k = self._consts(T.dtype, T.device)
        lay = scene.layout
        X = self._ends(T, k)                                                      # (3, 2, C, B)
        ok = torch.ones(B, dtype=torch.bool, device=T.device)
        groups = lay["groups"]
        tab, pc = lay["tab"], lay["prim_c"]
        shift = shift.expand(B, lay["num_pairs"]).T.contiguous()                  # (P, B)
        if len(tab):  # as in evaluate: the lower endpoint decides
            Xt = X.index_select(2, tab)
            d = torch.minimum(Xt[2, 0], Xt[2, 1]) - scene.scene.table_height - lay["r_tab"]
            ok &= ((d + shift[:len(tab)]).amin(0) >= 0)
        if len(pc):
            Xp = X.index_select(2, pc)
            d = _capsule_primitive(Xp[:, 0], Xp[:, 1], lay["r_prim"], scene.shapes, scene.R, scene.tr, scene.h,
                                   self.points, self.iters)[0]
            d = d if scene.prim_valid is None else torch.where(scene.prim_valid, d, self.pad_distance)
            ok &= ((d + shift[len(tab):len(tab) + len(pc)]).amin(0) >= 0)
        pi, pj = k["pi"], k["pj"]
        if len(pi):
            sh = shift[groups["self"]]                                            # (Ps, B)
            mid = X.sum(1) * 0.5                                                  # (3, C, B)
            dm = mid.index_select(1, pi) - mid.index_select(1, pj)                # (3, Ps, B)
            gap = (dm[0] * dm[0]).addcmul_(dm[1], dm[1]).addcmul_(dm[2], dm[2]).sqrt_()  # (Ps, B); not a dim-0 norm (slow)
            reach = (k["half"][pi] + k["half"][pj] + k["radii"][pi] + k["radii"][pj]).unsqueeze(1)
            near = (gap - reach + sh <= margin).nonzero()                        # (N, 2): pair, row
            if len(near):
                p, b = near.unbind(1)
                C = X.shape[2]
                Xf = X.reshape(3, 2, C * B)
                Xi, Xj = Xf.index_select(2, pi[p] * B + b), Xf.index_select(2, pj[p] * B + b)  # (3, 2, N)
                d = _capsule_capsule(Xi[:, 0], Xi[:, 1], k["r_i"][p, 0], Xj[:, 0], Xj[:, 1], k["r_j"][p, 0], False)[0]
                hit = (d + sh[p, b]) < 0
                ok.index_fill_(0, b[hit], False)
        return ok

    def _jacobian(self, T, s, n, jmask, k, axes=None):
        """(B, P, 14) from witness points ``s`` and normals ``n`` ((3, P, B) tensors)."""
        z, o = self.robot.joint_axes_world(T) if axes is None else axes           # (n_chain, B, 3)
        twist = torch.cat([z, torch.linalg.cross(o, z)], -1)                      # revolute joints
        if self.robot.has_prismatic:  # prismatic: (0, z)
            pri = self.robot.prismatic_mask(T.dtype, T.device).view(-1, 1, 1)
            twist = torch.where(pri, torch.cat([torch.zeros_like(z), z], -1), twist)
        s, n = s.detach(), n.detach()
        wrench = torch.cat([_cross(s, n), n], 0).permute(2, 1, 0)                 # (B, P, 6)
        Jc = torch.bmm(wrench.contiguous(), twist.permute(1, 2, 0).contiguous())  # (B, P, n_chain)
        return masked_to_actuated(Jc, jmask, k["E"], self.robot.actuated_columns(Jc.device))  # (B, P, 14)

    def distances_and_jacobian(self, q: torch.Tensor, scene: CollisionScene | None = None,
                               T: torch.Tensor | None = None):
        """Signed distances and their analytic Jacobian.

        Parameters
        ----------
        q : (B, 14) tensor
        scene : CollisionScene or None
        T : (F, B, 4, 4) tensor or None

        Returns
        -------
        d : (B, P) tensor
        J : (B, P, 14) tensor
            Pair layout in :meth:`layout`; padded slots hold ``pad_distance`` and zero rows.
        """
        r = self.evaluate(q, scene, T, jacobian=True)
        return r.d, r.J

    def distances(self, q: torch.Tensor, scene: CollisionScene | None = None, T: torch.Tensor | None = None):
        """(B, P) signed distances (no Jacobian; differentiable by autograd)."""
        return self.evaluate(q, scene, T, jacobian=False).d

    def layout(self, scene: CollisionScene | None = None) -> dict:
        """Where each group of pairs sits in ``P`` for ``scene`` (dict of str to slice)."""
        scene = CollisionScene() if scene is None else scene
        k = self._consts(torch.float64, "cpu")
        n_obs = 0 if scene.obstacles is None else scene.obstacles.num
        n_tgt = 0 if scene.target is None else scene.target.num
        return dict(self._layout(k, n_obs, n_tgt, scene.table_height is not None)["groups"])


def _check_prepared(prep: PreparedScene, B: int, T: torch.Tensor) -> None:
    """A scene prepared for ``B`` configurations in FK ``T``'s dtype and device, or one clear error."""
    if prep.batch != B or prep.dtype != T.dtype or prep.device != T.device:
        raise ValueError(f"scene prepared for {prep.batch} configurations ({prep.dtype}, {prep.device}), "
                         f"got {B} ({T.dtype}, {T.device})")
