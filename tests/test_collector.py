"""tric.core.collector: the collector paused through an entry point's imports, the objects alive frozen after the
scripts' imports, after the first job's setup and after the first job, not for a later job (a sweep's later job
collecting its own cycles as usual), a forked child freezing what it inherited; nothing at all in a process whose
entry point did not pause, or with TRIC_GC=0."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# run in a fresh interpreter: pause() and freeze() change the whole process's collector
PROBE = r"""
import gc, json, sys, weakref
from tric.core import collector

class Node:
    pass

def cycle():
    a, b = Node(), Node()
    a.other, b.other = b, a
    return weakref.ref(a)

out = {"paused": collector.pause(), "enabled_after_pause": gc.isenabled()}
kept = cycle()  # garbage before the first freeze (the imports'): frozen, never collected
out["froze"] = collector.freeze()  # after the imports
out["enabled_after_freeze"] = gc.isenabled()
out["frozen"] = gc.get_freeze_count()
gc.collect()
out["first_cycle_kept"] = kept() is not None
job = cycle()  # the first job's config: frozen with its setup
out["froze_setup"] = collector.freeze()
out["frozen_setup"] = gc.get_freeze_count()
gc.collect()
out["job_cycle_kept"] = job() is not None
imported = cycle()  # what the first job imports on the way (its optimiser's modules): frozen after it
out["froze_job"] = collector.freeze()  # after the first job
out["frozen_job"] = gc.get_freeze_count()
gc.collect()
out["imported_kept"] = imported() is not None
later = cycle()  # a later job's config: collected as usual
out["froze_again"] = collector.freeze()
out["frozen_after_fourth"] = gc.get_freeze_count()
gc.collect()
out["later_cycle_freed"] = later() is None
print(json.dumps(out))
"""


def _probe(env_extra=None, pre=""):
    env = {k: v for k, v in os.environ.items() if k != "TRIC_GC"}
    env.update(env_extra or {})
    out = subprocess.run([sys.executable, "-c", pre + PROBE], capture_output=True, text=True, env=env, cwd=ROOT,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_pause_then_freeze():
    r = _probe()
    assert r["paused"] and not r["enabled_after_pause"]
    assert r["froze"] and r["enabled_after_freeze"] and r["frozen"] > 0
    assert r["first_cycle_kept"]  # frozen: later collections skip it
    assert r["froze_setup"] and r["frozen_setup"] > r["frozen"] and r["job_cycle_kept"]
    assert r["froze_job"] and r["frozen_job"] > r["frozen_setup"] and r["imported_kept"]
    assert not r["froze_again"] and r["frozen_after_fourth"] == r["frozen_job"]  # three times per process
    assert r["later_cycle_freed"]  # what a later job makes is collected as usual


def test_off_with_the_environment_switch():
    r = _probe({"TRIC_GC": "0"})
    assert not r["paused"] and r["enabled_after_pause"]
    assert not r["froze"] and not r["froze_setup"] and not r["froze_again"] and r["frozen"] == 0
    assert not r["first_cycle_kept"]  # collected as usual


def test_a_collector_turned_off_already_stays_off():
    """A process that turned the collector off itself: pause() does nothing and freeze() neither freezes nor turns
    it on."""
    r = _probe(pre="import gc; gc.disable()\n")
    assert not r["paused"] and not r["froze"] and not r["enabled_after_freeze"] and r["frozen"] == 0


def test_nothing_without_pause():
    """A library user's process (and this test process): freeze() leaves the collector alone."""
    import gc

    from tric.core import collector

    before = gc.get_freeze_count()
    assert not collector.freeze()
    assert gc.get_freeze_count() == before and gc.isenabled()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Background forks on Linux only")
def test_forked_child_freezes_what_it_inherited(monkeypatch):
    import gc

    from tric.runs.background import Background

    monkeypatch.delenv("TRIC_FORK", raising=False)
    monkeypatch.delenv("TRIC_GC", raising=False)
    job = Background(gc.get_freeze_count, "a freeze count")
    assert job.forked
    assert job.result() > gc.get_freeze_count()
    monkeypatch.setenv("TRIC_GC", "0")
    assert Background(gc.get_freeze_count, "a freeze count").result() == gc.get_freeze_count()


@pytest.mark.parametrize("script", ["train.py", "evaluate.py"])
def test_entry_points_pause_before_their_imports(script):
    """The scripts' first statement after the docstring is the import of pause, their second its call: every
    other import (hydra, torch through tric.runs) comes after it."""
    body = ast.parse((ROOT / script).read_text()).body
    assert isinstance(body[0], ast.Expr)  # the docstring
    first, second = body[1], body[2]
    assert isinstance(first, ast.ImportFrom) and first.module == "tric.core.collector"
    assert [a.name for a in first.names] == ["pause"]
    assert isinstance(second, ast.Expr) and isinstance(second.value, ast.Call) and second.value.func.id == "pause"


def test_the_collector_is_back_on_when_the_app_starts():
    """run_app freezes the scripts' imports and turns the collector on before Hydra runs anything: a sweep that
    launches its jobs in worker processes never calls setup in its own process, which must collect as usual."""
    code = ("from tric.core.collector import pause; pause(); import gc; from tric.runs.guard import _run_app; "
            "_run_app(lambda: print(gc.isenabled(), gc.get_freeze_count() > 0))")
    env = {k: v for k, v in os.environ.items() if k != "TRIC_GC"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    assert out.stdout.split() == ["True", "True"], out
