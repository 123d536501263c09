"""The robot description: everything tric knows about a robot beyond its URDF.

One file per robot, ``conf/robot/NAME.yaml`` (also the Hydra config group ``robot``), parsed
once into a :class:`RobotDescription` and checked against the URDF by :class:`tric.core.robot.Robot`.
Generic code asks the description for names (landmarks, hand links, the teacher's pre-shape
joints); no module under ``tric/`` names a link, joint or file of any robot, except
:func:`default_description`, which reads the bundled robot's file.

Keys (``conf/robot/lwa3_sdh.yaml`` is the worked example):

``defaults``
    Hydra's defaults list (e.g. the robot's own training and validation sets); ignored here.
``name``
    The robot's name (the file's stem by convention).
``urdf``
    The URDF: a bare file name is one of the bundled URDFs (``urdf/`` in a checkout,
    ``tric/_urdf`` in a wheel), anything else a path; ``null``: the bundled ``NAME.urdf``.
``dof``
    Number of actuated (non-mimic) joints the URDF must have.
``landmarks``
    The robot landmarks of the paper's Sec. 4.1 as frames of the URDF: ``tips`` (two or more
    fingertips; each frame's z axis is the pad normal, pointing from the pad into the grasped
    object), ``digits`` (the lower digits, one per fingertip, same z convention) and ``palm``
    (the palm centre; its z axis is the approach direction, x the closing direction).
``hand``
    ``links``: the finger links, whose capsules may touch the target (contact pairs);
    ``joints``: the hand's joints (the rest are the arm's).
``home``
    The start posture of every method, one number per actuated joint.
``collision``
    ``table_exempt``: links not checked against the table (they stand on it);
    ``self_exclusions``: link pairs left out of self-collision;
    ``splits``: ``{link: n}`` covers that link's primitive by n side-by-side capsules;
    ``pad_allowance`` (m, default 0.03): how deep the finger capsules may indent the target and
    still count as in contact (about how far the capsules reach beyond the pads;
    :class:`tric.core.world.World`).
``sample_scale``
    ``{joint: factor}`` on the noisy samples' sigma (Eq. (12), in rad) for joints in other units
    (a prismatic finger's metres); 1 for the joints not named.
``training``
    Settings of a training run (``python train.py``) that the robot's landmarks call for:
    ``{"features.joints": bool, "model.prune_threshold": float}`` (e.g. a rigid two-finger
    gripper's landmarks give few independent pair features); they replace the config's values.
``teacher``
    ``pre_shapes``: ``{object kind: {joint: posture target}}`` for object kinds ``sphere``,
    ``cylinder``, ``box`` (the grasp's pre-shape; other joints go to ``home``);
    ``pre_shape_precision``: ``{joint: posture precision}`` for those joints.

:func:`RobotDescription.from_dict` refuses unknown keys, wrong types and bad numbers with one
:class:`DescriptionError` naming the file and the key; names missing from the URDF
are refused by :meth:`RobotDescription.check_against`.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

OBJECT_KINDS = ("sphere", "cylinder", "box")
"""Object kinds a pre-shape can be given for (:mod:`tric.core.scenes`' target codes)."""

DEFAULT_ROBOT = "lwa3_sdh"
"""The bundled robot, the description used where none is given."""

_TOP = ("name", "urdf", "dof", "landmarks", "hand", "home", "collision", "teacher", "sample_scale", "training")
_TRAINING = {"features.joints": bool, "model.prune_threshold": float}
_LANDMARKS = ("tips", "digits", "palm")
_HAND = ("links", "joints")
_COLLISION = ("table_exempt", "self_exclusions", "splits", "pad_allowance")
_TEACHER = ("pre_shapes", "pre_shape_precision")


class DescriptionError(ValueError):
    """A robot description that cannot be used; the message names the file and the key."""

    def __init__(self, source, key: str, problem: str):
        self.source, self.key = str(source), key
        super().__init__(f"{source}: {key}: {problem}")


def urdf_dir() -> Path:
    """The directory of the bundled URDFs (installed copy first, then the source tree)."""
    from importlib import resources

    try:
        packaged = resources.files("tric") / "_urdf"
        if packaged.is_dir():
            return Path(str(packaged))
    except (ModuleNotFoundError, FileNotFoundError):  # pragma: no cover - broken install
        pass
    return Path(__file__).resolve().parents[2] / "urdf"


@dataclass(frozen=True)
class RobotDescription:
    """A parsed ``conf/robot/NAME.yaml`` (see the module docstring for the keys)."""

    name: str
    urdf: str | None
    dof: int
    tips: tuple
    digits: tuple
    palm: str
    hand_links: tuple
    hand_joints: tuple
    home: tuple
    table_exempt: tuple = ()
    self_exclusions: tuple = ()
    splits: Mapping = field(default_factory=dict)
    pad_allowance: float = 0.03
    pre_shapes: Mapping = field(default_factory=dict)
    pre_shape_precision: Mapping = field(default_factory=dict)
    sample_scale: Mapping = field(default_factory=dict)
    training: Mapping = field(default_factory=dict)
    source: str = "<dict>"

    # ------------------------------------------------------------------ derived
    @property
    def landmarks(self) -> tuple:
        """The landmark frames in feature order: fingertips, lower digits, palm centre."""
        return self.tips + self.digits + (self.palm,)

    @property
    def urdf_path(self) -> Path:
        """Where the URDF is (:data:`urdf`: a bare name is a bundled file)."""
        if self.urdf is None:
            return urdf_dir() / f"{self.name}.urdf"
        p = Path(self.urdf)
        return urdf_dir() / p if p.parent == Path(".") and not p.is_file() else p

    def landmark_role(self, name: str) -> tuple:
        """``(role, k)`` of a landmark: ``("tip", k)``, ``("digit", k)`` or ``("palm", 0)``."""
        if name in self.tips:
            return "tip", self.tips.index(name)
        if name in self.digits:
            return "digit", self.digits.index(name)
        if name == self.palm:
            return "palm", 0
        raise KeyError(f"{name!r} is no landmark of {self.name} ({self.source})")

    def as_dict(self) -> dict:
        """The description in the file's form (what :meth:`from_dict` reads; the checkpoint's copy)."""
        return json.loads(json.dumps({
            "name": self.name, "urdf": self.urdf, "dof": self.dof,
            "landmarks": {"tips": list(self.tips), "digits": list(self.digits), "palm": self.palm},
            "hand": {"links": list(self.hand_links), "joints": list(self.hand_joints)},
            "home": list(self.home),
            "collision": {"table_exempt": list(self.table_exempt), "self_exclusions": [list(p) for p in self.self_exclusions],
                          "splits": dict(self.splits), "pad_allowance": self.pad_allowance},
            "teacher": {"pre_shapes": {k: dict(v) for k, v in self.pre_shapes.items()},
                        "pre_shape_precision": dict(self.pre_shape_precision)},
            "sample_scale": dict(self.sample_scale), "training": dict(self.training)}))

    def digest(self) -> str:
        """A hash of :meth:`as_dict` (part of :attr:`tric.core.robot.Robot.fingerprint`)."""
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()[:16]

    # ------------------------------------------------------------------ parsing
    @classmethod
    def from_dict(cls, d, source="<dict>") -> "RobotDescription":
        """Parse and validate a mapping (a loaded YAML file or Hydra's ``cfg.robot``).

        Raises
        ------
        DescriptionError
            Naming ``source`` and the first bad key.
        """
        def fail(key, problem):
            raise DescriptionError(source, key, problem)

        if not isinstance(d, Mapping):
            fail("(top level)", f"expected a mapping, got {type(d).__name__}")

        def known(m, keys, where):
            bad = sorted(set(map(str, m)) - set(keys))
            if bad:
                fail(where + str(bad[0]), f"unknown key (known: {', '.join(keys)})")

        def group(key):
            v = d.get(key)
            if v is None:
                return {}
            if not isinstance(v, Mapping):
                fail(key, f"expected a mapping, got {type(v).__name__}")
            return v

        def name(v, key):
            if not isinstance(v, str) or not v.strip():
                fail(key, f"expected a non-empty name, got {v!r}")
            return v

        def names(v, key, min_len=0):
            if v is None:
                v = []
            if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
                fail(key, f"expected a list of names, got {v!r}")
            out = tuple(name(x, f"{key}[{i}]") for i, x in enumerate(v))
            if len(out) < min_len:
                fail(key, f"needs at least {min_len} entries, got {len(out)}")
            if len(set(out)) != len(out):
                fail(key, f"duplicate names in {list(out)}")
            return out

        def number(v, key):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                fail(key, f"expected a finite number, got {v!r}")
            return float(v)

        d = {k: v for k, v in d.items() if k != "defaults"}  # Hydra's defaults list (read directly from the file)
        known(d, _TOP, "")
        for key in ("name", "dof", "landmarks", "hand", "home"):
            if d.get(key) is None:
                fail(key, "missing")
        nm = name(d["name"], "name")
        urdf = d.get("urdf")
        if urdf is not None:
            urdf = name(urdf, "urdf")
        dof = d["dof"]
        if isinstance(dof, bool) or not isinstance(dof, int) or dof < 1:
            fail("dof", f"expected a positive integer, got {dof!r}")
        lm = group("landmarks")
        known(lm, _LANDMARKS, "landmarks.")
        tips = names(lm.get("tips"), "landmarks.tips", 2)
        digits = names(lm.get("digits"), "landmarks.digits")
        if digits and len(digits) != len(tips):
            fail("landmarks.digits", f"one lower digit per fingertip: {len(tips)} tips, {len(digits)} digits")
        palm = name(lm.get("palm"), "landmarks.palm")
        every = tips + digits + (palm,)
        if len(set(every)) != len(every):
            fail("landmarks", f"a frame is named twice in {list(every)}")
        hand = group("hand")
        known(hand, _HAND, "hand.")
        hand_links = names(hand.get("links"), "hand.links", 1)
        hand_joints = names(hand.get("joints"), "hand.joints", 1)
        home = d["home"]
        if isinstance(home, (str, bytes)) or not hasattr(home, "__iter__"):
            fail("home", f"expected a list of {dof} numbers, got {home!r}")
        home = tuple(number(v, f"home[{i}]") for i, v in enumerate(home))
        if len(home) != dof:
            fail("home", f"expected {dof} numbers (dof), got {len(home)}")
        col = group("collision")
        known(col, _COLLISION, "collision.")
        table_exempt = names(col.get("table_exempt"), "collision.table_exempt")
        pairs = []
        for i, p in enumerate(col.get("self_exclusions") or ()):
            pr = names(p, f"collision.self_exclusions[{i}]")
            if len(pr) != 2:
                fail(f"collision.self_exclusions[{i}]", f"expected a pair of link names, got {list(pr)}")
            pairs.append(pr)
        splits = col.get("splits") or {}
        if not isinstance(splits, Mapping):
            fail("collision.splits", f"expected a mapping link: count, got {splits!r}")
        for k, v in splits.items():
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                fail(f"collision.splits.{k}", f"expected a positive integer, got {v!r}")
        pad = number(col.get("pad_allowance", 0.03), "collision.pad_allowance")
        if pad < 0:
            fail("collision.pad_allowance", f"a depth is >= 0, got {pad}")
        te = group("teacher")
        known(te, _TEACHER, "teacher.")
        shapes = te.get("pre_shapes") or {}
        if not isinstance(shapes, Mapping):
            fail("teacher.pre_shapes", f"expected a mapping object kind: {{joint: target}}, got {shapes!r}")
        known(shapes, OBJECT_KINDS, "teacher.pre_shapes.")
        pre = {}
        for kind, m in shapes.items():
            if not isinstance(m, Mapping):
                fail(f"teacher.pre_shapes.{kind}", f"expected a mapping joint: target, got {m!r}")
            pre[str(kind)] = {name(j, f"teacher.pre_shapes.{kind}"): number(v, f"teacher.pre_shapes.{kind}.{j}")
                              for j, v in m.items()}
        prec = te.get("pre_shape_precision") or {}
        if not isinstance(prec, Mapping):
            fail("teacher.pre_shape_precision", f"expected a mapping joint: precision, got {prec!r}")
        precision = {}
        for j, v in prec.items():
            x = number(v, f"teacher.pre_shape_precision.{j}")
            if x < 0:
                fail(f"teacher.pre_shape_precision.{j}", f"a precision is >= 0, got {x}")
            precision[str(j)] = x
        ss = d.get("sample_scale") or {}
        if not isinstance(ss, Mapping):
            fail("sample_scale", f"expected a mapping joint: factor, got {ss!r}")
        scale = {}
        for j, v in ss.items():
            x = number(v, f"sample_scale.{j}")
            if x <= 0:
                fail(f"sample_scale.{j}", f"a factor is > 0, got {x}")
            scale[str(j)] = x
        tr = d.get("training") or {}
        if not isinstance(tr, Mapping):
            fail("training", f"expected a mapping, got {tr!r}")
        known(tr, tuple(_TRAINING), "training.")
        training = {}
        for k, v in tr.items():
            if _TRAINING[k] is bool:
                if not isinstance(v, bool):
                    fail(f"training.{k}", f"expected true or false, got {v!r}")
                training[k] = v
            else:
                x = number(v, f"training.{k}")
                if not 0 < x <= 1:
                    fail(f"training.{k}", f"expected a number in (0, 1], got {x}")
                training[k] = x
        return cls(name=nm, urdf=urdf, dof=dof, tips=tips, digits=digits, palm=palm, hand_links=hand_links,
                   hand_joints=hand_joints, home=home, table_exempt=table_exempt, self_exclusions=tuple(pairs),
                   splits={str(k): int(v) for k, v in splits.items()}, pad_allowance=pad, pre_shapes=pre,
                   pre_shape_precision=precision, sample_scale=scale, training=training, source=str(source))

    @classmethod
    def load(cls, name_or_path) -> "RobotDescription":
        """Read ``conf/robot/NAME.yaml`` (a name) or a YAML file (a path)."""
        import yaml

        from tric.core.paths import conf_dir

        p = Path(name_or_path)
        if p.suffix not in (".yaml", ".yml"):
            p = conf_dir() / "robot" / f"{name_or_path}.yaml"
        try:
            d = yaml.safe_load(p.read_text(encoding="utf-8"))
        except OSError as exc:
            raise DescriptionError(p, "(file)", f"cannot read: {exc.strerror or exc}") from None
        except yaml.YAMLError as exc:
            raise DescriptionError(p, "(file)", f"not valid YAML: {exc}") from None
        return cls.from_dict(d, source=p)

    def check_against(self, joint_names, frames, movable_joints) -> None:
        """Refuse names the URDF lacks (called by :class:`tric.core.robot.Robot`).

        Parameters
        ----------
        joint_names : sequence of str
            The actuated joints.
        frames : collection of str
            Every link/frame.
        movable_joints : collection of str
            Every non-fixed joint (mimic ones included).
        """
        def fail(key, problem):
            raise DescriptionError(self.source, key, problem)

        frames = set(frames)
        for key, vals in (("hand.links", self.hand_links), ("collision.table_exempt", self.table_exempt),
                          ("collision.self_exclusions", [x for p in self.self_exclusions for x in p]),
                          ("collision.splits", list(self.splits))):
            bad = [v for v in vals if v not in frames]
            if bad:
                fail(key, f"link(s) {bad} not in the URDF")
        bad = [j for j in self.hand_joints if j not in movable_joints]
        if bad:
            fail("hand.joints", f"joint(s) {bad} are no movable joints of the URDF")
        for kind, m in self.pre_shapes.items():
            bad = [j for j in m if j not in joint_names]
            if bad:
                fail(f"teacher.pre_shapes.{kind}", f"joint(s) {bad} are no actuated joints of the URDF")
        bad = [j for j in self.pre_shape_precision if j not in joint_names]
        if bad:
            fail("teacher.pre_shape_precision", f"joint(s) {bad} are no actuated joints of the URDF")
        bad = [j for j in self.sample_scale if j not in joint_names]
        if bad:
            fail("sample_scale", f"joint(s) {bad} are no actuated joints of the URDF")


_DEFAULT: dict = {}


def default_description() -> RobotDescription:
    """The bundled robot's description (``conf/robot/lwa3_sdh.yaml``), read once."""
    if "d" not in _DEFAULT:
        _DEFAULT["d"] = RobotDescription.load(DEFAULT_ROBOT)
    return _DEFAULT["d"]
