"""Write ``tests/data/cycle_reference.npz``: rollouts of the teacher and two trained checkpoints.

The reference of ``tests/test_cycle_equivalence.py``, generated from the code *before* the
control cycle was restructured around one kinematics result per cycle (issue #13 item 3): commit
``b0b9518``. Rollouts of the same code differ between machines in their last bits (BLAS and
vector-math code paths chosen by the processor), and the chaotic ones (TRIC, the teacher on
cylinders) grow that to 0.1 rad, so a reference holds for the floating-point platform it was made
on. ``cycle_reference.npz`` is the first one (2026-12-17, its platform's fingerprint was not
recorded); ``cycle_reference_<fingerprint>.npz`` are the platforms added since, named by
:func:`platform_fingerprint`. To add the platform you are on, run the code of ``b0b9518`` (never
today's code: the reference is what the test compares today's code against)::

    git worktree add /tmp/before-13 b0b9518
    python tests/data/make_cycle_reference.py --code /tmp/before-13

``python tests/data/make_cycle_reference.py --compare`` prints how far this checkout's rollouts are
from every stored reference (the figures of ``tests/test_cycle_equivalence.py``'s docstring).

Checkpoints: ``cycle_tric.pt`` (``python train.py train.restarts=1``, the default TRIC model)
and ``cycle_dpl.pt`` (the same with ``model=dpl_mse``), copied here from their run folders.
Stored per method and scene set: the configurations every ``EVERY`` cycles (the start and the
end included), the minimum clearance at the same cycles, the step fractions and the safety flags of every cycle.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np
import torch
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

SETS = ("validation", "obstacle", "cylinder_test")
METHODS = ("teacher", "tric", "dpl")
EVERY = 25
DATA = Path(__file__).resolve().parent
LEGACY = DATA / "cycle_reference.npz"
"""The first reference (2026-12-17), made on a platform whose fingerprint was not recorded."""


def platform_fingerprint() -> str:
    """A name for this machine's floating-point results: a hash of the bits of the primitive operations
    the control cycle is made of (small GEMMs, ``bmm``, the Cholesky factorisation and solve, the
    elementwise functions, reductions) on fixed inputs, computed by torch alone on one thread. It
    does not depend on tric's code, so a change of tric's arithmetic cannot pass for a new platform."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        g = torch.Generator().manual_seed(0)

        def r(*shape):
            return torch.rand(*shape, generator=g, dtype=torch.float64) * 2 - 1

        a = r(1000)
        A = r(14, 14)
        spd = A @ A.T + 14 * torch.eye(14, dtype=torch.float64)
        outs = [torch.addmm(r(26), r(8, 14), r(14, 26)), r(185, 14) @ r(14, 14), torch.bmm(r(120, 4, 4), r(120, 4, 4)),
                r(31, 96) @ r(96, 120), torch.linalg.cholesky_ex(spd.expand(3, 14, 14))[0],
                torch.cholesky_solve(r(3, 14, 1), torch.linalg.cholesky(spd).expand(3, 14, 14)),
                a.sin(), a.cos(), a.exp(), (a.abs() + 1).log(), a.abs().sqrt(), a.tanh(), a.sigmoid(),
                torch.nn.functional.softplus(a), r(3, 147, 15).sum(0), r(147, 3).sum(-1),
                torch.linalg.vector_norm(r(120, 56, 3), dim=-1)]
        h = hashlib.sha256()
        for o in outs:
            h.update(o.contiguous().numpy().tobytes())
        return h.hexdigest()[:12]
    finally:
        torch.set_num_threads(threads)


def reference_path(fingerprint: str) -> Path:
    """Where the reference of the platform ``fingerprint`` is kept."""
    return DATA / f"cycle_reference_{fingerprint}.npz"


