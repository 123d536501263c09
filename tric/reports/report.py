"""RESULTS.md, tables and figures from sweeps: ``python -m tric.reports.report PATH... [--out DIR] [--results FILE]``.

Each PATH is a multirun directory (``multirun/DATE/TIME``) or a single run directory. A job is
a folder with ``.hydra/overrides.yaml``; its result is ``results.json``. Jobs are grouped by
experiment (the ``experiment=`` override) and, within one, by every override except ``seed``,
``hydra.*`` and the storage and logging settings (:data:`STORAGE_KEYS`); each group gives the mean +- std
over seeds of the scenes' mean grasp error, the mean success and collision-free rates, each
seed's value and the number of runs. A job without a readable ``results.json`` (failed,
killed, still running) is listed under "missing or broken runs", never silently dropped.
Teacher runs (``python evaluate.py method=teacher scene=S``) give the teacher's rows.

The document is made of the sections of :data:`SECTIONS`, in order: each has its own table
(one per experiment it shows; variants named as in the paper: K = 30, L_g on, M = 20, ...),
the paper's numbers beside ours, its figures (Figs. 5-7 drawn here, PNG and PDF; pictures
copied from the runs) and its discussion, ``results/discussion/<key>.md``, merged verbatim. A
discussion file no section names is appended as a section of its own, so no written text is
lost. Adding a section is one :class:`Section` entry in :data:`SECTIONS`.

Writes ``report.md``, ``report.csv`` (one row per experiment and variant) and the figures into
``--out`` (default: the first PATH); ``--results FILE`` writes the same document to FILE with
figure links relative to FILE's folder and the discussion merged (``benchmarks/reproduce.sh``:
``--out results --results RESULTS.md``). Without ``--results`` (or ``--discussion DIR``) the
report of one's own sweep carries the measured sections only.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import statistics
from dataclasses import dataclass, field
from pathlib import Path

from tric.runs.evaluation import collision_free_with_allowance_rate

STORAGE_KEYS = ("train.cache", "data.cache_dir", "logger", "eval.pictures")
"""Overrides that say where data, fits and logs are stored or what is drawn, not what is computed: not part of a
variant."""
DISCUSSION_DIR = Path("results") / "discussion"
"""Where the written discussion lives (relative to the current folder unless ``--discussion``)."""
METRIC_NOTE = ("Grasp error: mean +- std over the training seeds of each run's mean over its scenes (the teacher: "
               "mean +- std over the scenes); success (`eval.success`, default `both`): error < 0.25, collision-free "
               "with the pad allowance, within the joint limits and, for `both`, the grasp holds in the MuJoCo test "
               "(the physics hold column); a run without the hold test counts the geometric part alone.")


@dataclass(frozen=True)
class Picture:
    """A picture copied from a run of the sweep ``experiment`` (job with ``seed``) into the report."""

    experiment: str
    file: str          # in the job folder, e.g. "grasps_tric.png"
    name: str          # its name in the report folder
    caption: str
    seed: str = "0"
    where: tuple = ()  # ((override, value), ...) the job must also have; value "None": the override absent


@dataclass(frozen=True)
class Section:
    """One section of RESULTS.md.

    Parameters
    ----------
    key : str
        Its discussion file ``results/discussion/<key>.md``.
    title : str
    experiments : tuple of str
        The sweeps (``experiment=`` names) whose tables it shows.
    intro : str
        One line under the title (what was run).
    x : str or None
        For a figure: the override on the x axis (``data.M``, ``data.N``, ``eval.scenes``).
    figure : str
        The figure's title and file stem (``fig5_samples`` ...).
    log_x : bool
        Logarithmic x axis.
    teacher : tuple of str
        Scene sets whose teacher runs get a row in the section's teacher table.
    teacher_line : tuple of str
        Scene sets whose teacher runs get a dashed line in the figure.
    paper : tuple of (dict, str)
        The paper's numbers: ``({override: value}, "0.09 +- 0.02")`` matches every variant
        with those overrides; ``({"method": "teacher", "scene": S}, ...)`` a teacher row.
    paper_text : str
        The paper's claim where it gives no number (quoted under the table).
    pictures : tuple of Picture
    """

    key: str
    title: str
    experiments: tuple = ()
    intro: str = ""
    x: str | None = None
    figure: str = ""
    log_x: bool = False
    teacher: tuple = ()
    teacher_line: tuple = ()
    paper: tuple = ()
    paper_text: str = ""
    pictures: tuple = field(default_factory=tuple)
    scenes: tuple = ()

    def variants(self, variants: dict) -> dict:
        """The variants this section shows: those evaluated on :attr:`scenes` if given, else all but the
        final sets (:data:`FINAL_SETS`, which only their own section shows)."""
        def shows(variant):
            sc = dict(variant).get("eval.scenes")
            return sc in self.scenes if self.scenes else sc not in FINAL_SETS

        return {v: r for v, r in variants.items() if shows(v)}


FINAL_SETS = ("validation_final", "cylinder_final", "cylinder_final_2", "cylinder_final_3", "cylinder_final_4", "cylinder_final_5",
              "obstacle_final", "clutter_final")
"""Test sets drawn once with new seeds and scored once, after every choice was frozen (issues 11, 16)."""


SECTIONS: tuple[Section, ...] = (
    Section("summary", "Summary"),
    Section("validation", "Validation: teacher and TRIC (Sec. 4.2)", ("validation", "tric_wide_noise"),
            intro="`python train.py -m experiment=validation` (the defaults over 7 seeds) and "
                  "`experiment=tric_wide_noise` (sigma = 0.1 rad, 30 % single-joint samples).",
            teacher=("validation", "grid"),
            paper=(({"method": "teacher", "scene": "validation"}, "0.06 +- 0.01"),
                   ({"experiment": "validation"}, "0.08 +- 0.01")),
            pictures=(Picture("validation", "grasps_tric.png", "tric_validation_seed0.png",
                              "TRIC, seed 0, on the validation scenes"),)),
    Section("fig5_samples", "Fig. 5: the number of noisy samples M", ("fig5_samples",),
            intro="`python train.py -m experiment=fig5_samples`: M in {5, 10, 20, 40, 60} x K in {0, 30} x L_g on/off.",
            x="data.M", figure="Fig. 5: the effect of M", log_x=True, teacher_line=("validation",),
            paper_text="\"More samples allow better training of f, but with 60 samples the performance is close to "
                       "the teacher\"; \"the term L_g ... is beneficial\" (curves only, no numbers)."),
    Section("fig6_demos", "Fig. 6: the number of demonstrations N", ("fig6_demos",),
            intro="`python train.py -m experiment=fig6_demos`: N in {3, 9, 27} x K in {0, 30} x L_g on/off.",
            x="data.N", figure="Fig. 6: the effect of N", log_x=True, teacher_line=("validation",),
            paper_text="\"with as few as 3 trajectories TRIC could learn grasping\"; \"the mediocre performance of "
                       "TRIC with K = 30 at N = 9\" (curves only, no numbers)."),
    Section("fig7_dpl", "Fig. 7: distance between training and test scenes", ("fig7_dpl",),
            intro="`python train.py -m experiment=fig7_dpl`: (a) the 30 training scenes, (b) targets moved by 2 cm "
                  "(std), (c) by 4 cm.",
            x="eval.scenes", figure="Fig. 7: distance between training and test scenes",
            paper_text="\"the results degrade for DPL as the validation scenarios become remote from the training "
                       "samples, whereas TRIC remains robust\" (curves only, no numbers)."),
    Section("cylinder", "Cylinders (Sec. 4.2, third experiment)", ("cylinder",),
            intro="`python train.py -m experiment=cylinder`: 10 demonstrations on `cylinder_train`, tested on the "
                  "rotations of `cylinder_test`. Its evaluation goes beyond the paper (session 18): `planner=starts` "
                  "(`tric.runs.multistart`) runs the descent from home and 7 descents from perturbed home postures, "
                  "each reached from home, and keeps the end with the lowest f o phi. The rows `planner = none` are "
                  "the paper's controller, one descent from home, on the same fits "
                  "(`python train.py -m experiment=cylinder planner=none`).",
            teacher=("cylinder_test", "cylinder_shifted"),
            paper=(({"method": "teacher", "scene": "cylinder_test"}, "0.07 +- 0.01"),
                   ({"model.K": "30"}, "0.09 +- 0.02"), ({"model.K": "0"}, "0.19 +- 0.02")),
            pictures=(Picture("teacher_cylinder_test", "grasps_teacher.png", "teacher_cylinder_test.png",
                              "the teacher on `cylinder_test`"),
                      Picture("cylinder", "grasps_tric.png", "tric_cylinder_test_k30_seed0.png",
                              "TRIC K = 30, seed 0, on `cylinder_test`",
                              where=(("model.K", "30"), ("eval.scenes", "None"), ("planner", "None"))))),
    Section("obstacle", "Obstacle (Fig. 8b)", ("obstacle", "obstacle_wide_noise", "obstacle_starts"),
            intro="`python train.py -m experiment=obstacle` (trained without obstacles, tested with a box B in the "
                  "approach), `experiment=obstacle_wide_noise` (the same with `tric_wide_noise`'s samples) and "
                  "`experiment=obstacle_starts` (an extension beyond the paper: one more demonstration per target "
                  "from a perturbed start posture, `data.starts=1`).",
            teacher=("obstacle", "obstacle_large"),
            paper_text="\"TRIC is reasonably robust: the motion rate controller stays out of collisions ... the "
                       "grasping pose C ... can be found\" (a picture, no numbers).",
            pictures=(Picture("obstacle", "grasps_tric.png", "fig8b_tric_obstacle.png", "TRIC, seed 0, behind B"),
                      Picture("obstacle_wide_noise", "grasps_tric.png", "fig8b_tric_wide_noise_obstacle.png",
                              "TRIC with the wider noisy samples, seed 2, behind B", seed="2"),
                      Picture("obstacle_starts", "grasps_tric.png", "fig8b_tric_obstacle_starts.png",
                              "TRIC with demonstrations from varied starts (extension), seed 0, behind B"),
                      Picture("teacher_obstacle", "grasps_teacher.png", "fig8b_teacher_obstacle.png",
                              "the teacher behind B"))),
    Section("cylinder_obstacle", "Cylinders and the obstacle: diagnosis"),
    Section("final", "Final test sets (drawn once, scored once)",
            ("validation", "cylinder", "obstacle", "obstacle_starts", "clutter"),
            intro="`python train.py -m experiment=E eval.scenes=E_final` for E = validation, cylinder, obstacle, "
                  "obstacle_starts, clutter (the same fits, `train.cache=true`), run after every default and setting "
                  "was frozen; "
                  "`cylinder_final_2` (`eval.scenes=cylinder_final_2`) was drawn after the cylinder settings of "
                  "session 8 were chosen, since `cylinder_final` had been scored with the earlier ones. "
                  "`cylinder_final`, `obstacle_final` and `clutter_final` are therefore no longer sets scored once: "
                  "session 8's settings, and for the obstacle and clutter session 9's pace (chosen on development "
                  "data), were scored on them again. `experiment=obstacle_starts` (session 10) was scored on "
                  "`obstacle_final` once, after its setting was chosen. Session 11's `model.contact_margin` "
                  "(the learned controller's finger prior, chosen on `cylinder_train`'s folds) scored both cylinder "
                  "final sets again, `cylinder_final_2` included: neither is a set scored once any more, and session 12's "
                  "cylinder horizon (`control.steps: 400`, chosen on the same folds) scored them a third time. "
                  "Session 15's stratified `cylinder_train` scored them a fourth time; `cylinder_final_3` (seed 107) "
                  "was drawn after that choice (made on the development set `cylinder_dev`). Session 16's "
                  "`model.prune_threshold: 1.0` (chosen on `cylinder_dev` too) scored the three earlier cylinder final "
                  "sets again, `cylinder_final_3` a second time; `cylinder_final_4` (seed 108) was drawn after "
                  "that choice. Session 18's `planner=starts` (chosen on `cylinder_dev`) scored the four earlier "
                  "cylinder final sets again, `cylinder_final_4` a second time; `cylinder_final_5` (seed 109) was drawn "
                  "after that choice and is scored once, by this reproduction.",
            teacher=FINAL_SETS, scenes=FINAL_SETS),
    Section("panda", "Franka Panda (second robot)", ("panda",),
            intro="`python train.py -m experiment=panda` (TRIC on the Panda teacher's 27 demonstrations, seeds 0-2; "
                  "the description's `training:` defaults, chosen on folds of `panda_grid`) on `panda_validation` "
                  "and, with `eval.scenes=panda_final` (the same fits), on the final set drawn once after the choice; the "
                  "teacher: `python evaluate.py robot=panda method=teacher scene=S`.",
            teacher=("panda_validation", "panda_final"),
            pictures=(Picture("panda", "grasps_tric.png", "tric_panda_validation_seed0.png",
                              "TRIC on the Panda, seed 0, on `panda_validation`"),)),
    Section("features", "Feature selection (Sec. 4.3, Figs. 9 and 10)", ("features",),
            intro="`python train.py -m experiment=features`: the default model's feature scores.",
            paper_text="\"about 40 of 100\" features carry the cost; the fingertip-object features are the most "
                       "important.",
            pictures=(Picture("features", "feature_scores.png", "fig9_feature_scores.png", "Fig. 9: feature scores, "
                              "seed 0"),
                      Picture("features", "feature_pair_maps.png", "fig10_feature_pair_maps.png",
                              "Fig. 10: scores by landmark pair, seed 0"))),
    Section("physics", "Physics check of the grasps"),
    Section("reliability", "Reliability"),
    Section("clutter", "Clutter (beyond the paper: the learned cost in a global planner)", ("clutter",),
            intro="`python train.py -m experiment=clutter` (the `experiment=obstacle` models, evaluated with "
                  "`planner=ompl` on `clutter`); the teacher's row: `python evaluate.py method=teacher planner=ompl "
                  "scene=clutter`. The collision-free rate is guaranteed by the planner's margin and the safety "
                  "layer and is no evidence of anything.",
            teacher=("clutter",)),
)
"""The document's sections, in order (one entry per section: the only place to register one)."""

