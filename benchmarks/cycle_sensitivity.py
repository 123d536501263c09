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
    python benchmarks/cycle_sensitivity.py --methods teacher --sets cylinder_train grid --contact-margin 0.024 \
        --perturb=1e-13 --perturb=-1e-13 --per-scene       # the teacher's demonstrations, scene by scene

``--per-scene`` prints, for each ``--perturb``, the median over scenes of the joint difference at the end
of the rollout and how many scenes moved by more than 1e-3 rad, then for every scene that difference,
the joints (0-based) that moved by more than 1e-3 rad and those that end on the other side of 0
(both ends more than 0.05 rad from it: a mirror image shows as the joints that mirror). ``--contact-margin``
sets the controller's finger prior (``control.contact_margin``; ``experiment=cylinder``'s
teacher uses 0.024).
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
    from make_cycle_reference import METHODS, SETS

    ap.add_argument("--perturb", type=float, action="append", default=None,
                    help="added to every joint of the start (rad; default 1e-13); repeated: one comparison each")
    ap.add_argument("--threads", type=int, default=None,
                    help="compare unperturbed rollouts on 1 torch thread and on this many instead of perturbing")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--sets", nargs="+", default=list(SETS), help="scene sets (conf/scene)")
    ap.add_argument("--contact-margin", type=float, default=None, help="control.contact_margin (m)")
    ap.add_argument("--per-scene", action="store_true", help="one line per scene as well")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    args.perturb = args.perturb or [1e-13]

    import dataclasses

    import torch

    from make_cycle_reference import method, setup
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import home_posture
    from tric.runs.evaluation import run_method

    torch.set_num_threads(1)
    robot, world, ctrl = setup()
    if args.contact_margin is not None:
        ctrl = dataclasses.replace(ctrl, contact_margin=args.contact_margin)
    home = home_posture(torch.float64, robot=robot)
    rows = []
    print(f"{'method':<9}{'scene set':<15}{'perturb':>9}{'max |dq| (rad)':>16}{'at the end':>12}{'fractions differ':>18}")
    for name in args.methods:
        for scene_set in args.sets:
            scenes = load_scene_set(scene_set)

            def rollout(start, threads=1):
                torch.set_num_threads(threads)
                ro, _ = run_method(method(name, robot), scenes, world, ctrl, home=start)
                torch.set_num_threads(1)
                return ro

            a = rollout(home)
            others = ([(f"{args.threads} thr", None, rollout(home, args.threads))] if args.threads is not None else
                      [(f"{p:.0e}", p, rollout(home + p)) for p in args.perturb])
            for label, perturb, b in others:
                rows.append(dict(method=name, scene_set=scene_set, perturb=perturb, **_difference(a, b, scenes)))
                _print(rows[-1], label, args.per_scene)
    if args.json is not None:
        args.json.write_text(json.dumps({"perturb": args.perturb, "threads": args.threads, "rows": rows}, indent=1))


def _difference(a, b, scenes) -> dict:
    """How far rollout ``b`` is from ``a``: over the rollout, at its end, per scene, and in step fractions."""
    d = (a.q - b.q).abs()
    end = d[:, -1]
    qa, qb = a.q[:, -1], b.q[:, -1]
    flipped = (qa * qb < 0) & (qa.abs() > 0.05) & (qb.abs() > 0.05)  # a joint ends on the other side of 0
    return {"max_dq": float(d.max()), "end_dq": float(end.max()),
            "fractions_differ": int((a.step_fraction != b.step_fraction).sum()), "cycles": int(a.step_fraction.numel()),
            "scenes": [{"name": sc.name, "end_dq": float(end[k].max()),
                        "joints_moved": [int(j) for j in (end[k] > 1e-3).nonzero().flatten()],
                        "sign_flipped": [int(j) for j in flipped[k].nonzero().flatten()]}
                       for k, sc in enumerate(scenes)],
            "median_end_dq": float(end.amax(-1).median()), "scenes_moved": int((end.amax(-1) > 1e-3).sum())}


def _print(row: dict, label: str, per_scene: bool) -> None:
    print(f"{row['method']:<9}{row['scene_set']:<15}{label:>9}{row['max_dq']:>16.2e}{row['end_dq']:>12.2e}"
          f"{row['fractions_differ']:>11} of {row['cycles']}")
    if per_scene:
        print(f"    median over scenes at the end {row['median_end_dq']:.1e} rad; scenes moved > 1e-3 rad: "
              f"{row['scenes_moved']} of {len(row['scenes'])}")
        for sc in row["scenes"]:
            print(f"    {sc['name']:<24} at the end {sc['end_dq']:.1e} rad; joints moved > 1e-3: {sc['joints_moved']}; "
                  f"ending on the other side of 0: {sc['sign_flipped']}")


if __name__ == "__main__":
    main()
