"""Python's garbage collector kept off the objects a run loads at start-up: the same results, less time collecting.

Once torch, Hydra, pytorch-kinematics, matplotlib, MuJoCo and the robot are loaded, a run's process holds about
400,000-600,000 objects that the collector tracks (modules, functions, classes, dicts), and every full collection
walks all of them. A default ``python train.py`` made 7 full collections of 0.02-0.24 s each, most of them while
its imports grew the heap: 1.2-1.8 s of collector time, the interpreter lock held (so the restarts' threads waited
too). A forked picture child (:mod:`tric.runs.background`) that made one walked, and so wrote to and copied, the
whole inherited heap: 0.35-0.38 s of its 1.3-1.4 s of grasp pictures (BENCHMARKS.md, session 30).
None of those objects is garbage: they live as long as the process.

* :func:`pause` (the entry points' first line, before their imports: ``train.py``, ``evaluate.py``) turns the
  collector off (:mod:`tric.runs.setup` imports the robot's libraries with theirs);
* :func:`freeze` moves every object alive then into the permanent generation, which later collections skip
  (:func:`gc.freeze`), and turns the collector back on. Objects freed by their reference counts are freed as
  before; only reference cycles among the frozen objects are never collected. So it acts three times at most after
  a :func:`pause`: after the entry point's imports (:func:`tric.runs.guard.run_app`, before Hydra composes
  anything), after the first job's robot and world are loaded (:func:`tric.runs.setup.setup`: the libraries the
  robot loads, pytorch-kinematics, yourdfpy, trimesh, matplotlib and MuJoCo) and after the first job
  (:func:`tric.runs.guard.main_guard`: what it imported on the way, ``torch._dynamo`` for the optimiser, the
  pictures' and TensorBoard's modules, about 125,000 objects). The last two also keep the first job's own cycles,
  its composed config (about 5,000 objects, 0.8 MB). In a ``-m`` sweep whose jobs run one after another in one
  process, a later job's freeze would keep each job's config for the life of the process, so later jobs do not
  freeze; a sweep whose jobs run in worker processes has the collector back on in its launching process from the
  first freeze. It does nothing in a process whose entry point did not :func:`pause` (a library user's, the
  tests');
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

_left = 0  # the freezes still to make in this process: 3 after pause(), one fewer after each freeze()


def enabled() -> bool:
    """False with ``TRIC_GC=0`` (or false, no, off) in the environment; the default is on."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def pause() -> bool:
    """Turn the collector off until :func:`freeze` (an entry point, before its imports). Returns whether it did:
    not with ``TRIC_GC=0``, nor when the collector was off already (then :func:`freeze` leaves it off)."""
    global _left
    if not enabled() or not gc.isenabled():
        return False
    gc.disable()
    _left = 3
    return True


def freeze() -> bool:
    """The objects alive now left out of later collections, and the collector on again, the first three times it is
    called in a process whose entry point called :func:`pause` (else nothing). Returns whether it froze."""
    global _left
    if _left <= 0:  # no pause (or TRIC_GC=0 at it), or the three freezes made
        return False
    _left -= 1  # the imports, the first job's setup, the first job; a sweep's later jobs keep collecting their cycles
    gc.freeze()
    gc.enable()
    return True


def in_child() -> None:
    """In a forked child: what it inherited left out of its collections (unless ``TRIC_GC=0``)."""
    if enabled():
        gc.freeze()