# paper labels of override values: key -> value -> label ("{v}" is the value)
LABELS = {
    "model.K": "K = {v}",
    "loss.alpha_g": {"0": "L_g off", "0.0": "L_g off", "*": "L_g on"},
    "data.M": "M = {v}",
    "data.N": "N = {v}",
    "model": {"tric": "TRIC K = 30", "tric_linear": "TRIC K = 0", "dpl_mse": "DPL Eq. (1)",
              "dpl_howard": "DPL Eq. (2)"},
    "eval.scenes": {"perturbed_0": "(a) training scenes", "perturbed_2": "(b) 2 cm", "perturbed_4": "(c) 4 cm",
                    "panda_final": "panda_final (drawn once)"},
    "data.sigma": "sigma = {v} rad",
    "loss.alpha_n": "alpha_n = {v}",
    "train.restarts": "{v} restart(s)",
    "planner": {"none": "planner = none (the paper's one descent)"},
}


def label(key: str, value: str) -> str:
    """The paper's name of ``key=value`` (``model.K=30`` -> ``K = 30``); ``key = value`` else."""
    rule = LABELS.get(key)
    if isinstance(rule, str):
        return rule.format(v=value)
    if isinstance(rule, dict):
        return rule.get(value, rule.get("*", f"{key} = {value}"))
    return f"{key} = {value}"


