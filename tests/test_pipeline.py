"""End to end: the Hydra configs, tric.runs.jobs.train / evaluate (the jobs behind train.py and
evaluate.py) and the two scripts themselves, on a small but real setting (N = 3 demonstrations of
60 control cycles, 8 noisy samples, 5 L-BFGS iterations, 2 evaluation scenes).

The data set is built once into a module-wide cache directory and reused by every run here (the
runs share the data, control and teacher settings that make its key).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"

SCENES_YAML = """\
scenes:
  - name: e0
    target: {shape: sphere, radius: 0.05, position: [0.5, 0.1, 0.3]}
  - name: e1
    target: {shape: sphere, radius: 0.05, position: [0.6, -0.1, 0.4]}
"""

BAD_SCENES_YAML = """\
scenes:
  - name: ok
    target: {shape: sphere, radius: 0.05, position: [0.5, 0.1, 0.3]}
  - name: sunk
    target: {shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.02]}
"""

SUMMARY_KEYS = {"method", "scenes", "grasp_error_mean", "grasp_error_std", "success_rate",
                "collision_free_with_pad_allowance_rate", "physics_success_rate", "epsilon_mean"}
SCENE_KEYS = {"name", "grasp_error", "success", "clearance_with_pad_allowance_m", "within_limits",
              "max_penetration_m", "safety_interventions", "epsilon", "physics_success", "physics_drift_m"}


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("pipeline")
    (d / "scenes.yaml").write_text(SCENES_YAML)
    (d / "bad_scenes.yaml").write_text(BAD_SCENES_YAML)
    (d / "cache").mkdir()
    return d


def _train_overrides(work, *extra):
    return ["data.N=3", "data.M_build=8", "data.M=8", "train.iterations=5", "control.steps=60",
            "control.record_every=5", f"eval.scenes_file={work / 'scenes.yaml'}", f"data.cache_dir={work / 'cache'}",
            "logger.tensorboard=true", "eval.pictures=false", *extra]


def _compose(name, overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name=name, overrides=list(overrides))


def _results(run_dir):
    return json.loads((Path(run_dir) / "results.json").read_text())


def _check_results(res, method, names):
    s = res["summary"]
    assert SUMMARY_KEYS <= set(s), set(s)
    assert s["method"] == method and s["scenes"] == len(names)
    rows = res["scenes"]
    assert [r["name"] for r in rows] == names
    for r in rows:
        assert SCENE_KEYS <= set(r), set(r)
        assert 0.0 <= r["grasp_error"] <= 1.0
        assert r["clearance_with_pad_allowance_m"] >= 0.0 and r["within_limits"]  # the controller core's guarantees
        assert r["geometric_success"] == (r["grasp_error"] < 0.25)
        assert r["success"] == (r["geometric_success"] and r["physics_success"])  # eval.success=both
    errs = torch.tensor([r["grasp_error"] for r in rows], dtype=torch.float64)
    assert s["grasp_error_mean"] == pytest.approx(float(errs.mean()), abs=1e-12)
    assert s["grasp_error_std"] == pytest.approx(float(errs.std(unbiased=False)), abs=1e-12)
    assert s["collision_free_with_pad_allowance_rate"] == 1.0
    assert s["success_rate"] == pytest.approx(sum(r["success"] for r in rows) / len(rows))


def _png_ok(path):
    import matplotlib.image as mpimg

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert float(img[..., :3].std()) > 0.01  # not a blank canvas


# ------------------------------------------------------------------------------------ composition
def test_unknown_override_fails_at_compose():
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match="model.KK"):
        _compose("config", ["model.KK=3"])
    with pytest.raises(ConfigCompositionException, match="nonexistent"):
        _compose("config", ["model=nonexistent"])
    with pytest.raises(ConfigCompositionException, match="control.stepz"):
        _compose("evaluate", ["control.stepz=3"])


def test_config_defaults_compose():
    cfg = _compose("config", [])
    assert cfg.model.name == "tric" and cfg.model.K == 30 and cfg.data.N == 27 and cfg.scene.name == "grid"
    assert cfg.control.steps == 200 and list(cfg.control.backtrack) == [1.0, 0.5, 0.25, 0.1]
    ev = _compose("evaluate", [])
    assert ev.checkpoint is None and ev.method is None and ev.scene.name == "validation"


# ------------------------------------------------------------------------------------ training run
@pytest.fixture(scope="module")
def tric_run(work):
    from tric.runs.jobs import train

    cfg = _compose("config", _train_overrides(work))
    out = work / "run"
    ret = train(cfg, out_dir=out, progress=False)
    return out, ret


@pytest.mark.slow
def test_train_writes_run_directory(work, tric_run):
    import yaml

    out, ret = tric_run
    for name in ("checkpoint.pt", "results.json", "log.json"):
        assert (out / name).is_file(), name
    assert list(out.glob("events.out.tfevents.*")), "no TensorBoard event file"
    assert not list(out.glob("*.png")) and not list(out.glob("*.glb"))  # eval.pictures=false: none drawn
    res = _results(out)
    _check_results(res, "tric", ["e0", "e1"])
    assert ret == res["summary"]["grasp_error_mean"]
    assert res["training"]["demonstrations"] == 3 and res["training"]["M"] == 8
    assert res["training"]["features"] >= 1
    # train.restarts = 4 (default): seeds 0..3, the kept one has the lowest imitation error
    hist = res["training"]["history"]
    table = hist["restarts"]
    assert [r["seed"] for r in table] == [0, 1, 2, 3]
    errs = [r["imitation_error"] for r in table]
    assert all(e > 0 for e in errs) and hist["selected"] == errs.index(min(errs))
    assert hist["settings"]["seed"] == table[hist["selected"]]["seed"]
    assert hist["total"][-1] == pytest.approx(table[hist["selected"]]["final_loss"], abs=0)
    # the cache holds exactly one data set (all 27 grid scenes; the N = 3 subset is taken from it)
    assert len(list((work / "cache").glob("dataset-*.pt"))) == 1
    # the checkpoint: plain tensors, the resolved config inside
    ck = torch.load(out / "checkpoint.pt", weights_only=True)
    assert ck["method"] == "tric" and ck["model"]["K"] == 30
    conf = yaml.safe_load(ck["config"])
    assert conf["train"]["iterations"] == 5 and conf["data"]["M"] == 8 and conf["control"]["steps"] == 60
    # log.json and the event file carry the same eval scalars as results.json
    log = json.loads((out / "log.json").read_text())["scalars"]
    assert log["score/grasp_error_mean"][-1][1] == pytest.approx(ret, abs=1e-12)
    assert "loss/total" in log and len(log["loss/total"]) >= 2
    assert [v for _, v in log["loss/total"]] == hist["total"]  # the kept restart's iterations
    assert [v for _, v in log["select/imitation_error"]] == errs
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(out))
    ea.Reload()
    tags = set(ea.Tags()["scalars"])
    assert {"loss/total", "score/grasp_error_mean", "score/success_rate"} <= tags, tags
    assert ea.Scalars("score/grasp_error_mean")[-1].value == pytest.approx(ret, abs=1e-6)


@pytest.mark.slow
def test_evaluate_checkpoint_reproduces_training_evaluation(work, tric_run):
    """evaluate.py's job on the run directory: the same controller, scenes and numbers."""
    from tric.runs.jobs import evaluate

    out, _ = tric_run
    cfg = _compose("evaluate", [f"checkpoint={out}", f"eval.scenes_file={work / 'scenes.yaml'}", "control.steps=60",
                                "logger.tensorboard=false", "eval.pictures=true"])
    ev = work / "eval_ckpt"
    ret = evaluate(cfg, out_dir=ev)
    res, ref = _results(ev), _results(out)
    _check_results(res, "tric", ["e0", "e1"])
    assert ret == res["summary"]["grasp_error_mean"]
    for a, b in zip(res["scenes"], ref["scenes"]):
        assert a["grasp_error"] == pytest.approx(b["grasp_error"], abs=1e-9)
        assert a["clearance_with_pad_allowance_m"] == pytest.approx(b["clearance_with_pad_allowance_m"], abs=1e-9)
    _png_ok(ev / "grasps_tric.png")
    import trimesh

    glb = trimesh.load(ev / "grasps_tric.glb")  # the 3D scene of the final grasps
    assert {"e0/target", "e1/target", "e0/table"} <= set(glb.graph.nodes_geometry)
    assert not list(ev.glob("events.out.tfevents.*"))  # logger.tensorboard=false
    assert (ev / "log.json").is_file()


