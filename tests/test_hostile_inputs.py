"""Hostile inputs (issue #17): every case of the issue is refused with one line naming the file or
key, before any work, or handled; inputs are bounded; the cache is locked; killed writes leave
nothing behind. The fuzzed versions are in ``tests/test_fuzz.py``; the subprocess runs (exit
codes, two runs at once, SIGKILL) in ``tests/test_runs_reliability.py``."""

from __future__ import annotations

import io
import os
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from tric.runs.checkpoint import CheckpointError, controller_from_checkpoint
from tric.runs.dataset import DemonstrationError, load_demonstrations, save_demonstrations
from tric.core.errors import RobotModelError
from tric.core.robot import Robot
from tric.core.scenes import Scene, SceneError, Shape, check_scenes_for_robot, load_scene_file
from tric.runs.schema import ConfigError, validate

CONF = Path(__file__).resolve().parent.parent / "conf"
GOOD_SCENE = "scenes:\n  - name: a\n    target: {shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3]}\n"


def one_line(exc) -> str:
    text = str(exc)
    assert "\n" not in text and text, text
    return text


# ----------------------------------------------------------------------------- configs
def compose(overrides, name="config"):
    from hydra import compose as hcompose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return hcompose(config_name=name, overrides=list(overrides))


@pytest.mark.parametrize("override, key", [
    ("model.K=1.5", "model.K"), ("control.steps=abc", "control.steps"), ("loss.alpha_g=abc", "loss.alpha_g"),
    ("data.sigma=-1", "data.sigma"), ("data.N=5", "data.N"), ("seed=abc", "seed"), ("model.K=abc", "model.K"),
    ("loss.alpha_n=-1", "loss.alpha_n"), ("control.steps=0", "control.steps"),
    ("train.iterations=0", "train.iterations"), ("+foo=1", "foo"), ("+train.bogus=1", "train.bogus"),
    ("+eval.bogus=1", "eval.bogus"), ("loss.alpha_w=nan", "loss.alpha_w"), ("model.K=true", "model.K"),
    ("data.M=61", "data.M"), ("+model.hidden=4", "model.hidden"), ("control.backtrack=[1.0,0]", "control.backtrack"),
    ("data.single_joint=2", "data.single_joint"), ("+teacher.bogus=1", "teacher.bogus"),
    ("+teacher.home=false", "teacher.home"), ("+teacher.home=abc", "teacher.home"),  # found by test_fuzz
    ("train.threads=0", "train.threads"), ("train.threads=abc", "train.threads"),
])
def test_bad_training_config_is_refused_naming_the_key(override, key):
    with pytest.raises(ConfigError) as e:
        validate(compose([override]), "train")
    assert one_line(e.value).startswith(key), e.value


@pytest.mark.parametrize("overrides", [["method=teacher", "checkpoint=X"], [], ["method=student"]])
def test_bad_evaluate_config_is_refused(overrides):
    with pytest.raises(ConfigError) as e:
        validate(compose(overrides, "evaluate"), "evaluate")
    one_line(e.value)


@pytest.mark.parametrize("overrides", [[], ["model=dpl_mse"], ["model=tric_linear", "data.N=9"], ["experiment=cylinder"],
                                       ["experiment=obstacle"], ["model.K=0", "loss.alpha_g=0", "data.M=20", "seed=1"]])
def test_good_configs_pass(overrides):
    validate(compose(overrides), "train")


def test_every_shipped_config_validates():
    """Every experiment and model composes and validates (the schema covers what the project ships)."""
    for exp in sorted(p.stem for p in (CONF / "experiment").glob("*.yaml")):
        validate(compose([f"experiment={exp}"]), "train")
    for model in sorted(p.stem for p in (CONF / "model").glob("*.yaml")):
        validate(compose([f"model={model}"]), "train")
    validate(compose(["method=teacher"], "evaluate"), "evaluate")


