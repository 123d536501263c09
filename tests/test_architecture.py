"""The architecture, checked: the layers import downwards only, the runs never compare method
names, and a method is one registration (a toy method trains and evaluates through the
unchanged jobs).

Layers, lowest first: ``tric.core`` < ``tric.methods`` < ``tric.viz`` < ``tric.runs`` <
``tric.reports`` < ``tric.cli``. ``tric/__init__.py`` (run by every import of the package)
may import ``tric.core`` only.
"""

from __future__ import annotations

import ast
import json
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "tric"
LAYERS = ("core", "methods", "viz", "runs", "reports", "cli")


def _layer(path: Path, pkg: Path = PKG) -> str | None:
    rel = path.relative_to(pkg).parts
    if rel == ("__init__.py",):
        return None  # the package root
    return rel[0].removesuffix(".py")


def _tric_imports(path: Path):
    """``(line, module)`` of every ``tric.*`` import in ``path`` (module level and inside functions)."""
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "tric" or a.name.startswith("tric."):
                    yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "tric" or node.module.startswith("tric."):
                if node.module == "tric":  # from tric import runs / __version__
                    for a in node.names:
                        yield node.lineno, f"tric.{a.name}"
                else:
                    yield node.lineno, node.module
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            yield node.lineno, "." * node.level + (node.module or "")


def _violations(pkg: Path = PKG) -> list[str]:
    out = []
    for f in sorted(pkg.rglob("*.py")):
        own = _layer(f, pkg)
        for line, mod in _tric_imports(f):
            where = f"{f.relative_to(pkg.parent)}:{line} imports {mod}"
            if mod.startswith("."):
                out.append(f"{where} (relative imports hide the layer: import tric.<layer>...)")
                continue
            target = mod.split(".")[1] if "." in mod else None
            if target is None or target not in LAYERS:
                continue  # tric itself, tric.__version__
            if own is None:
                if target != "core":
                    out.append(f"{where} (tric/__init__.py runs on every import: core only)")
            elif own in LAYERS and LAYERS.index(target) > LAYERS.index(own):
                out.append(f"{where} (layer {own} below {target})")
    return out


def test_lower_layers_never_import_upper_ones():
    assert _violations() == []


def test_the_layer_check_sees_a_violation(tmp_path):
    """The check itself can fail: a core module that imports the runs (even inside a function) is caught."""
    import shutil

    pkg = tmp_path / "tric"
    shutil.copytree(PKG, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "core" / "bad.py").write_text("def f():\n    from tric.runs.jobs import train\n    return train\n")
    (pkg / "methods" / "bad.py").write_text("import tric.viz.plots\n")
    found = _violations(pkg)
    assert len(found) == 2 and "core/bad.py:2 imports tric.runs.jobs" in found[0] and "methods/bad.py:1" in found[1]


def _method_name_comparisons(path: Path, names) -> list[str]:
    """Comparisons (``==``, ``!=``, ``in``, ``not in``) of anything with a method-name string literal."""
    out = []

    def literals(node):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            yield node.value
        elif isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            for e in node.elts:
                yield from literals(e)

    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Compare):
            for side in (node.left, *node.comparators):
                hit = sorted(set(literals(side)) & set(names))
                if hit:
                    out.append(f"{path}:{node.lineno} compares with {hit}")
        elif isinstance(node, ast.Match):
            for case in node.cases:
                for sub in ast.walk(case.pattern):
                    if isinstance(sub, ast.MatchValue) and set(literals(sub.value)) & set(names):
                        out.append(f"{path}:{sub.lineno} matches a method name")
    return out


def test_the_runs_never_compare_method_names(tmp_path):
    from tric.methods import registry

    names = registry.names()
    assert {"teacher", "tric", "dpl_mse", "dpl_howard"} <= set(names)
    found = [v for f in sorted((PKG / "runs").rglob("*.py")) for v in _method_name_comparisons(f, names)]
    assert found == []
    bad = tmp_path / "bad.py"  # the check can fail
    bad.write_text("def f(m):\n    return m.name == 'tric' or m in ('dpl_mse',)\n")
    assert len(_method_name_comparisons(bad, names)) == 2


def test_every_model_config_names_a_registered_trained_method():
    import yaml

    from tric.methods import registry

    trained = set(registry.names(trained=True))
    named = set()
    for f in sorted((ROOT / "conf" / "model").glob("*.yaml")):
        d = yaml.safe_load(f.read_text())
        name = d.get("name")
        if name is None:  # a variant of another config (defaults: [tric])
            assert d.get("defaults"), f
            continue
        assert name in trained, f"{f.name}: model name {name!r} is not a registered trained method"
        named.add(name)
    assert named == trained  # and every trained method has its config


def test_the_registry_refuses_bad_registrations():
    from tric.methods import registry
    from tric.methods.base import Method, ModelSettings

    with pytest.raises(ValueError, match="registered already"):
        registry.register(Method("tric", ModelSettings, fit=lambda ctx: None, rebuild=lambda *a: None))
    with pytest.raises(ValueError, match="needs rebuild"):
        registry.register(Method("half", ModelSettings, fit=lambda ctx: None))
    with pytest.raises(KeyError, match="unknown method 'nope'.*tric"):
        registry.get("nope")
    assert "half" not in registry.names()