@pytest.fixture(scope="module")
def robot_world():
    from tric.runs.jobs import setup

    return setup(_compose("evaluate", []))


@pytest.mark.slow
def test_evaluate_teacher_matches_the_evaluator(work, robot_world):
    """method=teacher through the config equals the evaluator called directly with the same settings."""
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import evaluate as run_evaluation
    from tric.runs.jobs import evaluate
    from tric.core.scenes import load_scene_file
    from tric.methods.teacher.controller import TeacherConfig, TeacherMethod

    cfg = _compose("evaluate", ["method=teacher", f"eval.scenes_file={work / 'scenes.yaml'}", "control.steps=20",
                                "teacher.gain=0.15", "logger.tensorboard=false", "eval.pictures=false"])
    ev = work / "eval_teacher"
    evaluate(cfg, out_dir=ev)
    res = _results(ev)
    _check_results(res, "teacher", ["e0", "e1"])
    robot, world = robot_world
    direct, _, _ = run_evaluation(TeacherMethod(robot, TeacherConfig(gain=0.15)), load_scene_file(work / "scenes.yaml"),
                                  world, ControllerConfig(steps=20))
    for a, b in zip(res["scenes"], direct["scenes"]):
        assert a["grasp_error"] == pytest.approx(b["grasp_error"], abs=1e-12)
        assert a["clearance_with_pad_allowance_m"] == pytest.approx(b["clearance_with_pad_allowance_m"], abs=1e-12)


