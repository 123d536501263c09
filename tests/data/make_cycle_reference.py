"""Write ``tests/data/cycle_reference.npz``: rollouts of the teacher and two trained checkpoints.

The reference of ``tests/test_cycle_equivalence.py``, generated once from the code *before* the
control cycle was restructured around one kinematics result per cycle (issue #13 item 3); run
it again only to re-baseline deliberately::

    python tests/data/make_cycle_reference.py

Checkpoints: ``cycle_tric.pt`` (``python train.py train.restarts=1``, the default TRIC model)
and ``cycle_dpl.pt`` (the same with ``model=dpl_mse``), copied here from their run folders.
Stored per method and scene set: the configurations every ``EVERY`` cycles (the start and the
end included), the minimum clearance at the same cycles, the step fractions and the safety flags of every cycle.
"""

from __future__ import annotations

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


if __name__ == "__main__":
    ref = rollouts()
    np.savez_compressed(Path(__file__).parent / "cycle_reference.npz", **ref)
    for k, v in ref.items():
        if k.endswith("/safety"):
            print(k, "safety cycles:", int(v.sum()), "cut steps:", int((ref[k[:-6] + "step_fraction"] < 1).sum()))
