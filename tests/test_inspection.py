"""What a lab inspects: run names, logging, TensorBoard (live restarts, HParams, config, rollout
curves), rollout.npz and the browser viewer, the generated RESULTS.md / report.csv, and the
figure conventions (paper labels, log axes, legends outside, PDF, success marks)."""

from __future__ import annotations

import csv
import json
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

SCENES_YAML = """\
scenes:
  - name: e0
    target: {shape: sphere, radius: 0.05, position: [0.5, 0.1, 0.3]}
  - name: e1
    target: {shape: sphere, radius: 0.05, position: [0.6, -0.1, 0.4]}
    obstacles:
      - {shape: box, size: [0.06, 0.06, 0.06], position: [0.6, -0.1, 0.55]}
"""


def _compose(name, overrides):
    from hydra import compose, initialize_config_dir

    from tric.core.paths import conf_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose(config_name=name, overrides=list(overrides))


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("inspection")
    (d / "scenes.yaml").write_text(SCENES_YAML)
    return d


# ------------------------------------------------------------------------------------ names, paths
def test_run_name_from_overrides():
    from tric.core.paths import run_name

    ov = ["experiment=fig5_samples", "data.M=5", "model.K=0", "loss.alpha_g=0.4", "seed=1",
          "data.cache_dir=/tmp/x", "train.cache=true", "eval.scenes_file=/a/b/my scenes.yaml"]
    assert run_name(ov) == "M=5,K=0,alpha_g=0.4,seed=1,scenes_file=my_scenes.yaml"
    assert run_name([]) == "" and run_name([], "_") == ""
    assert run_name(["seed=2"], "_") == "_seed=2"
    assert len(run_name([f"data.M={'9' * 300}"])) == 120
    assert "/" not in run_name(["model=a/b/c"])


def test_conf_dir_holds_the_builtin_scene_sets():
    from tric.core.paths import conf_dir
    from tric.core.scenes import available_scene_sets, load_scene_set

    assert (conf_dir() / "config.yaml").is_file()
    assert {"validation", "grid", "obstacle", "cylinder_test"} <= set(available_scene_sets())
    assert len(load_scene_set("validation")) == 15


def test_progress_is_quiet_when_not_on_a_terminal():
    from tric.core import progress

    assert not progress.set_enabled(True)  # pytest captures stderr: no TTY
    b = progress.bar(10, "x")
    b.update()
    b.close()
    assert not progress.enabled()


def test_hparams_carry_every_swept_setting():
    from tric.runs.tblog import hparam_dict

    hp = hparam_dict(_compose("config", ["experiment=obstacle_wide_noise"]), "tric")
    for key in ("K", "M", "N", "alpha_g", "sigma", "single_joint", "range_floor", "iterations", "restarts", "seed",
                "eval_scenes", "scene"):
        assert key in hp, key
    assert hp["sigma"] == 0.1 and hp["single_joint"] == 0.3 and hp["eval_scenes"] == "obstacle"
    dpl = hparam_dict(_compose("config", ["model=dpl_mse"]), "dpl_mse")
    assert "K" not in dpl and dpl["method"] == "dpl_mse"  # no K = -1 for a DPL run


# ------------------------------------------------------------------------------------ a real run
@pytest.fixture(scope="module")
def trained(work):
    """A small TRIC run with 2 restarts, written the way train.py writes it."""
    from tric.runs.jobs import train

    cfg = _compose("config", ["data.N=3", "data.M_build=8", "data.M=8", "train.iterations=4", "train.restarts=2",
                              "control.steps=30", "control.record_every=5", f"eval.scenes_file={work / 'scenes.yaml'}",
                              f"data.cache_dir={work / 'cache'}", "logger.tensorboard=true", "eval.pictures=true"])
    out = work / "run"
    train(cfg, out_dir=out, progress=False)
    return out


def _events(path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(path), size_guidance={"tensors": 0, "scalars": 0})
    ea.Reload()
    return ea


