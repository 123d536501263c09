"""The distance-to-training benchmark of paper Fig. 7: TRIC against direct policy learning.

    python -m tric.reports.compare [--seeds 0 1 2] [--out outputs/compare] [--iterations 100]

Trains, on the default data set (27 grid demonstrations, M = 60), TRIC K = 30, TRIC K = 0, DPL
with Eq. (1) and DPL with Eq. (2) for every seed, and scores them and the teacher with the one
evaluator on the scene sets (a) ``perturbed_0`` (30 training scenes), (b) ``perturbed_2`` and
(c) ``perturbed_4`` (the targets moved by Gaussian offsets of 2 and 4 cm). Writes
``compare.json`` (every run), ``compare.md`` (mean +- std over seeds) and ``fig7_distance.png``
(grasp error against distance), plus end-posture pictures of each method on (c).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import torch

from tric.runs.evaluation import collision_free_with_allowance_rate

SETS = (("(a) training", "perturbed_0"), ("(b) 2 cm", "perturbed_2"), ("(c) 4 cm", "perturbed_4"))
METHODS = (("TRIC K=30", {"model": "tric", "model.K": 30}), ("TRIC K=0", {"model": "tric", "model.K": 0}),
           ("DPL Eq. (1)", {"model": "dpl_mse"}), ("DPL Eq. (2)", {"model": "dpl_howard"}))


def _compose(overrides):
    from hydra import compose, initialize_config_dir

    from tric.core.paths import conf_dir

    conf = conf_dir()
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return compose("config", overrides=overrides)


def run(seeds, out: Path, iterations: int = 100, pictures: bool = True) -> dict:
    from tric.runs.evaluation import evaluate, write_json
    from tric.runs.jobs import dataset, fit_method, setup, controller_config
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod

    out.mkdir(parents=True, exist_ok=True)
    rows = []
    base = _compose([f"train.iterations={iterations}"])
    robot, world = setup(base)
    ctrl = controller_config(base)
    ds_all, used, dcfg = dataset(base, robot, world, progress=False)
    ds = ds_all.subset(used)
    sets = {label: load_scene_set(name) for label, name in SETS}
    finals = {}
    for label, scenes in sets.items():
        res, ro, _ = evaluate(TeacherMethod(robot), scenes, world, ctrl)
        rows.append({**res["summary"], "method": "teacher", "seed": None, "set": label})
        finals[("teacher", label)] = ro.q[:, -1]
    for name, ov in METHODS:
        for seed in seeds:
            cfg = _compose([f"{k}={v}" for k, v in ov.items()] + [f"seed={seed}", f"train.iterations={iterations}"])
            method, _, hist = fit_method(cfg, robot, world, ds, dcfg)
            for label, scenes in sets.items():
                res, ro, _ = evaluate(method, scenes, world, ctrl)
                rows.append({**res["summary"], "method": name, "seed": seed, "set": label})
                if seed == seeds[0]:
                    finals[(name, label)] = ro.q[:, -1]
            print(f"{name} seed {seed}: " + ", ".join(
                f"{r['set']} {r['grasp_error_mean']:.3f}" for r in rows[-len(sets):]), flush=True)
    table = aggregate(rows)
    write_json({"runs": rows, "table": table}, out / "compare.json")
    (out / "compare.md").write_text(markdown(table))
    from tric.viz.plots import metric_vs_parameter_figure

    fig = metric_vs_parameter_figure(table, x="set", y="grasp_error_mean", yerr="grasp_error_std", series="method",
                                     x_order=[s for s, _ in SETS], hlines={"success threshold": 0.25},
                                     ylabel="grasp error", title="Fig. 7: distance between training and test scenes")
    fig.savefig(out / "fig7_distance.png", dpi=100)
    if pictures:
        from tric.viz.render import grasp_figure

        label = SETS[-1][0]
        scenes = sets[label][:4]
        for name in ["teacher"] + [m for m, _ in METHODS]:
            tag = name.replace(" ", "_").replace("(", "").replace(")", "").replace(".", "").replace("=", "")
            grasp_figure(robot, finals[(name, label)][:4], scenes, path=out / f"end_postures_{tag}.png",
                         titles=[f"{name}: {s.name}" for s in scenes])
    print(markdown(table))
    return {"runs": rows, "table": table}


def aggregate(rows) -> list[dict]:
    """Mean and spread over seeds per (method, set)."""
    out = []
    keys = []
    for r in rows:
        k = (r["method"], r["set"])
        if k not in keys:
            keys.append(k)
    for method, label in keys:
        sel = [r for r in rows if r["method"] == method and r["set"] == label]
        errs = [r["grasp_error_mean"] for r in sel]
        out.append({"method": method, "set": label, "runs": len(sel),
                    "grasp_error_mean": statistics.fmean(errs),
                    "grasp_error_std": statistics.pstdev(errs) if len(errs) > 1 else sel[0]["grasp_error_std"],
                    "success_rate": statistics.fmean(r["success_rate"] for r in sel),
                    "collision_free_rate": statistics.fmean(collision_free_with_allowance_rate(r) for r in sel)})
    return out


def markdown(table) -> str:
    sets = [s for s, _ in SETS]
    methods = []
    for r in table:
        if r["method"] not in methods:
            methods.append(r["method"])
    lines = ["| method | " + " | ".join(sets) + " |", "|---|" + "---|" * len(sets)]
    for m in methods:
        cells = []
        for s in sets:
            r = next(x for x in table if x["method"] == m and x["set"] == s)
            cells.append(f"{r['grasp_error_mean']:.3f} +- {r['grasp_error_std']:.3f} "
                         f"(success {r['success_rate']:.2f}, n={r['runs']})")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Grasp error mean +- std over training seeds (teacher: over scenes); success = error < 0.25, "
                 "collision-free, within limits.")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description="Paper Fig. 7: TRIC vs. DPL as test scenes move away from training")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--out", default="outputs/compare")
    ap.add_argument("--iterations", type=int, default=100, help="TRIC L-BFGS iterations")
    ap.add_argument("--no-pictures", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    run(args.seeds, Path(args.out), args.iterations, not args.no_pictures)


if __name__ == "__main__":
    main()
