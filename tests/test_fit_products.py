"""benchmarks/fit_products.py runs, and its reference row is the fit's own products (the same bits as themselves)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "fit_products.py"


def test_fit_products_runs_and_compares_bits():
    out = subprocess.run([sys.executable, str(SCRIPT), "--runs", "1", "--samples", "3000", "--restarts", "2"],
                         capture_output=True, text=True, check=True).stdout
    rows = {line[:40].strip(): line[40:].split() for line in out.splitlines()[2:]}
    assert set(rows) == {"as the fit makes them (per restart)", "y stored transposed (per restart)",
                         "the 2 restarts as one product"}, out
    ref = rows["as the fit makes them (per restart)"]
    assert ref[1] == "1.00" and ref[2:4] == ["True,", "True"] and ref[-1] == "0)", out
    for k, r in rows.items():
        float(r[0])  # median ms
        assert r[2] in ("True,", "False,") and r[3] in ("True", "False"), (k, out)
