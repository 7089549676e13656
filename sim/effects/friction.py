"""Friction elements: smoothed Coulomb friction and Berg's rubber friction model.

:class:`CoulombFriction` -- G = F_c tanh(dv / v_eps). ``v_eps`` (m/s) is a numerical
smoothing setting, not a calibrated parameter (constructor argument, default 1e-3 m/s,
about 2 % of the paper's velocity amplitudes of ~0.05 m/s). As v_eps -> 0 it tends to
ideal Coulomb friction F_c sign(dv), whose energy per harmonic cycle is 4 F_c X; the
smoothed law dissipates less, the deficit vanishing like O(v_eps / V). The smoothing
gives dG/d(dv) = F_c / v_eps at dv = 0: explicit integrators need a step small enough
for that damping rate (m / (F_c / v_eps)).

:class:`BergFriction` -- M. Berg, "A non-linear rubber spring model for rail vehicle
dynamics analysis", Vehicle System Dynamics 30 (1998) 197-212. The friction force F_f
after the last velocity reversal at (x_s, F_fs) follows, with a = F_fs / F_f_max,

    increasing dx:  F_f = F_fs + (x - x_s) (F_f_max - F_fs) / (x_2 (1 - a) + (x - x_s))
    decreasing dx:  F_f = F_fs + (x - x_s) (F_f_max + F_fs) / (x_2 (1 + a) - (x - x_s))

where F_f_max (N) is the maximum friction force and x_2 (m) the displacement needed to
go from F_f = 0 to F_f_max / 2 (on the virgin curve from the origin). Every branch starts
with the same tangent F_f_max / x_2 and tends to +-F_f_max; as x_2 -> 0 the model tends
to Coulomb friction F_f_max sign(dv).

Differential (state) form used here, so that integrators carry it as states
z = (F_f N, F_fs N, d 1):

    dF_f/dt = dv F_f_max (F_f_max - s F_f)^2 / (x_2 (F_f_max - s F_fs)^2),  s = sign(dv)

(differentiate the branch law and eliminate x - x_s), with dF_fs/dt = dd/dt = 0. The
memory (F_fs, and d = the direction of the current branch, 0 on the virgin curve) changes
only at velocity reversals: the *event kernel* sets F_fs = F_f and d = s when sign(dv)
differs from d. Integrators call it after each accepted step (a reversal is then located
to within one step). Within a step whose stages see the new direction before the event
is applied, the rate uses F_fs = F_f (a branch starting at the current point), which is
the correct tangent F_f_max / x_2 at a reversal.

Under an imposed motion (component test, restoring-force likelihood) the state equation
has a closed form between reversals (``path_kernel``: exact, O(1) per sample, no RK4).
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

from .._validate import as_param
from ..jit import cached_njit
from .base import Element, Param, Prior

__all__ = ["CoulombFriction", "BergFriction", "berg_branch"]

_INF = math.inf


# ---------------------------------------------------------------------------------------
@functools.cache
def _coulomb_kernels(v_eps: float):
    @numba.njit(error_model="numpy")
    def kern(theta, dx, dv, z, zdot):
        return theta[0] * math.tanh(dv / v_eps)

    @numba.njit(error_model="numpy")
    def tan(theta, dx, dv, z):
        t = math.tanh(dv / v_eps)
        return 0.0, theta[0] * (1.0 - t * t) / v_eps

    return kern, tan


class CoulombFriction(Element):
    """Smoothed Coulomb friction G = F_c tanh(dv / v_eps) (see module docstring).

    Args:
        v_eps: smoothing velocity (m/s), > 0, default 1e-3.

    Parameter ``F_c`` (N), bounds [0, inf), default 1 N, prior log-uniform(0.01, 100).
    """

    name = "coulomb_friction"
    equation = "G = F_c tanh(dv / v_eps) -> F_c sign(dv) as v_eps -> 0"
    params = (Param("F_c", "N", "Coulomb (sliding) friction force", 1.0, (0.0, _INF),
                    Prior("log-uniform", (0.01, 100.0))),)
    dissipative = True

    def __init__(self, v_eps: float = 1.0e-3):
        self.v_eps = float(as_param("v_eps", v_eps, unit="m/s"))

    def __repr__(self) -> str:
        return f"CoulombFriction(v_eps={self.v_eps:g})"

    def force(self, theta, dx, dv, z=None):
        (fc,) = self._cols(theta)
        v = np.asarray(dv, dtype=float) + 0.0 * np.asarray(dx, dtype=float)
        return fc * np.tanh(v / self.v_eps)

    def tangent(self, theta, dx, dv, z=None):
        (fc,) = self._cols(theta)
        v = np.asarray(dv, dtype=float) + 0.0 * np.asarray(dx, dtype=float)
        kv = fc * (1.0 - np.tanh(v / self.v_eps) ** 2) / self.v_eps
        return np.zeros_like(kv), kv

    def kernel(self):
        return _coulomb_kernels(self.v_eps)[0]

    def tangent_kernel(self):
        return _coulomb_kernels(self.v_eps)[1]


# ---------------------------------------------------------------------------------------
@cached_njit(error_model="numpy")
def _berg_branch_terms(fm, s, f, fs):
    """(w, D) of a Berg branch of direction s at force f after a reversal at fs: the
    remaining force headroom w = F_f_max - s F (>= 0: a state past F_f_max, e.g. after a
    large RK4 step, stops the branch instead of reversing it) and D = F_f_max - s F_fs
    (>= 1e-12 F_f_max: a reversal at the limit keeps a finite initial stiffness). Shared
    by the ODE kernel and the path kernel, which must clamp alike to agree."""
    den = fm - s * fs
    if den < 1e-12 * fm:
        den = 1e-12 * fm
    w = fm - s * f
    if w < 0.0:
        w = 0.0
    return w, den


@cached_njit(error_model="numpy")
def _berg_kernel(theta, dx, dv, z, zdot):
    fm = theta[0]
    x2 = theta[1]
    f = z[0]
    zdot[0] = 0.0
    zdot[1] = 0.0
    zdot[2] = 0.0
    if dv == 0.0:
        return f
    s = 1.0 if dv > 0.0 else -1.0
    d = z[2]
    sref = z[1] if (d == s or d == 0.0) else f
    num, den = _berg_branch_terms(fm, s, f, sref)
    zdot[0] = dv * fm * num * num / (x2 * den * den)
    return f


@cached_njit(error_model="numpy")
def _berg_tangent(theta, dx, dv, z):
    return 0.0, 0.0


@cached_njit(error_model="numpy")
def _berg_event(theta, dx, dv, z):
    if dv == 0.0:
        return False
    s = 1.0 if dv > 0.0 else -1.0
    if z[2] == s:
        return False
    if z[2] != 0.0:
        z[1] = z[0]
    z[2] = s
    return True


@cached_njit(error_model="numpy")
def _berg_path(theta, px, pdir, pk, z, F, KT, Z, store):
    """Closed-form Berg force along an imposed motion (path kernel, ``sim.effects.base``).

    On a piece of direction s the state equation is dF/du = F_f_max w^2 / (x_2 D^2) with
    w = F_f_max - s F (clamped >= 0 as the kernel), D = F_f_max - s F_fs (>= 1e-12 F_f_max)
    and u the displacement: 1/w grows linearly in s u, so from the point (x_a, F_a) where
    the branch started, F = F_a + u F_f_max w_a^2 / (x_2 D^2 + s F_f_max w_a u),
    u = x - x_a (s u >= 0 on the branch: the denominator stays >= x_2 D^2). For
    F_a = F_fs this is Berg's branch (``berg_branch``). A piece whose direction differs
    from d applies ``_berg_event`` (F_fs = F, d = s; on the virgin curve d = 0 -> s only)
    and anchors a new branch at its start. About 10 flops per node, no state integration.
    """
    fm = theta[0]
    x2 = theta[1]
    fs = z[1]
    d = z[2]
    xa = px[0]
    fa = z[0]
    s = 0.0  # direction of the current anchored branch (0: none yet, F constant)
    A = 0.0
    B = 1.0
    C = 0.0
    for n in range(px.shape[0]):
        if s != 0.0:
            u = px[n] - xa
            f = fa + u * A / (B + s * C * u)
        else:
            f = fa
        k = pk[n]
        if k >= 0:
            F[k] += f
            if store:
                Z[k, 0] = f
                Z[k, 1] = fs
                Z[k, 2] = d
        sn = pdir[n]
        if sn != 0.0 and sn != s:
            if d != sn:
                if d != 0.0:
                    fs = f
                d = sn
            s = sn
            xa = px[n]
            fa = f
            w, den = _berg_branch_terms(fm, s, f, fs)
            A = fm * w * w
            B = x2 * den * den
            C = fm * w
    if s != 0.0:
        u = px[px.shape[0] - 1] - xa
        z[0] = fa + u * A / (B + s * C * u)
    z[1] = fs
    z[2] = d


def berg_branch(F_f_max, x_2, F_fs, u):
    """Berg's closed-form branch (N): friction force a signed distance u (m) after a
    reversal at force F_fs (u > 0 increasing, u < 0 decreasing dx). Broadcasts."""
    fm, x2, fs, u = (np.asarray(a, dtype=float) for a in (F_f_max, x_2, F_fs, u))
    a = fs / fm
    pos = u >= 0.0
    den = np.where(pos, x2 * (1.0 - a) + u, x2 * (1.0 + a) - u)
    out = fs + u * np.where(pos, fm - fs, fm + fs) / den
    return float(out) if out.ndim == 0 else out


class BergFriction(Element):
    """Berg (1998) rubber friction with reversal memory (see module docstring).

    Parameters:
        F_f_max (N): maximum friction force, > 0, default 2 N, prior log-uniform(0.01, 100).
        x_2 (m): displacement from F_f = 0 to F_f_max / 2, > 0, default 20 um, prior
            log-uniform(1e-6, 1e-3). Initial branch stiffness F_f_max / x_2 (100 kN/m by
            default, comparable to k_d).

    States: F_f (N, the force), F_fs (N, force at the last reversal), d (1, direction of
    the current branch: +1, -1, 0 on the virgin curve). Has events (``event_kernel``).
    """

    name = "berg_friction"
    equation = ("Berg 1998: F_f = F_fs + (x - x_s)(F_f_max -+ F_fs)/(x_2 (1 -+ F_fs/F_f_max) "
                "+- (x - x_s)); differential form dF_f/dt = dv F_f_max (F_f_max - s F_f)^2 "
                "/ (x_2 (F_f_max - s F_fs)^2)")
    params = (
        Param("F_f_max", "N", "maximum friction force", 2.0, (0.0, _INF),
              Prior("log-uniform", (0.01, 100.0)), strict=(True, False)),
        Param("x_2", "m", "displacement to reach F_f_max/2 from F_f = 0", 2.0e-5,
              (0.0, _INF), Prior("log-uniform", (1.0e-6, 1.0e-3)), strict=(True, False)),
    )
    n_states = 3
    state_names = ("F_f", "F_fs", "d")
    has_events = True
    dissipative = True

    def force(self, theta, dx, dv, z=None):
        self._cols(theta)
        shape = np.broadcast_shapes(np.shape(theta)[:-1], np.shape(dx), np.shape(dv))
        z = self._state(z, shape)
        return np.broadcast_to(z[..., 0], np.broadcast_shapes(shape, z.shape[:-1])).copy()

    def state_rate(self, theta, dx, dv, z):
        fm, x2 = self._cols(theta)
        z = self._state(z)
        v = np.asarray(dv, dtype=float) + 0.0 * np.asarray(dx, dtype=float)
        f, fs, d = z[..., 0], z[..., 1], z[..., 2]
        s = np.sign(v)
        sref = np.where((d == s) | (d == 0.0), fs, f)
        den = np.maximum(fm - s * sref, 1e-12 * fm)
        num = np.maximum(fm - s * f, 0.0)
        rate = v * fm * num**2 / (x2 * den**2)
        shape = np.broadcast_shapes(rate.shape, z.shape[:-1])
        out = np.zeros(shape + (3,))
        out[..., 0] = rate
        return out

    def tangent(self, theta, dx, dv, z=None):
        self._cols(theta)
        shape = np.broadcast_shapes(np.shape(theta)[:-1], np.shape(dx), np.shape(dv))
        return np.zeros(shape), np.zeros(shape)

    def apply_events(self, theta, dx, dv, z):
        z = np.array(self._state(z), dtype=float)
        v = np.broadcast_to(np.asarray(dv, dtype=float), z.shape[:-1])
        s = np.sign(v)
        rev = (s != 0.0) & (z[..., 2] != s)
        z[..., 1] = np.where(rev & (z[..., 2] != 0.0), z[..., 0], z[..., 1])
        z[..., 2] = np.where(rev, s, z[..., 2])
        return z

    def kernel(self):
        return _berg_kernel

    def tangent_kernel(self):
        return _berg_tangent

    def event_kernel(self):
        return _berg_event

    def path_kernel(self):
        return _berg_path
