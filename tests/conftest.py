"""Shared fixtures: the bundled robot, an independent yourdfpy model of the same file, and
seeded reference configurations with their yourdfpy poses.

The reference poses come from yourdfpy (its own URDF parser and its own NumPy forward
kinematics, mimic joints included), so tests that compare against them check
:class:`tric.core.robot.Robot` against code that shares nothing with pytorch-kinematics.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from tric.core.robot import Robot, default_urdf_path

REF_SEED = 20110628
N_REF = 100


@pytest.fixture(scope="session")
def urdf_path():
    """Path of the bundled ``lwa3_sdh.urdf``."""
    return default_urdf_path()


@pytest.fixture(scope="session")
def urdf_text(urdf_path):
    """Text of the bundled URDF (tests derive broken variants from it)."""
    return urdf_path.read_text()


@pytest.fixture(scope="session")
def robot():
    """The bundled LWA 3 + SDH, loaded once per session."""
    return Robot.load()


@pytest.fixture(scope="session")
def yourdfpy_model(urdf_path):
    """yourdfpy's model of the bundled URDF (no meshes)."""
    import yourdfpy

    logging.getLogger("yourdfpy").setLevel(logging.ERROR)
    return yourdfpy.URDF.load(str(urdf_path), load_meshes=False)


def _random_q(robot: Robot, n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, robot.dof, generator=g, dtype=torch.float64)
    return robot.lower + (robot.upper - robot.lower) * u


@pytest.fixture(scope="session")
def random_q():
    """``random_q(robot, n, seed) -> (n, dof)`` float64 configurations uniform within the limits."""
    return _random_q


@pytest.fixture(scope="session")
def yourdfpy_poses():
    """``poses(model, joint_names, q, frames) -> (B, F, 4, 4) ndarray`` of world poses by yourdfpy."""

    def poses(model, joint_names, q, frames):
        q = np.asarray(q, dtype=np.float64).reshape(-1, len(joint_names))
        out = np.empty((q.shape[0], len(frames), 4, 4))
        for b in range(q.shape[0]):
            model.update_cfg(dict(zip(joint_names, q[b])))
            for i, f in enumerate(frames):
                out[b, i] = model.get_transform(f)
        return out

    return poses


@pytest.fixture(scope="session")
def ref_fk(robot, yourdfpy_model, yourdfpy_poses):
    """Seeded reference set: ``q`` (N_REF, 14) float64, ``frames`` (every link), ``T`` (N_REF, F, 4, 4) ndarray."""
    q = _random_q(robot, N_REF, REF_SEED)
    frames = sorted(yourdfpy_model.link_map)
    T = yourdfpy_poses(yourdfpy_model, robot.joint_names, q.numpy(), frames)
    return {"q": q, "frames": frames, "T": T}


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    """Small batched steps: one intra-op thread is faster (and steadier on a shared 2-core machine)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def fk_counter(robot, monkeypatch):
    """Records the batch size of every FK computation of ``robot`` (``forward_kinematics`` and the
    cycle's :class:`tric.core.kinematics.LevelFK`)."""
    from tric.core.kinematics import LevelFK

    calls = []
    inner = robot.expand  # the coupling, applied once per computation
    level = LevelFK.frames  # which LevelFK.__call__ and Robot.kinematics both call

    def counted(q):
        calls.append(q.shape[0])
        return inner(q)

    def counted_level(self, q):
        calls.append(q.shape[0])
        return level(self, q)

    monkeypatch.setattr(robot, "expand", counted)
    monkeypatch.setattr(LevelFK, "frames", counted_level)
    return calls


def write_tiny_checkpoint(path, robot):
    """A small TRIC checkpoint (K = 3, features fitted on 30 random postures) written to ``path``."""
    from tric.runs.checkpoint import save_checkpoint
    from tric.methods.tric.cost import Cost
    from tric.core.features import FeaturePreprocessor, TaskFeatures

    tf = TaskFeatures(robot)
    g = torch.Generator().manual_seed(8)
    q = robot.lower + (robot.upper - robot.lower) * torch.rand(30, robot.dof, generator=g, dtype=torch.float64)
    obj = torch.eye(4, dtype=torch.float64).expand(30, 4, 4).clone()
    obj[:, :3, 3] = torch.tensor([0.5, 0.0, 0.3], dtype=torch.float64)
    pre = FeaturePreprocessor.fit(tf(q, obj), tf.names, threshold=0.98)
    cost = Cost(pre.dim, 3, seed=1)
    save_checkpoint(path, "tric", {"K": 3, "D": pre.dim, "delta1": 1e3, "delta2": 0.03}, cost.state_dict(), pre, robot, "")
    return path


@pytest.fixture(scope="session")
def make_tiny_checkpoint():
    """:func:`write_tiny_checkpoint` (``make_tiny_checkpoint(path, robot) -> path``)."""
    return write_tiny_checkpoint