LABEL_ORDER = ("model", "model.K", "loss.alpha_g", "data.M", "data.N", "eval.scenes")
"""The order of the parts of a variant's name (the paper's: "K = 30, L_g on"); other keys follow."""


def variant_label(variant, skip=()) -> str:
    """``(("loss.alpha_g", "0.4"), ("model.K", "30"))`` -> ``"K = 30, L_g on"`` (``"defaults"`` if empty)."""
    items = sorted(((k, v) for k, v in variant if k not in skip),
                   key=lambda kv: (LABEL_ORDER.index(kv[0]) if kv[0] in LABEL_ORDER else len(LABEL_ORDER), kv[0]))
    return ", ".join(label(k, v) for k, v in items) or "defaults"


# ------------------------------------------------------------------------------- jobs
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


def _variant(ov: dict) -> tuple:
    return tuple(sorted((k, v) for k, v in ov.items() if not k.startswith("hydra.") and k not in STORAGE_KEYS))


def group(jobs: list[dict]) -> dict:
    """``{experiment: {variant (tuple of (key, value)): [jobs]}}`` over the jobs with results."""
    out: dict = {}
    for j in jobs:
        if j["results"] is None:
            continue
        ov = dict(j["overrides"])
        exp = ov.pop("experiment", "(none)")
        ov.pop("seed", None)
        out.setdefault(exp, {}).setdefault(_variant(ov), []).append(j)
    return out


