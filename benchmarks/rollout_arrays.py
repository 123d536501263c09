"""The control cycle's rollouts as arrays, to compare two checkouts byte for byte (not a timing).

The teacher, ``tests/data/cycle_tric.pt`` and ``tests/data/cycle_dpl.pt`` (``tests/data/make_cycle_reference.py``'s
methods and controller settings) on validation, obstacle and cylinder_test: each set as one batch (every cycle's
``q``, ``min_clearance``, ``limit_margin``, ``step_fraction``, ``safety``) and its first scene alone (``q``), 54
arrays. A rewrite that claims the same numbers must give the same bytes::

    PYTHONPATH=OLD python OLD/benchmarks/rollout_arrays.py --out old.npz    # in a worktree of the older commit
    python benchmarks/rollout_arrays.py --out new.npz
    python benchmarks/rollout_arrays.py --compare old.npz new.npz            # the arrays that differ, if any
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("q", "min_clearance", "limit_margin", "step_fraction", "safety")


def rollouts() -> dict:
    import torch

    from tric.core.scenes import load_scene_set
    from tric.runs.evaluation import run_method

    torch.set_num_threads(1)
    spec = importlib.util.spec_from_file_location("_cycle_reference", ROOT / "tests/data/make_cycle_reference.py")
    ref = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ref)
    robot, world, ctrl = ref.setup()
    out = {}
    for name in ref.METHODS:
        method = ref.method(name, robot)
        for s in ref.SETS:
            scenes = load_scene_set(s)
            ro, _ = run_method(method, scenes, world, ctrl)
            for f in FIELDS:
                out[f"{name}/{s}/{f}"] = getattr(ro, f).numpy()
            out[f"{name}/{s}/single/q"] = run_method(method, scenes[:1], world, ctrl)[0].q.numpy()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--out", type=Path, help="write this checkout's rollouts here (.npz)")
    what.add_argument("--compare", type=Path, nargs=2, metavar=("A", "B"), help="the arrays of A and B that differ")
    args = ap.parse_args()
    if args.out:
        sys.path.insert(0, str(ROOT))  # this checkout's tric, unless PYTHONPATH names another first
        import tric

        arrays = rollouts()
        np.savez(args.out, **arrays)
        print(f"{len(arrays)} arrays from {Path(tric.__file__).parent} -> {args.out}")
        return
    a, b = (np.load(p) for p in args.compare)
    keys = sorted(set(a.files) | set(b.files))
    differ = [k for k in keys if k not in a.files or k not in b.files or a[k].tobytes() != b[k].tobytes()
              or a[k].shape != b[k].shape or a[k].dtype != b[k].dtype]
    print(f"{len(keys)} arrays, {len(differ)} differ" + "".join(f"\n  {k}" for k in differ))
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
