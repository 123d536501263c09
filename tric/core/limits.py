"""Bounds on what tric reads from files, checked before parsing or decompressing.

A file from a stranger must not run for minutes or take the machine's memory. Each limit has a
default that fits the shipped data many times over and is settable by an environment variable
(a plain number, in the unit of its name):

======================================  =========  =============================================
variable                                default    bounds
======================================  =========  =============================================
``TRIC_MAX_SCENE_FILE_MB``              8          size of a scene file (``eval.scenes_file``, ``scene=file``)
``TRIC_MAX_YAML_NODES``                 1000000    YAML nodes in a scene file or a demonstration file's scenes
``TRIC_MAX_SCENES``                     10000      scenes in a scene file / demonstrations in a ``.npz``
``TRIC_MAX_OBSTACLES``                  256        obstacles in one scene
``TRIC_MAX_URDF_MB``                    16         size of a URDF
``TRIC_MAX_CHECKPOINT_MB``              512        size of a checkpoint file (and of its members, uncompressed)
``TRIC_MAX_NPZ_MB``                     1024       a demonstrations ``.npz``: file size and each member uncompressed
``TRIC_MAX_STEPS``                      100000     time steps of one demonstration
``TRIC_MAX_COORDINATE_M``               100        absolute position coordinate of a scene object (m)
``TRIC_MAX_SIZE_M``                     10         size (radius, edge, length) of a scene object (m)
======================================  =========  =============================================

YAML aliases (``*name``) are refused outright in scene data: they are how a 1 MB file expands
into 100,000 obstacles ("billion laughs"); the event stream is read and counted before any
node is built (:func:`safe_yaml_load`).
"""

from __future__ import annotations

import os

DEFAULTS = {
    "TRIC_MAX_SCENE_FILE_MB": 8,
    "TRIC_MAX_YAML_NODES": 1_000_000,
    "TRIC_MAX_SCENES": 10_000,
    "TRIC_MAX_OBSTACLES": 256,
    "TRIC_MAX_URDF_MB": 16,
    "TRIC_MAX_CHECKPOINT_MB": 512,
    "TRIC_MAX_NPZ_MB": 1024,
    "TRIC_MAX_STEPS": 100_000,
    "TRIC_MAX_COORDINATE_M": 100.0,
    "TRIC_MAX_SIZE_M": 10.0,
}


class LimitError(ValueError):
    """Raised when an environment variable holds an unusable limit."""


def limit(name: str) -> float:
    """The limit ``name`` (one of :data:`DEFAULTS`), from the environment or its default."""
    raw = os.environ.get(name)
    if raw is None or raw.strip() == "":
        return DEFAULTS[name]
    try:
        value = float(raw)
    except ValueError:
        raise LimitError(f"environment {name}={raw!r}: expected a positive number") from None
    if not value > 0 or value != value or value == float("inf"):
        raise LimitError(f"environment {name}={raw!r}: expected a positive finite number")
    return int(value) if isinstance(DEFAULTS[name], int) and value == int(value) else value


def max_bytes(name: str) -> int:
    """A ``*_MB`` limit in bytes."""
    return int(limit(name) * 1024 * 1024)


def check_file_size(path, name: str, fail) -> None:
    """Call ``fail(problem)`` when the file at ``path`` is larger than the ``name`` limit (bytes, MB)."""
    size = os.stat(path).st_size
    cap = max_bytes(name)
    if size > cap:
        fail(f"file is {size / 2**20:.1f} MB, above the limit of {cap / 2**20:g} MB (set {name} to allow more)")


def safe_yaml_load(text: str, fail):
    """``yaml.safe_load`` that refuses aliases and more than ``TRIC_MAX_YAML_NODES`` nodes.

    The events are streamed and counted first, so nothing is expanded or built for a refused
    document. ``fail(problem)`` is called (and must raise) on a refusal; ``yaml.YAMLError``
    propagates for malformed text.
    """
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    cap = limit("TRIC_MAX_YAML_NODES")
    n = 0
    for event in yaml.parse(text, Loader=loader):
        if isinstance(event, yaml.AliasEvent):
            mark = getattr(event, "start_mark", None)
            where = f" (line {mark.line + 1})" if mark is not None else ""
            fail(f"YAML alias '*{event.anchor}'{where}: aliases are not accepted in scene data (write the values out)")
        if isinstance(event, (yaml.ScalarEvent, yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            n += 1
            if n > cap:
                fail(f"more than {cap} YAML nodes (set TRIC_MAX_YAML_NODES to allow more)")
    return yaml.load(text, Loader=loader)