# ------------------------------------------------------------------------------------ bad input
@pytest.mark.slow
def test_negative_K_is_a_config_error(work, tric_run):
    from tric.runs.jobs import ConfigError, train

    cfg = _compose("config", _train_overrides(work, "model.K=-1", "logger.tensorboard=false"))
    out = work / "run_bad_K"
    with pytest.raises(ConfigError, match="model.K=-1"):
        train(cfg, out_dir=out, progress=False)
    assert not (out / "checkpoint.pt").exists() and not (out / "results.json").exists()


@pytest.mark.slow
def test_unknown_model_key_is_refused(work, tric_run, robot_world):
    """``+model.KK=3`` composes (Hydra appends it) but must not be silently ignored."""
    from tric.runs.jobs import ConfigError, dataset, fit_method

    from tric.runs.settings import parse

    cfg = _compose("config", _train_overrides(work, "+model.KK=3"))
    with pytest.raises(ConfigError, match="KK"):  # refused where the config is parsed, before any work
        parse(cfg)
    robot, world = robot_world
    ds, used, dcfg = dataset(_compose("config", _train_overrides(work)), robot, world, progress=False)  # cached by tric_run
    with pytest.raises(ConfigError, match="KK"):
        fit_method(cfg, robot, world, ds.subset(used), dcfg)


# the unknown-key check of the other groups (for contrast: these are refused)
def test_unknown_control_key_is_refused(work):
    from tric.runs.jobs import ConfigError, controller_config

    with pytest.raises(ConfigError, match="stepz"):
        controller_config(_compose("config", ["+control.stepz=3"]))


@pytest.mark.slow
def test_bad_scenes_file_leaves_results_untouched(work, tric_run):
    from tric.runs.jobs import evaluate
    from tric.core.scenes import SceneError

    out, _ = tric_run
    before = (out / "results.json").read_bytes()
    ev = work / "eval_existing"
    ev.mkdir()
    (ev / "results.json").write_text('{"summary": "an earlier evaluation"}')
    cfg = _compose("evaluate", [f"checkpoint={out}", f"eval.scenes_file={work / 'bad_scenes.yaml'}",
                                "logger.tensorboard=false"])
    with pytest.raises(SceneError) as info:
        evaluate(cfg, out_dir=ev)
    msg = str(info.value)
    assert str(work / "bad_scenes.yaml") in msg and "sunk" in msg and "below the table" in msg
    assert (out / "results.json").read_bytes() == before
    assert (ev / "results.json").read_text() == '{"summary": "an earlier evaluation"}'


