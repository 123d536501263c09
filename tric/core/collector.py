"""Python's cyclic garbage collector kept off the objects a run loads at start-up: the same results, less time collecting.

Once torch, Hydra, pytorch-kinematics, matplotlib, MuJoCo and the robot are loaded, a run's process holds about
half a million objects that the collector tracks (modules, functions, classes, dicts), and every full collection
walks all of them. A default ``python train.py`` made 7-8 full collections of 0.02-0.24 s each, most of them
while its imports grew the heap, about 1 s of its wall time with the interpreter lock held (so the restarts'
threads waited too); a forked picture child (:mod:`tric.runs.background`) that made one walked, and so copied on
write, the whole inherited heap: 0.3-0.4 s of its 0.6-0.7 s grasp figure (BENCHMARKS.md, session 30).
None of those objects is garbage: they live as long as the process.

* :func:`pause` (the entry points' first line, before their imports: ``train.py``, ``evaluate.py``) turns the
  collector off;
* :func:`freeze` (after a job's robot and world are loaded, :func:`tric.runs.setup.setup`) moves every object
  alive then into the permanent generation, which later collections skip (:func:`gc.freeze`), and turns the
  collector back on. Objects freed by their reference counts are freed as before; only reference cycles among
  the frozen objects are never collected. So it freezes once per process: in a ``-m`` sweep whose jobs run one
  after another in one process, the first job's setup freezes the modules and that job's own cycles (its composed
  config: about 5,000 objects, 0.8 MB), and a later job's freeze would keep each job's config for the life of the
  process, so later jobs do not freeze. It does nothing in a process whose entry point did not :func:`pause` (a
  library user's, the tests');
* :func:`in_child` (a forked child's first step) freezes what the child inherited, so its collections neither
  walk nor write the parent's objects (the use :func:`gc.freeze` documents).

Only when memory held in reference cycles is given back changes; no computation does, so every result is the
same to the last bit (BENCHMARKS.md, session 30: the runs' ``rollout.npz`` and pictures the same bytes).
``TRIC_GC=0`` in the environment (or false, no, off) turns all three off.
"""

from __future__ import annotations

import gc
import os

ENV = "TRIC_GC"

_paused = False  # pause() turned the collector off in this process and freeze() has not run since


def enabled() -> bool:
    """False with ``TRIC_GC=0`` (or false, no, off) in the environment; the default is on."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def pause() -> bool:
    """Turn the collector off until :func:`freeze` (an entry point, before its imports). Returns whether it did:
    not with ``TRIC_GC=0``, nor when the collector was off already (then :func:`freeze` leaves it off)."""
    global _paused
    if not enabled() or not gc.isenabled():
        return False
    gc.disable()
    _paused = True
    return True


def freeze() -> bool:
    """The objects alive now left out of later collections, and the collector on again, the first time it is called
    in a process whose entry point called :func:`pause` (else nothing). Returns whether it froze."""
    global _paused
    if not _paused or not enabled():
        return False
    _paused = False  # once per process: a sweep's later jobs keep collecting their own cycles
    gc.freeze()
    gc.enable()
    return True


def in_child() -> None:
    """In a forked child: what it inherited left out of its collections (unless ``TRIC_GC=0``)."""
    if enabled():
        gc.freeze()
