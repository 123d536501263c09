"""Where the package's data lives, from a checkout and from an installed wheel; the run directories' resolvers.

A wheel carries the Hydra configs as ``tric/conf`` and the URDF as ``tric/_urdf`` (see
``pyproject.toml``, ``[tool.hatch.build.targets.wheel.force-include]``); a source checkout has
them at the repository root (``conf/``, ``urdf/``). :func:`conf_dir` looks in the package
first, then in the checkout.
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent.parent  # tric/


def conf_dir() -> Path:
    """The directory of the Hydra configs (``config.yaml``, ``evaluate.yaml``, ``scene/``, ...).

    Raises
    ------
    FileNotFoundError
        When neither the installed copy nor a checkout's ``conf/`` exists (a broken install).
    """
    for cand in (_PACKAGE / "conf", _PACKAGE.parent / "conf"):
        if (cand / "config.yaml").is_file():
            return cand
    raise FileNotFoundError(f"tric's configs are missing: neither {_PACKAGE / 'conf'} nor {_PACKAGE.parent / 'conf'} "
                            "has config.yaml (reinstall the package)")


NAME_SKIP = ("experiment", "train.cache", "data.cache_dir", "hydra.launcher.n_jobs")
"""Overrides left out of run names: the sweep's experiment and where data are stored."""


def run_name(overrides, sep: str = "") -> str:
    """A short, file-name-safe name of a run from its Hydra overrides (TensorBoard shows it).

    ``["experiment=fig5_samples", "data.M=5", "model.K=0", "seed=1"]`` -> ``"M=5,K=0,seed=1"``:
    each key shortened to its last part, a path value to its file name, :data:`NAME_SKIP` and
    ``hydra.*`` left out, at most 120 characters. Registered as the OmegaConf resolver
    ``tric_name`` (``conf/config.yaml``'s run and sweep directories); ``sep`` is put in front
    of a non-empty name.

    Parameters
    ----------
    overrides : sequence of str
    sep : str

    Returns
    -------
    str
        ``""`` without overrides.
    """
    import re

    parts = []
    for item in overrides or ():
        key, eq, value = str(item).lstrip("+~").partition("=")
        if not eq or key in NAME_SKIP or key.startswith("hydra."):
            continue
        value = value.rstrip("/").rsplit("/", 1)[-1]
        parts.append(f"{key.rsplit('.', 1)[-1]}={value}")
    name = re.sub(r"[^A-Za-z0-9._=,+-]", "_", ",".join(parts))[:120]
    return f"{sep}{name}" if name else ""


_UNIQUE: dict = {}


def unique_dir(base: str) -> str:
    """Create ``base`` (or ``base_2``, ``base_3``, ...: the first that does not exist) and return it.

    ``os.mkdir`` is atomic: two processes asking for the same ``base`` in the same second get
    two directories. Within one process the same ``base`` always gives the same answer (Hydra
    resolves the interpolation more than once).
    """
    if base in _UNIQUE:
        return _UNIQUE[base]
    p = Path(base)
    p.parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10_000):
        cand = p if k == 1 else p.with_name(f"{p.name}_{k}")
        try:
            os.mkdir(cand)
        except FileExistsError:
            continue
        _UNIQUE[base] = str(cand)
        return str(cand)
    raise RuntimeError(f"{base}: no free run directory name")  # pragma: no cover


def register_resolvers() -> None:
    """Register ``${tric_name:overrides[,sep]}`` and ``${unique_dir:...}`` with OmegaConf (once; ``unique_dir``
    cached: one answer per config)."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("tric_name"):
        OmegaConf.register_new_resolver("tric_name", lambda ov, sep="": run_name(list(ov), str(sep)))
    if not OmegaConf.has_resolver("unique_dir"):
        OmegaConf.register_new_resolver("unique_dir", unique_dir, use_cache=True)