def summarize(runs: list[dict]) -> dict:
    errs = [r["results"]["summary"]["grasp_error_mean"] for r in runs]
    succ = [r["results"]["summary"]["success_rate"] for r in runs]
    seeds = sorted(((int(r["overrides"].get("seed", 0)) if str(r["overrides"].get("seed", "0")).lstrip("-").isdigit()
                     else 0, e) for r, e in zip(runs, errs)))
    return {"runs": len(runs), "grasp_error_mean": statistics.fmean(errs),
            "grasp_error_std": statistics.pstdev(errs) if len(errs) > 1 else 0.0,
            "success_rate": statistics.fmean(succ),
            "collision_free_rate": statistics.fmean(collision_free_with_allowance_rate(r["results"]["summary"])
                                                    for r in runs),
            # the MuJoCo hold test (tric.core.physics), where every run has it (older results do not)
            "physics_success_rate": _physics_rate([r["results"]["summary"] for r in runs]),
            "per_seed": [e for _, e in seeds]}


def _physics_rate(summaries: list[dict]):
    """Mean hold rate of the MuJoCo test over runs, or None where a run has none."""
    if all("physics_success_rate" in s for s in summaries):
        return statistics.fmean(s["physics_success_rate"] for s in summaries)
    return None


def _rate(x) -> str:
    return "-" if x is None else f"{x:.2f}"


