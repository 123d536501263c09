"""The clutter table of results/discussion/clutter.md from evaluate.py run directories.

    python benchmarks/clutter_table.py LABEL=RUN_DIR [LABEL=RUN_DIR ...]

Reads each run's ``results.json`` and prints one Markdown row per run: successes out of the
scenes (``success``: with the default ``eval.success=both`` the grasp also holds in the MuJoCo
test; and which), the geometric part alone (error < 0.25, clearance with the pad allowance,
limits, and for planned runs no arm/palm collision), the mean grasp error, the smallest clearance over the motion (for runs
with the planner: of arm and palm against everything, no allowance; ``min_clearance`` for the
others), the paths found and the median CPU seconds of planning per scene; then the reasons
of every scene that failed with the planner.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

from tric.runs.evaluation import clearance_with_allowance


def main(argv):
    reasons = []
    print("| run | scenes grasped | which (scene index) | geometric only | grasp error mean | min clearance (mm) | paths | "
          "median planning CPU s (goals + path) |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    for arg in argv:
        label, _, path = arg.partition("=")
        res = json.loads((Path(path) / "results.json").read_text())
        sc, s = res["scenes"], res["summary"]
        ok = [i for i, r in enumerate(sc) if r["success"]]
        planned = "planner" in s
        # the geometric part alone (error, allowance clearance, limits) and, with the planner, no arm/palm collision
        geo = sum(bool(r.get("geometric_success", r["success"])) and (not planned or r["arm_palm_clearance"] >= 0.0)
                  for r in sc)
        clear = min(r["arm_palm_clearance"] if planned else clearance_with_allowance(r) for r in sc)
        paths = f"{s['planner']['paths_found']}/{len(sc)}" if planned else "-"
        cpu = "-"
        if planned:
            cpu = (f"{statistics.median(r['planning']['cpu_seconds'] for r in sc):.2f} "
                   f"({statistics.median(r['planning']['goal_cpu_seconds'] for r in sc):.2f} + "
                   f"{statistics.median(r['planning']['cpu_seconds'] - r['planning']['goal_cpu_seconds'] for r in sc):.2f})")
            for r in sc:
                if not r["success"]:
                    hold = "" if "physics_success" not in r else \
                        f", holds in physics: {'yes' if r['physics_success'] else 'no'}"
                    why = r["planning"]["reason"] if not r["planning"]["found"] else \
                        (f"path found; grasp error {r['grasp_error']:.3f}{hold}, arm/palm clearance "
                         f"{1000 * r['arm_palm_clearance']:.1f} mm")
                    reasons.append(f"- {label}, {r['name']}: {why}")
        print(f"| {label} | {len(ok)}/{len(sc)} | {', '.join(str(i) for i in ok) or '-'} | {geo}/{len(sc)} | "
              f"{s['grasp_error_mean']:.3f} | "
              f"{1000 * clear:.1f} | {paths} | {cpu} |")
    if reasons:
        print("\nFailed scenes with the planner:\n")
        print("\n".join(reasons))


if __name__ == "__main__":
    main(sys.argv[1:])
