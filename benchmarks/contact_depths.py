"""How deep the hand is in the target at a run's final postures: the real geometry and the capsules.

    python benchmarks/contact_depths.py RUN_DIR --scene cylinder_train [--top 3]

For each scene of ``RUN_DIR/rollout.npz`` (its final posture) prints

* the deepest hand geoms in the target as MuJoCo sees them at the start of the physics hold test
  (:func:`tric.core.physics.initial_data`: the URDF's boxes; the judge refuses more than
  ``max_initial_penetration``, 5 mm), with their links;
* the finger capsules' depths in the target (:meth:`tric.core.world.World.clearance`'s contact
  pairs, without the pad allowance): the geometry the controller's finger prior acts on. The prior
  starts at a depth of ``pad_allowance - contact_margin`` (30 - 24 = 6 mm for ``experiment=cylinder``'s teacher).

A box much shallower than its capsule is touched with its face (the capsule overshoots the pad by
6-7 mm); about as deep as its capsule, with an edge (results/discussion/cylinder_obstacle.md, "Session 11").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere: tric from this checkout


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a run directory with rollout.npz")
    ap.add_argument("--scene", required=True, help="the scene set its scenes come from")
    ap.add_argument("--top", type=int, default=3, help="how many geoms and capsules per scene")
    args = ap.parse_args()

    import numpy as np
    import torch

    from tric.core import mujoco_scene as mjs
    from tric.core import physics as ph
    from tric.core.control import CONTACT
    from tric.core.robot import Robot
    from tric.core.scenes import batch, load_scene_set
    from tric.core.world import World

    robot = Robot.load()
    world = World(robot)
    ro = np.load(Path(args.run) / "rollout.npz")
    by_name = {s.name: s for s in load_scene_set(args.scene)}
    names = [str(n) for n in ro["names"]]
    sb = batch([by_name[n] for n in names], dtype=torch.float64)
    q = torch.as_tensor(ro["q"][:, -1], dtype=torch.float64)

    d, _, kind = world.clearance(q, sb, jacobian=False)
    cm = world.collision
    cap_links = [cm.capsule_links[c] for c in cm.contact_capsules.tolist()]  # the contact pairs' order (one target)
    depth_caps = (world.pad_allowance - d[:, kind == CONTACT]) * 1000.0       # mm, > 0 inside (clearance adds the allowance)
    holder = ph.HoldModel(robot)
    for i, name in enumerate(names):
        model, ids = holder.build(int(sb.target_code[i]), sb.target_pose[i].numpy(), sb.target_size[i].numpy(),
                                  mjs.obstacles(sb, i))
        data = ph.initial_data(model, ids, q[i].numpy())
        geoms = [(1000.0 * depth, model.body(model.geom_bodyid[g]).name) for depth, g in ph.target_contacts(data, ids)]
        caps = sorted(zip(depth_caps[i].tolist(), cap_links))[::-1]
        print(f"{name}: hand geoms (MuJoCo) " + ", ".join(f"{link} {mm:.2f} mm" for mm, link in geoms[:args.top])
              + " | capsules " + ", ".join(f"{link} {mm:.1f} mm" for mm, link in caps[:args.top]))


if __name__ == "__main__":
    main()
