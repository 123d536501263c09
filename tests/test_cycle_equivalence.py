"""The control cycle's data flow (one kinematics result per cycle, issue #13 item 3) leaves every
rollout as it was: the teacher and two trained checkpoints (TRIC, DPL) on validation, obstacle
and cylinder_test, against reference rollouts generated from the code before the change
(``tests/data/make_cycle_reference.py``; the references include cycles where the safety check
clamps, backtracks and recovers).

A reference holds for the floating-point platform it was made on (the processor picks the BLAS
and vector-math code paths, and the last bits differ). The rollouts in :data:`PORTABLE` stay
within 3e-11 of every platform's reference (measured on the three platforms so far), so they are
checked against all of them everywhere. The others are chaotic (TRIC, and the teacher on
cylinders: 0.04-0.26 rad between platforms, 0 between the code before and after on one platform)
and are checked against the reference of this platform, found by
:func:`make_cycle_reference.platform_fingerprint`; on a platform without one they are skipped,
with the command that adds it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"

import sys

sys.path.insert(0, str(DATA))
from make_cycle_reference import (  # noqa: E402
    EVERY, METHODS, SETS, method, platform_fingerprint, reference_path, references as stored_references, setup)

sys.path.remove(str(DATA))


PORTABLE = {("teacher", "validation"), ("teacher", "obstacle"), ("dpl", "validation"), ("dpl", "obstacle"),
            ("dpl", "cylinder_test")}
"""(method, scene set) whose rollouts agree across platforms to rounding (largest difference seen: 2.6e-11)."""


@pytest.fixture(scope="module")
def references():
    """{platform fingerprint (None: the legacy reference's unrecorded one): reference}."""
    return stored_references()


@pytest.fixture(scope="module")
def fingerprint():
    return platform_fingerprint()


@pytest.fixture(scope="module")
def reference(references, fingerprint):
    """This platform's reference, or the legacy one where this platform has none (the PORTABLE rollouts
    and the coverage test need no more)."""
    return references.get(fingerprint, references[None])


@pytest.fixture(scope="module")
def env():
    return setup()


@pytest.mark.parametrize("scene_set", SETS)
@pytest.mark.parametrize("name", METHODS)
def test_rollout_equals_the_reference(env, references, fingerprint, name, scene_set):
    from tric.core.scenes import load_scene_set
    from tric.runs.evaluation import run_method

    if (name, scene_set) in PORTABLE:
        against = references
    elif fingerprint in references:
        against = {fingerprint: references[fingerprint]}
    else:
        pytest.skip(f"no reference rollouts for this floating-point platform ({fingerprint}); {name} on {scene_set} "
                    f"is chaotic, so only this platform's reference can check it. Add it from the code before #13: "
                    f"git worktree add /tmp/before-13 b0b9518 && python tests/data/make_cycle_reference.py --code "
                    f"/tmp/before-13 (writes {reference_path(fingerprint).name})")
    robot, world, ctrl = env
    ro, _ = run_method(method(name, robot), load_scene_set(scene_set), world, ctrl)
    key = f"{name}/{scene_set}"
    for platform, reference in against.items():
        where = f"against the reference of platform {platform or 'legacy (cycle_reference.npz)'}"
        np.testing.assert_allclose(ro.q[:, ::EVERY].numpy(), reference[f"{key}/q"], rtol=0, atol=1e-9, err_msg=where)
        np.testing.assert_allclose(ro.min_clearance[:, ::EVERY].numpy(), reference[f"{key}/min_clearance"],
                                   rtol=0, atol=1e-9, err_msg=where)
        np.testing.assert_array_equal(ro.step_fraction.numpy(), reference[f"{key}/step_fraction"], err_msg=where)
        np.testing.assert_array_equal(ro.safety.numpy(), reference[f"{key}/safety"], err_msg=where)


def test_platform_fingerprint_is_stable_and_of_torch_alone(fingerprint):
    """The same name on repeated calls and whatever tric has computed in between (it reads no tric state)."""
    first = fingerprint
    import torch

    from tric.core.robot import Robot

    Robot.load().kinematics(torch.zeros(3, 14, dtype=torch.float64))
    assert platform_fingerprint() == first and len(first) == 12


def test_reference_covers_the_safety_layer(reference):
    """The references are worth comparing against: some cycles clamp or cut the step."""
    cut = sum(int((reference[f"{m}/{s}/step_fraction"] < 1).sum()) for m in METHODS for s in SETS)
    acted = sum(int(reference[f"{m}/{s}/safety"].sum()) for m in METHODS for s in SETS)
    assert cut > 0 and acted > cut
