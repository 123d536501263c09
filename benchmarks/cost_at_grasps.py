"""The learned cost at the learned controller's final postures and at the teacher's.

    python benchmarks/cost_at_grasps.py CHECKPOINT [--scene obstacle]

Rolls the checkpoint's controller and the teacher out on a scene set with the one evaluator
(:func:`tric.runs.evaluation.run_method`) and prints, per scene, f o phi of the checkpoint's cost
(normalised, Sec. 4.1) at both final postures with both grasp errors. A cost lower at a bad final
posture than at the teacher's grasp is wrong there; the controller only descends it.
"""

import argparse

import torch


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoint")
    ap.add_argument("--scene", default="obstacle")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import run_method, score
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.core.world import World

    robot = Robot.load()
    world = World(robot)
    method, _ = controller_from_checkpoint(args.checkpoint, robot)
    scenes = load_scene_set(args.scene)
    ro_l, sb = run_method(method, scenes, world, ControllerConfig())
    ro_t, _ = run_method(TeacherMethod(robot), scenes, world, ControllerConfig())
    f_l, f_t = (method.value(ro.q[:, -1], sb.target_pose) for ro in (ro_l, ro_t))
    e_l, e_t = ([r["grasp_error"] for r in score(ro, sb, world)] for ro in (ro_l, ro_t))
    print(f"{'scene':<16}{'f learned':>11}{'f teacher':>11}{'err learned':>13}{'err teacher':>13}")
    for i, name in enumerate(sb.names):
        print(f"{name:<16}{float(f_l[i]):>11.4f}{float(f_t[i]):>11.4f}{e_l[i]:>13.3f}{e_t[i]:>13.3f}")
    print(f"f lower at the learned controller's final posture in {int((f_l < f_t).sum())} of {len(sb.names)} scenes")


if __name__ == "__main__":
    main()