def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return v


def _sort_key(variant):
    """Numbers by value; named values (``model=...``) in the order of :data:`LABELS`, then by name."""
    def one(k, v):
        if isinstance(_num(v), float):
            return (0, _num(v), "")
        names = list(LABELS[k]) if isinstance(LABELS.get(k), dict) else []
        return (1, float(names.index(v)) if v in names else float(len(names)), str(v))

    return [one(k, v) for k, v in variant]


def _teacher_jobs(jobs: list[dict]) -> dict:
    """``{scene set: job}`` of the teacher runs (``method=teacher scene=S``; the last one wins)."""
    out = {}
    for j in jobs:
        ov = j["overrides"]
        if j["results"] is not None and ov.get("method") == "teacher" and "checkpoint" not in ov:
            out[ov.get("scene", "validation")] = j
    return out


def _paper(section: Section, exp: str, variant: tuple) -> str:
    d = dict(variant)
    for match, text in section.paper:
        if match.get("method") == "teacher":
            continue
        keys = {k for k in match if k != "experiment"}
        if match.get("experiment", exp) == exp and set(d) == keys and all(d[k] == match[k] for k in keys):
            return text  # the paper's number for exactly this variant (no other override)
    return ""


# ------------------------------------------------------------------------------- figures
def _figure(section: Section, exp: str, rows: list[dict], teacher: dict, out: Path) -> list[str]:
    """Fig. 5/6/7 of one experiment as PNG and PDF in ``out``; returns the PNG's file name (or [])."""
    from tric.viz.plots import metric_vs_parameter_figure

    x = section.x
    if not x or not rows or not all(x in r["variant_dict"] for r in rows):
        return []
    table = []
    for r in rows:
        rest = tuple((k, v) for k, v in r["variant"] if k != x)
        xv = r["variant_dict"][x]
        table.append({**r, "series": variant_label(rest) if rest else "TRIC",
                      x: label(x, xv) if isinstance(_num(xv), str) else _num(xv)})
    order = None
    if any(isinstance(t[x], str) for t in table):
        order = [label(x, v) for v in sorted({r["variant_dict"][x] for r in rows})]
    hlines = {"success threshold (0.25)": 0.25}
    for s in section.teacher_line:
        if s in teacher:
            hlines[f"teacher ({s})"] = teacher[s]["results"]["summary"]["grasp_error_mean"]
    xlabel = {"data.M": "M (noisy samples per time step)", "data.N": "N (demonstrations)",
              "eval.scenes": "test set"}.get(x, x)
    fig = metric_vs_parameter_figure(table, x=x, series="series", hlines=hlines, x_order=order,
                                     xscale="log" if section.log_x else "linear", xlabel=xlabel,
                                     ylabel="grasp error", title=section.figure, yerr_label="std over seeds")
    name = f"{exp}.png"
    fig.savefig(out / name, dpi=150, bbox_inches="tight")
    fig.savefig(out / f"{exp}.pdf", bbox_inches="tight")
    return [name]


