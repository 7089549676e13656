"""Linear viscoelastic elements: frequency-dependent stiffness with internal states.

The paper (§5) suspects Isolator 1's "non-linear stiffness is frequency dependent and
more dominant at higher frequencies"; these elements model that frequency dependence.

* :class:`Maxwell` -- spring k_m in series with dashpot c_m; state q (m) = dashpot
  displacement: G = k_m (dx - q), dq/dt = (k_m / c_m)(dx - q).
  k*(w) = k_m i w tau / (1 + i w tau), tau = c_m / k_m: -> k_m (a spring) for w tau >> 1,
  -> i w c_m (a dashpot) for w tau << 1.
* :class:`PronySeries` -- generalised Maxwell: n branches (k_i, tau_i) in parallel,
  G = sum_i k_i (dx - q_i), dq_i/dt = (dx - q_i)/tau_i, k* = sum_i k_i i w tau_i/(1 + i w tau_i).
  The equilibrium spring is a separate LinearSpring.
* :class:`FractionalKelvinVoigt` -- spring and springpot in parallel, G = k_f dx +
  c_f D^q dx, k* = k_f + c_f (i w)^q (0 < q < 1). Approximated in the time domain by a
  Prony series whose weights are closed-form in q (so q can be sampled): from the
  Stieltjes representation, for 0 < q < 1,

      (i w)^q = (sin(q pi)/pi) int_0^inf r^(q-1) i w / (r + i w) dr
              = (sin(q pi)/pi) int r^q [i w / (r + i w)] d(ln r),

  the integral in ln r is discretised by the midpoint rule with ``per_decade`` nodes per
  decade on [w_lo / 10^m, w_hi 10^m] (w_lo, w_hi: the band, m = ``margin_decades``), each
  node a Maxwell branch of relaxation rate r_i and stiffness c_f (sin(q pi)/pi) h r_i^q;
  the nodes of the same grid beyond the range are summed in closed form (geometric
  series) as a spring (r << w: branch -> 1) and a dashpot (r >> w: branch -> i w / r).
  With the defaults (band 1-200 Hz, 2 per decade, 2 decades margin: 13 branches) the
  complex modulus matches c_f (i w)^q to better than 0.1 % over the band for
  q in [0.05, 0.95] (tested at 0.2 %). The fastest branch has time constant
  ~1 / (w_hi 10^m) (~8 us by default): explicit integrators need steps below ~2.8x that
  or an exact treatment of these linear states.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

from .._validate import as_param
from ..errors import ParameterError
from ..jit import cached_njit
from .base import Element, Param, Prior, _freq_omega

__all__ = ["Maxwell", "PronySeries", "FractionalKelvinVoigt"]

_INF = math.inf


# ---------------------------------------------------------------------------------------
@cached_njit(error_model="numpy")
def _maxwell_kernel(theta, dx, dv, z, zdot):
    k = theta[0]
    c = theta[1]
    g = k * (dx - z[0])
    zdot[0] = g / c
    return g


@cached_njit(error_model="numpy")
def _maxwell_tangent(theta, dx, dv, z):
    return theta[0], 0.0


class Maxwell(Element):
    """Spring k_m in series with dashpot c_m (see module docstring).

    Parameters: ``k_m`` (N/m) [0, inf), default 20 kN/m, prior log-uniform(1e2, 1e6);
    ``c_m`` (N s/m) (0, inf), default 20 N s/m (tau = 1 ms, corner 159 Hz), prior
    log-uniform(1e-2, 1e4). State q (m).
    """

    name = "maxwell"
    equation = "G = k_m (dx - q) = c_m dq/dt (Maxwell: spring and dashpot in series)"
    params = (
        Param("k_m", "N/m", "Maxwell spring stiffness", 2.0e4, (0.0, _INF),
              Prior("log-uniform", (1.0e2, 1.0e6))),
        Param("c_m", "N s/m", "Maxwell dashpot coefficient", 20.0, (0.0, _INF),
              Prior("log-uniform", (1.0e-2, 1.0e4)), strict=(True, False)),
    )
    n_states = 1
    state_names = ("q",)
    dissipative = True
    linear = True

    def force(self, theta, dx, dv, z=None):
        k, _ = self._cols(theta)
        shape = np.broadcast_shapes(k.shape, np.shape(dx), np.shape(dv))
        z = self._state(z, shape)
        return k * (np.asarray(dx, float) - z[..., 0]) + 0.0 * np.asarray(dv, float)

    def state_rate(self, theta, dx, dv, z):
        k, c = self._cols(theta)
        z = self._state(z)
        return (k * (np.asarray(dx, float) - z[..., 0]) / c + 0.0 * np.asarray(dv, float))[
            ..., None]

    def tangent(self, theta, dx, dv, z=None):
        k, _ = self._cols(theta)
        shape = np.broadcast_shapes(k.shape, np.shape(dx), np.shape(dv))
        return np.broadcast_to(k, shape).copy(), np.zeros(shape)

    def kernel(self):
        return _maxwell_kernel

    def tangent_kernel(self):
        return _maxwell_tangent

    def complex_stiffness(self, theta, f_hz):
        k, c = self._cols(theta)
        iw = 1j * _freq_omega(f_hz)
        return k[..., None] * c[..., None] * iw / (k[..., None] + c[..., None] * iw)


# ---------------------------------------------------------------------------------------
@cached_njit(error_model="numpy")
def _prony_kernel(theta, dx, dv, z, zdot):
    n = z.shape[0]
    g = 0.0
    for i in range(n):
        gi = theta[2 * i] * (dx - z[i])
        zdot[i] = (dx - z[i]) / theta[2 * i + 1]
        g += gi
    return g


@cached_njit(error_model="numpy")
def _prony_tangent(theta, dx, dv, z):
    n = z.shape[0]
    k = 0.0
    for i in range(n):
        k += theta[2 * i]
    return k, 0.0


class PronySeries(Element):
    """Generalised Maxwell model: ``n_branches`` Maxwell branches (k_i, tau_i) in parallel.

    Args:
        n_branches: number of branches (>= 1), default 3.

    Parameters (per branch i = 1..n): ``k_p<i>`` (N/m) [0, inf), default 10 kN/m, prior
    log-uniform(10, 1e6); ``tau_p<i>`` (s) (0, inf), defaults log-spaced 1e-2, 1e-3, ...
    (one per decade), prior log-uniform(1e-5, 1). Joint constraint: tau_p1 > tau_p2 > ...
    (branches are exchangeable; ordering removes the label-switching of a sampler).
    States q_i (m).
    """

    name = "prony_series"
    equation = ("G = sum_i k_i (dx - q_i), dq_i/dt = (dx - q_i)/tau_i "
                "(generalised Maxwell / Prony series)")
    dissipative = True
    linear = True

    def __init__(self, n_branches: int = 3):
        if not isinstance(n_branches, int | np.integer) or n_branches < 1:
            raise ParameterError("n_branches", "an integer >= 1", n_branches)
        self.n_branches = int(n_branches)
        ps = []
        for i in range(1, self.n_branches + 1):
            ps.append(Param(f"k_p{i}", "N/m", f"stiffness of Prony branch {i}", 1.0e4,
                            (0.0, _INF), Prior("log-uniform", (10.0, 1.0e6))))
            ps.append(Param(f"tau_p{i}", "s", f"relaxation time of Prony branch {i}",
                            10.0 ** (-1 - i), (0.0, _INF), Prior("log-uniform", (1e-5, 1.0)),
                            strict=(True, False)))
        self.params = tuple(ps)
        self.n_states = self.n_branches
        self.state_names = tuple(f"q{i}" for i in range(1, self.n_branches + 1))

    def __repr__(self) -> str:
        return f"PronySeries(n_branches={self.n_branches})"

    def _kt(self, theta):
        t = self._theta(theta)
        return t[..., 0::2], t[..., 1::2]

    def _constraint_ok(self, theta):
        tau = theta[..., 1::2]
        return np.all(np.diff(tau, axis=-1) < 0, axis=-1)

    def _constraint_param(self) -> str:
        return "tau_p2"

    def _constraint_text(self) -> str:
        return "decreasing relaxation times tau_p1 > tau_p2 > ... (label ordering)"

    def force(self, theta, dx, dv, z=None):
        k, _ = self._kt(theta)
        dx = np.asarray(dx, float)[..., None]
        shape = np.broadcast_shapes(k.shape[:-1], dx.shape[:-1], np.shape(dv))
        z = self._state(z, shape)
        return np.sum(k * (dx - z), axis=-1) + 0.0 * np.asarray(dv, float)

    def state_rate(self, theta, dx, dv, z):
        _, tau = self._kt(theta)
        z = self._state(z)
        dx = np.asarray(dx, float)[..., None] + 0.0 * np.asarray(dv, float)[..., None]
        return (dx - z) / tau

    def tangent(self, theta, dx, dv, z=None):
        k, _ = self._kt(theta)
        ks = k.sum(axis=-1)
        shape = np.broadcast_shapes(ks.shape, np.shape(dx), np.shape(dv))
        return np.broadcast_to(ks, shape).copy(), np.zeros(shape)

    def kernel(self):
        return _prony_kernel

    def tangent_kernel(self):
        return _prony_tangent

    def complex_stiffness(self, theta, f_hz):
        k, tau = self._kt(theta)
        iw = 1j * _freq_omega(f_hz)
        br = k[..., None, :] * iw[:, None] * tau[..., None, :] / (
            1.0 + iw[:, None] * tau[..., None, :])
        return br.sum(axis=-1)


# ---------------------------------------------------------------------------------------
def _fkv_grid(band_hz, per_decade, margin_decades):
    lo = math.log(2 * math.pi * band_hz[0]) - margin_decades * math.log(10.0)
    hi = math.log(2 * math.pi * band_hz[1]) + margin_decades * math.log(10.0)
    n = max(1, int(math.ceil((hi - lo) / (math.log(10.0) / per_decade))))
    h = (hi - lo) / n
    return lo + 0.5 * h, h, n  # log of the first rate, step in ln r, number of branches


@cached_njit(error_model="numpy")
def _fkv_tails(q, lr0, h, n):
    """(first branch weight w_0, spring g0, dashpot ginf) per unit c_f for order q.

    Branch i has weight w_0 e^(q h i) and rate e^(lr0 + h i) (computed by recurrence)."""
    cq = math.sin(q * math.pi) / math.pi
    w0 = cq * h * math.exp(q * lr0)
    ru = math.exp(lr0 + (n - 1) * h)
    g0 = w0 * math.exp(-q * h) / (1.0 - math.exp(-q * h))
    ginf = cq * h * ru ** (q - 1.0) * math.exp((q - 1.0) * h) / (1.0 - math.exp((q - 1.0) * h))
    return w0, g0, ginf


@functools.cache
def _fkv_kernels(lr0: float, h: float, n: int):
    eh = math.exp(h)
    r0 = math.exp(lr0)

    @numba.njit(error_model="numpy")
    def kern(theta, dx, dv, z, zdot):
        kf = theta[0]
        cf = theta[1]
        q = theta[2]
        w, g0, ginf = _fkv_tails(q, lr0, h, n)
        eqh = math.exp(q * h)
        r = r0
        g = (kf + cf * g0) * dx + cf * ginf * dv
        for i in range(n):
            e = dx - z[i]
            g += cf * w * e
            zdot[i] = r * e
            w *= eqh
            r *= eh
        return g

    @numba.njit(error_model="numpy")
    def tan(theta, dx, dv, z):
        kf = theta[0]
        cf = theta[1]
        q = theta[2]
        w, g0, ginf = _fkv_tails(q, lr0, h, n)
        eqh = math.exp(q * h)
        sw = 0.0
        for _ in range(n):
            sw += w
            w *= eqh
        return kf + cf * (g0 + sw), cf * ginf

    return kern, tan


class FractionalKelvinVoigt(Element):
    """Fractional Kelvin-Voigt: G = k_f dx + c_f D^q dx (Prony approximation, module doc).

    Args:
        band_hz: (f_lo, f_hi) band (Hz) where the approximation is accurate, default (1, 200).
        per_decade: branches per decade of relaxation rate, default 2.
        margin_decades: decades of branches beyond each end of the band, default 2.

    Parameters: ``k_f`` (N/m) [0, inf), default 50 kN/m, prior log-uniform(1e3, 1e6);
    ``c_f`` (N s^q/m) [0, inf), default 2 kN s^q/m, prior log-uniform(1, 1e5);
    ``q`` (1) in (0, 1), default 0.3, prior uniform(0.05, 0.95).
    States: one per branch (m). Note: k_f duplicates a LinearSpring's k_d; use one.
    """

    name = "fractional_kelvin_voigt"
    equation = "G = k_f dx + c_f D^q dx, k* = k_f + c_f (i w)^q (springpot, 0 < q < 1)"
    params = (
        Param("k_f", "N/m", "static stiffness of the fractional Kelvin-Voigt element",
              5.0e4, (0.0, _INF), Prior("log-uniform", (1.0e3, 1.0e6))),
        Param("c_f", "N s^q/m", "springpot coefficient", 2.0e3, (0.0, _INF),
              Prior("log-uniform", (1.0, 1.0e5))),
        Param("q", "1", "fractional order (0 < q < 1)", 0.3, (0.0, 1.0),
              Prior("uniform", (0.05, 0.95)), strict=(True, True)),
    )
    dissipative = True
    linear = True
    _has_exact_option = True

    def __init__(self, band_hz=(1.0, 200.0), per_decade: float = 2.0,
                 margin_decades: float = 2.0):
        lo = as_param("band_hz", band_hz[0], unit="Hz")
        hi = as_param("band_hz", band_hz[1], unit="Hz")
        if hi <= lo:
            raise ParameterError("band_hz", "(f_lo, f_hi) with f_hi > f_lo", band_hz)
        self.band_hz = (float(lo), float(hi))
        self.per_decade = float(as_param("per_decade", per_decade))
        self.margin_decades = float(as_param("margin_decades", margin_decades,
                                             allow_zero=True))
        self._lr0, self._h, self.n_states = _fkv_grid(self.band_hz, self.per_decade,
                                                      self.margin_decades)
        self.state_names = tuple(f"q{i}" for i in range(self.n_states))

    def __repr__(self) -> str:
        return (f"FractionalKelvinVoigt(band_hz={self.band_hz}, per_decade={self.per_decade:g},"
                f" margin_decades={self.margin_decades:g})")

    @property
    def rates(self) -> np.ndarray:
        """Relaxation rates r_i (1/s) of the branches, shape (n_states,)."""
        return np.exp(self._lr0 + self._h * np.arange(self.n_states))

    def weights(self, q):
        """(branch weights (n_states,), spring g0, dashpot ginf) per unit c_f for order q."""
        w, g0, ginf = self._wq(q)
        return w, float(g0), float(ginf)

    def _wq(self, q):
        """Vectorised weights: q (...) -> w (..., n), g0 (...), ginf (...)."""
        q = np.asarray(q, dtype=float)
        n, h, lr0 = self.n_states, self._h, self._lr0
        cq = np.sin(q * np.pi) / np.pi
        lr = lr0 + h * np.arange(n)
        w = cq[..., None] * h * np.exp(q[..., None] * lr)
        rl, ru = math.exp(lr[0]), math.exp(lr[-1])
        g0 = cq * h * rl**q * np.exp(-q * h) / (1.0 - np.exp(-q * h))
        ginf = cq * h * ru ** (q - 1.0) * np.exp((q - 1.0) * h) / (1.0 - np.exp((q - 1.0) * h))
        return w, g0, ginf

    def force(self, theta, dx, dv, z=None):
        kf, cf, q = self._cols(theta)
        w, g0, ginf = self._wq(q)
        dxa = np.asarray(dx, float)
        shape = np.broadcast_shapes(kf.shape, dxa.shape, np.shape(dv))
        z = self._state(z, shape)
        return ((kf + cf * g0) * dxa + cf * ginf * np.asarray(dv, float)
                + cf * np.sum(w * (dxa[..., None] - z), axis=-1))

    def state_rate(self, theta, dx, dv, z):
        self._cols(theta)
        z = self._state(z)
        dxa = np.asarray(dx, float)[..., None] + 0.0 * np.asarray(dv, float)[..., None]
        return self.rates * (dxa - z) + 0.0 * np.asarray(theta, float)[..., :1]

    def tangent(self, theta, dx, dv, z=None):
        kf, cf, q = self._cols(theta)
        w, g0, ginf = self._wq(q)
        kx = kf + cf * (g0 + w.sum(axis=-1))
        kv = cf * ginf
        shape = np.broadcast_shapes(kx.shape, np.shape(dx), np.shape(dv))
        return np.broadcast_to(kx, shape).copy(), np.broadcast_to(kv, shape).copy()

    def kernel(self):
        return _fkv_kernels(self._lr0, self._h, self.n_states)[0]

    def tangent_kernel(self):
        return _fkv_kernels(self._lr0, self._h, self.n_states)[1]

    def complex_stiffness(self, theta, f_hz, *, exact: bool = True):
        """k* (N/m), shape B + (n_freq,): the exact law k_f + c_f (i w)^q (default), or
        with ``exact=False`` the Prony approximation the time-domain model realises."""
        kf, cf, q = self._cols(theta)
        iw = 1j * _freq_omega(f_hz)
        if exact:
            return kf[..., None] + cf[..., None] * iw ** q[..., None]
        w, g0, ginf = self._wq(q)
        r = self.rates
        br = np.sum(w[..., None, :] * iw[:, None] / (r + iw[:, None]), axis=-1)
        return kf[..., None] + cf[..., None] * (g0[..., None] + ginf[..., None] * iw + br)