@pytest.mark.slow
def test_tensorboard_run(trained):
    res = json.loads((trained / "results.json").read_text())
    hist = res["training"]["history"]
    kept = hist["selected"]
    folders = sorted(p.name for p in (trained / "restarts").iterdir())
    seeds = [r["seed"] for r in hist["restarts"]]
    assert folders == sorted(f"{r}_seed{s}" + ("_kept" if r == kept else "") for r, s in enumerate(seeds))
    # every restart's curves; the kept one's equal the run's own loss/total and the history
    main = _events(trained)
    kept_ev = _events(trained / "restarts" / f"{kept}_seed{seeds[kept]}_kept")
    other = _events(trained / "restarts" / f"{1 - kept}_seed{seeds[1 - kept]}")
    loss = [e.value for e in main.Scalars("loss/total")]
    assert [e.value for e in kept_ev.Scalars("loss/total")] == pytest.approx(loss, rel=1e-6)
    assert loss == pytest.approx(hist["total"], rel=1e-6)
    assert len(other.Scalars("loss/total")) >= 2
    assert other.Scalars("loss/total")[-1].value == pytest.approx(hist["restarts"][1 - kept]["final_loss"], rel=1e-6)
    tags = set(main.Tags()["scalars"])
    # metrics once (HParams), no eval/* or hparam/* single-dot charts; rollout curves per cycle
    assert {"score/grasp_error_mean", "score/success_rate"} <= tags
    assert not any(t.startswith(("eval/", "hparam/")) for t in tags), tags
    assert len(main.Scalars("score/grasp_error_mean")) == 1
    assert main.Scalars("score/grasp_error_mean")[0].value == pytest.approx(res["summary"]["grasp_error_mean"],
                                                                            abs=1e-6)
    for t in ("rollout/f_mean", "rollout/target_distance_mean", "rollout/clearance_min"):
        assert len(main.Scalars(t)) == 31, t  # every control cycle, 0..30
    z = np.load(trained / "rollout.npz")
    assert main.Scalars("rollout/clearance_min")[-1].value == pytest.approx(float(z["curve_clearance"][:, -1].min()),
                                                                            abs=1e-6)
    from tensorboard.plugins.hparams import plugin_data_pb2

    content = main.PluginTagToContent("hparams")
    start = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/session_start_info"])
    hp = dict(start.session_start_info.hparams)
    assert hp["method"].string_value == "tric" and hp["K"].number_value == 30
    assert {"sigma", "single_joint", "iterations", "range_floor", "restarts", "M", "N", "alpha_g"} <= set(hp)
    exp = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/experiment"]).experiment
    assert "score/grasp_error_mean" in {m.name.tag for m in exp.metric_infos}
    assert "config/text_summary" in main.Tags()["tensors"]
    assert not (trained / "hparams").exists()  # HParams live in the run itself
    assert {"pictures/tric_grasps", "pictures/rollout_curves", "pictures/feature_scores"} <= set(main.Tags()["images"])


