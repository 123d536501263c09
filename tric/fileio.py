"""Atomic file writes: a temporary file in the target's folder, renamed into place.

A reader never sees a partial file, and a write that fails (an exception, a full disk) leaves
whatever was at the path untouched. The files that later runs read or that a failed run must
not leave half-written go through :func:`atomic_write`: checkpoints, cached data sets,
preprocessing, ``results.json`` and ``log.json``, demonstration files and ``.glb`` scenes
(figures and reports are written directly).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable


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
    fd, tmp = tempfile.mkstemp(prefix=f"{path.name}.", suffix=suffix, dir=path.parent)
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


def atomic_torch_save(obj, path) -> None:
    """``torch.save`` through :func:`atomic_write`."""
    import torch

    atomic_write(path, lambda tmp: torch.save(obj, tmp))
