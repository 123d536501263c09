"""Progress bars (tqdm) for the long steps, quiet where nobody watches.

Bars show on a terminal only: never when stderr is not a TTY (logs, CI, SLURM) and never in a
Hydra multirun (parallel jobs would interleave their bars). :func:`set_enabled` is the run's
switch (``tric.runs.jobs.train`` / ``evaluate`` set it from their ``progress`` argument);
:func:`bar` hands out a tqdm bar or a silent stand-in with the same ``update`` / ``close`` /
``set_postfix_str``.
"""

from __future__ import annotations

import sys

_ENABLED = False


def watched() -> bool:
    """True on a terminal outside a Hydra multirun."""
    try:
        if not sys.stderr.isatty():
            return False
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        if HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
            return False
    except Exception:  # noqa: BLE001 - outside Hydra
        pass
    return True


def set_enabled(requested: bool) -> bool:
    """Turn the bars on when ``requested`` and :func:`watched`; returns the new state."""
    global _ENABLED
    _ENABLED = bool(requested) and watched()
    return _ENABLED


def enabled() -> bool:
    return _ENABLED


class _Silent:
    def update(self, n=1):
        pass

    def set_postfix_str(self, s="", refresh=True):
        pass

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def bar(total: int | None, desc: str, on: bool | None = None, leave: bool = False):
    """A tqdm bar of ``total`` steps (or a silent one when bars are off; ``on`` overrides)."""
    if not (_ENABLED if on is None else on):
        return _Silent()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, leave=leave, dynamic_ncols=True, file=sys.stderr)
