"""The scripts as a user runs them (issue #17): bad input ends in one line and exit code 2 with a
``FAILED`` marker; two runs started at once get their own directories and build the data set
once; a run killed (SIGKILL) during any of its writes loses nothing written before, and the next
run leaves no temporary file behind. Tiny configs (3 training scenes, 10 control cycles, 2
L-BFGS iterations) keep each run to seconds."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ONE = "scenes:\n  - name: a\n    target: {shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3]}\n"
THREE = ONE + ("  - name: b\n    target: {shape: sphere, radius: 0.05, position: [0.55, 0.1, 0.3]}\n"
               "  - name: c\n    target: {shape: sphere, radius: 0.05, position: [0.45, -0.1, 0.35]}\n")
TIMEOUT = 240

pytestmark = pytest.mark.slow


def tiny(tmp: Path, run_dir: str) -> list[str]:
    (tmp / "three.yaml").write_text(THREE)
    (tmp / "one.yaml").write_text(ONE)
    return [f"scene=file", f"scene.path={tmp / 'three.yaml'}", "data.N=3", "data.M=2", "data.M_build=2",
            "control.steps=10", "train.iterations=2", "train.restarts=1", f"eval.scenes_file={tmp / 'one.yaml'}",
            "eval.pictures=false", "logger.tensorboard=false", "model.K=2", f"data.cache_dir={tmp / 'cache'}",
            f"hydra.run.dir=${{unique_dir:{run_dir}}}"]


def env(**extra):
    e = dict(os.environ, OMP_NUM_THREADS="1", **extra)
    e.pop("TRIC_DEBUG", None)
    return e


def start(script, args, cwd, **extra):
    return subprocess.Popen([sys.executable, str(ROOT / script), *args], cwd=cwd, env=env(**extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(p):
    out, err = p.communicate(timeout=TIMEOUT)
    return p.returncode, out, err


def snapshot(*folders) -> dict:
    out = {}
    for f in folders:
        for p in Path(f).rglob("*"):
            if p.is_file() and not p.name.endswith(".lock"):
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def temps(folder) -> list:
    return [str(p) for p in Path(folder).rglob("*") if ".tric-tmp." in p.name]


def test_bad_input_exits_2_with_one_line_and_failed(tmp_path):
    (tmp_path / "bin.yaml").write_bytes(os.urandom(500))
    (tmp_path / "rand.npz").write_bytes(os.urandom(500))
    (tmp_path / "ck").mkdir()
    (tmp_path / "ck" / "checkpoint.pt").write_bytes(os.urandom(500))
    cases = [("train.py", ["+foo=1"], "foo"), ("train.py", ["model.K=1.5"], "model.K"),
             ("train.py", ["foo=1"], "foo"), ("train.py", ["model.K=(("], "model.K"),
             ("train.py", [f"eval.scenes_file={tmp_path / 'bin.yaml'}"], "bin.yaml"),
             ("train.py", [f"data.demonstrations={tmp_path / 'rand.npz'}"], "rand.npz"),
             ("evaluate.py", ["method=teacher", "checkpoint=X"], "checkpoint"),
             ("evaluate.py", [f"checkpoint={tmp_path / 'ck'}"], "checkpoint.pt")]
    procs = [start(s, a + [f"hydra.run.dir=${{unique_dir:{tmp_path / 'runs' / str(i)}}}"], tmp_path)
             for i, (s, a, _) in enumerate(cases)]
    for i, (p, (script, args, word)) in enumerate(zip(procs, cases)):
        rc, out, err = finish(p)
        assert rc == 2, (args, rc, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and word in lines[0], (args, err)
        assert "Traceback" not in err + out and "weights_only=False" not in err
        run = tmp_path / "runs" / str(i)
        if run.is_dir():  # the job started (Hydra's own refusals come before any run directory)
            assert word in (run / "FAILED").read_text()
    assert not temps(tmp_path)


def test_two_runs_at_once_never_collide_and_build_once(tmp_path):
    """Two identical trainings started together: two run directories, one data set, one fit."""
    base = str(tmp_path / "runs" / "same-second")
    procs = [start("train.py", tiny(tmp_path, base) + ["train.cache=true"], tmp_path) for _ in range(2)]
    results = [finish(p) for p in procs]
    for rc, out, err in results:
        assert rc == 0, err[-2000:]
    dirs = sorted({line.split("run directory: ")[1].strip() for _, out, _ in results for line in out.splitlines()
                   if "run directory: " in line})
    assert dirs == sorted([base, base + "_2"])
    for d in map(Path, dirs):
        assert json.loads((d / "results.json").read_text())["summary"]["grasp_error_mean"] >= 0
        assert (d / "checkpoint.pt").is_file() and not (d / "FAILED").exists()
    built = sum(out.count("building the data set") for _, out, _ in results)
    assert built == 1, [out for _, out, _ in results]
    assert len(list((tmp_path / "cache").glob("dataset-*.pt"))) == 1
    assert sum(out.count("from the fit cache") for _, out, _ in results) == 1  # the fit too: one trains, one loads
    assert len(list((tmp_path / "cache").glob("fit-*.pt"))) == 1
    assert not list((tmp_path / "cache").glob("*.lock")) and not temps(tmp_path)


KILLER = """
import os, runpy, signal, sys
target = os.environ["KILL_AT"]
real = os.replace
def replace(src, dst, *a, **k):
    if os.path.basename(str(dst)).startswith(target):
        os.kill(os.getpid(), signal.SIGKILL)   # the temporary file is written, the rename never happens
    return real(src, dst, *a, **k)
