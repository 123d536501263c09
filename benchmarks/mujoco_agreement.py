"""How far MuJoCo's pair distances are from the torch collision model's (the planner's two checkers).

    python benchmarks/mujoco_agreement.py [--sets clutter,cylinder_test,obstacle_large,validation] [--states 200] [--scenes 2]

For random configurations (uniform within the joint limits) of the first ``--scenes`` scenes of
each set, every pair of the collision model's layout is measured twice: by the torch model
(:meth:`tric.core.world.World.clearance`, the pad allowance taken off contact pairs) and by
``mujoco.mj_geomDistance`` on the same pair of :class:`tric.core.geometry.mujoco_validity.MujocoValidity`
(:func:`~tric.core.geometry.mujoco_validity.torch_pair_distances` and ``MujocoValidity.pair_distances``).
Prints, per pair kind, the largest difference among separated pairs (0 < d < 0.15 m) and among
penetrating ones (d <= 0), with their counts.
"""

from __future__ import annotations

import argparse

KIND_NAMES = ("scene", "target", "self", "contact")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", default="clutter,cylinder_test,obstacle_large,validation")
    ap.add_argument("--states", type=int, default=200)
    ap.add_argument("--scenes", type=int, default=2)
    args = ap.parse_args()

    import torch

    from tric.core.geometry.mujoco_validity import MujocoValidity, torch_pair_distances
    from tric.core.robot import Robot
    from tric.core.scenes import batch, load_scene_set
    from tric.core.world import World

    torch.set_num_threads(1)
    robot = Robot.load()
    world = World(robot)
    gen = torch.Generator().manual_seed(0)
    for name in args.sets.split(","):
        for scene in load_scene_set(name)[: args.scenes]:
            mv = MujocoValidity(world, batch([scene]), [0.0] * 4)
            q = robot.lower + torch.rand(args.states, robot.dof, generator=gen, dtype=torch.float64) * (
                robot.upper - robot.lower)
            d, kind = torch_pair_distances(world, scene, q)
            m = mv.pair_distances(q)
            sep = {k: [0, 0.0] for k in range(4)}
            pen = {k: [0, 0.0] for k in range(4)}
            for b in range(q.shape[0]):
                for p in range(mv.num_pairs):
                    want = float(d[b, p])
                    if want >= 0.15:
                        continue
                    got = m[b, p]
                    acc = sep if want > 0 else pen
                    k = int(kind[p])
                    acc[k][0] += 1
                    acc[k][1] = max(acc[k][1], abs(got - want))
            row = "  ".join(f"{KIND_NAMES[k]} {sep[k][1]:.1e} ({sep[k][0]}) / {pen[k][1]:.1e} ({pen[k][0]})"
                            for k in range(4))
            print(f"{scene.name:<18} max |mujoco - torch|, separated (count) / penetrating (count): {row}", flush=True)


if __name__ == "__main__":
    main()
