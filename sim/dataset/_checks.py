"""Small validators shared by the schema, reader and importers of isolator-dataset/1.

Every check raises :class:`sim.errors.DatasetFormatError` naming the file, the field and
what was expected. ``file`` is the name *inside* the data set (``dataset.toml``, a run
file, ``static.csv``, ``modal.csv``); the reader prefixes the data-set directory.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from ..errors import DatasetFormatError
from ..limits import current_limits, override_hint

__all__: list[str] = []

TOML = "dataset.toml"


def number(file, field, value, *, unit="", positive=True, allow_zero=False) -> float:
    """A finite real number (TOML int or float, never bool or string) as float."""
    u = f" in {unit}" if unit else ""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DatasetFormatError(file, field, f"a number{u}", value)
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise DatasetFormatError(file, field, f"a finite number{u}", value)
    if positive and (v < 0 or (v == 0 and not allow_zero)):
        what = "non-negative" if allow_zero else "positive"
        raise DatasetFormatError(file, field, f"a {what} number{u}", value)
    return v


def plausible(file, field, v: float | None, *, lo: float | None = None,
              hi: float | None = None, unit: str = "") -> float | None:
    """``v`` unless it lies outside physical sense (``v <= lo`` or ``v >= hi``); then an
    error naming the override (``allow_unphysical``), unless that limit is set."""
    if v is None or current_limits().allow_unphysical:
        return v
    if (lo is not None and v <= lo) or (hi is not None and v >= hi):
        rng = " and ".join(([f"> {lo:g}"] if lo is not None else [])
                           + ([f"< {hi:g}"] if hi is not None else []))
        raise DatasetFormatError(file, field, f"a value of physical sense, {rng} {unit}"
                                 + override_hint("allow_unphysical"), v)
    return v


def opt_number(file, field, value, **kw) -> float | None:
    return None if value is None else number(file, field, value, **kw)


def text(file, field, value, *, nonempty=True) -> str:
    if not isinstance(value, str) or (nonempty and not value.strip()):
        raise DatasetFormatError(file, field, "a non-empty string" if nonempty else "a string",
                                 value)
    return value


def choice(file, field, value, choices: Iterable[str]) -> str:
    choices = tuple(choices)
    if value not in choices:
        raise DatasetFormatError(file, field, "one of " + ", ".join(f'"{c}"' for c in choices),
                                 value)
    return value


def table(file, field, value) -> dict:
    if not isinstance(value, dict):
        raise DatasetFormatError(file, field, "a table", value)
    return value


def required(file, d: dict, key: str, prefix: str):
    if key not in d:
        raise DatasetFormatError(file, prefix + key, "this required key")
    return d[key]


def finite_1d(file, field, arr) -> np.ndarray:
    """A 1-D float64 array with only finite samples (read-only copy)."""
    a = np.asarray(arr)
    if a.dtype.kind not in "iuf":
        raise DatasetFormatError(file, field, "real numeric samples", f"dtype {a.dtype}")
    a = np.array(a, dtype=float)
    if a.ndim != 1:
        raise DatasetFormatError(file, field, "a 1-D array of samples", f"shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DatasetFormatError(file, field, "finite samples (no NaN or infinite values)",
                                 f"{a[i]} at sample {i} ({int(bad.sum())} non-finite)")
    a.setflags(write=False)
    return a


def frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
