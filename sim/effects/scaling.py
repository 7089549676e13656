"""Data-scaled default priors of the effects (``Effect.scaled_prior``).

Every dimensional parameter's prior is centred on the data's own scales
(``sim.measure.linear_scales.DataScales``: the best linear k_d, c, the largest r.m.s.
deflection x, velocity v, isolator force F and the analysis band), so that the same
defaults serve an isolator at 1e5 N/m, a damper at 1e4 N s/m or a circuit in volts:

* a positive scale: log-normal with median m, geometric sd ``GSD`` = 100 (a factor 100
  per sd), truncated to [1e-3 m, 1e3 m];
* a signed coefficient of a stiffness term: normal(0, sd) with sd such that the term is
  ``SIGNED_FRACTION`` (0.5) x the linear force k_d x at the largest deflection;
* new terms are a ``FRACTION`` (0.1) of the linear one at the data's scales (the median;
  the width covers 1e-4 .. 100 x the linear term).

Rules (x, v, F, k, c as above; w_mid = 2 pi sqrt(f_lo f_hi) of the band):
k_d ~ k; c ~ c; gamma (power law, at alpha = 2) sd k / x; k2 sd k / x; k3 sd k / x^2;
c2 ~ r c / v; c3 ~ r c / v^2; c_p ~ r c v^(1 - 1.5); F_c, F_f_max ~ r F; x_2 ~ r x;
k_bw ~ r k; beta ~ 1 / x, gamma_bw uniform(-1e3 / x, 1e3 / x) (n = 1); k_m ~ r k,
c_m ~ r k / w_mid; Prony k_pi ~ r k, tau_pi ~ 1 / w_i (w_i log-spaced over the band);
k_f ~ r k, c_f ~ r k / w_mid^0.5. Dimensionless shape parameters (alpha, p, n, q) and
rig effects keep their library priors (None here).
"""

from __future__ import annotations

import math

from .base import Prior

__all__ = ["GSD", "FRACTION", "SIGNED_FRACTION", "scaled_prior", "lognormal_around"]

GSD = 100.0
FRACTION = 0.1
SIGNED_FRACTION = 0.5
_SPAN = 1e3


def lognormal_around(median: float) -> Prior | None:
    """log-normal(median, GSD) truncated to [median / 1e3, 1e3 median]; None when the
    median is not a finite positive number."""
    m = float(median)
    if not (math.isfinite(m) and m > 0):
        return None
    return Prior("lognormal", (m, GSD, m / _SPAN, m * _SPAN))


def _normal(sd: float) -> Prior | None:
    return Prior("normal", (0.0, float(sd))) if math.isfinite(sd) and sd > 0 else None


def _w_mid(s) -> float:
    lo, hi = s.band_hz
    lo = max(lo, hi / 1e3)
    return 2.0 * math.pi * math.sqrt(lo * hi)


def scaled_prior(effect_name: str, param: str, s, *, index: int = 0,
                 n_branches: int = 1) -> Prior | None:
    """The data-scaled prior of ``param`` of effect ``effect_name`` (module rules), or
    None (keep the library prior). ``s``: a DataScales; ``index`` / ``n_branches``: the
    Prony branch (0-based) and the branch count."""
    k, c, x, v, F = s.k_d, s.c, s.x_rms, s.v_rms, s.f_rms
    r, q = FRACTION, SIGNED_FRACTION
    ln = lognormal_around
    e, p = effect_name, param
    if e == "linear_spring" and p == "k_d":
        return ln(k)
    if e == "viscous_damper" and p == "c":
        return ln(c)
    if e == "power_law_stiffness" and p == "gamma":
        return _normal(q * k / x)
    if e == "polynomial_stiffness":
        return {"k2": _normal(q * k / x), "k3": _normal(q * k / x ** 2)}.get(p)
    if e == "quadratic_damping" and p == "c2":
        return ln(r * c / v)
    if e == "cubic_damping" and p == "c3":
        return ln(r * c / v ** 2)
    if e == "power_damping" and p == "c_p":
        return ln(r * c * v ** (1.0 - 1.5))
    if e in ("coulomb_friction", "berg_friction") and p in ("F_c", "F_f_max"):
        return ln(r * F)
    if e == "berg_friction" and p == "x_2":
        return ln(r * x)
    if e == "bouc_wen":
        if p == "k_bw":
            return ln(r * k)
        if p == "beta":
            return ln(1.0 / x)
        if p == "gamma_bw":
            return Prior("uniform", (-_SPAN / x, _SPAN / x))
    if e == "maxwell":
        return {"k_m": ln(r * k), "c_m": ln(r * k / _w_mid(s))}.get(p)
    if e == "prony_series":
        if p.startswith("k_p"):
            return ln(r * k)
        if p.startswith("tau_p"):
            lo, hi = s.band_hz
            lo = max(lo, hi / 1e3)
            t = 0.5 if n_branches == 1 else index / (n_branches - 1)
            f = math.exp(math.log(lo) + t * (math.log(hi) - math.log(lo)))
            return ln(1.0 / (2.0 * math.pi * f))
    if e == "fractional_kelvin_voigt":
        return {"k_f": ln(r * k), "c_f": ln(r * k / math.sqrt(_w_mid(s)))}.get(p)
    return None
