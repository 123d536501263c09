"""Branches on tensor values in code that a control-cycle recording traces (:mod:`tric.core.cycle_trace`).

A trace records one path through the Python around the tensor operations, so a test such as
``if bool(mask.any()):`` is frozen as it went while recording. :func:`any_true` is that test in a form
a recording can keep. Its caller writes the branch so that the taken side (True) is right for every
input and the other side (False) is the cheap one, right where no element of ``cond`` is True:

* eagerly: ``bool(cond.any())``, the test itself;
* in a trace that is not a cycle recording (someone's own :func:`torch.jit.trace`): True, so the
  graph holds the side that is right for every input (what such traces got before this module);
* while :func:`tric.core.cycle_trace.record`'s cycle runs under :func:`guarded`: False, so the graph
  holds the cheap side, and ``cond.any()`` is kept as a *guard*. The recorded graph returns its
  guards beside the cycle's results, and a replay in which one is True is discarded for the eager
  cycle, which takes the branch. A replay whose guards are all False took the path the eager cycle
  would have taken, so both run the same kernels on the same inputs: the same numbers, bit for bit.

:data:`GUARDS` ``= False`` turns the guards off (recordings then hold the side that is right for every
input, as before; ``benchmarks/cycle_products.py`` records both ways).
"""

from __future__ import annotations

import threading
from contextlib import contextmanager

import torch

GUARDS = True
"""Whether cycle recordings keep :func:`any_true`'s tests as guards (False: they record the taken side)."""

_LOCAL = threading.local()  # the guards of the recording under way on this thread (tracing is per thread too)


@contextmanager
def guarded():
    """Within: :func:`any_true` under a trace appends its tests to the yielded list and returns False."""
    guards: list = []
    before = getattr(_LOCAL, "guards", None)
    _LOCAL.guards = guards
    try:
        yield guards
    finally:
        _LOCAL.guards = before


def any_true(cond: torch.Tensor) -> bool:
    """Whether the branch guarded by the boolean tensor ``cond`` is taken (see the module docstring).

    Parameters
    ----------
    cond : bool tensor
        True where the cheap side of the branch would be wrong.

    Returns
    -------
    bool
        ``bool(cond.any())`` eagerly; under a trace, True, or False with a guard kept when a
        recording under :func:`guarded` is under way and :data:`GUARDS` is on.
    """
    if not torch.jit.is_tracing():
        return bool(cond.any())
    guards = getattr(_LOCAL, "guards", None)
    if guards is None or not GUARDS:
        return True
    guards.append(cond.any())
    return False