def setup():
    from tric.core.control import ControllerConfig
    from tric.core.robot import Robot
    from tric.core.world import World

    robot = Robot.load(description="lwa3_sdh")  # conf/robot/lwa3_sdh.yaml
    world = World(robot)
    ctrl = ControllerConfig.from_dict(yaml.safe_load((ROOT / "conf/control/default.yaml").read_text()))
    return robot, world, ctrl


def method(name, robot):
    from tric.methods.teacher.controller import TeacherConfig, TeacherMethod
    from tric.runs.checkpoint import controller_from_checkpoint

    if name == "teacher":
        tc = TeacherConfig.from_dict(yaml.safe_load((ROOT / "conf/teacher/default.yaml").read_text()))
        return TeacherMethod(robot, tc)
    return controller_from_checkpoint(Path(__file__).parent / f"cycle_{name}.pt", robot)[0]


def rollouts():
    """{f"{method}/{set}/{field}": array} of every method on every set."""
    from tric.core.scenes import load_scene_set
    from tric.runs.evaluation import run_method

    torch.set_num_threads(1)
    robot, world, ctrl = setup()
    out = {}
    for m in METHODS:
        meth = method(m, robot)
        for s in SETS:
            ro, _ = run_method(meth, load_scene_set(s), world, ctrl)
            key = f"{m}/{s}"
            out[f"{key}/q"] = ro.q[:, ::EVERY].numpy()
            out[f"{key}/min_clearance"] = ro.min_clearance[:, ::EVERY].numpy()
            out[f"{key}/step_fraction"] = ro.step_fraction.numpy()
            out[f"{key}/safety"] = ro.safety.numpy()
    return out


def references() -> dict:
    """{platform fingerprint (None: the legacy reference's unrecorded one): {field: array}} of every stored reference."""
    def load(path):
        with np.load(path) as z:
            return {k: z[k] for k in z.files}

    out = {None: load(LEGACY)}
    for path in sorted(DATA.glob("cycle_reference_*.npz")):
        out[path.stem.removeprefix("cycle_reference_")] = load(path)
    return out


def compare():
    """Print, per method and scene set, the largest joint difference between this checkout's rollouts and every
    stored reference: over the whole rollout and at the first stored cycle (``EVERY``)."""
    now = rollouts()
    fp = platform_fingerprint()
    for platform, ref in references().items():
        print(f"against {'cycle_reference.npz (legacy)' if platform is None else reference_path(platform).name}"
              f"{' (this platform)' if platform == fp else ''}:")
        for m in METHODS:
            for s in SETS:
                d = np.abs(now[f"{m}/{s}/q"] - ref[f"{m}/{s}/q"])
                print(f"  {m:8s} {s:14s} max {d.max():.3g} rad, at cycle {EVERY} {d[:, 1].max():.3g} rad")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--code", type=Path,
                      help="write this platform's reference from the code in this checkout, by its own "
                           "tests/data/make_cycle_reference.py, conf/ and checkpoints (the code before #13: b0b9518)")
    what.add_argument("--compare", action="store_true",
                      help="print how far this checkout's rollouts are from every stored reference (writes nothing)")
    args = ap.parse_args()
    if args.compare:
        compare()
        sys.exit(0)
    code = args.code.resolve()
    sys.path.insert(0, str(code))  # its tric, ahead of this checkout's
    import importlib.util

    spec = importlib.util.spec_from_file_location("_reference_code", code / "tests/data/make_cycle_reference.py")
    generator = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = generator
    spec.loader.exec_module(generator)
    ref = generator.rollouts()
    import tric

    assert Path(tric.__file__).resolve().is_relative_to(code), f"rolled out {tric.__file__}, not the code in {code}"
    out = reference_path(platform_fingerprint())
    np.savez_compressed(out, **ref)
    print("wrote", out, "from the code in", code)
    for k, v in ref.items():
        if k.endswith("/safety"):
            print(k, "safety cycles:", int(v.sum()), "cut steps:", int((ref[k[:-6] + "step_fraction"] < 1).sum()))