def test_schema_has_an_entry_for_every_declared_key():
    """A key a config file declares but the schema does not check would pass unchecked: add it."""
    from tric.runs.schema import CLOSED_GROUPS, declared_keys, full_schema

    schema = full_schema()
    missing = sorted(k for k in declared_keys() if "." in k and k.split(".")[0] in CLOSED_GROUPS and k not in schema
                     and not any(k.startswith(s + ".") for s, v in schema.items() if v.type == "any"))
    assert not missing, f"add these keys to tric/runs/schema.py SCHEMA: {missing}"


# ----------------------------------------------------------------------------- URDFs
@pytest.mark.parametrize("edit, words", [
    (lambda t: _joint_attr(t, "origin", "xyz", "0 nan 0"), "non-finite <origin>"),
    (lambda t: _joint_attr(t, "origin", "rpy", "0 0 inf"), "non-finite <origin>"),
    (lambda t: t.replace('lower="', 'lower="nan" x="', 1), "non-finite <limit"),
    (lambda t: _first_radius(t, "-0.02"), "size"),
    (lambda t: _first_radius(t, "0"), "size"),
])
def test_bad_numbers_in_the_urdf_are_refused(urdf_text, edit, words):
    text = edit(urdf_text)
    assert text != urdf_text
    with pytest.raises(RobotModelError) as e:
        Robot(text, "edited.urdf")
    assert words in one_line(e.value)


def _joint_attr(text, tag, attr, value):
    i = text.index('type="revolute"')
    j = text.index(f'<{tag} ', i)
    a = text.index(f'{attr}="', j) + len(attr) + 2
    return text[:a] + value + text[text.index('"', a):]


def _first_radius(text, value):
    i = text.index("<collision>")
    j = text.index('radius="', i) + len('radius="')
    k = text.index('"', j)
    return text[:j] + value + text[k:]


def test_binary_and_oversized_urdf_are_refused(tmp_path, monkeypatch):
    p = tmp_path / "bin.urdf"
    p.write_bytes(bytes(range(256)) * 10)
    with pytest.raises(RobotModelError):
        Robot.load(p)
    big = tmp_path / "big.urdf"
    big.write_text("<robot>" + " " * (2 * 2**20) + "</robot>")
    monkeypatch.setenv("TRIC_MAX_URDF_MB", "1")
    with pytest.raises(RobotModelError, match="TRIC_MAX_URDF_MB"):
        Robot.load(big)


