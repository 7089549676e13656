"""Exact dynamic stiffness of a uniform Euler-Bernoulli beam segment (paper Eq. 1a, 2a).

The segment of length ``l`` (m), bending stiffness ``EI`` (N m^2, complex for hysteretic
damping) and mass per length ``rhoA`` (kg/m) vibrating harmonically at ``omega`` (rad/s)
satisfies EI phi'''' - omega^2 rhoA phi = 0 exactly. Its end forces and moments are linear
in the end displacements and slopes q = (w1, theta1, w2, theta2) (theta = dw/dy):
F = D(omega) q with the transcendental (Kolousek) matrix

    D = EI / delta * [[ l^-3 f11,  l^-2 f12,  l^-3 f13,  l^-2 f14],
                      [ .       ,  l^-1 f22, -l^-2 f14,  l^-1 f24],
                      [ .       ,  .       ,  l^-3 f11, -l^-2 f12],
                      [ sym     ,  .       ,  .       ,  l^-1 f22]]

with lambda = k l, k^4 = omega^2 rhoA / EI, s, c = sin, cos(lambda), S, C = sinh, cosh,
delta = 1 - c C and f11 = lambda^3 (s C + c S), f12 = lambda^2 s S, f13 = -lambda^3 (s + S),
f14 = lambda^2 (C - c), f22 = lambda (s C - c S), f24 = lambda (S - s). At omega = 0 it is
the static Hermite stiffness EI/l^3 [[12, 6l, -12, 6l], ...].

Numerics: every entry is a ratio of entire functions of x = lambda^4 = omega^2 rhoA l^4/EI.
For |x| < 1 both numerator and delta are evaluated as power series in x (no cancellation,
exact static limit); otherwise the trigonometric form divided by cosh(lambda) is used
(no overflow for any lambda). The Wittrick-Williams member count J0 (number of clamped-
clamped natural frequencies of the segment below omega) is returned alongside.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

__all__ = ["segment_terms", "segment_j0", "SERIES_X"]

#: below |x| = |lambda|^4 < SERIES_X the power series in x are used
SERIES_X = 1.0
_NTERMS = 9  # terms in x: the neglected term is < 1/(4*9)! ~ 3e-42 of the leading one


def _series_coefficients() -> dict[str, np.ndarray]:
    """Coefficients (in powers of x = lambda^4) of delta/x and of f_ij/x, exact rationals."""
    deg = 4 * _NTERMS + 8
    fact = [math.factorial(n) for n in range(deg + 1)]
    sin = [Fraction(0)] * (deg + 1)
    cos = [Fraction(0)] * (deg + 1)
    sinh = [Fraction(0)] * (deg + 1)
    cosh = [Fraction(0)] * (deg + 1)
    for n in range(deg + 1):
        if n % 2:
            sinh[n] = Fraction(1, fact[n])
            sin[n] = Fraction((-1) ** ((n - 1) // 2), fact[n])
        else:
            cosh[n] = Fraction(1, fact[n])
            cos[n] = Fraction((-1) ** (n // 2), fact[n])

    def mul(p, q):
        r = [Fraction(0)] * (deg + 1)
        for i, pi in enumerate(p):
            if pi:
                for j in range(deg + 1 - i):
                    if q[j]:
                        r[i + j] += pi * q[j]
        return r

    def add(p, q, sq=1):
        return [a + sq * b for a, b in zip(p, q, strict=True)]

    one = [Fraction(1)] + [Fraction(0)] * deg
    sC, cS, cC, sS = mul(sin, cosh), mul(cos, sinh), mul(cos, cosh), mul(sin, sinh)
    # (series in lambda, power of lambda multiplying it in f_ij, overall sign)
    table = {
        "delta": (add(one, cC, -1), 0),
        "f11": (add(sC, cS), 3),
        "f12": (sS, 2),
        "f13": (add(sin, sinh), 3),  # sign applied below
        "f14": (add(cosh, cos, -1), 2),
        "f22": (add(sC, cS, -1), 1),
        "f24": (add(sinh, sin, -1), 1),
    }
    out = {}
    for name, (ser, p) in table.items():
        # lambda^p * ser(lambda) = x * sum_k a_k x^k  (only powers 4k + 4 survive)
        coeffs = []
        for k in range(_NTERMS):
            n = 4 * k + 4 - p
            coeffs.append(float(ser[n]) if 0 <= n <= deg else 0.0)
        for n in range(deg + 1):  # the lacunary structure is exact: check it once
            if ser[n] and (n + p) % 4:
                raise RuntimeError(f"series of {name} is not lacunary at degree {n}")
        c = np.array(coeffs)
        out[name] = -c if name == "f13" else c
    return out


_COEF = _series_coefficients()


def _poly(c: np.ndarray, x):
    """Horner evaluation of sum_k c[k] x^k (x real or complex ndarray)."""
    r = np.full_like(x, c[-1])
    for ck in c[-2::-1]:
        r = r * x + ck
    return r


def segment_terms(x):
    """Dimensionless dynamic-stiffness terms of a segment, as functions of x = lambda^4.

    Args:
        x: ndarray, omega^2 rhoA l^4 / EI (real >= 0 undamped; complex with EI complex).

    Returns:
        (f, dhat): ``f`` a dict with keys ``f11, f12, f13, f14, f22, f24`` holding the
        matrix terms *already divided by delta* (same shape as ``x``), and ``dhat`` =
        delta / (x cosh(lambda)) -- a pole-free factor that is positive near x = 0 and
        changes sign exactly where delta does (used to remove the segment's poles from
        det D). Multiply fij by EI / l^p as in the module docstring.
    """
    x = np.asarray(x)
    cplx = np.iscomplexobj(x)
    x = x.astype(complex if cplx else float)
    small = np.abs(x) < SERIES_X
    lam = x ** 0.25 if cplx else np.sqrt(np.sqrt(np.maximum(x, 0.0)))
    e = np.exp(-lam)
    e2 = e * e
    h = 2.0 * e / (1.0 + e2)  # sech(lambda)
    t = (1.0 - e2) / (1.0 + e2)  # tanh(lambda)
    s, c = np.sin(lam), np.cos(lam)
    l2 = lam * lam
    l3 = l2 * lam
    with np.errstate(divide="ignore", invalid="ignore"):
        den = h - c  # delta / cosh(lambda)
        f = {
            "f11": l3 * (s + c * t) / den,
            "f12": l2 * s * t / den,
            "f13": -l3 * (s * h + t) / den,
            "f14": l2 * (1.0 - c * h) / den,
            "f22": lam * (s - c * t) / den,
            "f24": lam * (t - s * h) / den,
        }
        dhat = den / x
    if np.any(small):
        xs = x[small]
        ds = _poly(_COEF["delta"], xs)
        for k in f:
            f[k][small] = _poly(_COEF[k], xs) / ds
        dhat[small] = ds * h[small]
    return f, dhat


def segment_j0(x) -> np.ndarray:
    """Clamped-clamped natural frequencies of the segment below omega (Wittrick-Williams J0).

    J0 = i - (1 - (-1)^i sgn(delta)) / 2 with i = floor(lambda / pi) (Williams & Wittrick,
    1970), for real x = lambda^4 >= 0. Integer ndarray of the shape of ``x``.
    """
    x = np.asarray(x, dtype=float)
    lam = np.sqrt(np.sqrt(np.maximum(x, 0.0)))
    i = np.floor(lam / np.pi)
    e = np.exp(-lam)
    sgn = np.where(2.0 * e / (1.0 + e * e) - np.cos(lam) >= 0.0, 1.0, -1.0)
    sgn = np.where(np.abs(x) < SERIES_X, 1.0, sgn)
    par = np.where(i % 2 == 0, 1.0, -1.0)
    return (i - 0.5 * (1.0 - par * sgn)).astype(np.int64)
