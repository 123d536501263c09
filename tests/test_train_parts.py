"""benchmarks/train_parts.py runs, and each replacement it times gives what it replaced: the same teacher motions,
the same FK poses, the same broadcast shape."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "train_parts.py"


def test_train_parts_runs_and_its_replacements_are_exact():
    out = subprocess.run([sys.executable, str(SCRIPT), "--runs", "1"], capture_output=True, text=True,
                         check=True).stdout
    rows = [line for line in out.splitlines()[2:] if line.strip()]
    assert len(rows) == 11, out
    for line in rows:
        assert float(line[72:83]) > 0, line
    assert sum("same" in line for line in rows) == 3 and all(line.endswith("True") for line in rows if "same" in line), out
