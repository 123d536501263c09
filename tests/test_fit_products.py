"""benchmarks/fit_products.py runs: its reference rows are the whole products (the same bits as themselves), and the
fit's blocks give their bits (products, and the cost's whole forward and backward pass)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "fit_products.py"


def test_fit_products_runs_and_compares_bits():
    out = subprocess.run([sys.executable, str(SCRIPT), "--runs", "1", "--samples", "5000", "--restarts", "2"],
                         capture_output=True, text=True, check=True).stdout
    products, passes = out.split("\n\n")
    rows = {line[:40].strip(): line[40:].split() for line in products.splitlines()[2:]}
    assert set(rows) == {"whole products (per restart)", "by blocks of 2304 (the fit's)",
                         "y stored transposed (per restart)", "the 2 restarts as one product",
                         "numpy's BLAS, by the fit's blocks"}, out
    ref = rows["whole products (per restart)"]
    assert ref[1] == "1.00" and ref[2:4] == ["True,", "True"] and ref[-2] == "0);", out
    assert rows["by blocks of 2304 (the fit's)"][2:4] == ["True,", "True"], out
    for k, r in rows.items():
        float(r[0]), float(r[-1])  # median ms, GFLOP/s
        assert r[2] in ("True,", "False,") and r[3] in ("True", "False"), (k, out)
    assert "; torch's BLAS: " in products.splitlines()[0] and ", numpy's: " in products.splitlines()[0], out
    rows = {line[:40].strip(): line[40:].split() for line in passes.strip().splitlines()[2:]}
    assert set(rows) == {"whole products", "by blocks of 2304 (the fit's)"}, out
    assert rows["whole products"][1:] == ["1.00", "True"], out
    assert rows["by blocks of 2304 (the fit's)"][2] == "True", out


def test_fit_products_default_data_set_fit():
    """--fit: the default data set's loss evaluation and a (short) fit, whole and by blocks, the same bits."""
    out = subprocess.run([sys.executable, str(SCRIPT), "--runs", "1", "--samples", "3000", "--restarts", "1", "--fit",
                          "--fit-runs", "1", "--iterations", "2"], capture_output=True, text=True, check=True).stdout
    table = out.split("\n\n")[2].strip().splitlines()
    assert table[0].startswith("the default data set (1080 steps x 60 samples, D = 96, K = 30), seed 2"), out
    rows = {line[:40].strip(): line[40:].split() for line in table[2:]}
    assert set(rows) == {"whole products", "by blocks of 2304 (the fit's)"}, out
    for r in rows.values():
        float(r[0]), float(r[1])  # ms, s
        assert r[2:] == ["True;", "True"], out
