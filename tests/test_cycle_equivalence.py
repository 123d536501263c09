"""The control cycle's data flow (one kinematics result per cycle, issue #13 item 3) leaves every
rollout as it was: the teacher and two trained checkpoints (TRIC, DPL) on validation, obstacle
and cylinder_test, against reference rollouts generated from the code before the change
(``tests/data/make_cycle_reference.py``; the references include cycles where the safety check
clamps, backtracks and recovers).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"

import sys

sys.path.insert(0, str(DATA))
from make_cycle_reference import EVERY, METHODS, SETS, method, setup  # noqa: E402

sys.path.remove(str(DATA))


@pytest.fixture(scope="module")
def reference():
    with np.load(DATA / "cycle_reference.npz") as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def env():
    return setup()


@pytest.mark.parametrize("scene_set", SETS)
@pytest.mark.parametrize("name", METHODS)
def test_rollout_equals_the_reference(env, reference, name, scene_set):
    from tric.core.scenes import load_scene_set
    from tric.runs.evaluation import run_method

    robot, world, ctrl = env
    ro, _ = run_method(method(name, robot), load_scene_set(scene_set), world, ctrl)
    key = f"{name}/{scene_set}"
    np.testing.assert_allclose(ro.q[:, ::EVERY].numpy(), reference[f"{key}/q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ro.min_clearance[:, ::EVERY].numpy(), reference[f"{key}/min_clearance"],
                               rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ro.step_fraction.numpy(), reference[f"{key}/step_fraction"])
    np.testing.assert_array_equal(ro.safety.numpy(), reference[f"{key}/safety"])


def test_reference_covers_the_safety_layer(reference):
    """The references are worth comparing against: some cycles clamp or cut the step."""
    cut = sum(int((reference[f"{m}/{s}/step_fraction"] < 1).sum()) for m in METHODS for s in SETS)
    acted = sum(int(reference[f"{m}/{s}/safety"].sum()) for m in METHODS for s in SETS)
    assert cut > 0 and acted > cut
