"""Non-linear elastic (stiffness) elements: the Eq. 8 power law and the Eq. 3 polynomials.

* :class:`PowerLawStiffness` -- the non-linear term of Eq. 8,
  G = -gamma dx |dx|^(alpha - 1); with a :class:`~sim.effects.linear.LinearSpring` it is
  the paper's elastic force f^e = k_d dx - gamma dx |dx|^(alpha-1). Any real alpha > 1;
  gamma > 0 softens (the paper's isolators), gamma < 0 hardens.
* :func:`single_valued_limit` -- |gamma|_m of §7: the largest softening gamma for which
  f^e stays single-valued (monotonic) on |dx| <= x_max. From
  d f^e / d dx = k_d - alpha gamma |dx|^(alpha-1) > 0 on |dx| <= x_max (the minimum is at
  |dx| = x_max for alpha > 1):  gamma < |gamma|_m = k_d / (alpha x_max^(alpha-1)).
* :func:`multivalued_displacement` -- the inverse: the |dx| where that tangent vanishes,
  x* = (k_d / (alpha gamma))^(1/(alpha-1)) (inf when gamma <= 0); beyond it Eq. 8 is
  multi-valued and integrators return a status.
* :func:`equivalent_stiffness` -- the amplitude-dependent linear stiffness of Eq. 8 seen
  by the quasi-linear models (the k_d of Table 2 that falls with the excitation level):
  harmonic (describing function) k_eq = k_d - gamma X^(alpha-1) (2/sqrt(pi))
  Gamma(alpha/2 + 1)/Gamma(alpha/2 + 3/2) at amplitude X; Gaussian (statistical
  linearisation, random excitation as in §4-5) k_eq = k_d - gamma sigma^(alpha-1)
  2^((alpha+1)/2) Gamma(alpha/2 + 1)/sqrt(pi) at r.m.s. sigma. For alpha = 3 these are the
  classical Duffing results 3/4 gamma X^2 and 3 gamma sigma^2.
* :class:`PolynomialStiffness` -- sum_j k_j dx^j, j >= 2 (the static forms Xi_{1,b} of
  Eq. 3 without the linear k_1 = k_d, which is the LinearSpring, and without the constant
  k_0 that the paper says to ignore physically). Even orders are asymmetric: they make
  tension (dx > 0) and compression (dx < 0) stiffnesses differ, as Isolators 1 and 3 show.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

from .._validate import as_param
from ..errors import ParameterError
from ..jit import cached_njit
from .base import Element, Param, Prior

__all__ = [
    "PowerLawStiffness",
    "PolynomialStiffness",
    "single_valued_limit",
    "multivalued_displacement",
    "equivalent_stiffness",
]

_INF = math.inf


@cached_njit(error_model="numpy")
def _power_kernel(theta, dx, dv, z, zdot):
    alpha = theta[0]
    gamma = theta[1]
    if alpha == 2.0:  # the paper's optimum: avoid pow() in the integrators' inner loop
        return -gamma * dx * abs(dx)
    if alpha == 3.0:
        return -gamma * dx * dx * dx
    return -gamma * dx * abs(dx) ** (alpha - 1.0)


@cached_njit(error_model="numpy")
def _power_tangent(theta, dx, dv, z):
    alpha = theta[0]
    gamma = theta[1]
    if alpha == 2.0:
        return -2.0 * gamma * abs(dx), 0.0
    if alpha == 3.0:
        return -3.0 * gamma * dx * dx, 0.0
    return -gamma * alpha * abs(dx) ** (alpha - 1.0), 0.0


class PowerLawStiffness(Element):
    """G = -gamma dx |dx|^(alpha-1): the non-linear elastic term of Eq. 8.

    Parameters:
        alpha (1): exponent, alpha > 1 (strict), default 2 (the paper's optimum alpha' for
            Isolators 1 and 3), prior uniform(1.2, 3.5).
        gamma (N/m^alpha): coefficient, either sign; > 0 softening. Default 50 MN/m^2
            (Isolator 1, alpha = 2, §7), prior normal(0, 1e8). The prior's scale is for
            alpha ~ 2 and |dx| ~ 0.1-1 mm; its unit changes with alpha, so when alpha is
            sampled consider the scale-free eps = gamma x_ref^(alpha-1) / k_d instead.

    The tangent -alpha gamma |dx|^(alpha-1) is continuous for every alpha > 1; the force
    is C^1 but not C^2 at dx = 0 for alpha < 2.
    """

    name = "power_law_stiffness"
    equation = "G = -gamma dx |dx|^(alpha-1) (Richards & Singh Eq. 8, second term)"
    params = (
        Param("alpha", "1", "power-law exponent (> 1)", 2.0, (1.0, _INF),
              Prior("uniform", (1.2, 3.5)), strict=(True, False)),
        Param("gamma", "N/m^alpha", "power-law coefficient (> 0 softening)", 50.0e6,
              (-_INF, _INF), Prior("normal", (0.0, 1.0e8))),
    )

    def force(self, theta, dx, dv, z=None):
        alpha, gamma = self._cols(theta)
        dx = np.asarray(dx, dtype=float)
        return -gamma * dx * np.abs(dx) ** (alpha - 1.0) + 0.0 * np.asarray(dv, float)

    def tangent(self, theta, dx, dv, z=None):
        alpha, gamma = self._cols(theta)
        dx = np.asarray(dx, dtype=float)
        kx = -gamma * alpha * np.abs(dx) ** (alpha - 1.0)
        shape = np.broadcast_shapes(kx.shape, np.shape(dv))
        return np.broadcast_to(kx, shape).copy(), np.zeros(shape)

    def kernel(self):
        return _power_kernel

    def tangent_kernel(self):
        return _power_tangent


def single_valued_limit(k_d, alpha, x_max):
    """|gamma|_m (N/m^alpha) of §7: Eq. 8 is single-valued on |dx| <= x_max iff gamma < it.

    Args:
        k_d: linear stiffness (N/m), > 0; array or scalar (broadcast).
        alpha: exponent (1), > 1.
        x_max: largest |dx| of the motion (m), > 0.

    Returns:
        k_d / (alpha x_max^(alpha-1)), broadcast shape. At gamma = |gamma|_m the tangent
        k_d - alpha gamma |dx|^(alpha-1) of the elastic force is exactly 0 at |dx| = x_max.
    """
    k = as_param("k_d", k_d, unit="N/m")
    a = _alpha(alpha)
    x = as_param("x_max", x_max, unit="m")
    return k / (a * np.power(x, a - 1.0))


def multivalued_displacement(k_d, alpha, gamma):
    """|dx| (m) where the Eq. 8 tangent k_d - alpha gamma |dx|^(alpha-1) vanishes.

    x* = (k_d / (alpha gamma))^(1/(alpha-1)) for gamma > 0; +inf for gamma <= 0 (a
    hardening or linear law never becomes multi-valued). Broadcasts k_d (N/m, >= 0),
    alpha (> 1) and gamma (N/m^alpha).
    """
    k = as_param("k_d", k_d, unit="N/m", allow_zero=True)
    a = _alpha(alpha)
    g = as_param("gamma", gamma, unit="N/m^alpha", positive=False)
    k, a, g = np.broadcast_arrays(np.asarray(k, float), np.asarray(a, float),
                                  np.asarray(g, float))
    out = np.full(k.shape, np.inf)
    pos = g > 0
    out[pos] = (k[pos] / (a[pos] * g[pos])) ** (1.0 / (a[pos] - 1.0))
    return float(out) if out.ndim == 0 else out


def equivalent_stiffness(k_d, alpha, gamma, amplitude, excitation: str = "harmonic"):
    """Equivalent linear stiffness (N/m) of f^e = k_d dx - gamma dx |dx|^(alpha-1) (Eq. 8).

    Args:
        k_d (N/m), alpha (> 1), gamma (N/m^alpha): Eq. 8 parameters (broadcast).
        amplitude (m): harmonic amplitude X (``excitation="harmonic"``: first-harmonic
            describing function) or r.m.s. sigma of a zero-mean Gaussian dx
            (``"gaussian"``: statistical linearisation, k_eq = E[dx f^e] / E[dx^2]).

    Returns:
        k_eq, broadcast shape (see module docstring for the closed forms).
    """
    from scipy.special import gammaln

    k = as_param("k_d", k_d, unit="N/m", allow_zero=True)
    a = np.asarray(_alpha(alpha), dtype=float)
    g = np.asarray(as_param("gamma", gamma, unit="N/m^alpha", positive=False), dtype=float)
    x = np.asarray(as_param("amplitude", amplitude, unit="m", allow_zero=True), dtype=float)
    if excitation == "harmonic":
        c = 2.0 / math.sqrt(math.pi) * np.exp(gammaln(a / 2 + 1) - gammaln(a / 2 + 1.5))
    elif excitation == "gaussian":
        c = 2.0 ** ((a + 1) / 2) * np.exp(gammaln(a / 2 + 1)) / math.sqrt(math.pi)
    else:
        raise ParameterError("excitation", "'harmonic' or 'gaussian'", excitation)
    out = k - g * x ** (a - 1.0) * c
    return float(out) if np.ndim(out) == 0 else out


def _alpha(alpha):
    a = as_param("alpha", alpha, unit="1")
    if np.any(np.asarray(a) <= 1.0):
        raise ParameterError("alpha", "an exponent alpha > 1 (Eq. 8)", np.asarray(a).tolist())
    return a


# ---------------------------------------------------------------------------------------
# polynomial stiffness (Eq. 3)

_POLY_DEFAULTS = {2: -2.3e6, 3: 203.6e6}  # Table 1, Isolator 1, Xi_{1,3}: k2 N/m^2, k3 N/m^3


@functools.cache
def _poly_kernels(orders: tuple[int, ...]):
    n = len(orders)

    @numba.njit(error_model="numpy")
    def kern(theta, dx, dv, z, zdot):
        g = 0.0
        for i in range(n):
            g += theta[i] * dx ** orders[i]
        return g

    @numba.njit(error_model="numpy")
    def tan(theta, dx, dv, z):
        k = 0.0
        for i in range(n):
            k += orders[i] * theta[i] * dx ** (orders[i] - 1)
        return k, 0.0

    return kern, tan


class PolynomialStiffness(Element):
    """G = sum_j k_j dx^j over ``orders`` (integers >= 2): the static forms of Eq. 3.

    Args:
        orders: the polynomial orders, default (2, 3) (parameters ``k2``, ``k3``); e.g.
            ``(3,)`` for a pure cubic (Duffing) term.

    Parameters ``k<j>`` (N/m^j), any sign, defaults from Table 1 (Isolator 1,
    Xi_{1,3}: k2 = -2.3 MN/m^2, k3 = 203.6 MN/m^3; 0 for other orders), prior
    normal(0, 1e5 x 1e3^(j-1)): a non-linear term as large as a 100 kN/m linear one at
    |dx| = 1 mm is one standard deviation.
    """

    name = "polynomial_stiffness"
    equation = "G = sum_j k_j dx^j, j >= 2 (Richards & Singh Eq. 3, Xi_{1,b} without k_1)"

    def __init__(self, orders=(2, 3)):
        try:
            orders = tuple(int(j) for j in orders)
        except (TypeError, ValueError):
            raise ParameterError("orders", "a sequence of integers >= 2", orders) from None
        if not orders or any(j < 2 for j in orders) or len(set(orders)) != len(orders):
            raise ParameterError("orders", "distinct integers >= 2 (k_1 is the "
                                 "LinearSpring, k_0 is not physical)", orders)
        self.orders = orders
        self.params = tuple(
            Param(f"k{j}", f"N/m^{j}", f"order-{j} polynomial stiffness coefficient",
                  _POLY_DEFAULTS.get(j, 0.0), (-_INF, _INF),
                  Prior("normal", (0.0, 1.0e5 * 1.0e3 ** (j - 1))))
            for j in orders)

    def __repr__(self) -> str:
        return f"PolynomialStiffness(orders={self.orders})"

    def force(self, theta, dx, dv, z=None):
        cols = self._cols(theta)
        dx = np.asarray(dx, dtype=float)
        g = 0.0 * np.asarray(dv, dtype=float)
        for j, k in zip(self.orders, cols, strict=True):
            g = g + k * dx**j
        return g

    def tangent(self, theta, dx, dv, z=None):
        cols = self._cols(theta)
        dx = np.asarray(dx, dtype=float)
        kx = 0.0 * np.asarray(dv, dtype=float)
        for j, k in zip(self.orders, cols, strict=True):
            kx = kx + j * k * dx ** (j - 1)
        return kx, np.zeros_like(kx)

    def kernel(self):
        return _poly_kernels(self.orders)[0]

    def tangent_kernel(self):
        return _poly_kernels(self.orders)[1]
