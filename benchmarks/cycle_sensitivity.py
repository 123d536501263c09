"""How far a rollout moves when its start moves by rounding: what "rollouts equal within 1e-9" asks of a faster cycle.

Issue #15 asks for a faster control cycle whose rollouts equal today's within 1e-9 on validation,
obstacle and cylinder_test (``tests/test_cycle_equivalence.py``). This script rolls out the
methods of that test (the teacher and the stored TRIC and DPL checkpoints) twice, from the home
posture and from the home posture plus ``--perturb`` on every joint, and prints the largest joint
difference over the rollout, at its end, and the number of cycles whose step fraction differs.
A difference far above the perturbation means the rollout is not continuous in rounding-size
changes (the merit's argmin over step fractions, the safety check's thresholds): any rewrite
that rounds differently (a reordered sum, a fused kernel, ``torch.compile``) can then break the
1e-9 bound, and only arithmetic that is the same operation for operation keeps it.

    python benchmarks/cycle_sensitivity.py [--perturb 1e-13] [--json out.json]
    python benchmarks/cycle_sensitivity.py --threads 2     # instead: the same start, 1 torch thread against 2
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "data"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--perturb", type=float, default=1e-13, help="added to every joint of the start (rad)")
    ap.add_argument("--threads", type=int, default=None,
                    help="compare unperturbed rollouts on 1 torch thread and on this many instead of perturbing")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    import torch

    from make_cycle_reference import METHODS, SETS, method, setup
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import home_posture
    from tric.runs.evaluation import run_method

    torch.set_num_threads(1)
    robot, world, ctrl = setup()
    home = home_posture(torch.float64, robot=robot)
    rows = []
    print(f"{'method':<9}{'scene set':<15}{'max |dq| (rad)':>16}{'at the end':>12}{'fractions differ':>18}")
    for name in METHODS:
        for scene_set in SETS:
            scenes = load_scene_set(scene_set)
            a, _ = run_method(method(name, robot), scenes, world, ctrl, home=home)
            if args.threads is None:
                b, _ = run_method(method(name, robot), scenes, world, ctrl, home=home + args.perturb)
            else:
                torch.set_num_threads(args.threads)
                b, _ = run_method(method(name, robot), scenes, world, ctrl, home=home)
                torch.set_num_threads(1)
            d = (a.q - b.q).abs()
            row = {"method": name, "scene_set": scene_set, "max_dq": float(d.max()), "end_dq": float(d[:, -1].max()),
                   "fractions_differ": int((a.step_fraction != b.step_fraction).sum()),
                   "cycles": int(a.step_fraction.numel())}
            rows.append(row)
            print(f"{name:<9}{scene_set:<15}{row['max_dq']:>16.2e}{row['end_dq']:>12.2e}"
                  f"{row['fractions_differ']:>11} of {row['cycles']}")
    if args.json is not None:
        args.json.write_text(json.dumps({"perturb": args.perturb, "threads": args.threads, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
