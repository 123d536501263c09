"""Tables and figures from sweeps: ``python -m tric.report PATH... [--out DIR]``.

Each PATH is a multirun directory (``multirun/DATE/TIME``) or a single run directory. A job is
a folder with ``.hydra/overrides.yaml``; its result is ``results.json``. Jobs are grouped by
experiment (the ``experiment=`` override) and, within one, by every override except ``seed``,
``hydra.*`` and the storage settings (:data:`STORAGE_KEYS`); each group gives the mean +- std over seeds of the validation grasp error and the
mean success rate, with the number of runs. A job without a readable ``results.json`` (failed,
killed, still running) is listed under "missing or broken runs", never silently dropped.

Figures shaped like the paper's: Fig. 5 (grasp error against ``data.M``), Fig. 6 (against
``data.N``) and Fig. 7 (against the test set ``eval.scenes``), one line per remaining variant.
Writes ``report.md`` and the PNGs into ``--out`` (default: the first PATH).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

X_AXIS = {"fig5_samples": "data.M", "fig6_demos": "data.N", "fig7_dpl": "eval.scenes"}
STORAGE_KEYS = ("train.cache", "data.cache_dir")
"""Overrides that say where data and fits are stored, not what is computed: not part of a variant."""
TITLES = {"fig5_samples": "Fig. 5: the effect of M", "fig6_demos": "Fig. 6: the effect of N",
          "fig7_dpl": "Fig. 7: distance between training and test scenes"}


def find_jobs(paths) -> list[Path]:
    """Job directories (with ``.hydra/overrides.yaml``) under the given paths."""
    jobs = []
    for p in map(Path, paths):
        if (p / ".hydra" / "overrides.yaml").is_file():
            jobs.append(p)
        jobs.extend(sorted(d.parent.parent for d in p.glob("*/.hydra/overrides.yaml")))
    return sorted(set(jobs))


def read_job(job: Path) -> dict:
    """``{"dir", "overrides": {key: value}, "results": dict or None, "problem": str or None}``."""
    import yaml

    ov = {}
    for item in yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text()) or []:
        key, _, value = str(item).partition("=")
        ov[key.lstrip("+~")] = value
    res, problem = None, None
    path = job / "results.json"
    if not path.is_file():
        problem = "no results.json (failed or unfinished)"
    else:
        try:
            res = json.loads(path.read_text())
            float(res["summary"]["grasp_error_mean"])
        except (ValueError, KeyError, TypeError) as exc:
            res, problem = None, f"broken results.json ({type(exc).__name__}: {exc})"
    return {"dir": str(job), "overrides": ov, "results": res, "problem": problem}


def group(jobs: list[dict]) -> dict:
    """``{experiment: {variant (tuple of (key, value)): [jobs]}}`` over the jobs with results."""
    out: dict = {}
    for j in jobs:
        if j["results"] is None:
            continue
        ov = dict(j["overrides"])
        exp = ov.pop("experiment", "(none)")
        ov.pop("seed", None)
        variant = tuple(sorted((k, v) for k, v in ov.items() if not k.startswith("hydra.") and k not in STORAGE_KEYS))
        out.setdefault(exp, {}).setdefault(variant, []).append(j)
    return out


def summarize(runs: list[dict]) -> dict:
    errs = [r["results"]["summary"]["grasp_error_mean"] for r in runs]
    succ = [r["results"]["summary"]["success_rate"] for r in runs]
    return {"runs": len(runs), "grasp_error_mean": statistics.fmean(errs),
            "grasp_error_std": statistics.pstdev(errs) if len(errs) > 1 else 0.0,
            "success_rate": statistics.fmean(succ),
            "collision_free_rate": statistics.fmean(r["results"]["summary"]["collision_free_rate"] for r in runs)}


def _num(v):
    try:
        return float(v)
    except ValueError:
        return v


def report(paths, out: Path | None = None) -> str:
    jobs = [read_job(j) for j in find_jobs(paths)]
    out = Path(out or paths[0])
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# Sweep report", "", f"{len(jobs)} jobs under {', '.join(map(str, paths))}.", ""]
    for exp, variants in sorted(group(jobs).items()):
        lines += [f"## {exp}", "", "| variant | grasp error (mean +- std over seeds) | success | collision-free | runs |",
                  "|---|---|---|---|---|"]
        rows = []
        for variant, runs in sorted(variants.items(), key=lambda kv: [(_num(v) if isinstance(_num(v), float) else 0,
                                                                     str(v)) for _, v in kv[0]]):
            s = summarize(runs)
            name = ", ".join(f"{k}={v}" for k, v in variant) or "(defaults)"
            lines.append(f"| {name} | {s['grasp_error_mean']:.3f} +- {s['grasp_error_std']:.3f} | "
                         f"{s['success_rate']:.2f} | {s['collision_free_rate']:.2f} | {s['runs']} |")
            rows.append({**dict(variant), **s})
        lines.append("")
        x = X_AXIS.get(exp)
        if x and rows and all(x in r for r in rows):
            from tric.plots import metric_vs_parameter_figure

            for r in rows:
                r["series"] = ", ".join(f"{k}={r[k]}" for k, _ in sorted(r.items())
                                        if k not in (x, "series", "runs", "grasp_error_mean", "grasp_error_std",
                                                     "success_rate", "collision_free_rate")) or "TRIC"
                r[x] = _num(r[x])
            fig = metric_vs_parameter_figure(rows, x=x, series="series", hlines={"success threshold": 0.25},
                                             ylabel="grasp error", title=TITLES[exp])
            fig.savefig(out / f"{exp}.png", dpi=100)
            lines += [f"![{exp}]({exp}.png)", ""]
    bad = [j for j in jobs if j["results"] is None]
    lines += ["## Missing or broken runs", ""]
    lines += [f"- `{j['dir']}`: {j['problem']} (overrides: {j['overrides']})" for j in bad] or ["- none"]
    text = "\n".join(lines) + "\n"
    (out / "report.md").write_text(text)
    return text


def main(argv=None):
    ap = argparse.ArgumentParser(description="Markdown tables and figures from tric sweeps")
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    import sys

    for p in map(Path, args.paths):  # refuse before any work: one line, exit code 2
        if not p.is_dir():
            print(f"error: {p}: {'no such directory' if not p.exists() else 'not a directory'} "
                  "(pass multirun/DATE/TIME or a run directory)", file=sys.stderr)
            sys.exit(2)
    if not find_jobs(args.paths):
        print(f"error: {', '.join(args.paths)}: no runs found (no */.hydra/overrides.yaml)", file=sys.stderr)
        sys.exit(2)
    print(report(args.paths, args.out))


if __name__ == "__main__":
    main()
