"""The batch-last FK of :mod:`tric.core.treefk` against pytorch-kinematics and yourdfpy.

pytorch-kinematics (:meth:`Robot.forward_kinematics`, i.e. ``_fk_impl``) is the reference the
fast path is held to: float64, 1e-10. yourdfpy checks the same poses independently, and a
URDF with prismatic joints checks the prismatic term against ``_fk_impl`` directly.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
import torch
from lxml import etree

from tric.core.features import TaskFeatures
from tric.core.robot import chain_fk
from tric.core.treefk import TreeFK

TIGHT64 = 1e-10


def _as_4x4(P: torch.Tensor) -> torch.Tensor:
    """(K, 3, 4, B) batch-last rows -> (K, B, 4, 4) homogeneous matrices."""
    K, _, _, B = P.shape
    bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=P.dtype).expand(K, B, 1, 4)
    return torch.cat([P.permute(0, 3, 1, 2), bottom], dim=2)


@pytest.mark.parametrize("which", ["all", "landmarks", "shuffled"])
def test_treefk_float64_matches_pytorch_kinematics(robot, random_q, which):
    """Every frame, the landmarks, or frames in an arbitrary order (inner frames included)."""
    names = list(robot.frame_to_idx)
    frames = {"all": names, "landmarks": list(robot.landmarks),
              "shuffled": ["tip_2", "arm_3_link", "palm_center", "sdh_finger_12_link", "world", "digit_3"]}[which]
    fk = TreeFK(robot, frames)
    q = random_q(robot, 400, seed=5)
    ref = robot.forward_kinematics(q)[robot.frame_indices(frames)]  # (K, B, 4, 4)
    got = _as_4x4(fk(q))
    assert got.shape == ref.shape
    assert (got - ref).abs().max().item() < TIGHT64


def test_treefk_matches_yourdfpy(robot, ref_fk):
    """Independent check: yourdfpy's own parser and NumPy FK, mimic joints included."""
    frames = ref_fk["frames"]
    got = _as_4x4(TreeFK(robot, frames)(ref_fk["q"])).transpose(0, 1).numpy()
    np.testing.assert_allclose(got, ref_fk["T"], rtol=0, atol=TIGHT64)


def test_treefk_float32_and_chunk_plans(robot, random_q):
    """float32 within float32 rounding; one plan reused across chunks gives the same numbers."""
    fk = TreeFK(robot, robot.landmarks, extra_slots=1)
    q = random_q(robot, 300, seed=6)
    ref = robot.forward_kinematics(q)[robot.frame_indices(robot.landmarks)]
    got = _as_4x4(fk(q.float())).double()
    assert (got - ref).abs().max().item() < 5e-6
    plan = fk.plan(100, torch.float64)
    for s in range(0, 300, 100):
        P = plan.run(q[s:s + 100])
        r0, r1 = fk.output_range
        assert r0 == fk.extra_start + 1  # the free slot sits right before the requested frames
        np.testing.assert_array_equal(P[r0:r1].numpy(), fk(q[s:s + 100]).numpy())


def test_treefk_prismatic_joints(urdf_text, random_q, robot):
    """Prismatic joints (translation along the axis) against pytorch-kinematics' ``_fk_impl``.

    :class:`Robot` refuses prismatic joints, so the chain is built with pytorch-kinematics
    directly and handed to :class:`TreeFK` through the same ``fk_inputs`` interface.
    """
    import pytorch_kinematics as pk

    root = etree.fromstring(urdf_text.encode())
    for name, axis in (("arm_4_joint", "0 0.6 0.8"), ("sdh_finger_13_joint", "1 0 0")):
        (j,) = root.xpath(f"/robot/joint[@name='{name}']")
        j.set("type", "prismatic")
        j.find("axis").set("xyz", axis)
        j.find("limit").set("lower", "-0.05"), j.find("limit").set("upper", "0.05")
    text = etree.tostring(root, encoding="unicode")
    chain = pk.build_chain_from_urdf(text.encode()).to(dtype=torch.float64)
    chain.axes = chain.axes / torch.linalg.vector_norm(chain.axes, dim=1, keepdim=True)  # unit in float64, as Robot does
    n = len(chain.get_joint_parameter_names())
    E, c = torch.eye(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64)
    inputs = (E, c, chain._static_offsets, chain._joint_indices_clamped, chain.joint_type_indices,
              chain._direct_parent_idx, list(chain._bfs_levels), chain.axes, chain._has_revolute,
              chain._has_prismatic, chain._num_frames)
    fake = types.SimpleNamespace(fk_inputs=lambda dtype, device="cpu": inputs, path="prismatic.urdf",
                                 frame_indices=lambda names: [chain.frame_to_idx[f] for f in names])
    frames = list(chain.frame_to_idx)
    th = torch.rand(200, n, dtype=torch.float64, generator=torch.Generator().manual_seed(8)) * 0.2 - 0.1
    ref = chain_fk(th, *inputs)
    got = _as_4x4(TreeFK(fake, frames)(th))
    assert bool(chain._has_prismatic)
    assert (got - ref).abs().max().item() < TIGHT64


def test_treefk_refuses_unknown_joint_types(robot):
    """A joint type code it does not know (e.g. a future planar joint) is refused by name."""
    inputs = list(robot.fk_inputs(torch.float64))
    inputs[4] = inputs[4].clone()
    inputs[4][3] = 7
    fake = types.SimpleNamespace(fk_inputs=lambda dtype, device="cpu": tuple(inputs), path="x.urdf",
                                 frame_indices=robot.frame_indices)
    with pytest.raises(ValueError, match="joint type codes \\[7\\]"):
        TreeFK(fake, robot.landmarks)


def test_features_batched_in_inference_mode(robot, random_q):
    """First called under ``torch.inference_mode`` (as the benchmark does), later outside it: same numbers."""
    f = TaskFeatures(robot)
    q = random_q(robot, 90, seed=10)
    obj = torch.eye(4, dtype=torch.float64)
    with torch.inference_mode():
        a = f.features_batched(q, obj, chunk=64, compile=False)
    b = f.features_batched(q, obj, chunk=64, compile=False)
    assert torch.equal(a, b)
    torch.testing.assert_close(b, f(q, obj.expand(90, 4, 4)), rtol=0, atol=1e-12)


def test_features_batched_generic_fallback(robot, random_q):
    """Without a TreeFK (joint types it lacks), features_batched runs the generic kernel: same bits as __call__."""
    f = TaskFeatures(robot)
    f._tree_fk = None
    q = random_q(robot, 150, seed=9)
    obj = torch.eye(4, dtype=torch.float64)
    assert torch.equal(f.features_batched(q, obj, chunk=64, compile=False), f(q, obj.expand(150, 4, 4)))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_features_batched_bits_do_not_depend_on_the_chunk(robot, random_q, dtype):
    """Every operation of the default path is per configuration, so the chunk size (a speed setting,
    ``EAGER_CHUNK``) cannot change a bit of the data set's features."""
    f = TaskFeatures(robot)
    q = random_q(robot, 1000, seed=11).to(dtype)
    obj = torch.eye(4, dtype=dtype)
    ref = f.features_batched(q, obj, chunk=1000, compile=False)
    for chunk in (64, 333, 512):
        assert torch.equal(f.features_batched(q, obj, chunk=chunk, compile=False), ref)