# ------------------------------------------------------------------------------- document
def common_overrides(variants) -> tuple:
    """The ``(key, value)`` pairs every variant of an experiment shares (one sweep's command-line settings)."""
    vs = [set(v) for v in variants]
    return tuple(sorted(set.intersection(*vs))) if len(vs) > 1 else ()


def _table(section: Section, exp: str, variants: dict, csv_rows: list) -> tuple[list[str], list[dict]]:
    common = common_overrides(variants)
    head = f"**`experiment={exp}`**"
    if common:
        head += " with " + ", ".join(f"`{k}={v}`" for k, v in common) + " in every run"
    lines = [head, "",
             "| variant | grasp error (mean +- std over seeds) | success | physics hold | collision-free (pad allowance) "
             "| per seed | runs | paper |",
             "|---|---|---|---|---|---|---|---|"]
    rows = []
    for variant, runs in sorted(variants.items(), key=lambda kv: _sort_key(kv[0])):
        s = summarize(runs)
        name = variant_label(tuple(kv for kv in variant if kv not in common))
        paper = _paper(section, exp, variant) if not common else ""
        per_seed = ", ".join(f"{e:.3f}" for e in s["per_seed"])
        lines.append(f"| {name} | {s['grasp_error_mean']:.3f} +- {s['grasp_error_std']:.3f} | "
                     f"{s['success_rate']:.2f} | {_rate(s['physics_success_rate'])} | {s['collision_free_rate']:.2f} | "
                     f"{per_seed} | {s['runs']} | "
                     f"{paper} |")
        rows.append({**s, "variant": tuple(kv for kv in variant if kv not in common), "variant_dict": dict(variant)})
        csv_rows.append({"section": section.key, "experiment": exp, "variant": name,
                         "overrides": " ".join(f"{k}={v}" for k, v in variant), "runs": s["runs"],
                         "grasp_error_mean": f"{s['grasp_error_mean']:.6f}",
                         "grasp_error_std": f"{s['grasp_error_std']:.6f}", "success_rate": f"{s['success_rate']:.6f}",
                         "collision_free_rate": f"{s['collision_free_rate']:.6f}",
                         "physics_success_rate": "" if s["physics_success_rate"] is None
                         else f"{s['physics_success_rate']:.6f}",
                         "per_seed": " ".join(f"{e:.6f}" for e in s["per_seed"]), "paper": paper})
    return lines + [""], rows


def _teacher_table(section: Section, teacher: dict, csv_rows: list) -> list[str]:
    have = [s for s in section.teacher if s in teacher]
    if not have:
        return []
    lines = ["**teacher** (`python evaluate.py method=teacher scene=S`)", "",
             "| scene set | grasp error (mean +- std over scenes) | success | physics hold | "
             "collision-free (pad allowance) | scenes | paper |",
             "|---|---|---|---|---|---|---|"]
    for s in have:
        sm = teacher[s]["results"]["summary"]
        paper = next((t for m, t in section.paper if m.get("method") == "teacher" and m.get("scene") == s), "")
        n = len(teacher[s]["results"].get("scenes", []))
        lines.append(f"| `{s}` | {sm['grasp_error_mean']:.3f} +- {sm['grasp_error_std']:.3f} | "
                     f"{sm['success_rate']:.2f} | {_rate(_physics_rate([sm]))} | "
                     f"{collision_free_with_allowance_rate(sm):.2f} | {n} | {paper} |")
        csv_rows.append({"section": section.key, "experiment": "teacher", "variant": f"scene = {s}",
                         "overrides": f"method=teacher scene={s}", "runs": 1,
                         "grasp_error_mean": f"{sm['grasp_error_mean']:.6f}",
                         "grasp_error_std": f"{sm['grasp_error_std']:.6f}",
                         "success_rate": f"{sm['success_rate']:.6f}",
                         "collision_free_rate": f"{collision_free_with_allowance_rate(sm):.6f}",
                         "physics_success_rate": _rate(_physics_rate([sm])).replace("-", ""),
                         "per_seed": "", "paper": paper})
    return lines + [""]


