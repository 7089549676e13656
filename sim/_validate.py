"""Validation of physical parameters at the boundary (value objects validate in __init__)."""

from __future__ import annotations

import numpy as np

from .errors import ParameterError

__all__ = ["as_param"]


def as_param(
    name: str,
    value,
    *,
    unit: str = "",
    positive: bool = True,
    allow_zero: bool = False,
    allow_inf: bool = False,
) -> float | np.ndarray:
    """Return ``value`` as a float (scalar) or float ndarray (a batch of parameter sets).

    Raises ``ParameterError`` naming ``name`` when the value is NaN, infinite (unless
    ``allow_inf``), or not strictly positive (``positive``; zero passes with ``allow_zero``).
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, f"a real number{_u(unit)}", value) from None
    except OverflowError:  # e.g. a 400-digit integer
        raise ParameterError(name, f"a finite number{_u(unit)}", value) from None
    if np.any(np.isnan(arr)):
        raise ParameterError(name, f"a real number{_u(unit)}, not NaN", value)
    if not allow_inf and np.any(np.isinf(arr)):
        raise ParameterError(name, f"a finite number{_u(unit)}", value)
    if positive:
        bad = arr < 0 if allow_zero else arr <= 0
        if np.any(bad):
            what = "non-negative" if allow_zero else "positive"
            shown = arr if arr.ndim == 0 else arr[bad][:3]
            raise ParameterError(name, f"a {what} number{_u(unit)}", shown.tolist())
    return float(arr) if arr.ndim == 0 else arr


def _u(unit: str) -> str:
    return f" in {unit}" if unit else ""
