"""Fuzzing the readers of files from strangers (issue #17): scene files, demonstration files,
checkpoints, URDF edits and config overrides.

Each example must end in success or in the reader's own error (an input error of
:func:`tric.runs.guard.input_errors`, whose message is one line): never another exception (a
traceback of the scripts), never a hang past the per-example deadline, never a change to the
file read. Inputs that load are used a little further (a controller step, a clearance, the
config's dataclasses) so that "success" means usable. Seeded (``derandomize``) and bounded:
the whole file runs in well under a minute on 2 cores.
"""

from __future__ import annotations


import io
import re
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tric.runs.guard import input_errors

FUZZ = settings(max_examples=40, deadline=timedelta(seconds=20), derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
GOOD_SCENE = ("scenes:\n  - name: a\n    target: {shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3], rpy: [0, 0, 0]}\n"
              "    obstacles:\n      - {shape: box, size: [0.1, 0.3, 0.02], position: [0.5, 0.0, 0.45]}\n"
              "  - name: b\n    target: {shape: cylinder, radius: 0.05, length: 0.3, position: [0.55, 0.0, 0.3]}\n")


def expect_ok_or_input_error(fn, *args):
    """``fn(*args)``; returns its result or None on an input error (checked to be one line)."""
    try:
        return fn(*args)
    except input_errors() as exc:
        assert "\n" not in str(exc) and str(exc), repr(exc)
        assert "Traceback" not in str(exc)
        return None


def mutate_text(text: str, data) -> str:
    """Random edits of ``text``: replace, insert or delete short pieces, or swap in odd tokens."""
    tokens = ["nan", ".nan", "-.inf", "1.0e+300", "-1", "0", "", "[", "]", "{", "}", ":", "&a", "*a", "!!python/object:os.system",
              "\x00", "\t", "'", '"', "\\", "1e9", "-0.0", "true", "null", "~", "- ", "\n", "  ", "é", "\ufeff"]
    for _ in range(data.draw(st.integers(1, 6))):
        i = data.draw(st.integers(0, len(text)))
        n = data.draw(st.integers(0, 8))
        token = data.draw(st.one_of(st.sampled_from(tokens), st.text(max_size=6)))
        text = text[:i] + token + text[i + n:]
    return text


# ----------------------------------------------------------------------------- scene files
json_like = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers(-10**20, 10**20)
                         | st.text(max_size=10),
                         lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=5),
                         max_leaves=30)
shape_like = st.fixed_dictionaries({"shape": st.sampled_from(["sphere", "box", "cylinder", "cone", 3])},
                                   optional={"radius": json_like, "length": json_like, "size": json_like,
                                             "position": st.lists(st.floats(-2e3, 2e3) | json_like, max_size=4),
                                             "rpy": st.lists(st.floats(allow_nan=True), max_size=4)})
scene_like = st.fixed_dictionaries({"name": st.text(max_size=5) | json_like, "target": shape_like | json_like},
                                   optional={"obstacles": st.lists(shape_like, max_size=4) | json_like})


@FUZZ
@given(data=st.data())
def test_fuzz_scene_files(tmp_path, data):
    from tric.core.scenes import load_scene_file

    kind = data.draw(st.sampled_from(["bytes", "mutated", "structured", "random_yaml"]))
    if kind == "bytes":
        blob = data.draw(st.binary(max_size=3000))
    elif kind == "mutated":
        blob = mutate_text(GOOD_SCENE, data).encode("utf-8", "surrogatepass")
    elif kind == "structured":
        blob = yaml.safe_dump({"scenes": data.draw(st.lists(scene_like, max_size=4))}).encode()
    else:
        blob = yaml.safe_dump(data.draw(json_like)).encode()
    p = tmp_path / "scenes.yaml"
    p.write_bytes(blob)
    scenes = expect_ok_or_input_error(load_scene_file, p)
    assert p.read_bytes() == blob
    if scenes is not None:
        from tric.core.scenes import batch

        sb = batch(scenes)
        assert torch.isfinite(sb.target_pose).all() and torch.isfinite(sb.obstacle_size).all()


# ----------------------------------------------------------------------------- demonstrations
@pytest.fixture(scope="module")
def demo_bytes(tmp_path_factory, robot):
    from tric.runs.dataset import save_demonstrations
    from tric.core.scenes import parse_scenes

    path = tmp_path_factory.mktemp("fz") / "d.npz"
    q = torch.zeros(2, 4, robot.dof, dtype=torch.float64).clamp(robot.lower, robot.upper)
    save_demonstrations(path, q, torch.tensor([3, 2]), parse_scenes(yaml.safe_load(GOOD_SCENE)))
    return path.read_bytes()