def _copy_pictures(section: Section, jobs: list[dict], out: Path) -> list[tuple[str, str]]:
    """Copy the section's pictures from their runs into ``out``: ``[(file name, caption)]`` found."""
    found = []
    for pic in section.pictures:
        for j in jobs:
            ov = j["overrides"]
            d = Path(j["dir"])
            is_teacher = pic.experiment.startswith("teacher_") and ov.get("method") == "teacher" and \
                ov.get("scene") == pic.experiment[len("teacher_"):]
            is_exp = ov.get("experiment") == pic.experiment and str(ov.get("seed", "0")) == pic.seed and \
                all(str(ov.get(k)) == v for k, v in pic.where)
            if (is_teacher or is_exp) and (d / pic.file).is_file():
                if (d / pic.file).resolve() != (out / pic.name).resolve():
                    shutil.copyfile(d / pic.file, out / pic.name)
                found.append((pic.name, pic.caption))
                break
    return found


def read_discussions(directory) -> dict:
    """``{stem: text}`` of the ``*.md`` files in ``directory`` (none if it does not exist)."""
    d = Path(directory)
    return {p.stem: p.read_text().strip() for p in sorted(d.glob("*.md"))} if d.is_dir() else {}


def _demote(text: str) -> str:
    """A discussion's own headings one level below the section's (``#`` -> ``###``), its title line dropped."""
    lines = text.splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    out = []
    fence = False
    for ln in lines:
        if ln.startswith("```"):
            fence = not fence
        if not fence and ln.startswith("#"):
            hashes = len(ln) - len(ln.lstrip("#"))
            ln = "#" * min(hashes + 1, 6) + ln[hashes:] if hashes >= 2 else "###" + ln[hashes:]
        out.append(ln)
    return "\n".join(out).strip()


def _relink(text: str, discussion_dir, doc_dir) -> str:
    """A discussion's Markdown links to its own files (``![x](clutter/a.png)``) made relative to ``doc_dir``,
    the folder of the document it is merged into; other links are left as they are."""
    if discussion_dir is None or doc_dir is None:
        return text
    base = Path(discussion_dir)
    prefix = os.path.relpath(base.resolve(), Path(doc_dir).resolve()).replace(os.sep, "/")
    if prefix == ".":
        return text

    def fix(m):
        target = m.group(2)
        if "://" in target or target.startswith(("/", "#")) or not (base / target).exists():
            return m.group(0)
        return f"{m.group(1)}{prefix}/{target})"

    return re.sub(r"(!?\[[^\]]*\]\()([^)\s]+)\)", fix, text)


