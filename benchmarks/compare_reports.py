"""Two reproductions side by side: every experiment and variant of two ``report.csv`` files.

    python benchmarks/compare_reports.py A.csv B.csv [--names A B] [--changed-only]

``report.csv`` is written by ``python -m tric.reports.report`` (``benchmarks/reproduce.sh`` writes
``results/report.csv``; an earlier one is in git: ``git show COMMIT:results/report.csv > A.csv``).
Prints a markdown table with each row's grasp error (mean over seeds, and per seed), success rate
and physics-hold rate in both files, and how many rows are equal to the printed precision. Made for
comparing the same code on two machines, whose floating-point results differ in their last bits
(``tests/data/make_cycle_reference.py``: ``platform_fingerprint``).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

KEY = ("section", "experiment", "variant")


def _rows(path: Path) -> dict:
    with open(path, newline="") as fh:
        return {tuple(r[k] for k in KEY): r for r in csv.DictReader(fh)}


def _error(r) -> str:
    if r is None:
        return "absent"
    mean = f"{float(r['grasp_error_mean']):.3f}"
    seeds = ", ".join(f"{float(x):.3f}" for x in r.get("per_seed", "").replace(",", " ").split())
    return f"{mean} ({seeds})" if seeds else mean


def _rate(r, key) -> str:
    return "" if r is None or r.get(key) in (None, "") else f"{float(r[key]):.2f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--names", nargs=2, default=("A", "B"))
    ap.add_argument("--changed-only", action="store_true", help="only the rows that differ")
    args = ap.parse_args()
    A, B = _rows(args.a), _rows(args.b)
    na, nb = args.names
    keys = list(A) + [k for k in B if k not in A]
    print(f"| section | experiment | variant | grasp error {na} (per seed) | grasp error {nb} (per seed) "
          f"| success {na} / {nb} | physics hold {na} / {nb} |")
    print("|---|---|---|---|---|---|---|")
    same = 0
    for k in keys:
        a, b = A.get(k), B.get(k)
        cells = (_error(a), _error(b), _rate(a, "success_rate"), _rate(b, "success_rate"),
                 _rate(a, "physics_success_rate"), _rate(b, "physics_success_rate"))
        equal = a is not None and b is not None and cells[0] == cells[1] and cells[2] == cells[3] and cells[4] == cells[5]
        same += equal
        if equal and args.changed_only:
            continue
        print(f"| {k[0]} | {k[1]} | {k[2]} | {cells[0]} | {cells[1]} | {cells[2]} / {cells[3]} | {cells[4]} / {cells[5]} |")
    print(f"\n{same} of {len(keys)} rows equal to the printed precision "
          f"({len(A)} rows in {args.a.name}, {len(B)} in {args.b.name}).")


if __name__ == "__main__":
    main()
