"""Where the learned cylinder grasps fail, against the training set's range of rotations.

    python benchmarks/cylinder_ranges.py SWEEP [SWEEP ...]
    python benchmarks/cylinder_ranges.py EVAL_RUN [EVAL_RUN ...]     # evaluate.py checkpoint=RUN runs

Each SWEEP is a ``python train.py -m experiment=cylinder ...`` output folder, or the folder of one
``python evaluate.py checkpoint=RUN scene=S [planner=ompl]`` run (its training set, K and seed are then
read from RUN's config; the evaluated set is S, and a planner other than ``none`` is named beside it).
For every sweep the script prints one markdown row per K: the training scene set, the evaluation set,
the successes per seed, their total, the mean grasp error over all its scenes, and how many failures
lie below, inside and above the range of the training set's rotations (the angle about Y of ``rpy``),
with the failures' angles (``x N``: N failures at that angle, one per seed). The scene sets are read
from each job's own config (``.hydra/config.yaml``), so the script takes any cylinder sweep, the test
sets' included.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

def _angles(scene_cfg, cache: dict) -> dict:
    """``{scene name: rotation about Y (deg)}`` of a scene set (a name or a config), built once per set.

    A config is keyed by its content, not its name: ``+scene.draw=stratified`` keeps the name."""
    from omegaconf import OmegaConf

    from tric.core.scenes import load_scene_set

    key = scene_cfg if isinstance(scene_cfg, str) else OmegaConf.to_yaml(scene_cfg, sort_keys=True)
    if key not in cache:
        cache[key] = {s.name: math.degrees(s.target.rpy[1]) for s in load_scene_set(scene_cfg)}
    return cache[key]


def _name(scene_set) -> str:
    return scene_set if isinstance(scene_set, str) else scene_set.name


def _configs(job: Path):
    """(training config, evaluated scene set, label of the evaluation) of a ``train.py`` job, or of an
    ``evaluate.py checkpoint=RUN`` job (the training config is RUN's own)."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(job / ".hydra" / "config.yaml")
    if not cfg.get("checkpoint"):
        evaluated = cfg.eval.scenes or cfg.scene
        return cfg, evaluated, _name(evaluated)
    run = Path(cfg.checkpoint)
    train_cfg = OmegaConf.load((run if run.is_dir() else run.parent) / ".hydra" / "config.yaml")
    planner = cfg.get("planner", {}).get("name", "none")
    return train_cfg, cfg.scene, _name(cfg.scene) + ("" if planner == "none" else f"`, `planner={planner}")


def sweep_rows(sweep: Path) -> list[dict]:
    """The rows of one sweep folder, one per ``model.K``: successes and failures against the training range."""
    from tric.reports.report import find_jobs

    jobs = [j for j in find_jobs([sweep]) if (j / "results.json").is_file()]
    if not jobs:
        raise SystemExit(f"error: {sweep}: no job folder with a results.json")
    rows, sets = {}, {}
    for job in jobs:  # find_jobs' order: a sweep's jobs by name
        cfg, evaluated, eval_label = _configs(job)
        train = _angles(cfg.scene, sets)
        lo, hi = min(train.values()), max(train.values())
        results = json.loads((job / "results.json").read_text())["scenes"]
        scenes = _angles(evaluated, sets)
        row = rows.setdefault(int(cfg.model.K), {
            "K": int(cfg.model.K), "train_set": cfg.scene.name, "eval_set": eval_label,
            "train_range": (lo, hi), "seeds": [], "successes": [], "errors": [], "below": [], "inside": [],
            "above": []})
        row["seeds"].append(int(cfg.seed))
        row["successes"].append(sum(bool(s["success"]) for s in results))
        row["errors"] += [float(s["grasp_error"]) for s in results]
        for s in results:
            if not s["success"]:
                a = scenes[s["name"]]
                row["below" if a < lo else "above" if a > hi else "inside"].append(round(a, 1))
    return list(rows.values())


def _angles_text(angles: list) -> str:
    counts = {a: angles.count(a) for a in sorted(set(angles))}
    return ", ".join(f"{a}" + (f" x{n}" if n > 1 else "") for a, n in counts.items())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", nargs="+", type=Path)
    args = ap.parse_args()
    print("| training set (its rotations) | evaluated on | K | successes per seed (seeds) | total | mean error "
          "| failures below / inside / above the training range (their angles, deg) |")
    print("|---|---|---|---|---|---|---|")
    for sweep in args.sweeps:
        for r in sweep_rows(sweep):
            lo, hi = r["train_range"]
            fails = "; ".join(f"{k}: {_angles_text(r[k])}" for k in ("below", "inside", "above") if r[k])
            print(f"| `{r['train_set']}` ({lo:.1f}-{hi:.1f}) | `{r['eval_set']}` | {r['K']} "
                  f"| {', '.join(map(str, r['successes']))} ({', '.join(map(str, r['seeds']))}) "
                  f"| {sum(r['successes'])}/{len(r['errors'])} | {sum(r['errors']) / len(r['errors']):.3f} "
                  f"| {len(r['below'])} / {len(r['inside'])} / {len(r['above'])}" + (f" ({fails})" if fails else "")
                  + " |")

if __name__ == "__main__":
    main()
