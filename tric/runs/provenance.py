"""Which source files a cached result depends on, derived from the imports (cache keys that cannot go stale).

A cache key that lists its source files by hand goes stale as soon as the computation imports a
module the list forgot (the data set's Eq. (14) weights come from ``losses.py``, which the
hand-written list left out). :func:`source_closure` reads the ``import`` statements of the
package's modules (module-level and local ones, with :mod:`ast`; nothing is imported) and
follows every ``tric.*`` import from the given roots, so a module the computation can reach is
always part of the key, and a module it cannot reach (a plot, the report) never is.
"""

from __future__ import annotations

import ast
import hashlib
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent.parent
"""The installed ``tric`` package (its ``*.py`` files are what the keys hash)."""

DATASET_ROOTS = ("tric.runs.dataset", "tric.runs.training_data:data_spec", "tric.methods.teacher.method",
                 "tric.methods.teacher.controller", "tric.core.world", "tric.core.scenes", "tric.core.robot")
"""The modules whose code builds a data set (teacher rollouts, features, noisy samples, Eq. (14) weights);
``tric.runs.training_data`` (which also imports the run's settings) by its own file only."""


def _method_modules() -> tuple[str, ...]:
    from tric.methods.registry import builtin_modules  # the registry imports them by name, not by an import statement

    return tuple(builtin_modules())


FIT_ROOTS = DATASET_ROOTS + ("tric.runs.fitting:fit_method", "tric.methods.registry", *_method_modules(),
                             "tric.methods.tric.fit", "tric.runs.selection", "tric.methods.tric.controller",
                             "tric.methods.dpl.policy", "tric.methods.dpl.controller", "tric.runs.checkpoint")
"""The modules whose code trains and selects a fit: every registered method folder's ``method`` module
and what it imports (``tric.runs.fitting`` itself by its own file only: it also reads the run's settings)."""


def _module_file(name: str, root: Path) -> Path | None:
    rel = name.split(".")[1:]
    if not rel:
        return root / "__init__.py"
    for cand in (root.joinpath(*rel).with_suffix(".py"), root.joinpath(*rel, "__init__.py")):
        if cand.is_file():
            return cand
    return None


PACKAGE = __name__.split(".")[0]
"""The package's import name (``tric``)."""


def _in_package(module: str) -> bool:
    return module.split(".")[0] == PACKAGE


def _imports(path: Path) -> set[str]:
    """The ``tric.*`` modules that ``path`` imports anywhere in its body."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if _in_package(a.name))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if _in_package(node.module):
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)  # from tric.core import physics
    parents = set()
    for name in out:  # importing tric.core.geometry.sdf runs tric/__init__, tric/core/__init__, ...
        parts = name.split(".")
        parents.update(".".join(parts[:i]) for i in range(1, len(parts)))
    out |= parents
    return out


def source_closure(roots, package_dir: Path | None = None) -> list[Path]:
    """Every package file reachable through ``tric.*`` imports from ``roots``, sorted.

    Parameters
    ----------
    roots : sequence of str
        Module names (``"tric.runs.dataset"``). ``"tric.runs.fitting:fit_method"`` adds that module's own
        file without following its imports (a module that also imports the run's settings and the evaluator).
    package_dir : Path, optional
        Where the package's files are (default: this package).
    """
    root = Path(package_dir) if package_dir is not None else PACKAGE_DIR
    leaves = {r.partition(":")[0] for r in roots if ":" in r}  # their own file, their imports not followed
    files, visited = set(), set()
    todo = [r.partition(":")[0] for r in roots]
    for name in todo:
        if _module_file(name, root) is None:
            raise ValueError(f"{name}: no such module under {root}")
    while todo:
        name = todo.pop()
        if name in visited:
            continue
        visited.add(name)
        f = _module_file(name, root)
        if f is None:
            continue  # not a module of the package (e.g. ``from tric import __version__``)
        files.add(f)
        if name not in leaves:
            todo.extend(_imports(f) - visited)
    return sorted(files)


def source_hash(roots, package_dir: Path | None = None) -> str:
    """sha256 (16 hex digits) over the names and bytes of :func:`source_closure` ``(roots)``."""
    root = Path(package_dir) if package_dir is not None else PACKAGE_DIR
    h = hashlib.sha256()
    for f in source_closure(roots, root):
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]
