"""Small validators of virtual-rig plans (errors name the plan file and the field)."""

from __future__ import annotations

import math

from ..errors import DatasetFormatError

__all__: list[str] = []


def _err(file, field_, expected, got=None):
    return DatasetFormatError(file, field_, expected, got)


def _num(file, where, v, *, unit="", allow_zero=False, positive=True):
    u = f" in {unit}" if unit else ""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _err(file, where, f"a finite number{u}", v)
    try:
        v = float(v)
    except OverflowError:  # an integer beyond float range
        v = math.inf
    if not math.isfinite(v):
        raise _err(file, where, f"a finite number{u}", v)
    if positive and (v < 0 or (v == 0 and not allow_zero)):
        raise _err(file, where, f"a {'non-negative' if allow_zero else 'positive'} "
                   f"number{u}", v)
    return v


def _int(file, where, v, lo):
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise _err(file, where, f"an integer >= {lo}", v)
    return int(v)


def _table(file, where, v):
    if not isinstance(v, dict):
        raise _err(file, where, "a table", v)
    return v


def _only(file, prefix, d, allowed):
    for k in d:
        if k not in allowed:
            raise _err(file, prefix + k, "one of the keys " + ", ".join(allowed), k)


def _need(file, prefix, d, key):
    if key not in d:
        raise _err(file, prefix + key, "this required key")
    return d[key]


def _refile(e: DatasetFormatError, file: str, prefix: str = "") -> DatasetFormatError:
    """A schema error (file dataset.toml) re-addressed to the plan file."""
    fld = e.field if e.field is None else prefix + e.field
    return DatasetFormatError(file, fld, e.expected, e.got)