arrays = st.one_of(
    st.builds(lambda shape, v: np.full(shape, v), st.lists(st.integers(0, 5), max_size=4).map(tuple),
              st.floats(allow_nan=True) | st.integers(-5, 5)),
    st.builds(np.array, st.text(max_size=40)),
    st.builds(lambda s: np.array(s, dtype="S"), st.text(alphabet="abc", max_size=5)),
    st.just(np.zeros((2, 4, 14))), st.just(np.array([3, 2])), st.just(np.array([0, 9])),
    st.just(np.array(GOOD_SCENE)), st.just(np.array(GOOD_SCENE.replace("0.5, 0.0, 0.3", "0.0, 0.0, 0.1"))),
)


@FUZZ
@given(data=st.data())
def test_fuzz_demonstration_files(tmp_path, robot, demo_bytes, data):
    from tric.runs.dataset import load_demonstrations

    kind = data.draw(st.sampled_from(["flip", "truncate", "members", "bytes"]))
    if kind == "flip":
        b = bytearray(demo_bytes)
        for _ in range(data.draw(st.integers(1, 8))):
            b[data.draw(st.integers(0, len(b) - 1))] = data.draw(st.integers(0, 255))
        blob = bytes(b)
    elif kind == "truncate":
        blob = demo_bytes[: data.draw(st.integers(0, len(demo_bytes)))]
    elif kind == "members":
        names = data.draw(st.lists(st.sampled_from(["q", "lengths", "scenes", "extra"]), min_size=1, max_size=4, unique=True))
        buf = io.BytesIO()
        np.savez(buf, **{n: data.draw(arrays) for n in names})
        blob = buf.getvalue()
    else:
        blob = data.draw(st.binary(max_size=2000))
    p = tmp_path / "demos.npz"
    p.write_bytes(blob)
    out = expect_ok_or_input_error(load_demonstrations, p, robot)
    assert p.read_bytes() == blob
    if out is not None:
        q, lengths, scenes = out
        assert torch.isfinite(q).all() and len(scenes) == q.shape[0] == lengths.shape[0]


# ----------------------------------------------------------------------------- checkpoints
@pytest.fixture(scope="module")
def ckpt_setup(tmp_path_factory, robot, make_tiny_checkpoint):
    from tric.core.scenes import parse_scenes
    from tric.core.world import World

    path = make_tiny_checkpoint(tmp_path_factory.mktemp("ck") / "checkpoint.pt", robot)
    return path.read_bytes(), torch.load(path, weights_only=True), World(robot), parse_scenes(yaml.safe_load(GOOD_SCENE))[:1]


def _paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


odd_values = st.one_of(st.none(), st.integers(-3, 10**6), st.floats(allow_nan=True), st.text(max_size=5),
                       st.lists(st.integers(0, 5), max_size=3), st.just(torch.tensor([float("nan")])),
                       st.just(torch.zeros(0)), st.just(torch.zeros(3, 3)), st.just(torch.tensor([10**6])),
                       st.just({}), st.just(torch.zeros(2, dtype=torch.long)))


@settings(FUZZ, max_examples=30)
@given(data=st.data())
def test_fuzz_checkpoints(tmp_path, robot, ckpt_setup, data):
    import copy

    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import evaluate

    raw, good, world, scenes = ckpt_setup
    kind = data.draw(st.sampled_from(["edit", "edit", "flip", "bytes"]))
    p = tmp_path / "checkpoint.pt"
    if kind == "edit":
        ck = copy.deepcopy(good)
        for _ in range(data.draw(st.integers(1, 3))):
            paths = list(_paths(ck))
            if not paths:
                break
            path = data.draw(st.sampled_from(paths))
            parent = ck
            for k in path[:-1]:
                parent = parent[k]
            if data.draw(st.booleans()):
                parent.pop(path[-1])
            else:
                parent[path[-1]] = data.draw(odd_values)
        torch.save(ck, p)
    elif kind == "flip":
        b = bytearray(raw)
        for _ in range(data.draw(st.integers(1, 6))):
            b[data.draw(st.integers(0, len(b) - 1))] = data.draw(st.integers(0, 255))
        p.write_bytes(bytes(b))
    else:
        p.write_bytes(data.draw(st.binary(max_size=3000)))
    before = p.read_bytes()
    out = expect_ok_or_input_error(controller_from_checkpoint, p, robot)
    assert p.read_bytes() == before
    if out is not None:  # a checkpoint that loads drives the robot
        res, ro, _ = evaluate(out[0], scenes, world, ControllerConfig(steps=2))
        assert torch.isfinite(ro.q).all()


