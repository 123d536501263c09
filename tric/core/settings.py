"""Config dataclasses from Hydra/YAML mappings, refusing unknown keys with one clear message."""

from __future__ import annotations

from typing import Mapping


def checked_fields(cls, d: Mapping | None, what: str, tuples: tuple = ()) -> dict:
    """``d`` as keyword arguments for dataclass ``cls``.

    Parameters
    ----------
    cls : dataclass type
    d : mapping or None
    what : str
        The config group named in the error (``"controller"``, ``"teacher"``, ...).
    tuples : tuple of str
        Fields whose lists become tuples of floats.

    Raises
    ------
    ValueError
        For keys ``cls`` does not have, listing the known ones.
    """
    d = dict(d or {})
    known = set(cls.__dataclass_fields__)
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"unknown {what} setting(s) {sorted(unknown)}; known: {sorted(known)}")
    for k in tuples:
        if d.get(k) is not None:  # None: the field's own default meaning (e.g. the robot description's value)
            d[k] = number_tuple(d[k], f"{what}.{k}")
    return d


def number_tuple(v, where: str) -> tuple:
    """``v`` (a list or tuple of numbers) as a tuple of floats, or one ValueError naming ``where``."""
    if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__") \
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
        raise ValueError(f"{where}={v!r}: expected a list of numbers")
    return tuple(float(x) for x in v)