# ----------------------------------------------------------------------------- scene files
def _scene_file(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


@pytest.mark.parametrize("text, words", [
    (bytes(range(256)) * 4, "UTF-8"),
    (GOOD_SCENE.replace("0.05", "1.0e+300"), "TRIC_MAX_SIZE_M"),
    (GOOD_SCENE.replace("0.5, 0.0", "1.0e+9, 0.0"), "TRIC_MAX_COORDINATE_M"),
    (GOOD_SCENE.replace("0.05", ".nan"), "non-finite"),
    (GOOD_SCENE.replace("0.05", "1e300"), "expected a number"),
    ("a: &a [1, 2]\nb: *a\n", "alias"),
    ("scenes: [\n", "YAML"),
    ("- 1\n- 2\n", "mapping"),
    ("", "mapping"),
])
def test_bad_scene_files_are_refused(tmp_path, text, words):
    with pytest.raises(SceneError) as e:
        load_scene_file(_scene_file(tmp_path, text))
    assert words in one_line(e.value)


def test_alias_bomb_is_refused_before_expansion(tmp_path):
    """A billion-laughs scene file: refused from the event stream, nothing is expanded."""
    obst = "{shape: box, size: [0.01, 0.01, 0.01], position: [0.2, 0.3, 0.1]}"
    lines = ["o0: &o0 [" + ", ".join([obst] * 10) + "]"]
    for k in range(1, 9):
        lines.append(f"o{k}: &o{k} [" + ", ".join([f"*o{k - 1}"] * 10) + "]")
    lines.append("scenes:\n  - name: a\n    target: {shape: sphere, radius: 0.05, position: [0.5, 0, 0.3]}\n    obstacles: *o8")
    with pytest.raises(SceneError, match="alias"):
        load_scene_file(_scene_file(tmp_path, "\n".join(lines)))


def test_scene_counts_and_file_size_are_bounded(tmp_path, monkeypatch):
    many = "scenes:\n" + "".join(f"  - name: s{i}\n    target: {{shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3]}}\n"
                                 for i in range(30))
    monkeypatch.setenv("TRIC_MAX_SCENES", "20")
    with pytest.raises(SceneError, match="TRIC_MAX_SCENES"):
        load_scene_file(_scene_file(tmp_path, many))
    monkeypatch.setenv("TRIC_MAX_SCENES", "30")
    assert len(load_scene_file(_scene_file(tmp_path, many))) == 30
    obst = "".join(f"      - {{shape: box, size: [0.01, 0.01, 0.01], position: [0.2, {0.02 * i}, 0.1]}}\n" for i in range(5))
    text = GOOD_SCENE + "    obstacles:\n" + obst
    monkeypatch.setenv("TRIC_MAX_OBSTACLES", "4")
    with pytest.raises(SceneError, match="TRIC_MAX_OBSTACLES"):
        load_scene_file(_scene_file(tmp_path, text))
    monkeypatch.setenv("TRIC_MAX_OBSTACLES", "5")
    assert len(load_scene_file(_scene_file(tmp_path, text))[0].obstacles) == 5
    monkeypatch.setenv("TRIC_MAX_SCENE_FILE_MB", "0.001")
    with pytest.raises(SceneError, match="TRIC_MAX_SCENE_FILE_MB"):
        load_scene_file(_scene_file(tmp_path, many))
    monkeypatch.setenv("TRIC_MAX_YAML_NODES", "50")
    monkeypatch.setenv("TRIC_MAX_SCENE_FILE_MB", "8")
    with pytest.raises(SceneError, match="TRIC_MAX_YAML_NODES"):
        load_scene_file(_scene_file(tmp_path, many))


def test_bad_limit_setting_is_one_line(tmp_path, monkeypatch):
    from tric.core.limits import LimitError

    monkeypatch.setenv("TRIC_MAX_SCENES", "lots")
    with pytest.raises(LimitError, match="TRIC_MAX_SCENES"):
        load_scene_file(_scene_file(tmp_path, GOOD_SCENE))


@pytest.mark.parametrize("position, words", [((100.0, 0.0, 0.3), "reach"), ((0.0, 0.0, 0.1), "fixed link")])
def test_targets_out_of_reach_or_inside_the_base_are_refused(robot, position, words):
    with pytest.raises(SceneError) as e:
        check_scenes_for_robot([Scene("far", Shape.sphere(0.05, position))], robot, "s.yaml")
    assert words in one_line(e.value) and "far" in str(e.value)


def test_reach_is_a_true_bound(robot, random_q):
    """No posture puts a landmark beyond Robot.reach (the bound the scene check uses)."""
    q = random_q(robot, 500, 5)
    p = robot.link_poses(q, list(robot.landmarks))[..., :3, 3]
    assert float(p.norm(dim=-1).max()) <= robot.reach
    assert robot.reach < 1.5 * float(p.norm(dim=-1).max())


def test_built_in_scene_sets_pass_the_robot_check(robot):
    from tric.core.scenes import available_scene_sets, load_scene_set

    for name in available_scene_sets():
        if name != "file":
            check_scenes_for_robot(load_scene_set(name), robot, name)


# ----------------------------------------------------------------------------- demonstrations
@pytest.fixture(scope="module")
def demo_file(tmp_path_factory, robot):
    from tric.core.scenes import parse_scenes
    import yaml

    path = tmp_path_factory.mktemp("demo") / "demos.npz"
    q = torch.zeros(2, 4, robot.dof, dtype=torch.float64).clamp(robot.lower, robot.upper)
    scenes = parse_scenes(yaml.safe_load(GOOD_SCENE + GOOD_SCENE.split("\n", 1)[1].replace("name: a", "name: b")))
    save_demonstrations(path, q, torch.tensor([3, 2]), scenes)
    return path


def test_demo_file_round_trip(demo_file, robot):
    q, lengths, scenes = load_demonstrations(demo_file, robot)
    assert q.shape == (2, 4, robot.dof) and lengths.tolist() == [3, 2] and [s.name for s in scenes] == ["a", "b"]


def _rewrite(src, dst, change):
    """Copy the .npz ``src`` to ``dst`` with ``change(dict of arrays)`` applied."""
    with np.load(src) as f:
        d = {k: f[k] for k in f.files}
    change(d)
    np.savez_compressed(dst, **d)
    return dst


@pytest.mark.parametrize("kind, words", [
    ("truncated", "zip"), ("random", "zip"), ("extra", "unexpected member"), ("object", "dtype"),
    ("alias", "alias"), ("nan", "not finite"), ("missing", "missing"),
])
def test_bad_demo_files_are_refused(tmp_path, demo_file, robot, kind, words):
    p = tmp_path / "bad.npz"
    data = demo_file.read_bytes()
    if kind == "truncated":
        p.write_bytes(data[: len(data) // 2])
    elif kind == "random":
        p.write_bytes(os.urandom(4096))
    elif kind == "extra":
        _rewrite(demo_file, p, lambda d: d.update(hidden=np.zeros(10)))
    elif kind == "object":
        with zipfile.ZipFile(p, "w") as zf:
            for k in ("q", "lengths", "scenes"):
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.array([1, "x"], dtype=object), allow_pickle=True)
                zf.writestr(f"{k}.npy", buf.getvalue())
    elif kind == "alias":
        _rewrite(demo_file, p, lambda d: d.update(scenes=np.array("x: &a [1]\nscenes: *a\n")))
    elif kind == "nan":
        _rewrite(demo_file, p, lambda d: d["q"].__setitem__((0, 1, 3), np.nan))
    elif kind == "missing":
        _rewrite(demo_file, p, lambda d: d.pop("lengths"))
    with pytest.raises(DemonstrationError) as e:
        load_demonstrations(p, robot)
    assert words in one_line(e.value), e.value


def test_npz_member_sizes_are_read_from_the_directory_first(tmp_path, demo_file, robot, monkeypatch):
    """A small file hiding a big array (here 8 MB of zeros, compressed to a few KB) is refused from
    the zip directory, before anything is decompressed; a header that declares more data than its
    member holds is refused before numpy allocates it."""
    p = _rewrite(demo_file, tmp_path / "hidden.npz", lambda d: d.update(q=np.zeros((2, 37450, 14))))
    assert p.stat().st_size < 200_000
    monkeypatch.setenv("TRIC_MAX_NPZ_MB", "2")
    with pytest.raises(DemonstrationError, match="uncompressed"):
        load_demonstrations(p, robot)
    monkeypatch.delenv("TRIC_MAX_NPZ_MB")
    lie = tmp_path / "lie.npz"
    with zipfile.ZipFile(demo_file) as src, zipfile.ZipFile(lie, "w") as dst:
        for info in src.infolist():
            raw = src.read(info)
            if info.filename == "q.npy":
                raw = raw.replace(b"(2, 4, 14)", b"(2000000, 4000, 14)".ljust(10)[:len(b"(2000000, 4000, 14)")], 1)
            dst.writestr(info.filename, raw)
    with pytest.raises(DemonstrationError):
        load_demonstrations(lie, robot)


# ----------------------------------------------------------------------------- checkpoints
@pytest.fixture(scope="module")
def good_ckpt(tmp_path_factory, robot, make_tiny_checkpoint):
    return make_tiny_checkpoint(tmp_path_factory.mktemp("ck") / "checkpoint.pt", robot)


def _mutated(good, tmp_path, change):
    ck = torch.load(good, weights_only=True)
    change(ck)
    p = tmp_path / "bad.pt"
    torch.save(ck, p)
    return p


@pytest.mark.parametrize("change, words", [
    (lambda ck: ck.pop("robot"), "robot"),
    (lambda ck: ck["preprocessing"].pop("raw_names"), "raw_names"),
    (lambda ck: next(iter(ck["state_dict"].values())).fill_(float("nan")), "NaN"),
    (lambda ck: ck["model"].pop("D"), "D"),
    (lambda ck: ck["model"].update(K="x"), "do not match"),
    (lambda ck: ck.update(state_dict=[1, 2]), "state_dict"),
    (lambda ck: ck["preprocessing"].update(keep=torch.tensor([10_000])), "keep"),
])
def test_bad_checkpoints_are_refused(tmp_path, robot, good_ckpt, change, words):
    controller_from_checkpoint(good_ckpt, robot)
    with pytest.raises(CheckpointError) as e:
        controller_from_checkpoint(_mutated(good_ckpt, tmp_path, change), robot)
    assert words in one_line(e.value)


def test_random_bytes_checkpoint_gives_no_unsafe_advice(tmp_path, robot):
    for blob in (os.urandom(5000), b"PK\x03\x04" + os.urandom(300)):
        p = tmp_path / "checkpoint.pt"
        p.write_bytes(blob)
        with pytest.raises(CheckpointError) as e:
            controller_from_checkpoint(p, robot)
        assert "weights_only=False" not in one_line(e.value) and "will likely succeed" not in str(e.value)


def test_pickled_payload_checkpoint_runs_no_code(tmp_path, robot):
    import pickle

    class Boom:
        def __reduce__(self):
            return (os.system, ("touch " + str(tmp_path / "pwned"),))

    p = tmp_path / "checkpoint.pt"
    torch.save({"format": "tric-checkpoint", "x": Boom()}, p, pickle_module=pickle)
    with pytest.raises(CheckpointError) as e:
        controller_from_checkpoint(p, robot)
    assert not (tmp_path / "pwned").exists() and "weights_only=False" not in one_line(e.value)


# ----------------------------------------------------------------------------- smaller cases
def test_preprocessor_on_equal_postures_is_refused(robot):
    from tric.core.features import FeaturePreprocessor, TaskFeatures

    tf = TaskFeatures(robot)
    q = torch.zeros(5, 14, dtype=torch.float64)
    obj = torch.eye(4, dtype=torch.float64)
    obj[:3, 3] = torch.tensor([0.5, 0.0, 0.3], dtype=torch.float64)
    with pytest.raises(ValueError, match="equal postures"):
        FeaturePreprocessor.fit(tf(q, obj), tf.names)


def test_report_on_a_missing_folder_exits_2(tmp_path, capsys):
    from tric.reports.report import main

    for arg in (str(tmp_path / "nonexistent"), str(tmp_path)):
        with pytest.raises(SystemExit) as e:
            main([arg])
        assert e.value.code == 2
        assert capsys.readouterr().err.count("\n") == 1


def test_gitignore_ignores_no_tracked_file():
    import subprocess

    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(["git", "ls-files", "-ci", "--exclude-standard"], cwd=root, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "", out.stdout


def test_main_guard_writes_failed_and_exits_2(tmp_path, capsys):
    from tric.runs.guard import main_guard
    from tric.runs.jobs import train

    cfg = compose(["model.K=1.5"])
    with pytest.raises(SystemExit) as e:
        main_guard(train, cfg, out_dir=tmp_path)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "model.K" in err and "Traceback" not in err
    assert "model.K" in (tmp_path / "FAILED").read_text()


def test_main_guard_reports_a_bug_in_one_line(tmp_path, capsys):
    from tric.runs.guard import main_guard

    def broken(cfg):
        raise IndexError("index 5 is out of bounds")

    with pytest.raises(SystemExit) as e:
        main_guard(broken, compose([]), out_dir=tmp_path)
    assert e.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("error: internal error: IndexError") and err.count("\n") == 1


def test_unquoted_sweep_directory_override_gets_the_quoting_hint(monkeypatch):
    """A ``-m`` job directory (``0_K=30,seed=0``) passed unquoted: the message names the override
    and shows the quoted form, which Hydra then parses to the same path."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    from tric.runs.guard import _bad_override

    path = "multirun/cyl/0_K=30,seed=0"
    monkeypatch.setattr(sys, "argv", ["evaluate.py", f"checkpoint={path}", "scene=validation"])
    with pytest.raises(OverrideParseException) as e:
        OverridesParser.create().parse_overrides(sys.argv[1:])
    msg = _bad_override(e.value)
    assert msg.startswith(f"override 'checkpoint={path}' does not parse")
    quoted = msg.split("e.g. ")[1]
    assert quoted == f"checkpoint=\"'{path}'\""
    as_the_shell_passes_it = "checkpoint=" + quoted[len("checkpoint="):].strip('"')
    assert OverridesParser.create().parse_overrides([as_the_shell_passes_it])[0].value() == path
    monkeypatch.setattr(sys, "argv", ["evaluate.py", "model.K=[1"])  # no '=' or ',' in the value: no hint
    with pytest.raises(OverrideParseException) as e:
        OverridesParser.create().parse_overrides(sys.argv[1:])
    assert "quoted" not in _bad_override(e.value)


# ----------------------------------------------------------------------------- files, locks, cache
def test_stale_temp_files_are_removed_live_ones_kept(tmp_path):
    import subprocess
    import sys

    from tric.core.fileio import _HOST, TEMP_MARK, atomic_write

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f"results.json{TEMP_MARK}{_HOST}.{dead.pid}.abc.tmp"
    live = tmp_path / f"results.json{TEMP_MARK}{_HOST}.{os.getpid()}.abc.tmp"
    stale.write_text("partial")
    live.write_text("being written")
    atomic_write(tmp_path / "other.json", lambda t: Path(t).write_text("{}"))
    assert not stale.exists() and live.exists()


def _build_once(args):
    import time

    from tric.runs.dataset import cached

    cache_dir, counter = args

    def build():
        with open(counter, "a") as f:
            f.write("built\n")
        time.sleep(1.0)
        from tric.runs.dataset import DemoSet

        z = torch.zeros
        return DemoSet(z(1, 2, 14), torch.ones(1, dtype=torch.long), z(1, 2, 3), z(1, 2, 3, 14), z(1, 1, 2, 14),
                       z(1, 1, 2, 3), z(1, 1, 2), [{"name": "a"}], ["f0", "f1", "f2"])

    ds = cached({"k": 1}, cache_dir, build, progress=False)
    return ds.N


def test_concurrent_cache_builds_build_once(tmp_path):
    import multiprocessing as mp

    counter = tmp_path / "count.txt"
    with mp.get_context("spawn").Pool(3) as pool:
        assert pool.map(_build_once, [(str(tmp_path / "c"), str(counter))] * 3) == [1, 1, 1]
    assert counter.read_text().count("built") == 1


def test_cache_prune_keeps_the_most_recently_used(tmp_path):
    import time

    from tric.runs.cache import entries, main, prune

    for i, name in enumerate(["dataset-a.pt", "dataset-b.pt", "fit-c.pt"]):
        p = tmp_path / name
        p.write_bytes(b"x" * 1000)
        os.utime(p, (time.time() - 100 + i, time.time() - 100 + i))
    removed = prune(tmp_path, 2000)
    assert [p.name for p in removed] == ["dataset-a.pt"]
    assert [e[0].name for e in entries(tmp_path)] == ["fit-c.pt", "dataset-b.pt"]
    main(["--dir", str(tmp_path), "clear"])
    assert entries(tmp_path) == []
    with pytest.raises(SystemExit) as e:
        main(["--dir", str(tmp_path / "none"), "list"])
    assert e.value.code == 2
