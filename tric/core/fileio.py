"""Atomic file writes: a temporary file in the target's folder, renamed into place.

A reader never sees a partial file, and a write that fails (an exception, a full disk) leaves
whatever was at the path untouched. The files that later runs read or that a failed run must
not leave half-written go through :func:`atomic_write`: checkpoints, cached data sets,
preprocessing, ``results.json`` and ``log.json``, demonstration files and ``.glb`` scenes
(figures and reports are written directly).

The temporary file's name carries the host and process id of its writer, so that a later
write into the same folder, or the next run (:mod:`tric.runs.guard`), removes what a killed write
left (:func:`clean_stale_temps`). :class:`file_lock` serialises builders of one cache entry.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable

TEMP_MARK = ".tric-tmp."
"""Marks the name of a temporary file of :func:`atomic_write` (see :func:`clean_stale_temps`)."""
_HOST = "".join(c if c.isalnum() or c == "-" else "-" for c in __import__("socket").gethostname()) or "host"


def atomic_write(path, write: Callable[[str], None], suffix: str = ".tmp") -> Path:
    """Call ``write(tmp_path)`` on a fresh temporary file, then rename it to ``path``.

    Parameters
    ----------
    path : str or Path
        Destination; its folder is created if needed.
    write : callable ``(str) -> None``
        Writes the whole content to the given path.
    suffix : str
        Ending of the temporary name (``np.savez`` wants ``.npz``).

    Returns
    -------
    Path
        The destination. The file gets the permissions of a normal new file (the umask), not
        the 0600 of :func:`tempfile.mkstemp`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temps(path.parent, depth=1)
    fd, tmp = tempfile.mkstemp(prefix=f"{path.name}{TEMP_MARK}{_HOST}.{os.getpid()}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def clean_stale_temps(folder, depth: int = 1, max_age_s: float = 7 * 86400.0, max_entries: int = 20000) -> list:
    """Remove the temporary files of killed :func:`atomic_write` calls under ``folder``.

    A temporary file is named ``<name>.tric-tmp.<host>.<pid>.<random><suffix>``; it is stale
    when its writer (``pid`` on this host) no longer runs, or (another host's) when it is older
    than ``max_age_s``. Running writers' files are left alone.

    Parameters
    ----------
    folder : str or Path
    depth : int
        Folder levels searched (1: ``folder`` itself).
    max_entries : int
        Stop after looking at this many directory entries (a bound on the time spent).

    Returns
    -------
    list of Path
        The files removed.
    """
    import time

    removed = []
    root = Path(folder)
    if not root.is_dir():
        return removed
    level = [root]
    seen = 0
    for _ in range(max(depth, 1)):
        nxt = []
        for d in level:
            try:
                entries = list(os.scandir(d))
            except OSError:
                continue
            seen += len(entries)
            if seen > max_entries:
                return removed
            for e in entries:
                if e.is_dir(follow_symlinks=False):
                    nxt.append(Path(e.path))
                    continue
                if TEMP_MARK not in e.name:
                    continue
                host, _, rest = e.name.split(TEMP_MARK, 1)[1].partition(".")
                pid = rest.split(".", 1)[0]
                try:
                    age = time.time() - e.stat(follow_symlinks=False).st_mtime
                    stale = (host == _HOST and pid.isdigit() and not _alive(int(pid))) or age > max_age_s
                    if stale:
                        os.unlink(e.path)
                        removed.append(Path(e.path))
                except OSError:
                    continue
        level = nxt
    return removed


class file_lock:
    """An exclusive advisory lock (``fcntl.flock``) on ``path`` for a ``with`` block.

    Other processes block in ``__enter__`` until the holder leaves its block (or dies: the
    kernel releases the lock of a killed process). Where ``fcntl`` is missing it does nothing.
    """

    def __init__(self, path):
        self.path = Path(path)
        self._fd = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        fcntl.flock(self._fd, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        if self._fd is not None:
            import fcntl

            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
        return False


def atomic_torch_save(obj, path) -> None:
    """``torch.save`` through :func:`atomic_write`."""
    import torch

    atomic_write(path, lambda tmp: torch.save(obj, tmp))