# --------------------------------------------------------------------------- a toy method end to end
@dataclass(frozen=True)
class HomeSettings:
    """The toy's ``model.*`` keys (with the preprocessing keys every trained method has)."""

    prune_threshold: float = 0.98
    range_floor: float = 0.0
    stay_precision: float = 10.0   # of its one task: stay where you are (a key no shipped method has)


class HomeController:
    """Never moves: one task asking for a zero step."""

    name = "home"

    def __init__(self, robot, pre, precision: float):
        from tric.core.features import TaskFeatures

        self.robot, self.pre, self.precision = robot, pre, float(precision)
        self.features = TaskFeatures(robot, joints=TaskFeatures.has_joints(pre.raw_names))

    def tasks_for(self, sb, world):
        from tric.core.control import Task

        def tasks(kin, step):  # the cycle's kinematics result (tric.core.kinematics.Kinematics)
            q = kin.q
            B, n = q.shape
            eye = torch.eye(n, dtype=q.dtype).expand(B, n, n)
            return [Task(eye, torch.zeros_like(q), torch.full((B, 1), self.precision, dtype=q.dtype))]

        return tasks


def _home_method():
    from tric.methods.base import Fit, Method

    def fit(ctx):
        hp = {"precision": float(ctx.settings.stay_precision), "D": ctx.pre.dim}
        return Fit(HomeController(ctx.robot, ctx.pre, hp["precision"]), hp, {"seed": torch.tensor([ctx.seed])},
                   {"final_loss": 0.0})

    def rebuild(robot, hp, state_dict, pre):
        if int(hp["D"]) != pre.dim:
            raise ValueError("preprocessing does not match")
        return HomeController(robot, pre, hp["precision"])

    return Method("home", HomeSettings, fit=fit, rebuild=rebuild)


@pytest.fixture
def home_method():
    from tric.methods import registry

    registry.register(_home_method())
    yield
    registry.unregister("home")


SCENES = """\
scenes:
  - name: a
    target: {shape: sphere, radius: 0.05, position: [0.5, 0.1, 0.3]}
  - name: b
    target: {shape: sphere, radius: 0.05, position: [0.6, -0.1, 0.4]}
"""


def _compose(name, overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name=name, overrides=list(overrides))


@pytest.mark.slow
def test_a_registered_toy_method_trains_and_evaluates_through_the_jobs(tmp_path, home_method):
    """A method registered from outside the package (no edit of tric/runs/) is validated, trained,
    checkpointed, evaluated and reloaded by the normal job functions."""
    from omegaconf import open_dict

    from tric.methods.teacher.controller import home_posture
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.jobs import evaluate, setup, train
    from tric.runs.schema import ConfigError, validate

    (tmp_path / "scenes.yaml").write_text(SCENES)
    common = ["control.steps=20", "control.record_every=5", "logger.tensorboard=false", "eval.pictures=false",
              f"eval.scenes_file={tmp_path / 'scenes.yaml'}"]
    cfg = _compose("config", ["scene=file", f"scene.path={tmp_path / 'scenes.yaml'}", "data.N=2", "data.M_build=4",
                              "data.M=4", "train.restarts=2", f"data.cache_dir={tmp_path / 'cache'}", *common])
    with open_dict(cfg):
        cfg.model = {"name": "home", "stay_precision": 3.0, "prune_threshold": 0.98, "range_floor": 0.3}
    validate(cfg, "train")  # the schema knows the registered method and its keys
    with open_dict(cfg):
        cfg.model.bogus = 1
    with pytest.raises(ConfigError, match="bogus"):
        validate(cfg, "train")
    with open_dict(cfg):
        del cfg.model["bogus"]
        cfg.model.stay_precision = "high"
    with pytest.raises(ConfigError, match="model.stay_precision='high': expected a finite number"):
        validate(cfg, "train")  # typed from the toy's settings dataclass
    with open_dict(cfg):
        cfg.model.stay_precision = 3.0

    run = tmp_path / "run"
    err = train(cfg, out_dir=run, progress=False)
    res = json.loads((run / "results.json").read_text())
    assert res["summary"]["method"] == "home" and res["summary"]["grasp_error_mean"] == err
    assert [r["seed"] for r in res["training"]["history"]["restarts"]] == [0, 1]
    robot, world = setup(cfg)
    method, ck = controller_from_checkpoint(run, robot)
    assert isinstance(method, HomeController) and ck["method"] == "home" and ck["model"]["precision"] == 3.0
    assert int(ck["state_dict"]["seed"]) in (0, 1)
    import numpy as np

    q = np.load(run / "rollout.npz")["q"]
    home = home_posture().numpy()
    assert np.abs(q - home).max() < 1e-3  # it never moves (up to the priors' nudges, none at home)

    ev = tmp_path / "eval"
    evaluate(_compose("evaluate", [f"checkpoint={run}", *common]), out_dir=ev)
    again = json.loads((ev / "results.json").read_text())
    assert again["summary"]["method"] == "home"
    assert [r["grasp_error"] for r in again["scenes"]] == [r["grasp_error"] for r in res["scenes"]]