def build(paths, out: Path, discussion_dir=None, link_prefix: str = "", sections=SECTIONS,
          doc_dir=None) -> tuple[str, list]:
    """The document (Markdown) and the CSV rows; figures and pictures are written into ``out``.

    ``doc_dir``: the folder the document goes to (default ``out``), for the discussions' own links."""
    doc_dir = out if doc_dir is None else doc_dir
    jobs = [read_job(j) for j in find_jobs(paths)]
    groups = group(jobs)
    teacher = _teacher_jobs(jobs)
    discussions = read_discussions(discussion_dir) if discussion_dir is not None else {}
    csv_rows: list = []
    shown = set()
    lines = ["# Results", "",
             f"Generated by `python -m tric.reports.report` from {len(jobs)} jobs under "
             f"{', '.join(f'`{p}`' for p in paths)}; do not edit by hand: the written discussion is in "
             f"`results/discussion/<section>.md` (merged below by name) and the sections are registered in "
             f"`tric.reports.report.SECTIONS`. {METRIC_NOTE}", ""]

    def section_text(sec: Section) -> list[str]:
        if not any(e in groups for e in sec.experiments) and not any(t in teacher for t in sec.teacher) \
                and sec.key not in discussions:
            return []  # nothing measured, nothing written
        body = []
        if sec.intro:
            body += [sec.intro, ""]
        body += _teacher_table(sec, teacher, csv_rows)
        for exp in sec.experiments:
            if exp not in groups:
                body += [f"**`experiment={exp}`**: no runs found.", ""]
                continue
            shown.add(exp)
            variants = sec.variants(groups[exp])
            if not variants:
                continue
            tl, rows = _table(sec, exp, variants, csv_rows)
            body += tl
            for name in _figure(sec, exp, rows, teacher, out):
                body += [f"![{sec.figure}]({link_prefix}{name}) ([PDF]({link_prefix}{Path(name).stem}.pdf); error "
                         f"bars: std over seeds)", ""]
        if sec.paper_text:
            body += [f"Paper: {sec.paper_text}", ""]
        for name, caption in _copy_pictures(sec, jobs, out):
            body += [f"![{caption}]({link_prefix}{name})", f"*{caption}* (`{name}`)", ""]
        if sec.key in discussions:
            body += [_relink(_demote(discussions[sec.key]), discussion_dir, doc_dir), ""]
        return body

    for sec in sections:
        body = section_text(sec)
        if body:
            lines += [f"## {sec.title}", ""] + body
    known = {s.key for s in sections}
    for exp in sorted(set(groups) - shown):  # sweeps no section shows
        if exp == "(none)" and all(j["overrides"].get("method") == "teacher"
                                   for vs in groups[exp].values() for j in vs):
            continue
        sec = Section(exp, f"Other runs: `{exp}`", (exp,))
        lines += [f"## {sec.title}", ""] + section_text(sec)
    for stem in sorted(set(discussions) - known):  # discussion files no section registers
        text = discussions[stem]
        first = text.splitlines()[0] if text else ""
        title = first[2:].strip() if first.startswith("# ") else stem.replace("_", " ").capitalize()
        lines += [f"## {title}", "", _relink(_demote(text), discussion_dir, doc_dir), ""]
    bad = [j for j in jobs if j["results"] is None]
    lines += ["## Missing or broken runs", ""]
    lines += [f"- `{j['dir']}`: {j['problem']} (overrides: {j['overrides']})" for j in bad] or ["- none"]
    return "\n".join(lines).rstrip() + "\n", csv_rows


CSV_FIELDS = ("section", "experiment", "variant", "overrides", "runs", "grasp_error_mean", "grasp_error_std",
              "success_rate", "physics_success_rate", "collision_free_rate", "per_seed", "paper")


def report(paths, out: Path | None = None, results: Path | None = None, discussion_dir=None) -> str:
    """Write ``report.md``, ``report.csv`` and the figures into ``out``; the document to ``results`` too.

    The discussion files (``discussion_dir``; :data:`DISCUSSION_DIR` when ``results`` is given
    and no folder is named) are merged only into a document that asks for them: a plain report
    of one's own sweep has the measured sections alone. A section with neither runs nor
    discussion is left out.

    Returns
    -------
    str
        The document (``report.md``'s text).
    """
    out = Path(out or paths[0])
    out.mkdir(parents=True, exist_ok=True)
    if discussion_dir is None and results is not None:
        discussion_dir = DISCUSSION_DIR
    text, rows = build(paths, out, discussion_dir)
    (out / "report.md").write_text(text)
    with open(out / "report.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        w.writerows(rows)
    if results is not None:
        results = Path(results)
        prefix = os.path.relpath(out.resolve(), results.resolve().parent).replace(os.sep, "/")
        doc, _ = build(paths, out, discussion_dir, link_prefix="" if prefix == "." else prefix + "/",
                       doc_dir=results.resolve().parent)
        results.write_text(doc)
    return text


def main(argv=None):
    ap = argparse.ArgumentParser(description="RESULTS.md-style tables and figures from tric sweeps")
    ap.add_argument("paths", nargs="+", help="sweep folders (multirun/DATE/TIME) or run folders")
    ap.add_argument("--out", default=None, help="folder for report.md, report.csv and the figures (default: the "
                                                "first path)")
    ap.add_argument("--results", default=None, help="also write the document here (e.g. RESULTS.md)")
    ap.add_argument("--discussion", default=None, help=f"merge the discussion files of this folder (default with "
                                                       f"--results: {DISCUSSION_DIR}; else none)")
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
    print(report(args.paths, args.out, args.results, args.discussion))


if __name__ == "__main__":
    main()
