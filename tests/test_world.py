"""The world's clearance (tric.core.world): the collision model's distances with the controller's
conventions, from a scene batch laid out once.

Checked against :meth:`tric.core.geometry.RobotCollisionModel.evaluate` on the batch's own
:class:`tric.core.geometry.CollisionScene`: padded obstacle slots read ``+inf``, the finger pairs
(contact) are shifted by the pad allowance, every other pair is the model's distance itself.
"""

from __future__ import annotations

import pytest
import torch

from tric.core.control import CONTACT, SCENE, SELF, TARGET
from tric.core.scenes import Scene, Shape, batch
from tric.methods.teacher.controller import home_posture
from tric.core.world import World, collision_scene

F64 = torch.float64


def test_clearance_matches_the_collision_model(robot):
    world = World(robot)
    scenes = [Scene("cyl", Shape.cylinder(0.04, 0.2, (0.6, 0.0, 0.3)), (Shape.box((0.04, 0.4, 0.4), (0.5, 0.3, 0.5)),)),
              Scene("ball", Shape.sphere(0.05, (0.5, -0.2, 0.4)))]  # padded: one obstacle slot unused
    sb = batch(scenes)
    g = torch.Generator().manual_seed(5)
    q = robot.clamp(home_posture().expand(2, -1) + 0.2 * torch.randn(2, robot.dof, generator=g, dtype=F64))
    r = world.collision.evaluate(q, collision_scene(sb))
    expected = r.d.masked_fill(~r.valid, float("inf"))
    expected[:, r.groups["contact"]] += world.pad_allowance
    clearance = world.clearance_fn(sb)
    for d, J, kind in (clearance(robot.kinematics(q)), clearance(robot.kinematics(q.clone())), world.clearance(q, sb)):
        assert torch.equal(d, expected)
        assert torch.equal(J, r.J)
        assert bool(torch.isinf(d[1, r.groups["obstacles"]]).any()) and bool(torch.isfinite(d[0]).all())
        for group, k in (("table", SCENE), ("obstacles", SCENE), ("target", TARGET), ("contact", CONTACT),
                         ("self", SELF)):
            assert bool((kind[r.groups[group]] == k).all()), group
    # rows of other scenes (the safety check's backtracking)
    index = torch.tensor([1, 1, 0])
    d, J, _ = clearance(robot.kinematics(q[index]), index)
    assert torch.equal(d, expected[index]) and torch.equal(J, r.J[index])
    d, J, _ = clearance(robot.kinematics(q, axes=False), None, False)
    assert J is None and torch.equal(d, expected)


def test_clearance_jacobian_needs_the_joint_axes(robot):
    """The cycle's distances come from its kinematics: asking for their Jacobian from kinematics
    without the joint axes is one clear error (so is the feature Jacobian's)."""
    from tric.core.features import TaskFeatures

    world = World(robot)
    sb = batch([Scene("ball", Shape.sphere(0.05, (0.5, -0.2, 0.4)))])
    kin = robot.kinematics(home_posture().unsqueeze(0), axes=False)
    with pytest.raises(ValueError, match="joint axes"):
        world.clearance_fn(sb)(kin, None, True)
    d, J, _ = world.clearance_fn(sb)(kin, None, False)
    assert J is None and torch.equal(d, world.clearance(kin.q, sb, jacobian=False)[0])
    with pytest.raises(ValueError, match="joint axes"):
        TaskFeatures(robot).features_and_jacobian(kin.q, sb.target_pose, kin=kin)


def test_collision_free_equals_the_clearance_test(robot):
    """``collision_free`` (far self pairs pruned by a bound) gives exactly the booleans of
    ``clearance(...).min(-1) >= 0`` on samples around a posture, about half of them colliding,
    in both dtypes, with obstacles, a padded slot and per-row scenes."""
    world = World(robot)
    scenes = [Scene("cyl", Shape.cylinder(0.04, 0.2, (0.6, 0.0, 0.3)), (Shape.box((0.04, 0.4, 0.4), (0.5, 0.3, 0.5)),)),
              Scene("ball", Shape.sphere(0.05, (0.5, -0.2, 0.4)))]
    g = torch.Generator().manual_seed(6)
    q = home_posture().expand(3000, -1) + 0.6 * torch.randn(3000, robot.dof, generator=g, dtype=F64)
    owner = torch.arange(3000) % 2
    for dtype in (torch.float32, F64):
        sb = batch(scenes, dtype=dtype)
        d, _, _ = world.clearance(q.to(dtype), sb, owner, jacobian=False)
        expected = d.min(-1).values >= 0
        got = world.collision_free(q.to(dtype), sb, owner)
        assert 0.2 < expected.float().mean().item() < 0.8  # both answers occur
        assert torch.equal(got, expected)
