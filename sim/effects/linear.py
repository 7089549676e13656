"""Linear elements: the spring k_d and the viscous damper c of G = c v + g(x) (paper §4).

Defaults follow Table 2 of Richards & Singh (Isolator 1, lowest level): k_d = 81.0 kN/m
and zeta = 6.8 % on m_d = 1.3 kg. Note on units: the table's ``c`` column (7.1) is
c / (2 pi) -- with k_d = 81 kN/m, m_d = 1.3 kg and zeta = 6.8 % the SI viscous coefficient
is c = 2 zeta sqrt(k_d m_d) = 44.6 N s/m = 2 pi x 7.1. isocal uses SI: c = 44.6 N s/m.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import cached_njit
from .base import Element, Param, Prior, _freq_omega

__all__ = ["LinearSpring", "ViscousDamper"]

_INF = math.inf


@cached_njit(error_model="numpy")
def _spring_kernel(theta, dx, dv, z, zdot):
    return theta[0] * dx


@cached_njit(error_model="numpy")
def _spring_tangent(theta, dx, dv, z):
    return theta[0], 0.0


@cached_njit(error_model="numpy")
def _damper_kernel(theta, dx, dv, z, zdot):
    return theta[0] * dv


@cached_njit(error_model="numpy")
def _damper_tangent(theta, dx, dv, z):
    return 0.0, theta[0]


class LinearSpring(Element):
    """G = k_d dx (the linear elastic term of Eq. 8 and of g(x), §4).

    Parameters: ``k_d`` (N/m), bounds [0, inf), default 81 kN/m (Table 2, Isolator 1),
    prior log-uniform(1e3, 1e6) N/m. Complex stiffness k* = k_d.
    """

    name = "linear_spring"
    equation = "G = k_d dx (Richards & Singh §4, Eq. 8 first term)"
    params = (
        Param("k_d", "N/m", "linear dynamic stiffness", 81.0e3, (0.0, _INF),
              Prior("log-uniform", (1.0e3, 1.0e6))),
    )
    linear = True

    def force(self, theta, dx, dv, z=None):
        (k,) = self._cols(theta)
        return k * np.asarray(dx, dtype=float) + 0.0 * np.asarray(dv, dtype=float)

    def tangent(self, theta, dx, dv, z=None):
        (k,) = self._cols(theta)
        shape = np.broadcast_shapes(k.shape, np.shape(dx), np.shape(dv))
        return np.broadcast_to(k, shape).copy(), np.zeros(shape)

    def kernel(self):
        return _spring_kernel

    def tangent_kernel(self):
        return _spring_tangent

    def complex_stiffness(self, theta, f_hz):
        (k,) = self._cols(theta)
        w = _freq_omega(f_hz)
        return k[..., None] + 0j * w


class ViscousDamper(Element):
    """G = c dv (linear viscous damping, §4: G = c x1' + g(x1)).

    Parameters: ``c`` (N s/m), bounds [0, inf), default 44.6 N s/m (= 2 pi x 7.1, Table 2
    in SI, see module docstring), prior log-uniform(1, 1e3) N s/m. k* = i omega c.
    """

    name = "viscous_damper"
    equation = "G = c dv (Richards & Singh §4)"
    params = (
        Param("c", "N s/m", "linear viscous damping coefficient", 2.0 * math.pi * 7.1,
              (0.0, _INF), Prior("log-uniform", (1.0, 1.0e3))),
    )
    dissipative = True
    linear = True

    def force(self, theta, dx, dv, z=None):
        (c,) = self._cols(theta)
        return c * np.asarray(dv, dtype=float) + 0.0 * np.asarray(dx, dtype=float)

    def tangent(self, theta, dx, dv, z=None):
        (c,) = self._cols(theta)
        shape = np.broadcast_shapes(c.shape, np.shape(dx), np.shape(dv))
        return np.zeros(shape), np.broadcast_to(c, shape).copy()

    def kernel(self):
        return _damper_kernel

    def tangent_kernel(self):
        return _damper_tangent

    def complex_stiffness(self, theta, f_hz):
        (c,) = self._cols(theta)
        w = _freq_omega(f_hz)
        return 1j * w * c[..., None]
