"""Non-linear viscous damping: quadratic, cubic and power-law (G as a function of dv only).

The paper (§7) keeps damping linear ("non-linear damping is not considered in this
study") but cites s.d.o.f. studies with non-linear damping [12, 13]; these are the forms
those use. All are odd in dv, so they dissipate energy for c >= 0:

* :class:`QuadraticDamping`  G = c2 dv |dv|          (c2 in N s^2/m^2)
* :class:`CubicDamping`      G = c3 dv^3             (c3 in N s^3/m^3)
* :class:`PowerDamping`      G = c_p |dv|^p sign(dv) (c_p in N (s/m)^p, p > 0)

Default values make each a ~5-10 % correction to the Table 2 linear damper
(c = 44.6 N s/m) at dv ~ 0.05 m/s (0.5 mm at 16 Hz).

Equivalent viscous damping under harmonic motion dv = V cos(w t) (equal energy per
cycle): c_eq = c_p V^(p-1) 2 Gamma(p/2 + 1) / (sqrt(pi) Gamma(p/2 + 3/2)), i.e.
8 c2 V / (3 pi) for p = 2 and 3 c3 V^2 / 4 for p = 3 (``equivalent_viscous``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import gammaln

from ..jit import cached_njit
from .base import Element, Param, Prior

__all__ = ["QuadraticDamping", "CubicDamping", "PowerDamping", "equivalent_viscous"]

_INF = math.inf


@cached_njit(error_model="numpy")
def _quad_kernel(theta, dx, dv, z, zdot):
    return theta[0] * dv * abs(dv)


@cached_njit(error_model="numpy")
def _quad_tangent(theta, dx, dv, z):
    return 0.0, 2.0 * theta[0] * abs(dv)


@cached_njit(error_model="numpy")
def _cubic_kernel(theta, dx, dv, z, zdot):
    return theta[0] * dv * dv * dv


@cached_njit(error_model="numpy")
def _cubic_tangent(theta, dx, dv, z):
    return 0.0, 3.0 * theta[0] * dv * dv


@cached_njit(error_model="numpy")
def _power_kernel(theta, dx, dv, z, zdot):
    c = theta[0]
    p = theta[1]
    if dv == 0.0:
        return 0.0
    return c * abs(dv) ** p * (1.0 if dv > 0.0 else -1.0)


@cached_njit(error_model="numpy")
def _power_tangent(theta, dx, dv, z):
    c = theta[0]
    p = theta[1]
    if dv == 0.0:
        if p < 1.0:
            return 0.0, math.inf
        if p == 1.0:
            return 0.0, c
        return 0.0, 0.0
    return 0.0, c * p * abs(dv) ** (p - 1.0)


def equivalent_viscous(c_p, p, v_amp):
    """Harmonic equivalent viscous coefficient (N s/m) of G = c_p |dv|^p sign(dv).

    Equal dissipated energy per cycle at velocity amplitude ``v_amp`` (m/s):
    c_eq = c_p V^(p-1) 2 Gamma(p/2 + 1) / (sqrt(pi) Gamma(p/2 + 3/2)). Broadcasts.
    """
    c_p, p, v = (np.asarray(a, dtype=float) for a in (c_p, p, v_amp))
    ratio = np.exp(gammaln(p / 2 + 1.0) - gammaln(p / 2 + 1.5))
    return c_p * v ** (p - 1.0) * 2.0 * ratio / math.sqrt(math.pi)


class _VelocityOnly(Element):
    dissipative = True

    def _g(self, cols, v):
        raise NotImplementedError

    def _gv(self, cols, v):
        raise NotImplementedError

    def force(self, theta, dx, dv, z=None):
        v = np.asarray(dv, dtype=float) + 0.0 * np.asarray(dx, dtype=float)
        return self._g(self._cols(theta), v)

    def tangent(self, theta, dx, dv, z=None):
        v = np.asarray(dv, dtype=float) + 0.0 * np.asarray(dx, dtype=float)
        kv = self._gv(self._cols(theta), v)
        return np.zeros_like(kv), kv


class QuadraticDamping(_VelocityOnly):
    """G = c2 dv |dv| (quadratic, e.g. turbulent/velocity-squared damping).

    Parameter ``c2`` (N s^2/m^2), bounds [0, inf), default 100, prior log-uniform(1, 1e4).
    Harmonic equivalent viscous damping: c_eq = 8 c2 V / (3 pi) at velocity amplitude V.
    """

    name = "quadratic_damping"
    equation = "G = c2 dv |dv| (non-linear damping of Richards & Singh refs [12, 13])"
    params = (Param("c2", "N s^2/m^2", "quadratic damping coefficient", 100.0, (0.0, _INF),
                    Prior("log-uniform", (1.0, 1.0e4))),)

    def _g(self, cols, v):
        return cols[0] * v * np.abs(v)

    def _gv(self, cols, v):
        return 2.0 * cols[0] * np.abs(v)

    def kernel(self):
        return _quad_kernel

    def tangent_kernel(self):
        return _quad_tangent


class CubicDamping(_VelocityOnly):
    """G = c3 dv^3.

    Parameter ``c3`` (N s^3/m^3), bounds [0, inf), default 2000, prior
    log-uniform(10, 1e6). Harmonic equivalent: c_eq = 3 c3 V^2 / 4.
    """

    name = "cubic_damping"
    equation = "G = c3 dv^3 (non-linear damping of Richards & Singh refs [12, 13])"
    params = (Param("c3", "N s^3/m^3", "cubic damping coefficient", 2000.0, (0.0, _INF),
                    Prior("log-uniform", (10.0, 1.0e6))),)

    def _g(self, cols, v):
        return cols[0] * v**3

    def _gv(self, cols, v):
        return 3.0 * cols[0] * v**2

    def kernel(self):
        return _cubic_kernel

    def tangent_kernel(self):
        return _cubic_tangent


class PowerDamping(_VelocityOnly):
    """G = c_p |dv|^p sign(dv): p = 1 viscous, p = 2 quadratic, p -> 0 Coulomb-like.

    Parameters ``c_p`` (N (s/m)^p), bounds [0, inf), default 10, prior
    log-uniform(0.01, 1e4); ``p`` (1), p > 0, default 1.5, prior uniform(0.2, 3).
    For p < 1 dG/d(dv) is infinite at dv = 0 (returned as +inf there; finite elsewhere).
    """

    name = "power_damping"
    equation = "G = c_p |dv|^p sign(dv) (power-law damping, refs [12, 13] generalised)"
    params = (
        Param("c_p", "N (s/m)^p", "power-law damping coefficient", 10.0, (0.0, _INF),
              Prior("log-uniform", (0.01, 1.0e4))),
        Param("p", "1", "velocity exponent (> 0)", 1.5, (0.0, _INF),
              Prior("uniform", (0.2, 3.0)), strict=(True, False)),
    )

    def _g(self, cols, v):
        c, p = cols
        return c * np.abs(v) ** p * np.sign(v)

    def _gv(self, cols, v):
        c, p = cols
        c, p, v = np.broadcast_arrays(c, p, v)
        out = np.empty(v.shape)
        nz = v != 0.0
        out[nz] = c[nz] * p[nz] * np.abs(v[nz]) ** (p[nz] - 1.0)
        pz = p[~nz]
        out[~nz] = np.where(pz < 1.0, np.inf, np.where(pz == 1.0, c[~nz], 0.0))
        return out

    def kernel(self):
        return _power_kernel

    def tangent_kernel(self):
        return _power_tangent
