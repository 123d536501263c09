"""benchmarks/compare_reports.py: two report.csv files side by side, rows matched by section, experiment and variant."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from tric.reports.report import CSV_FIELDS

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "compare_reports.py"


def _write(path, rows):
    """A report.csv as ``python -m tric.reports.report`` writes it (its columns; those not given empty)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS, restval="")
        w.writeheader()
        w.writerows(rows)


def test_rows_are_matched_by_name_and_differences_listed(tmp_path):
    row = dict(section="cylinder", experiment="cylinder", variant="K = 30", grasp_error_mean="0.0877",
               success_rate="1.0", physics_success_rate="1.0", per_seed="0.093 0.085 0.084")
    other = dict(row, variant="K = 0", grasp_error_mean="0.99", success_rate="0.0", per_seed="0.98 1.0 1.0")
    _write(tmp_path / "a.csv", [row, other])
    _write(tmp_path / "b.csv", [dict(other), dict(row, grasp_error_mean="0.0821", per_seed="0.078 0.085 0.084")])
    out = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "a.csv"), str(tmp_path / "b.csv"),
                          "--changed-only"], capture_output=True, text=True, check=True).stdout
    assert "1 of 2 rows equal" in out
    changed = [ln for ln in out.splitlines() if ln.startswith("| cylinder")]
    assert len(changed) == 1 and "0.088 (0.093, 0.085, 0.084)" in changed[0] and "0.082 (0.078, 0.085, 0.084)" in changed[0]
