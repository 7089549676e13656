"""Bouc-Wen hysteresis (smooth rate-independent hysteresis with one internal state).

G = k_bw z,   dz/dt = A dv - beta |dv| |z|^(n-1) z - gamma_bw dv |z|^n,   A = 1.

Parameterisation (non-redundant): the classical model G = alpha k dx + (1 - alpha) k z
with (A, beta, gamma, n) is over-parameterised -- scaling z by s and (A, beta, gamma) by
(s, s^(1-n), s^(1-n)) with k -> k/s leaves G unchanged. isocal fixes A = 1, so z is a
displacement (m) that follows dx with unit slope after each reversal, and leaves the
elastic share alpha k dx to a separate LinearSpring. Then

* k_bw (N/m): initial (post-reversal) stiffness of the hysteretic part;
* z_max = (beta + gamma_bw)^(-1/n) (m): the saturation ("yield") displacement of z, so
  the hysteretic force saturates at F_y = k_bw z_max;
* beta, gamma_bw (m^-n): loop shape; gamma_bw = beta gives linear unloading, and as
  n -> inf with beta = gamma_bw the element tends to elastic-perfectly-plastic with
  stiffness k_bw and yield force F_y (loop area 4 F_y (X - z_max) at amplitude X > z_max);
* n (1) >= 1: sharpness of the elastic-plastic transition.

Admissibility (bounded, passive hysteresis; Ikhouane & Rodellar): beta > 0 and
-beta < gamma_bw <= beta (a joint constraint reported by ``validate_theta``).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import cached_njit
from .base import Element, Param, Prior

__all__ = ["BoucWen"]

_INF = math.inf


@cached_njit(error_model="numpy")
def _bw_kernel(theta, dx, dv, z, zdot):
    k = theta[0]
    beta = theta[1]
    gam = theta[2]
    n = theta[3]
    zz = z[0]
    az = abs(zz)
    azn1 = az ** (n - 1.0)
    zdot[0] = dv - beta * abs(dv) * azn1 * zz - gam * dv * azn1 * az
    return k * zz


@cached_njit(error_model="numpy")
def _bw_tangent(theta, dx, dv, z):
    return 0.0, 0.0


class BoucWen(Element):
    """Bouc-Wen hysteretic element with A = 1 (see module docstring).

    Parameters and default priors:
        k_bw (N/m) [0, inf): default 40 kN/m, log-uniform(1e2, 1e6).
        beta (m^-n) (0, inf): default 1e4 (with gamma_bw = 1e4, n = 1: z_max = 50 um,
            F_y = 2 N), log-uniform(1e2, 1e6) -- scale valid for n ~ 1.
        gamma_bw (m^-n): default 1e4, uniform(-1e6, 1e6); constraint -beta < gamma_bw <= beta.
        n (1) [1, inf): default 1, uniform(1, 4).
    State: z (m), the hysteretic displacement.
    """

    name = "bouc_wen"
    equation = ("G = k_bw z, dz/dt = dv - beta |dv| |z|^(n-1) z - gamma_bw dv |z|^n "
                "(Bouc-Wen, A = 1; Richards & Singh ref. [20])")
    params = (
        Param("k_bw", "N/m", "initial stiffness of the hysteretic part", 4.0e4, (0.0, _INF),
              Prior("log-uniform", (1.0e2, 1.0e6))),
        Param("beta", "m^-n", "Bouc-Wen shape parameter beta", 1.0e4, (0.0, _INF),
              Prior("log-uniform", (1.0e2, 1.0e6)), strict=(True, False)),
        Param("gamma_bw", "m^-n", "Bouc-Wen shape parameter gamma", 1.0e4, (-_INF, _INF),
              Prior("uniform", (-1.0e6, 1.0e6))),
        Param("n", "1", "sharpness of the elastic-plastic transition", 1.0, (1.0, _INF),
              Prior("uniform", (1.0, 4.0))),
    )
    n_states = 1
    state_names = ("z",)
    dissipative = True

    def _constraint_ok(self, theta):
        beta, gam = theta[..., 1], theta[..., 2]
        return (gam > -beta) & (gam <= beta)

    def _constraint_param(self) -> str:
        return "gamma_bw"

    def _constraint_text(self) -> str:
        return "-beta < gamma_bw <= beta (bounded, passive Bouc-Wen hysteresis)"

    def force(self, theta, dx, dv, z=None):
        k = self._cols(theta)[0]
        shape = np.broadcast_shapes(k.shape, np.shape(dx), np.shape(dv))
        z = self._state(z, shape)
        return k * z[..., 0] + 0.0 * np.asarray(dx, float) + 0.0 * np.asarray(dv, float)

    def state_rate(self, theta, dx, dv, z):
        _, beta, gam, n = self._cols(theta)
        z = self._state(z)[..., 0]
        v = np.asarray(dv, dtype=float) + 0.0 * np.asarray(dx, dtype=float)
        az = np.abs(z)
        azn1 = az ** (n - 1.0)
        return (v - beta * np.abs(v) * azn1 * z - gam * v * azn1 * az)[..., None]

    def tangent(self, theta, dx, dv, z=None):
        k = self._cols(theta)[0]
        shape = np.broadcast_shapes(k.shape, np.shape(dx), np.shape(dv))
        return np.zeros(shape), np.zeros(shape)

    def kernel(self):
        return _bw_kernel

    def tangent_kernel(self):
        return _bw_tangent

    @staticmethod
    def z_max(beta, gamma_bw, n):
        """Saturation displacement (beta + gamma_bw)^(-1/n) (m)."""
        return (np.asarray(beta, float) + np.asarray(gamma_bw, float)) ** (-1.0 / np.asarray(n))
