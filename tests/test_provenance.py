"""Cache keys from the import graph (tric.runs.provenance): every reachable source file is in them."""

from __future__ import annotations

import shutil

import pytest

from tric.runs.provenance import DATASET_ROOTS, FIT_ROOTS, PACKAGE_DIR, source_closure, source_hash


def test_closures_follow_the_imports():
    data = {f.name for f in source_closure(DATASET_ROOTS)}
    fit = {f.name for f in source_closure(FIT_ROOTS)}
    # the Eq. (14) weights of a data set are computed in losses.py (the hand-written list forgot it)
    assert {"data.py", "losses.py", "teacher.py", "control.py", "geometry.py", "features.py"} <= data
    assert data <= fit and {"training.py", "selection.py", "cost.py", "pipeline.py"} <= fit
    # a picture or the report never refits or rebuilds anything
    assert not {"plots.py", "viz.py", "report.py", "tblog.py", "view.py"} & fit


@pytest.mark.parametrize("roots", [DATASET_ROOTS, FIT_ROOTS], ids=["dataset", "fit"])
def test_key_changes_with_every_file_it_depends_on_and_no_other(tmp_path, roots):
    pkg = tmp_path / "tric"
    shutil.copytree(PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__", "conf", "_urdf"))
    base = source_hash(roots, pkg)
    assert base == source_hash(roots)  # the copy hashes as the package does
    deps = {f.name for f in source_closure(roots, pkg)}
    for f in sorted(pkg.glob("*.py")):
        text = f.read_text()
        f.write_text(text + "\n# edited\n")
        changed = source_hash(roots, pkg) != base
        f.write_text(text)
        assert changed == (f.name in deps), f.name


def test_a_new_import_joins_the_key(tmp_path):
    pkg = tmp_path / "tric"
    shutil.copytree(PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__", "conf", "_urdf"))
    assert "plots.py" not in {f.name for f in source_closure(DATASET_ROOTS, pkg)}
    data = pkg / "data.py"
    data.write_text(data.read_text() + "\n\ndef _f():\n    from tric.viz.plots import metric_vs_parameter_figure  # noqa\n")
    assert "plots.py" in {f.name for f in source_closure(DATASET_ROOTS, pkg)}


def test_unknown_root_is_refused():
    with pytest.raises(ValueError, match="tric.nope"):
        source_closure(("tric.nope",))