@pytest.mark.slow
def test_rollout_npz_is_what_was_scored(trained, robot):
    from tric.viz.viewer import fingertip_traces, load_run

    run = load_run(trained)
    res = json.loads((trained / "results.json").read_text())
    assert run.names == ["e0", "e1"] and run.q.shape == (2, 31, 14)
    assert run.joint_names == list(robot.joint_names)
    assert [bool(s) for s in run.success] == [r["success"] for r in res["scenes"]]
    np.testing.assert_allclose(run.grasp_error, [r["grasp_error"] for r in res["scenes"]], atol=1e-12)
    assert len(run.scenes[1].obstacles) == 1
    # the clearance curve's minimum is results.json's clearance_with_pad_allowance_m (float32 storage)
    np.testing.assert_allclose(run.curves["clearance"].min(1), [r["clearance_with_pad_allowance_m"] for r in res["scenes"]], atol=1e-6)
    # fingertip traces against yourdfpy's forward kinematics (independent of pytorch-kinematics)
    import yourdfpy

    from tric.core.robot import default_urdf_path

    urdf = yourdfpy.URDF.load(str(default_urdf_path()))
    tr = fingertip_traces(robot, run.q)
    cfg = {n: float(v) for n, v in zip(run.joint_names, run.q[1, -1])}
    urdf.update_cfg([cfg[n] for n in urdf.actuated_joint_names])
    for k, tip in enumerate(("tip_1", "tip_2", "tip_3")):
        np.testing.assert_allclose(tr[1, k, -1], urdf.get_transform(tip)[:3, 3], atol=1e-6)
    # the target distance curve: mean fingertip signed distance to the sphere, by hand
    centre = np.array(run.scenes[0].target.position)
    d = np.linalg.norm(tr[0, :, -1] - centre, axis=-1) - 0.05
    assert run.curves["target_distance"][0, -1] == pytest.approx(d.mean(), abs=1e-5)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_viewer_serves_the_page(trained):
    port = _free_port()
    p = subprocess.Popen([sys.executable, "-m", "tric.viz.viewer", str(trained), "--port", str(port)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline, page = time.time() + 90, None
        while time.time() < deadline and p.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                    page = (r.status, r.read().decode("utf-8", "replace"))
                    break
            except OSError:
                time.sleep(0.5)
        assert page is not None, f"no page; viewer exited {p.poll()}: {p.stdout.read() if p.poll() is not None else ''}"
        assert page[0] == 200 and "<html" in page[1].lower()
    finally:
        p.terminate()
        p.wait(timeout=20)


def test_viewer_refuses_a_folder_without_rollouts(tmp_path):
    from tric.viz.viewer import ViewerError, load_run

    with pytest.raises(ViewerError, match="no rollout.npz"):
        load_run(tmp_path)
    r = subprocess.run([sys.executable, "-m", "tric.viz.viewer", str(tmp_path), "--port", "0"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "no rollout.npz" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------------------------ the report
def _job(root: Path, name: str, overrides: list, errors: list | None, success: float = 1.0):
    d = root / name
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    if errors is not None:
        m = statistics.fmean(errors)
        res = {"summary": {"grasp_error_mean": m, "grasp_error_std": statistics.pstdev(errors),
                           "success_rate": success, "collision_free_rate": 1.0, "method": "x",
                           "scenes": len(errors)},
               "scenes": [{"name": f"s{i}", "grasp_error": e} for i, e in enumerate(errors)]}
        (d / "results.json").write_text(json.dumps(res))
    return d


@pytest.fixture()
def sweeps(tmp_path):
    """Sweep folders shaped like benchmarks/reproduce.sh's, with known numbers."""
    root = tmp_path / "rep"
    vals = {("5", "0"): (0.8, 0.7), ("5", "30"): (0.5, 0.3), ("20", "0"): (0.6, 0.6), ("20", "30"): (0.1, 0.2)}
    i = 0
    for (M, K), errs in vals.items():
        for seed, e in enumerate(errs):
            _job(root / "fig5_samples", f"{i}_x", ["experiment=fig5_samples", f"data.M={M}", f"model.K={K}",
                                                   "loss.alpha_g=0.4", f"seed={seed}", "train.cache=true"], [e, e])
            i += 1
    for N, e in (("3", 0.3), ("27", 0.1)):
        _job(root / "fig6_demos", f"{N}_x", ["experiment=fig6_demos", f"data.N={N}", "seed=0"], [e])
    for seed, e in enumerate((0.05, 0.07)):
        _job(root / "validation", f"{seed}", ["experiment=validation", f"seed={seed}"], [e])
    _job(root / "cylinder", "0", ["experiment=cylinder", "model.K=30", "seed=0"], [0.4, 0.6], success=0.5)
    _job(root / "cylinder", "1", ["experiment=cylinder", "model.K=30", "seed=1"], None)  # failed job
    _job(root, "teacher_validation", ["method=teacher", "scene=validation"], [0.05, 0.06])
    disc = tmp_path / "discussion"
    disc.mkdir()
    (disc / "fig5_samples.md").write_text("# Fig. 5\n\nMore samples help (a sentence only the discussion has).\n")
    (disc / "physics.md").write_text("# Physics\n\n## Hold test\n\nThe physics prose.\n\n![hold](physics/hold.png) "
                                     "[paper](https://example.org/p.pdf)\n")
    (disc / "physics").mkdir()
    (disc / "physics" / "hold.png").write_bytes(b"png")
    (disc / "brand_new.md").write_text("# A new finding\n\nUnregistered prose.\n")
    return root, disc


def test_report_sections_tables_csv_and_discussion(sweeps, tmp_path):
    from tric.reports.report import SECTIONS, report

    root, disc = sweeps
    out = tmp_path / "out"
    results = tmp_path / "RESULTS.md"
    text = report([root / d for d in ("fig5_samples", "fig6_demos", "validation", "cylinder")] + [root],
                  out, results=results, discussion_dir=disc)
    sec = {s.split("\n", 1)[0]: s for s in text.split("\n## ")[1:]}
    fig5 = next(v for k, v in sec.items() if k.startswith("Fig. 5"))
    fig6 = next(v for k, v in sec.items() if k.startswith("Fig. 6"))
    # one table per experiment, each in its own section: Fig. 5's rows are not under Fig. 6
    assert "| K = 30, M = 20 | 0.150 +- 0.050 |" in fig5 and "N = 3" not in fig5
    assert "| N = 3 | 0.300 +- 0.000 |" in fig6 and "M = 20" not in fig6
    assert "`loss.alpha_g=0.4`" in fig5  # shared by every variant: said once, not in each name
    assert "More samples help (a sentence only the discussion has)." in fig5
    # the paper's numbers beside ours; the teacher's row
    val = next(v for k, v in sec.items() if k.startswith("Validation"))
    assert "| defaults | 0.060 +- 0.010 |" in val and "0.08 +- 0.01" in val
    assert "| `validation` | 0.055 +- 0.005 |" in val and "0.06 +- 0.01" in val
    cyl = next(v for k, v in sec.items() if k.startswith("Cylinders"))
    assert "| K = 30 | 0.500 +- 0.000 | 0.50 |" in cyl and "0.09 +- 0.02" in cyl
    # discussion files merged by name, registered or not; failed job listed
    assert "## Physics" in text and "### Hold test" in text and "The physics prose." in text
    assert "## A new finding" in text and "Unregistered prose." in text
    assert "physics" in {s.key for s in SECTIONS}
    assert "no results.json" in sec["Missing or broken runs"]
    # figures: PNG and PDF, linked; RESULTS.md links relative to its own folder
    for f in ("fig5_samples.png", "fig5_samples.pdf", "fig6_demos.png", "fig6_demos.pdf"):
        assert (out / f).is_file() and (out / f).stat().st_size > 3000, f
    assert "](fig5_samples.png)" in text
    assert "](out/fig5_samples.png)" in results.read_text()
    # a discussion's own pictures are linked from where each document lies; web links stay
    assert "![hold](../discussion/physics/hold.png)" in text
    assert "![hold](discussion/physics/hold.png)" in results.read_text()
    assert "[paper](https://example.org/p.pdf)" in results.read_text()
    # report.csv: one row per experiment and variant, the same numbers
    rows = list(csv.DictReader(open(out / "report.csv")))
    r = next(r for r in rows if r["experiment"] == "fig5_samples" and r["variant"] == "K = 30, M = 20")
    assert float(r["grasp_error_mean"]) == pytest.approx(0.15) and float(r["grasp_error_std"]) == pytest.approx(0.05)
    assert r["runs"] == "2" and r["per_seed"].split() == ["0.100000", "0.200000"]
    assert any(r["experiment"] == "teacher" and r["paper"] == "0.06 +- 0.01" for r in rows)


def test_report_panda_section_shows_both_sets_and_the_teacher(tmp_path):
    """experiment=panda on panda_validation and panda_final (benchmarks/reproduce.sh's folders): one section
    with a row per set over the seeds, and the Panda teacher's rows on both sets."""
    from tric.reports.report import report

    root = tmp_path / "rep"
    for seed, (ev, ef) in enumerate(((0.10, 0.20), (0.30, 0.40), (0.20, 0.30))):
        _job(root / "panda", f"{seed}_x", ["experiment=panda", f"seed={seed}", "train.cache=true"], [ev])
        _job(root / "panda_final", f"{seed}_x", ["experiment=panda", "eval.scenes=panda_final", f"seed={seed}",
                                                 "train.cache=true"], [ef], success=0.8)
    _job(root, "teacher_panda_validation", ["robot=panda", "method=teacher", "scene=panda_validation"], [0.05, 0.07])
    _job(root, "teacher_panda_final", ["robot=panda", "method=teacher", "scene=panda_final"], [0.04, 0.06])
    text = report([root / "panda", root / "panda_final", root], tmp_path / "out")
    sec = {s.split("\n", 1)[0]: s for s in text.split("\n## ")[1:]}
    panda = sec["Franka Panda (second robot)"]
    assert "| defaults | 0.200 +- 0.082 | 1.00 |" in panda
    assert "| panda_final (drawn once) | 0.300 +- 0.082 | 0.80 |" in panda
    assert "| `panda_validation` | 0.060 +- 0.010 |" in panda and "| `panda_final` | 0.050 +- 0.010 |" in panda
    assert not any(k.startswith("Other runs") for k in sec)


def test_report_figure_conventions(sweeps, tmp_path):
    from tric.reports import report as rp
    from tric.viz.plots import metric_vs_parameter_figure

    root, disc = sweeps
    rp.report([root / "fig5_samples"], tmp_path / "o", discussion_dir=disc)
    rows = [{"series": s, "M": M, "grasp_error_mean": e, "grasp_error_std": 0.01}
            for s in ("K = 0", "K = 30") for M, e in ((5, 0.8), (20, 0.3), (60, 0.1))]
    fig = metric_vs_parameter_figure(rows, "M", series="series", xscale="log", yerr_label="std over seeds",
                                     path=tmp_path / "f.png")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    leg = ax.get_legend()
    assert leg.get_title().get_text() == "error bars: std over seeds"
    assert [t.get_text() for t in leg.get_texts()] == ["K = 0", "K = 30"]
    fig.canvas.draw()
    lb, axb = leg.get_window_extent(), ax.get_window_extent()
    assert lb.x0 >= axb.x1  # the legend is right of the data
    assert (tmp_path / "f.pdf").read_bytes()[:4] == b"%PDF"
    assert rp.label("loss.alpha_g", "0.0") == "L_g off" and rp.label("loss.alpha_g", "0.4") == "L_g on"
    assert rp.variant_label((("loss.alpha_g", "0.4"), ("model.K", "30"))) == "K = 30, L_g on"


def test_grasp_grid_marks_success_and_has_a_legend(robot):
    from tric.viz import render as viz
    from tric.core.scenes import parse_scenes
    from tric.methods.teacher.controller import home_posture
    import yaml

    scenes = parse_scenes(yaml.safe_load(SCENES_YAML))
    fig = viz.grasp_figure(robot, home_posture().expand(2, -1), scenes, errors=[0.1, 0.6], success=[True, False])
    subs = [sf for sf in fig.subfigs if sf._suptitle is not None]
    assert [sf._suptitle.get_text() for sf in subs] == ["e0  e = 0.100  success", "e1  e = 0.600  FAILURE"]
    assert subs[0]._suptitle.get_color() == viz.SUCCESS_COLOR and subs[1]._suptitle.get_color() == viz.FAILURE_COLOR
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert texts == ["fingertip 1", "fingertip 2", "fingertip 3", "palm centre", "target", "obstacle"]
    with pytest.raises(ValueError, match="success flags"):
        viz.grasp_figure(robot, home_posture().expand(2, -1), scenes, success=[True])


def test_obstacle_outline_is_a_box():
    import trimesh

    from tric.viz.render import _outline_segments

    segs = _outline_segments(np.asarray(trimesh.creation.box(extents=(0.1, 0.2, 0.3)).triangles))
    assert segs.shape == (12, 2, 3)
    lengths = sorted(np.round(np.linalg.norm(segs[:, 1] - segs[:, 0], axis=-1), 6))
    assert lengths == [0.1] * 4 + [0.2] * 4 + [0.3] * 4


def test_report_final_sets_have_their_own_section(tmp_path):
    """Runs on the final sets (drawn once, scored once) are shown in their own section only."""
    from tric.reports.report import report

    root = tmp_path / "rep"
    for seed, (e, ef) in enumerate(((0.05, 0.07), (0.06, 0.09))):
        _job(root / "validation", f"{seed}_v", ["experiment=validation", f"seed={seed}"], [e])
        _job(root / "validation_final", f"{seed}_f", ["experiment=validation", f"seed={seed}",
                                                     "eval.scenes=validation_final"], [ef])
    text = report([root / "validation", root / "validation_final"], tmp_path / "out")
    sec = {s.split("\n", 1)[0]: s for s in text.split("\n## ")[1:]}
    val = next(v for k, v in sec.items() if k.startswith("Validation"))
    final = next(v for k, v in sec.items() if k.startswith("Final test sets"))
    assert "| defaults | 0.055 +- 0.005 |" in val and "validation_final" not in val
    assert "| eval.scenes = validation_final | 0.080 +- 0.010 |" in final
