"""Work in a forked child process (tric.runs.background) and the run's pictures drawn there (tric.runs.tblog)."""

from __future__ import annotations

import os
import signal
import sys

import numpy as np
import pytest

from tric.runs import background
from tric.runs.background import Background, BackgroundError, cancel_unread

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a child is forked on Linux only")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@linux_only
def test_the_value_comes_from_a_child_process():
    job = Background(lambda: (os.getpid(), [1.5, "x"]), "a test")
    assert job.forked
    pid = job._pid
    child, value = job.result()
    assert child == pid != os.getpid() and value == [1.5, "x"]
    assert not job.forked and _gone(pid)  # reaped
    assert job.result() == (child, value)  # read once, kept


@linux_only
def test_the_child_works_on_a_copy_and_the_parent_goes_on():
    seen = {"n": 0}

    def work():
        seen["n"] += 1
        return seen["n"]

    job = Background(work, "a test")
    seen["n"] = 10  # the parent's change after the fork is not the child's
    assert job.result() == 1 and seen["n"] == 10


def test_inline_without_fork(monkeypatch):
    monkeypatch.setenv(background.ENV, "0")
    assert not background.fork_enabled()
    calls = []
    job = Background(lambda: calls.append(os.getpid()) or "done", "a test")
    assert not job.forked and calls == []  # computed when asked for
    assert job.result() == "done" and calls == [os.getpid()]


@linux_only
def test_a_failure_in_the_child_is_raised_with_its_traceback():
    def broken():
        raise KeyError("no such picture")

    job = Background(broken, "the feature pictures")
    with pytest.raises(BackgroundError, match="the feature pictures failed in the child process") as err:
        job.result()
    assert "KeyError: 'no such picture'" in str(err.value) and "broken" in str(err.value)


@linux_only
def test_an_unpicklable_result_and_a_killed_child_are_errors():
    with pytest.raises(BackgroundError, match="failed in the child process"):
        Background(lambda: (lambda: 1), "a lambda").result()
    with pytest.raises(BackgroundError, match="ended without a result .killed by signal 9"):
        Background(lambda: os.kill(os.getpid(), signal.SIGKILL), "a killed child").result()


@linux_only
def test_cancel_stops_the_child():
    import time

    job = Background(lambda: time.sleep(60), "a sleeper")
    pid = job._pid
    other = Background(lambda: (job.cancel(), _gone(pid)), "a copy of the sleeper's handle")
    assert other.result() == (None, False)  # another process's copy of the handle leaves the child alone
    cancel_unread([job, None])
    assert _gone(pid) and not job.forked
    job.cancel()  # again: nothing to do


@linux_only
def test_a_dropped_handle_stops_its_child_and_a_failed_fork_runs_inline(monkeypatch):
    import gc
    import time

    job = Background(lambda: time.sleep(60), "a sleeper")
    pid = job._pid
    del job
    gc.collect()
    assert _gone(pid)

    def no_fork():
        raise OSError(12, "Cannot allocate memory")

    monkeypatch.setattr(os, "fork", no_fork)
    job = Background(lambda: os.getpid(), "a test")
    assert not job.forked and job.result() == os.getpid()


@pytest.fixture(scope="module")
def grasp_inputs(robot):
    import torch

    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import home_posture

    scenes = load_scene_set("validation")[:2]
    q = home_posture().expand(2, -1).clone() + torch.tensor([0.1, -0.2]).view(2, 1)
    return robot, q, scenes, [s.name for s in scenes], [0.1, 0.4], [True, False], "tric"


def _grasps(grasp_inputs):
    from tric.runs.tblog import grasp_pictures

    return grasp_pictures(*grasp_inputs)


@linux_only
def test_pictures_drawn_in_a_child_are_the_inline_bytes(grasp_inputs, monkeypatch):
    """The grasp picture and the glTF scene, forked and inline: the same bytes (the same code on the same numbers)."""
    forked = Background(lambda: _grasps(grasp_inputs), "the grasp pictures")
    assert forked.forked
    (pic_f,), glb_f = forked.result()
    monkeypatch.setenv(background.ENV, "0")
    (pic_i,), glb_i = Background(lambda: _grasps(grasp_inputs), "the grasp pictures").result()
    assert pic_f == pic_i and glb_f == glb_i
    assert pic_f.tag == "pictures/tric_grasps" and pic_f.png_name == "grasps_tric.png"
    assert pic_f.png[:8] == b"\x89PNG\r\n\x1a\n" and glb_f[:4] == b"glTF"


def test_a_picture_is_what_savefig_writes_and_tensorboard_shows_its_pixels(grasp_inputs, tmp_path):
    """RunLogger.add_pictures: the PNG file has savefig's bytes; the event file's image is those bytes, the same
    pixels (one drawing, one encoding)."""
    import matplotlib.image as mimage
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from tric.runs.tblog import RunLogger, picture
    from tric.viz.render import grasp_figure

    robot, q, scenes = grasp_inputs[:3]

    def fig():
        return grasp_figure(robot, q[:1], scenes[:1], panel_size=2.0, dpi=100)

    fig().savefig(tmp_path / "savefig.png", dpi=100)
    log = RunLogger(tmp_path / "run")
    log.add_pictures([picture("pictures/one", fig(), "one.png", step=3)])
    log.close()
    png = (tmp_path / "run" / "one.png").read_bytes()
    assert png == (tmp_path / "savefig.png").read_bytes()
    ev = EventAccumulator(str(tmp_path / "run"), size_guidance={"images": 0})
    ev.Reload()
    (img,) = ev.Images("pictures/one")
    assert img.step == 3 and img.encoded_image_string == png
    rgba = mimage.imread(tmp_path / "run" / "one.png")
    assert (img.height, img.width) == rgba.shape[:2] and np.all(rgba[..., 3] == 1.0)  # opaque: RGBA shows as RGB
