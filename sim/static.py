"""Static stiffness of an isolator: polynomial fits Xi_{a,b} (paper §3, Eq. 3-4).

A static load-deflection test applies known loads ``f_s`` (N, positive in tension) and
records the deflection ``x_s`` (m) after a fixed settling time, in load order: compression
loading, unloading, tension loading, unloading (§3, Figs. 3-5). The paper fits

.. math::  \\Xi_{a,b}(x_s) = \\sum_{j=a}^{b} k_j x_s^j                         (3)

by least squares, with a in {0, 1} (a = 0 adds the unphysical offset k_0 that absorbs the
hysteresis "bowing") and judges them by a *redefined* coefficient of determination measured
from the line through the origin Xi_{1,1} instead of from the mean:

.. math::  R^2_{a,b} = (S_{1,1} - S_{a,b}) / S_{1,1},\\quad
           S_{a,b} = \\sum_i (f_{si} - \\Xi_{a,b}(x_{si}))^2                   (4a, b)

so R^2_{1,1} = 0 by construction, and R^2 is non-decreasing along nested models.

Coefficients are SI: k_j in N/m^j (k_0 in N, k_1 in N/m, k_2 in N/m^2, ...). Table 1 of the
paper prints k_1 in kN/m and k_2, k_3 in MN/m^2, MN/m^3.

Because the loop is open (hysteresis), the load history is kept: :func:`split_branches`
cuts the record into loading/unloading branches in load order and :func:`hysteresis_area`
returns the work enclosed by the loop (J).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

__all__ = [
    "StaticFit",
    "Branch",
    "fit_static",
    "r_squared",
    "fit_table",
    "split_branches",
    "hysteresis_area",
    "TABLE1_MODELS",
]

#: The models of Table 1 in the paper's row order (a, b): Xi_11, Xi_01, Xi_12, Xi_02, ...
TABLE1_MODELS: tuple[tuple[int, int], ...] = ((1, 1), (0, 1), (1, 2), (0, 2), (1, 3), (0, 3))

_B_MAX = 5


@dataclass(frozen=True, eq=False)
class StaticFit:
    """A least-squares static stiffness polynomial Xi_{a,b} (Eq. 3).

    Attributes:
        a: lowest power, 0 (with offset k_0) or 1 (through the origin).
        b: highest power, 1 <= b <= 5.
        coefficients: k_a, ..., k_b, shape (b - a + 1,), SI units N/m^j.
        standard_errors: their least-squares standard errors, shape (b - a + 1,), from
            s^2 (X^T X)^-1 with s^2 = S_ab / (n - p); NaN when n == p.
        residual_sum: S_{a,b} of Eq. 4b (N^2).
        n: number of data points.
    """

    a: int
    b: int
    coefficients: np.ndarray
    standard_errors: np.ndarray
    residual_sum: float
    n: int

    def k(self, j: int) -> float:
        """Coefficient k_j (N/m^j); 0.0 for powers outside a..b."""
        if not isinstance(j, int | np.integer) or j < 0:
            raise ParameterError("j", "a non-negative integer power", j)
        if j < self.a or j > self.b:
            return 0.0
        return float(self.coefficients[j - self.a])

    @property
    def powers(self) -> tuple[int, ...]:
        return tuple(range(self.a, self.b + 1))

    def predict(self, x) -> np.ndarray | float:
        """Xi_{a,b}(x): the static force (N) at deflection ``x`` (m), any shape."""
        x = np.asarray(x, dtype=float)
        out = np.zeros_like(x)
        for c in self.coefficients[::-1]:  # Horner on k_b .. k_a
            out = out * x + c
        out = out * x**self.a
        return float(out) if out.ndim == 0 else out

    def slope(self, x=0.0) -> np.ndarray | float:
        """Tangent stiffness dXi/dx (N/m) at ``x`` (m); at x = 0 it is k_1."""
        x = np.asarray(x, dtype=float)
        out = np.zeros_like(x)
        for j, c in zip(self.powers, self.coefficients, strict=True):
            if j >= 1:
                out = out + j * c * x ** (j - 1)
        return float(out) if out.ndim == 0 else out


@dataclass(frozen=True, eq=False)
class Branch:
    """One monotone segment of a static test in load order.

    Attributes:
        kind: "compression-loading", "compression-unloading", "tension-loading" or
            "tension-unloading" (positive force is tension).
        start, stop: the branch is rows ``start .. stop`` inclusive; adjacent branches
            share their end row.
        x: deflections (m), f: forces (N) of those rows.
    """

    kind: str
    start: int
    stop: int
    x: np.ndarray
    f: np.ndarray


def _xy(x, f, xname="x_m", fname="f_n", min_n=2):
    x = np.asarray(x, dtype=float)
    f = np.asarray(f, dtype=float)
    if x.ndim != 1:
        raise ParameterError(xname, "a 1-D array of deflections in m", x.shape)
    if f.shape != x.shape:
        raise ParameterError(fname, f"a 1-D array of forces in N of the same length as "
                             f"{xname} ({x.size})", f.shape)
    for name, v in ((xname, x), (fname, f)):
        if not np.all(np.isfinite(v)):
            raise ParameterError(name, "finite values (no NaN or inf)")
    if x.size < min_n:
        raise ParameterError(xname, f"at least {min_n} data points", x.size)
    return x, f


def _check_ab(a, b):
    if isinstance(a, bool) or not isinstance(a, int | np.integer) or a not in (0, 1):
        raise ParameterError("a", "0 (with constant term k_0) or 1 (through the origin)", a)
    if (isinstance(b, bool) or not isinstance(b, int | np.integer)
            or not 1 <= b <= _B_MAX):
        raise ParameterError("b", f"an integer 1 <= b <= {_B_MAX}", b)
    return int(a), int(b)


def fit_static(x_m, f_n, a: int, b: int) -> StaticFit:
    """Least-squares fit of Xi_{a,b}(x) = sum_{j=a}^{b} k_j x^j to static data (Eq. 3).

    Args:
        x_m: deflections x_s (m), shape (n,).
        f_n: static forces f_s (N, positive in tension), shape (n,).
        a: 0 (model with constant k_0) or 1 (through the origin).
        b: highest power, 1 <= b <= 5.

    Returns:
        StaticFit with k_a..k_b (N/m^j), their standard errors and S_{a,b} (N^2).

    The columns x^j are scaled by max|x|^j before the solve (SVD ``lstsq``), so that
    millimetre deflections and fifth powers do not ruin the conditioning.
    """
    a, b = _check_ab(a, b)
    p = b - a + 1
    x, f = _xy(x_m, f_n, min_n=p)
    scale = float(np.max(np.abs(x)))
    if scale == 0.0:
        raise ParameterError("x_m", "deflections that are not all zero")
    powers = np.arange(a, b + 1)
    X = (x[:, None] / scale) ** powers[None, :]
    if np.linalg.matrix_rank(X) < p:
        raise ParameterError("x_m", f"at least {p} distinct deflections for Xi_{a},{b}")
    beta, *_ = np.linalg.lstsq(X, f, rcond=None)
    resid = f - X @ beta
    S = float(resid @ resid)
    dof = x.size - p
    if dof > 0:
        cov = S / dof * np.linalg.inv(X.T @ X)
        se = np.sqrt(np.diag(cov))
    else:
        se = np.full(p, np.nan)
    unscale = scale ** powers.astype(float)
    coef, se = beta / unscale, se / unscale
    coef.setflags(write=False)
    se.setflags(write=False)
    return StaticFit(a=a, b=b, coefficients=coef, standard_errors=se, residual_sum=S,
                     n=int(x.size))


def _residual_sum(fit: StaticFit, x, f) -> float:
    r = f - fit.predict(x)
    return float(r @ r)


def r_squared(fit: StaticFit, x_m, f_n) -> float:
    """The paper's redefined coefficient of determination R^2_{a,b} (Eq. 4a), in [.., 1].

    R^2 = (S_11 - S_ab) / S_11, where S_11 is the residual sum of the line through the
    origin Xi_{1,1} fitted to the same data and S_ab that of ``fit`` evaluated on
    ``(x_m, f_n)``. It is 0 for Xi_{1,1} itself and 1 for a perfect fit. It is a fraction,
    not a percentage (Table 1 prints percent).
    """
    if not isinstance(fit, StaticFit):
        raise ParameterError("fit", "a StaticFit from fit_static", type(fit).__name__)
    x, f = _xy(x_m, f_n)
    S11 = _residual_sum(fit_static(x, f, 1, 1), x, f)  # same arithmetic as S_ab below
    if S11 == 0.0:
        raise ParameterError("f_n", "data not exactly on a line through the origin "
                             "(S_11 = 0 makes R^2 of Eq. 4a undefined)")
    return (S11 - _residual_sum(fit, x, f)) / S11


def fit_table(x_m, f_n, b_max: int = 3) -> dict[tuple[int, int], tuple[StaticFit, float]]:
    """All models of Table 1: {(a, b): (fit, R^2_{a,b})} for b = 1..b_max, a = 1 then 0.

    The dict is ordered as Table 1 lays out its rows: Xi_11, Xi_01, Xi_12, Xi_02, Xi_13,
    Xi_03, ... R^2 is a fraction (Eq. 4a).
    """
    if (isinstance(b_max, bool) or not isinstance(b_max, int | np.integer)
            or not 1 <= b_max <= _B_MAX):
        raise ParameterError("b_max", f"an integer 1 <= b_max <= {_B_MAX}", b_max)
    x, f = _xy(x_m, f_n)
    out: dict[tuple[int, int], tuple[StaticFit, float]] = {}
    for b in range(1, int(b_max) + 1):
        for a in (1, 0):
            fit = fit_static(x, f, a, b)
            out[(a, b)] = (fit, r_squared(fit, x, f))
    return out


def split_branches(x_m, f_n) -> list[Branch]:
    """Cut a static test (rows in load order) into monotone loading/unloading branches.

    A step between rows i and i+1 is *loading* when |f| grows and *unloading* when it
    shrinks; its side (compression f < 0, tension f > 0) is that of its end with the larger
    |f|. Consecutive steps of the same kind form one branch; steps at constant load (creep
    readings) join the branch they follow. The §3 history gives four branches:
    compression-loading, compression-unloading, tension-loading, tension-unloading; longer
    histories (repeated cycles) give more, always in load order.

    Args:
        x_m: deflections (m), shape (n,), in load order.
        f_n: forces (N, tension positive), shape (n,).

    Returns:
        list of :class:`Branch`, in load order.
    """
    x, f = _xy(x_m, f_n)
    kinds: list[str | None] = []
    for i in range(x.size - 1):
        f0, f1 = f[i], f[i + 1]
        if f1 == f0:
            kinds.append(None)
            continue
        big = f1 if abs(f1) >= abs(f0) else f0
        side = "tension" if big > 0 else "compression"
        kinds.append(f"{side}-{'loading' if abs(f1) > abs(f0) else 'unloading'}")
    # constant-load steps join the preceding branch (or the following one at the start)
    last = next((k for k in kinds if k is not None), None)
    if last is None:
        raise ParameterError("f_n", "a load history with at least one change of load")
    filled = []
    for k in kinds:
        last = k if k is not None else last
        filled.append(last)
    first = next(k for k in kinds if k is not None)
    for i, k in enumerate(kinds):
        if k is not None:
            break
        filled[i] = first
    branches: list[Branch] = []
    start = 0
    for i in range(1, len(filled) + 1):
        if i == len(filled) or filled[i] != filled[start]:
            stop = i  # rows start..i inclusive (step i-1 ends at row i)
            branches.append(Branch(kind=filled[start], start=start, stop=stop,
                                   x=x[start:stop + 1].copy(), f=f[start:stop + 1].copy()))
            start = i
    return branches


def hysteresis_area(x_m, f_n) -> float:
    """Work enclosed by the load-deflection loop, the closed integral of f dx (J).

    The record (rows in load order) is closed by the chord from the last row back to the
    first and integrated with the trapezoidal (shoelace) rule, which is exact for the
    polygon through the data points. For a passive isolator traversed in load order
    (loading branch above the unloading branch in tension, below it in compression) the
    result is positive: the energy dissipated per cycle. A negative value means the loop
    runs the other way (e.g. x and f sign conventions disagree); a figure-eight loop
    returns the difference of its lobes.

    Args:
        x_m: deflections (m), shape (n,), in load order, n >= 3.
        f_n: forces (N), shape (n,).
    """
    x, f = _xy(x_m, f_n, min_n=3)
    xc = np.append(x, x[0])
    fc = np.append(f, f[0])
    # closed integral of f dx with the trapezoidal rule on each segment
    return float(np.sum(0.5 * (fc[1:] + fc[:-1]) * np.diff(xc)))
