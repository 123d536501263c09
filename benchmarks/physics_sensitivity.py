"""How the teacher's hold-test verdicts depend on the physical parameters (a diagnosis, not a timing).

    python benchmarks/physics_sensitivity.py

The teacher's final postures on validation, cylinder_test and obstacle, the hold test with one
:class:`tric.core.physics.PhysicsConfig` field changed per row; prints holds / scenes and the largest
drift. The table is in results/discussion/physics.md.
"""

from __future__ import annotations

import torch

VARIANTS = ({}, {"friction": 0.3}, {"friction": 1.0}, {"finger_kp": 10.0}, {"finger_kp": 40.0},
            {"close_extra_deg": 2.0}, {"close_extra_deg": 10.0}, {"torsion": 0.0},
            {"elliptic": False, "impratio": 1.0}, {"object_mass": 0.5}, {"push_force": 5.0}, {"timestep": 0.002})
SETS = ("validation", "cylinder_test", "obstacle")


def main():
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import run_method
    from tric.core.physics import PhysicsConfig, hold_test
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.core.world import World

    torch.set_num_threads(1)
    robot = Robot.load()
    world = World(robot)
    finals = {}
    for s in SETS:
        ro, sb = run_method(TeacherMethod(robot), load_scene_set(s), world, ControllerConfig())
        finals[s] = (robot.clamp(ro.q[:, -1]), sb)
    print("| change | " + " | ".join(SETS) + " |")
    print("|---|" + "---|" * len(SETS))
    for kw in VARIANTS:
        cells = []
        for s in SETS:
            q, sb = finals[s]
            r = hold_test(robot, q, sb, PhysicsConfig(**kw))
            cells.append(f"{sum(x.holds for x in r)}/{len(r)} (max drift {1000 * max(x.drift for x in r):.0f} mm)")
        name = ", ".join(f"{k}={v}" for k, v in kw.items()) or "defaults"
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
