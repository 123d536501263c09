"""The entry points' guard: one line and exit code 2 for bad input, no traceback, nothing lost.

``train.py`` and ``evaluate.py`` run as ``run_app(main)`` with ``main`` a Hydra app whose task
function is ``main_guard(fn, cfg)``:

* :func:`run_app` turns Hydra's own refusals (an override that does not parse, a key that is
  not in the config, an unknown config choice) into ``error: <one line>`` and exit code 2 (and first freezes
  the scripts' imports out of later garbage collections, :mod:`tric.core.collector`);
* :func:`main_guard` validates the composed config (:func:`tric.runs.schema.validate`) before any
  work, removes the temporary files of killed writes (:func:`tric.core.fileio.clean_stale_temps`),
  tunes the allocator (:func:`tric.core.allocator.tune`), runs the job (and, after a process's first job, freezes
  what it imported, :func:`tric.core.collector.freeze`) and turns every error into
  ``error: <one line>`` on stderr and exit code 2 (bad input: the project's errors name the file
  or key and the problem) or 1 (anything else: a bug, reported as ``internal error``). A failed
  run writes ``FAILED`` (the message) into its run directory; nothing written earlier is touched.

``TRIC_DEBUG=1`` in the environment shows the traceback instead.

The scripts end through :func:`exit_now` (the exit code as before; the threading module's exit hooks,
the join of non-daemon threads and the ``atexit`` handlers run, the output is flushed, then
``os._exit``): the interpreter's teardown, 0.7 s of a ``train.py`` run, is skipped.
``TRIC_FAST_EXIT=0`` turns that off.

Run directories never collide: ``hydra.run.dir`` and ``hydra.sweep.dir`` go through the
``unique_dir`` resolver (:func:`tric.core.paths.unique_dir`), which creates the directory exclusively and
appends ``_2``, ``_3``, ... when a run started in the same second has it already.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from tric.core.paths import register_resolvers  # the run directories' resolvers (${unique_dir:...})

DEBUG_ENV = "TRIC_DEBUG"
FAST_EXIT_ENV = "TRIC_FAST_EXIT"


def debug() -> bool:
    """Whether ``TRIC_DEBUG`` asks for tracebacks."""
    return os.environ.get(DEBUG_ENV, "").strip() not in ("", "0", "false", "no")


def fast_exit_enabled() -> bool:
    """Whether the scripts end through :func:`exit_now` (``TRIC_FAST_EXIT=0``: no, the interpreter's normal exit)."""
    return os.environ.get(FAST_EXIT_ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def exit_now(code=0):
    """End the process with ``code`` as ``sys.exit(code)`` would, skipping the interpreter's teardown.

    After a run, Python's finalisation (freeing every module and object; ``import torch`` alone
    costs 0.5 s of CPU there, a run of ``train.py`` about 0.7 s) does nothing the run needs. What
    does matter still happens, in the interpreter's order: the threading module's exit hooks
    (concurrent.futures and joblib's loky stop their workers; a sweep's pool would otherwise keep
    the process waiting for its idle workers) and the join of non-daemon threads, then the
    ``atexit`` handlers (``logging.shutdown`` flushes and closes the log files, ``weakref.finalize``
    removes temporary folders), and Python's and the C library's output buffers are flushed. Then
    :func:`os._exit`.
    ``code`` follows :class:`SystemExit`: None is 0, an int is itself, anything else is printed
    to stderr and gives 1.
    """
    import atexit
    import ctypes
    import threading

    if code is None:
        code = 0
    elif not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    # what the interpreter's exit runs first, in its order: the threading module's exit hooks (concurrent.futures and
    # joblib's loky stop their executors there) and the join of non-daemon threads, then the atexit handlers
    threading._shutdown()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed or broken stream has nothing left to flush
            pass
    try:
        ctypes.CDLL(None).fflush(None)  # C-level stdio (extension modules' printf)
    except (OSError, AttributeError):
        pass
    os._exit(code)


def one_line(exc: BaseException, limit: int = 600) -> str:
    """The exception's message on one line (whitespace collapsed, at most ``limit`` characters)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


register_resolvers()  # ${unique_dir:...} and ${tric_name:...} (tric.core.paths)


def input_errors() -> tuple:
    """The exception types that mean bad input (each names its file or key)."""
    from tric.runs.checkpoint import CheckpointError
    from tric.runs.dataset import DemonstrationError
    from tric.core.errors import RobotModelError
    from tric.core.limits import LimitError
    from tric.core.scenes import SceneError
    from tric.runs.schema import ConfigError
    from tric.methods.tric.fit import TrainingError

    return (ConfigError, SceneError, RobotModelError, CheckpointError, DemonstrationError, TrainingError, LimitError)


def _run_dir(out_dir=None) -> Path | None:
    if out_dir is not None:
        return Path(out_dir)
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except Exception:  # noqa: BLE001 - outside a Hydra app
        return None


def mark_failed(out: Path | None, message: str) -> None:
    """Write ``FAILED`` (the message) into the run directory ``out``, if there is one."""
    if out is None or not out.is_dir():
        return
    try:
        from tric.core.fileio import atomic_write

        atomic_write(out / "FAILED", lambda tmp: Path(tmp).write_text(message + "\n"))
    except OSError:
        pass


def clean_for(cfg, out: Path | None) -> None:
    """Remove temporary files of killed writes: in the data cache and the runs beside ``out``."""
    from tric.core.fileio import clean_stale_temps

    try:
        cache = cfg.get("data", {}).get("cache_dir") if hasattr(cfg, "get") else None
    except Exception:  # noqa: BLE001
        cache = None
    if cache:
        clean_stale_temps(cache)
    if out is not None:
        clean_stale_temps(out.parent.parent if len(out.parts) > 2 else out.parent, depth=3)


def main_guard(fn, cfg, app: str | None = None, out_dir=None):
    """Validate ``cfg``, run ``fn(cfg)``, and turn any error into one line and an exit code.

    Parameters
    ----------
    fn : callable
        :func:`tric.runs.jobs.train` or :func:`tric.runs.jobs.evaluate`.
    cfg : DictConfig
    app : str, optional
        ``"train"`` or ``"evaluate"`` (default: from ``fn``'s name) for :func:`tric.runs.schema.validate`.

    Returns
    -------
    What ``fn`` returns. Exits with code 2 on bad input, 1 on an internal error, 130 when
    interrupted; the run directory then holds ``FAILED``.
    """
    from tric.core.allocator import tune
    from tric.core.collector import freeze
    from tric.runs.schema import validate

    tune()  # freed large buffers kept for reuse: the same results with fewer page faults (tric.core.allocator)
    app = app or ("evaluate" if getattr(fn, "__name__", "") == "evaluate" else "train")
    out = _run_dir(out_dir)
    try:
        validate(cfg, app)
        clean_for(cfg, out)
        value = fn(cfg)
        freeze()  # the first job's imports out of a sweep's later collections (tric.core.collector)
        return value
    except KeyboardInterrupt:
        mark_failed(out, "interrupted")
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)
    except MemoryError:
        mark_failed(out, "out of memory")
        print("error: out of memory (the inputs are too large for this machine)", file=sys.stderr)
        sys.exit(2)
    except Exception as exc:  # noqa: BLE001 - every error ends as one line
        if debug():
            raise
        bad_input = isinstance(exc, input_errors())
        msg = one_line(exc) if bad_input else f"internal error: {type(exc).__name__}: {one_line(exc)}"
        mark_failed(out, msg)
        print(f"error: {msg}" + ("" if bad_input else f" (set {DEBUG_ENV}=1 for the traceback)"), file=sys.stderr)
        sys.exit(2 if bad_input else 1)


def run_app(main) -> None:
    """Call a ``@hydra.main`` function, turning Hydra's refusals into one line and exit code 2.

    The process then ends through :func:`exit_now` instead of returning: the same exit code,
    without the interpreter's teardown (``TRIC_FAST_EXIT=0``: it returns, as before).
    """
    if not fast_exit_enabled():
        return _run_app(main)
    try:
        _run_app(main)
    except SystemExit as exc:
        exit_now(exc.code)
    exit_now(0)


def _run_app(main) -> None:
    from tric.core.collector import freeze

    freeze()  # the scripts' imports out of later garbage collections, the collector on again (tric.core.collector)
    os.environ.setdefault("HYDRA_FULL_ERROR", "1")  # Hydra raises instead of printing its own report
    try:
        main()
    except SystemExit:
        raise
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)
    except Exception as exc:  # noqa: BLE001 - Hydra's errors: bad overrides, unknown keys or choices
        if debug():
            raise
        from hydra.errors import HydraException
        from omegaconf.errors import OmegaConfBaseException

        if isinstance(exc, (HydraException, OmegaConfBaseException, ValueError)):
            msg = _bad_override(exc) or one_line(exc)
            if isinstance(exc.__cause__, OmegaConfBaseException):
                msg += " (" + one_line(exc.__cause__).split(" full_key:")[0] + ")"
            print(f"error: {msg}", file=sys.stderr)
            sys.exit(2)
        print(f"error: internal error: {type(exc).__name__}: {one_line(exc)} (set {DEBUG_ENV}=1 for the traceback)",
              file=sys.stderr)
        sys.exit(1)


def _bad_override(exc) -> str | None:
    """For an override that does not parse: the message naming it (Hydra's names no override)."""
    from hydra.errors import OverrideParseException

    if not isinstance(exc, OverrideParseException):
        return None
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    for arg in sys.argv[1:]:
        if arg.startswith("-"):
            continue
        try:
            parser.parse_overrides([arg])
        except OverrideParseException as e:
            return f"override {arg!r} does not parse: {one_line(e).split(' See https')[0]}" + _quote_hint(arg)
    return None


def _quote_hint(arg: str) -> str:
    """A hint for a value holding ``=`` or ``,`` (a ``-m`` sweep's job directory, ``0_K=30,seed=0``)."""
    key, _, value = arg.partition("=")
    if value and value[0] not in "'\"" and any(c in value for c in "=,"):
        return f"; a value with '=' or ',' must be quoted for Hydra, e.g. {key}=\"'{value}'\""
    return ""
