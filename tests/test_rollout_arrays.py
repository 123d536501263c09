"""benchmarks/rollout_arrays.py --compare names the arrays that differ (in bytes, shape or dtype) and exits 1."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "rollout_arrays.py"


def _compare(a, b):
    return subprocess.run([sys.executable, str(SCRIPT), "--compare", str(a), str(b)], capture_output=True, text=True)


def test_compare_names_what_differs(tmp_path):
    q = np.linspace(0.0, 1.0, 12).reshape(3, 4)
    np.savez(tmp_path / "a.npz", **{"tric/validation/q": q, "teacher/validation/q": q})
    np.savez(tmp_path / "b.npz", **{"tric/validation/q": q, "teacher/validation/q": q})
    same = _compare(tmp_path / "a.npz", tmp_path / "b.npz")
    assert same.returncode == 0 and "2 arrays, 0 differ" in same.stdout, same.stdout
    q2 = q.copy()
    q2[1, 2] = np.nextafter(q2[1, 2], 2.0)  # one bit
    np.savez(tmp_path / "c.npz", **{"tric/validation/q": q2, "teacher/validation/q": q.astype(np.float32)})
    diff = _compare(tmp_path / "a.npz", tmp_path / "c.npz")
    assert diff.returncode == 1 and "2 arrays, 2 differ" in diff.stdout, diff.stdout
    assert "tric/validation/q" in diff.stdout and "teacher/validation/q" in diff.stdout