@pytest.mark.slow
def test_train_dpl_mse_end_to_end(work, tric_run):
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.methods.dpl.controller import PolicyController
    from tric.runs.jobs import train
    from tric.core.robot import Robot

    cfg = _compose("config", _train_overrides(work, "model=dpl_mse", "eval.pictures=true", "logger.tensorboard=false"))
    out = work / "run_dpl"
    ret = train(cfg, out_dir=out, progress=False)
    res = _results(out)
    _check_results(res, "dpl_mse", ["e0", "e1"])
    assert ret == res["summary"]["grasp_error_mean"]
    assert len(list((work / "cache").glob("dataset-*.pt"))) == 1  # the TRIC run's data set was reused
    _png_ok(out / "grasps_dpl_mse.png")
    method, ck = controller_from_checkpoint(out, Robot.load())
    assert isinstance(method, PolicyController) and ck["method"] == "dpl_mse"


@pytest.mark.slow
def test_train_on_users_demonstration_file(work, tric_run):
    """data.demonstrations: two of the teacher's demonstrations written with save_demonstrations."""
    from tric.runs.dataset import DemoSet, save_demonstrations
    from tric.runs.jobs import train
    from tric.core.scenes import parse_scenes

    (cache_file,) = (work / "cache").glob("dataset-*.pt")
    ds = DemoSet.from_state_dict(torch.load(cache_file, weights_only=True))
    assert ds.N == 27 and ds.q.shape[1] == 60 // 5 + 1
    path = work / "my_demos.npz"
    save_demonstrations(path, ds.q[[0, 13]], ds.lengths[[0, 13]], parse_scenes({"scenes": [ds.scenes[0], ds.scenes[13]]}))
    cfg = _compose("config", _train_overrides(work, f"data.demonstrations={path}", "data.N=2",
                                              "logger.tensorboard=false"))
    out = work / "run_demos"
    train(cfg, out_dir=out, progress=False)
    res = _results(out)
    _check_results(res, "tric", ["e0", "e1"])
    assert res["training"]["demonstrations"] == 2
    assert len(list((work / "cache").glob("dataset-*.pt"))) == 2  # its own cache entry


