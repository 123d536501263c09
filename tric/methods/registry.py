"""The method registry: each folder under ``tric/methods/`` registers its methods here.

    from tric.methods.registry import get, names
    get("tric").fit(ctx)                 # train (tric.methods.base.FitContext)
    get("teacher").build(robot, tcfg)    # an untrained method's controller
    names(trained=True)                  # ('dpl_howard', 'dpl_mse', 'tric', ...)

The built-in methods are found, not listed: every subpackage ``tric.methods.<folder>`` that has
a ``method`` module is imported on the first lookup, and that module calls :func:`register`.
Adding a method is therefore one folder (``tric/methods/<folder>/method.py`` registering a
:class:`tric.methods.base.Method`) plus one ``conf/model/<name>.yaml`` with ``name: <name>``.
Code outside the package (a test, a user's plug-in) can :func:`register` a method too.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from tric.methods.base import Method

_REGISTRY: dict[str, Method] = {}
_DISCOVERED = False


def register(method: Method, replace: bool = False) -> Method:
    """Add ``method`` under ``method.name``; a second registration of a name is refused unless ``replace``."""
    if not isinstance(method, Method):
        raise TypeError(f"register() takes a tric.methods.base.Method, got {type(method).__name__}")
    if not method.name or not isinstance(method.name, str):
        raise ValueError(f"a method needs a non-empty name, got {method.name!r}")
    if method.fit is not None and method.rebuild is None:
        raise ValueError(f"method {method.name!r}: a trained method needs rebuild (its controller from a checkpoint)")
    if method.fit is None and method.build is None:
        raise ValueError(f"method {method.name!r}: an untrained method needs build (its controller from its settings)")
    old = _REGISTRY.get(method.name)
    if old is not None and old is not method and not replace:
        raise ValueError(f"method {method.name!r} is registered already")
    _REGISTRY[method.name] = method
    return method


def unregister(name: str) -> None:
    """Remove ``name`` (a test's toy method); absent names are ignored."""
    _REGISTRY.pop(name, None)


def builtin_modules() -> list[str]:
    """``tric.methods.<folder>.method`` of every method folder of the package, sorted."""
    here = Path(__file__).resolve().parent
    return sorted(f"tric.methods.{m.name}.method" for m in pkgutil.iter_modules([str(here)])
                  if m.ispkg and (here / m.name / "method.py").is_file())


def _discover() -> None:
    global _DISCOVERED
    if _DISCOVERED:
        return
    _DISCOVERED = True
    for mod in builtin_modules():
        importlib.import_module(mod)


def get(name: str) -> Method:
    """The method registered as ``name``.

    Raises
    ------
    KeyError
        For an unknown name (the message lists the registered ones).
    """
    _discover()
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown method {name!r} (registered: {', '.join(names())})") from None


def names(trained: bool | None = None) -> tuple[str, ...]:
    """The registered names, sorted; ``trained=True``/``False``: only trained / untrained methods."""
    _discover()
    return tuple(sorted(n for n, m in _REGISTRY.items() if trained is None or m.trained == trained))
