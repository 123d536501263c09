"""The paper's experiments as Hydra sweeps: every config composes, runs as a reduced smoke sweep
(joblib, the default launcher), the submitit path runs through ``submitit_local``, a failed job is
reported without losing the others, and ``tric.reports.report`` turns the sweeps into tables."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXPERIMENTS = ("validation", "fig5_samples", "fig6_demos", "fig7_dpl", "cylinder", "obstacle", "features",
               "tric_wide_noise", "obstacle_wide_noise", "obstacle_starts", "panda", "clutter")
# one job each: every swept key pinned to one value
PIN = {"fig5_samples": ["data.M=4", "model.K=0", "loss.alpha_g=0.4", "seed=0"],
       "fig6_demos": ["data.N=3", "model.K=0", "loss.alpha_g=0.0", "seed=0"],
       "fig7_dpl": ["model=dpl_mse", "eval.scenes=perturbed_2", "seed=0"],
       "cylinder": ["model.K=0", "seed=0", "data.N=3"],
       "obstacle": ["seed=0"],
       "features": ["seed=0"],
       "validation": ["seed=0"],
       "tric_wide_noise": ["seed=0"],
       "obstacle_wide_noise": ["seed=0"],
       "obstacle_starts": ["seed=0"],
       "panda": ["seed=0"],
       # train.py through the planner end to end (a small search: the smoke scene has no clutter)
       "clutter": ["seed=0", "planner.pool=2000", "planner.starts=8", "planner.descent_steps=10",
                   "planner.time_limit=1", "planner.settle=1", "planner.close_steps=5"]}
SCENES = """scenes:
  - name: a
    target: {shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3]}
"""


def _small(tmp: Path, cache: Path) -> list[str]:
    (tmp / "scenes.yaml").write_text(SCENES)
    return ["data.N=3", "data.M_build=4", "data.M=4", "train.iterations=3", "control.steps=20",
            f"eval.scenes_file={tmp / 'scenes.yaml'}", "eval.pictures=false", "logger=none",
            f"data.cache_dir={cache}", "hydra.launcher.n_jobs=1"]


def _job(sweep: Path, num: int) -> Path:
    """Job ``num``'s folder (``<num>_<overrides>``, conf/config.yaml's hydra.sweep.subdir)."""
    found = [d for d in sweep.iterdir() if d.is_dir() and d.name.split("_", 1)[0] == str(num)]
    assert len(found) == 1, sorted(p.name for p in sweep.iterdir())
    return found[0]


def _sweep(args, tmp: Path, check=True):
    r = subprocess.run([sys.executable, "train.py", "-m", *args, f"hydra.sweep.dir={tmp}"], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
    if check:
        assert r.returncode == 0, r.stderr[-3000:]
    return r


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_composes_and_sweeps_three_seeds(name):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[f"experiment={name}"], return_hydra_config=True)
    params = dict(cfg.hydra.sweeper.params)
    assert len(str(params["seed"]).split(",")) >= 3
    for key in params:  # every swept key exists in the composed config (or is a config group)
        assert key in ("model", "scene") or cfg.get(key.split(".")[0]) is not None, key
    assert "joblib" in cfg.hydra.launcher._target_


@pytest.mark.slow
@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_smoke_sweep(name, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(name)
    cache = tmp_path_factory.getbasetemp() / "cache"
    _sweep([f"experiment={name}", *_small(tmp, cache), *PIN[name]], tmp / "sweep")
    assert (_job(tmp / "sweep", 0) / "results.json").is_file()
    if name == "clutter":  # the final evaluation went through the planner
        import json

        row = json.loads((_job(tmp / "sweep", 0) / "results.json").read_text())["scenes"][0]
        assert "planning" in row and row["planning"]["reason"]


@pytest.mark.slow
def test_submitit_local_sweep_and_report(tmp_path_factory):
    from tric.reports.report import report

    tmp = tmp_path_factory.mktemp("submitit")
    cache = tmp_path_factory.getbasetemp() / "cache"
    args = ["hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10", *_small(tmp, cache)]
    args = [a for a in args if not a.startswith("hydra.launcher.n_jobs")] + ["seed=0,1", "model.K=0"]
    _sweep(args, tmp / "sweep")
    for job in (0, 1):
        assert (_job(tmp / "sweep", job) / "results.json").is_file()
    text = report([tmp / "sweep"], tmp / "report")
    assert "M = 4" in text and text.count("| 2 |") == 1  # one variant, two seeds
    assert "cache_dir" not in text  # where data is stored is no part of a variant (tric.reports.report.STORAGE_KEYS)
    assert (tmp / "report" / "report.md").is_file()


@pytest.mark.slow
def test_failed_job_is_reported_and_the_others_kept(tmp_path_factory):
    from tric.reports.report import report

    tmp = tmp_path_factory.mktemp("failing")
    cache = tmp_path_factory.getbasetemp() / "cache"
    r = _sweep([*_small(tmp, cache), "model.K=0,-1"], tmp / "sweep", check=False)
    assert r.returncode != 0  # the sweep says a job failed
    assert (_job(tmp / "sweep", 0) / "results.json").is_file()  # the good job's results are on disk
    text = report([tmp / "sweep"], tmp / "report")
    missing = text.split("## Missing or broken runs")[1]
    assert "model.K': '-1'" in missing and "no results.json" in missing