# ------------------------------------------------------------------------------------ the scripts
def _run(script, args, cwd):
    env = dict(os.environ)
    env.pop("TRIC_COMPILE", None)
    return subprocess.run([sys.executable, str(ROOT / script), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env=env)


@pytest.mark.slow
def test_non_finite_training_names_the_restart_and_writes_nothing(work, tric_run):
    from tric.runs.jobs import train
    from tric.methods.tric.fit import TrainingError

    out = work / "run_overflow"
    cfg = _compose("config", _train_overrides(work, "loss.alpha_w=1e308", "logger.tensorboard=false"))
    with pytest.raises(TrainingError, match=r"restart 1/4 \(seed 0\): training stopped at the initial point: the value "
                                            r"of (L1|objective) is not finite"):
        train(cfg, out_dir=out, progress=False)
    assert not (out / "checkpoint.pt").exists() and not (out / "results.json").exists()


@pytest.mark.slow
def test_fit_cache_reuses_an_identical_fit_only(work, tric_run, tmp_path):
    """train.cache=true: the second run with the same training settings loads the fit (other
    evaluation settings allowed) and gives the same numbers; another loss weight, or a broken
    cache entry, trains again."""
    from tric.runs.jobs import fit_cache_path, setup, train

    cache = tmp_path / "cache"
    shutil.copytree(work / "cache", cache)  # the data set only: the first run must train
    ov = lambda *extra: _compose("config", _train_overrides(work, "train.cache=true", f"data.cache_dir={cache}",
                                                            "logger.tensorboard=false", *extra))
    train(ov(), out_dir=tmp_path / "a", progress=False)
    a = _results(tmp_path / "a")
    fits = list(cache.glob("fit-*.pt"))
    robot, _ = setup(ov())
    from tric.runs.dataset import DataConfig

    assert fits == [fit_cache_path(ov(), robot, DataConfig.from_dict(dict(ov().data)))]
    assert not a["training"]["from_cache"]
    # the reference run (no cache) trained the same model: same results
    for x, y in zip(a["scenes"], _results(tric_run[0])["scenes"]):
        assert x["grasp_error"] == pytest.approx(y["grasp_error"], abs=1e-12)
    train(ov("eval.pictures=true"), out_dir=tmp_path / "b", progress=False)  # evaluation settings are not in the key
    b = _results(tmp_path / "b")
    assert b["training"]["from_cache"] and b["training"]["history"] == a["training"]["history"]
    assert [r["grasp_error"] for r in b["scenes"]] == [r["grasp_error"] for r in a["scenes"]]
    # eval.pictures=true draws the run's pictures; the feature numbers are the same as without them
    assert not list((tmp_path / "a").glob("*.png"))
    assert {p.name for p in (tmp_path / "b").glob("*.png")} == {
        "feature_scores.png", "feature_pair_maps.png", "rollout_curves.png", "grasps_tric.png"}
    assert b["features"] == a["features"] and a["features"]["active_95"] >= 1 and len(a["features"]["top"]) >= 1
    ca, cb = (torch.load(tmp_path / d / "checkpoint.pt", weights_only=True) for d in "ab")
    assert all(torch.equal(ca["state_dict"][k], cb["state_dict"][k]) for k in ca["state_dict"])
    log = json.loads((tmp_path / "b" / "log.json").read_text())["scalars"]
    assert [v for _, v in log["loss/total"]] == a["training"]["history"]["total"]  # replayed from the cache
    train(ov("loss.alpha_w=0.002"), out_dir=tmp_path / "c", progress=False)
    assert not _results(tmp_path / "c")["training"]["from_cache"] and len(list(cache.glob("fit-*.pt"))) == 2
    fits[0].write_bytes(b"not a checkpoint")
    train(ov(), out_dir=tmp_path / "d", progress=False)
    d = _results(tmp_path / "d")
    assert not d["training"]["from_cache"]
    assert [r["grasp_error"] for r in d["scenes"]] == [r["grasp_error"] for r in a["scenes"]]


@pytest.mark.slow
def test_scripts_run_and_print_the_table(work, tric_run, tmp_path):
    tr = _run("train.py", _train_overrides(work, "logger.tensorboard=false", f"hydra.run.dir={tmp_path / 'cli'}"),
              tmp_path)
    assert tr.returncode == 0, tr.stderr[-3000:]
    assert "grasp error" in tr.stdout and "tric: 2 scenes" in tr.stdout, tr.stdout
    assert all(f"\n{n} " in tr.stdout for n in ("e0", "e1"))
    assert f"run directory: {tmp_path / 'cli'}" in tr.stdout
    assert (tmp_path / "cli" / "checkpoint.pt").is_file()
    # the same data, seed and settings as the in-process run: the same result
    cli, ref = _results(tmp_path / "cli"), _results(tric_run[0])
    for a, b in zip(cli["scenes"], ref["scenes"]):
        assert a["grasp_error"] == pytest.approx(b["grasp_error"], abs=1e-9)
    ev = _run("evaluate.py", ["method=teacher", f"eval.scenes_file={work / 'scenes.yaml'}", "control.steps=10",
                              "logger.tensorboard=false", "eval.pictures=false", f"hydra.run.dir={tmp_path / 'ev'}"],
              tmp_path)
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert "teacher: 2 scenes" in ev.stdout and "grasp error" in ev.stdout, ev.stdout
    _check_results(_results(tmp_path / "ev"), "teacher", ["e0", "e1"])
    assert not (tmp_path / ".cache").exists() and not (tmp_path / "outputs").exists()


@pytest.mark.slow
@pytest.mark.parametrize("script,args,words", [
    ("train.py", ["data.N=4"], ["data.N=4", "3, 9 and 27"]),
    ("evaluate.py", ["checkpoint=/nonexistent/run"], ["/nonexistent/run", "no such checkpoint"]),
])
def test_scripts_bad_value_exit_2_with_one_line(work, tmp_path, script, args, words):
    r = _run(script, [*args, "logger.tensorboard=false", f"hydra.run.dir={tmp_path / 'r'}"], tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    for w in words:
        assert w in lines[0], lines[0]
    assert "Traceback" not in r.stdout + r.stderr
