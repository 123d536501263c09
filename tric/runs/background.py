"""Work done in a forked child process while the run goes on: :class:`Background` (a run's pictures).

After the training, ``python train.py`` evaluates the kept cost and draws the run's pictures: the feature scores and
landmark-pair maps (Figs. 9-10), the final grasps and their glTF scene. The drawing is matplotlib, Python that holds
the interpreter lock, so on a thread it would not run beside the evaluation (which holds the lock too, between its
replayed cycles and its MuJoCo steps); until session 29 it ran after the evaluation, on one of the machine's two
cores, while the other was idle. In a child process forked at the moment its inputs exist, it runs on the other
core: the feature pictures beside the evaluation, the grasp pictures beside the rollout file and the curves
(BENCHMARKS.md, session 29).

The child computes ``fn()`` on its copy of the parent's memory and sends the pickled result back through a pipe; it
writes no file and touches no TensorBoard writer, so everything the run writes is still written by the run itself
(:meth:`Background.result`), in the same order of content, and a child that is cancelled or fails leaves nothing.
The pictures are the same bytes either way (``tests/test_background.py``): the same code on the same numbers.

A child is forked only on Linux (fork is unsafe on macOS with some system frameworks, absent on Windows) and unless
``TRIC_FORK=0`` (or false, no, off) is set; otherwise, and when the fork itself fails (no memory or processes left),
``fn()`` runs inline when its result is asked for.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import traceback
from typing import Callable

from tric.core.collector import in_child

ENV = "TRIC_FORK"


def fork_enabled() -> bool:
    """Whether :class:`Background` forks: on Linux, unless ``TRIC_FORK`` is 0, false, no or off."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return False
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


class BackgroundError(RuntimeError):
    """The work failed in the child process (the message has the child's traceback), or the child died."""


class Background:
    """``fn()`` computed in a forked child process (:func:`fork_enabled`), or inline by :meth:`result`.

    Parameters
    ----------
    fn : callable ``() -> picklable``
        Must not write files or use the parent's open writers: only its return value comes back.
    what : str
        Names the work in errors ("the feature pictures").

    A handle is used once: :meth:`result` (waits for the child, returns ``fn()``'s value or raises
    :class:`BackgroundError`) or :meth:`cancel` (kills the child). A handle whose owner fails before either
    should be cancelled (the entry points do it in a ``finally``); a child whose parent has exited dies on its
    first write to the closed pipe.
    """

    def __init__(self, fn: Callable[[], object], what: str):
        self.what = what
        self._owner = os.getpid()  # a forked child's copy of this handle leaves the child alone (cancel)
        self._fn, self._pid, self._fd = fn, None, None
        self._done, self._value = False, None
        if fork_enabled():
            for stream in (sys.stdout, sys.stderr):  # nothing buffered twice
                try:
                    stream.flush()
                except (AttributeError, OSError, ValueError):
                    pass
            read, write = os.pipe()
            try:
                pid = os.fork()
            except OSError:  # no memory or processes left for a child: the work runs inline, in result()
                os.close(read)
                os.close(write)
                return
            if pid == 0:  # the child: never returns
                os.close(read)
                _child(fn, write)
            os.close(write)
            self._pid, self._fd = pid, read

    @property
    def forked(self) -> bool:
        """Whether a child process computes it (still running, or finished and not yet read)."""
        return self._pid is not None

    def result(self):
        """``fn()``'s value: read from the child (waiting for it), or computed now when nothing was forked."""
        if self._done:
            return self._value
        fn, self._fn = self._fn, None
        if self._pid is None:
            self._value = fn()
        else:
            with os.fdopen(self._fd, "rb") as f:
                data = f.read()
            self._fd = None
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
            if not data:
                raise BackgroundError(f"{self.what}: the child process ended without a result ({_status(status)})")
            ok, payload = pickle.loads(data)
            if not ok:
                raise BackgroundError(f"{self.what} failed in the child process:\n{payload}")
            self._value = payload
        self._done = True
        return self._value

    def __del__(self):  # a handle dropped unread: its child is not left running
        try:
            self.cancel()
        except Exception:  # noqa: BLE001 - at interpreter exit os may be half torn down
            pass

    def cancel(self) -> None:
        """Kill the child if one runs (its result is dropped); a handle already read is left as it is. In another
        process than the one that made the handle (a later child's copy of it) it does nothing."""
        if os.getpid() != self._owner:
            return
        if self._pid is not None:
            try:
                os.kill(self._pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(self._pid, 0)
            os.close(self._fd)
            self._pid = self._fd = None
        self._fn = None
        self._done = True


def cancel_unread(handles) -> None:
    """Cancel every handle of ``handles`` (None entries skipped) that is not yet read: a run's ``finally``."""
    for h in handles:
        if h is not None:
            h.cancel()


def _status(status: int) -> str:
    if os.WIFSIGNALED(status):
        return f"killed by signal {os.WTERMSIG(status)}"
    return f"exit code {os.WEXITSTATUS(status)}"


def _child(fn, fd: int) -> None:
    """The forked child: ``fn()`` and its pickled ``(ok, value or traceback)`` into ``fd``, then ``os._exit``
    (no interpreter teardown, no ``atexit`` handler, no flush of the parent's buffered files)."""
    code = 0
    try:
        in_child()  # the inherited objects out of the child's garbage collections (tric.core.collector)
        signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl-C ends the child; the parent reports it
        torch = sys.modules.get("torch")
        if torch is not None:
            torch.set_num_threads(1)  # the parent's thread pool is not the child's
        try:
            out = (True, fn())
        except BaseException:  # noqa: BLE001 - sent to the parent, which raises it
            out, code = (False, traceback.format_exc()), 1
        try:
            data = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
        except BaseException:  # noqa: BLE001 - an unpicklable result
            data, code = pickle.dumps((False, traceback.format_exc())), 1
        with os.fdopen(fd, "wb") as f:
            f.write(data)
    except BaseException:  # noqa: BLE001 - a closed pipe (the parent is gone): nothing to report to
        code = code or 1
    finally:
        os._exit(code)
