"""glibc's allocator told to keep freed large buffers: the same arithmetic with fewer page faults.

The L-BFGS fits of Eq. (11) allocate the same few temporaries in every evaluation: the unit
activations and their gradient, ``(K + 1, S * M)`` float64, 16 MB each on the default data set
(K = 30, 1,080 steps x 60 samples), about 400 evaluations per restart. glibc serves a block that
large with a fresh ``mmap`` and returns it with ``munmap`` when freed (or, once its dynamic
threshold has risen, trims it off the top of the heap), so the kernel zeroes every page of every
temporary again on first touch. A default ``python train.py`` made 1.4-2.0 million minor page
faults (5-8 GB of zeroed pages) and spent 2.9-3.6 s of its CPU time in the kernel for them
(BENCHMARKS.md, session 17: 0.65-0.72 million with :func:`tune`).

:func:`tune` sets three of glibc's ``mallopt`` parameters for the process:

* ``M_MMAP_THRESHOLD`` 32 MiB (glibc's largest): blocks up to that size come from the heap, so a
  freed temporary is reused by the next evaluation's;
* ``M_TRIM_THRESHOLD`` 1 GiB: the heap's free top is kept, not handed back after every evaluation;
* ``M_TOP_PAD`` 64 MiB: the heap grows in larger steps.

Only where memory comes from changes; every operation, its inputs and its alignment (PyTorch
aligns every buffer to 64 bytes either way) are the same, so the results are the same to the last
bit (``tests/test_allocator.py``, and the checkpoints and results of the runs measured in
BENCHMARKS.md). The price is memory: freed blocks stay with the process (up to 1 GiB of free heap
top, beside whatever else the allocator keeps) instead of going back to the system early.

The entry points call it (:func:`tric.runs.guard.main_guard`: ``train.py``, ``evaluate.py`` and
every job of a sweep); a library user may call it once at start-up. ``TRIC_MALLOC=0`` in the
environment turns it off. On a C library that is not glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import os

ENV = "TRIC_MALLOC"

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # glibc's <malloc.h>
SETTINGS = ((M_MMAP_THRESHOLD, 32 << 20), (M_TRIM_THRESHOLD, 1 << 30), (M_TOP_PAD, 64 << 20))
"""``(parameter, value)`` pairs passed to ``mallopt``."""


def enabled() -> bool:
    """False with ``TRIC_MALLOC=0`` (or false, no, off) in the environment; the default is on."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def _glibc():
    """The process's C library if it is glibc (it has ``gnu_get_libc_version`` and ``mallopt``), else None."""
    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # noqa: B018 - only glibc has it
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return None
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return libc


def tune() -> bool:
    """Apply :data:`SETTINGS` to this process's allocator.

    Returns True when glibc accepted every setting; False when turned off (``TRIC_MALLOC=0``), on
    another C library, or when glibc refused one (the others stay applied: each only changes where
    memory comes from). Calling it again changes nothing.
    """
    if not enabled():
        return False
    libc = _glibc()
    if libc is None:
        return False
    return all(libc.mallopt(param, value) == 1 for param, value in SETTINGS)