# ----------------------------------------------------------------------------- URDF edits
@pytest.fixture(scope="module")
def urdf_numbers(urdf_text):
    """(start, end) of every numeric attribute value in the bundled URDF."""
    return [m.span(2) for m in re.finditer(r'(xyz|rpy|radius|length|size|lower|upper|multiplier|offset|velocity|effort)="([^"]*)"',
                                           urdf_text)]


@settings(FUZZ, max_examples=25)
@given(data=st.data())
def test_fuzz_urdf_edits(urdf_text, urdf_numbers, data):
    from tric.core.robot import Robot
    from tric.core.scenes import Scene, Shape, batch
    from tric.core.world import World

    text = urdf_text
    for _ in range(data.draw(st.integers(1, 3))):
        a, b = data.draw(st.sampled_from(urdf_numbers))
        value = data.draw(st.one_of(st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e300", "-0.02", "abc", "", "0 0",
                                                     "1 2 3 4", "nan nan nan"]),
                                    st.floats(-10, 10).map(str), st.lists(st.floats(-5, 5), min_size=3, max_size=3)
                                    .map(lambda v: " ".join(map(str, v)))))
        text = text[:a] + value + text[b:]
    if data.draw(st.booleans()):  # and maybe delete an element
        tags = [m.start() for m in re.finditer(r"<(origin|limit|axis|collision|mimic)\b", text)]
        i = data.draw(st.sampled_from(tags))
        j = text.index(">", i) + 1
        text = text[:i] + text[j:] if text[j - 2] == "/" else text
    robot = expect_ok_or_input_error(Robot, text, "edited.urdf")
    if robot is not None:  # a robot that loads has finite geometry everywhere tric looks
        q = robot.clamp(torch.zeros(2, robot.dof, dtype=torch.float64))
        T = robot.forward_kinematics(q)
        assert torch.isfinite(T).all()
        world = World(robot)
        d, _, _ = world.clearance(q, batch([Scene("a", Shape.sphere(0.05, (0.5, 0.0, 0.3)))] * 2), jacobian=False)
        assert not torch.isnan(d).any()


# ----------------------------------------------------------------------------- config overrides
@pytest.fixture(scope="module")
def base_cfgs():
    from hydra import compose, initialize_config_dir

    conf = Path(__file__).resolve().parent.parent / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return compose(config_name="config"), compose(config_name="evaluate", overrides=["method=teacher"])


@settings(FUZZ, max_examples=80)
@given(data=st.data())
def test_fuzz_config_overrides(base_cfgs, data):
    from omegaconf import OmegaConf, open_dict
    from omegaconf.errors import OmegaConfBaseException

    from tric.core.control import ControllerConfig
    from tric.runs.dataset import DataConfig
    from tric.runs.schema import full_schema, validate
    from tric.methods.teacher.controller import TeacherConfig

    app = data.draw(st.sampled_from(["train", "evaluate"]))
    cfg = (base_cfgs[0] if app == "train" else base_cfgs[1]).copy()
    keys = sorted(full_schema()) + ["foo", "train.bogus", "eval.bogus", "model.hidden", "control.stepz"]
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(keys))
        value = data.draw(st.one_of(st.none(), st.booleans(), st.integers(-5, 100), st.floats(allow_nan=True),
                                    st.text(max_size=4), st.lists(st.floats(-1, 2), max_size=3), st.just("???")))
        try:
            with open_dict(cfg):
                OmegaConf.update(cfg, key, value, force_add=True)
        except OmegaConfBaseException:  # OmegaConf cannot even hold it (a list over a group): Hydra refuses it first
            assume(False)
    if _validated(validate, cfg, app):  # passed: the readers of the config accept it too
        plain = OmegaConf.to_container(cfg, resolve=True)
        ControllerConfig.from_dict(plain["control"])
        TeacherConfig.from_dict(plain["teacher"])
        if app == "train":
            DataConfig.from_dict(plain["data"])


def _validated(validate, cfg, app) -> bool:
    try:
        validate(cfg, app)
        return True
    except input_errors():
        return False