os.replace = replace
sys.argv = sys.argv[1:]
sys.path.insert(0, os.path.dirname(sys.argv[0]))   # the checkout, as for `python train.py`
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def test_sigkill_during_each_write_loses_nothing(tmp_path):
    args = tiny(tmp_path, str(tmp_path / "runs" / "r"))
    rc, out, err = finish(start("train.py", args + ["train.cache=true"], tmp_path))
    assert rc == 0, err[-2000:]
    before = snapshot(tmp_path / "runs", tmp_path / "cache")
    assert any("dataset-" in k for k in before) and any("fit-" in k for k in before)
    # each write of a training run: new data set and fit (another data seed / seed), then the run's own files
    for target, extra in [("dataset-", ["data.seed=1"]), ("fit-", ["seed=1"]), ("checkpoint.pt", []),
                          ("results.json", []), ("log.json", [])]:
        p = subprocess.Popen([sys.executable, "-c", KILLER, str(ROOT / "train.py"), *args, "train.cache=true", *extra],
                             cwd=tmp_path, env=env(KILL_AT=target), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        rc, _, err = finish(p)
        assert rc == -signal.SIGKILL, (target, rc, err[-2000:])
        assert temps(tmp_path), target  # the killed write left its temporary file
    rc, out, err = finish(start("train.py", args + ["train.cache=true", "seed=1", "data.seed=1"], tmp_path))
    assert rc == 0, err[-2000:]
    after = snapshot(tmp_path / "runs", tmp_path / "cache")
    assert {k: after.get(k) for k in before} == before  # every earlier output byte-identical
    assert not temps(tmp_path), temps(tmp_path)
    for ck in (tmp_path / "runs").glob("*/checkpoint.pt"):  # the overrides beside a checkpoint describe it
        import torch
        import yaml

        cfg = yaml.safe_load(torch.load(ck, weights_only=True)["config"])
        for item in yaml.safe_load((ck.parent / ".hydra" / "overrides.yaml").read_text()):
            key, _, value = item.partition("=")
            if key.startswith("hydra."):
                continue
            node = cfg
            for part in key.lstrip("+").split("."):
                node = node[part]
            if isinstance(node, dict):  # a group choice (scene=file): the chosen config's name
                assert node.get("name") == value, (ck, key, value, node)
                continue
            assert str(node) == value or yaml.safe_load(value) == node, (ck, key, value, node)
