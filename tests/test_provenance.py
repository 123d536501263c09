"""Cache keys from the import graph (tric.runs.provenance): every reachable source file is in them."""

from __future__ import annotations

import shutil

import pytest

from tric.runs.provenance import DATASET_ROOTS, FIT_ROOTS, PACKAGE_DIR, source_closure, source_hash


def _rel(files, root=PACKAGE_DIR):
    return {str(f.relative_to(root)) for f in files}


def test_closures_follow_the_imports():
    data = _rel(source_closure(DATASET_ROOTS))
    fit = _rel(source_closure(FIT_ROOTS))
    # the Eq. (14) weights of a data set are computed in the loss module (the hand-written list forgot it)
    assert {"runs/dataset.py", "methods/tric/loss.py", "methods/teacher/controller.py", "core/control.py",
            "core/geometry/collision_model.py", "core/geometry/__init__.py", "core/features.py"} <= data
    assert {"__init__.py", "core/__init__.py", "methods/__init__.py"} <= data  # parents run on import
    assert data <= fit and {"methods/tric/fit.py", "runs/selection.py", "methods/tric/cost.py", "runs/fitting.py",
                         "methods/tric/method.py", "methods/dpl/method.py"} <= fit
    # a picture or the report never refits or rebuilds anything
    assert not {"viz/plots.py", "viz/render.py", "reports/report.py", "runs/tblog.py", "viz/viewer.py"} & fit


@pytest.mark.parametrize("roots", [DATASET_ROOTS, FIT_ROOTS], ids=["dataset", "fit"])
def test_key_changes_with_every_file_it_depends_on_and_no_other(tmp_path, roots):
    pkg = tmp_path / "tric"
    shutil.copytree(PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__", "conf", "_urdf"))
    base = source_hash(roots, pkg)
    assert base == source_hash(roots)  # the copy hashes as the package does
    deps = _rel(source_closure(roots, pkg), pkg)
    for f in sorted(pkg.rglob("*.py")):
        text = f.read_text()
        f.write_text(text + "\n# edited\n")
        changed = source_hash(roots, pkg) != base
        f.write_text(text)
        assert changed == (str(f.relative_to(pkg)) in deps), f


def test_a_new_import_joins_the_key(tmp_path):
    pkg = tmp_path / "tric"
    shutil.copytree(PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__", "conf", "_urdf"))
    assert "viz/plots.py" not in _rel(source_closure(DATASET_ROOTS, pkg), pkg)
    data = pkg / "runs" / "dataset.py"
    data.write_text(data.read_text() + "\n\ndef _f():\n    from tric.viz.plots import metric_vs_parameter_figure  # noqa\n")
    assert "viz/plots.py" in _rel(source_closure(DATASET_ROOTS, pkg), pkg)


def test_unknown_root_is_refused():
    with pytest.raises(ValueError, match="tric.nope"):
        source_closure(("tric.nope",))
