"""Reference integrator: scipy ``solve_ivp`` on the first-order form of Eq. 7.

    M x'' + C x' + K x + a G(a.x, a.v, z) = e_drive f1(t),    z' = zdot(a.x, a.v, z)

with the isolator's *total* force kernel (no linear / remainder split, unlike the compiled
path), adaptive steps (default DOP853, rtol 1e-10; atol 1e-3 rtol x the running maximum of
each state) restarted at every sample (the force's slope changes there), and the same
input model as the compiled integrator: f1 piecewise linear between
samples. Slow (a Python right-hand side); meant for verification and short records.

Status checks: terminal events for |x_i| > max_abs_x, |dx| > max_abs_dx and for the static
tangent dG/d(dx) (dv = 0) crossing zero (MULTIVALUED); a solver failure or non-finite
value is DIVERGED. Outputs from the sample interval containing the event on are zero.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from .status import Status

__all__ = ["integrate_reference"]


def integrate_reference(M, C, K, a_vec, drive, kern, tan, n_states, theta, force, fs_hz,
                        s0, z0, *, max_abs_x=1.0, max_abs_dx=math.inf, rtol=1e-10,
                        atol=None, solver="DOP853", events=None):
    """Integrate one parameter set; returns a dict of arrays (see ``sim.integrate.api``).

    Args:
        M, C, K: (n, n) structure without isolator; a_vec (n,); drive: DOF index.
        kern, tan: the isolator's total force and tangent kernels (numba, called from
            Python).
        theta: (n_params,); force: (N,) N at fs_hz; s0: (2 n,) [x0, v0]; z0: (n_states,).
        rtol: relative tolerance. atol: absolute tolerance per state, scalar or (2n + nz,);
            default: 1e-3 * rtol * (running maximum of |y_i|) per component, floored at
            the motion one sample of the largest force gives a free mass (F dt^2/m, F dt/m).
        solver: a ``solve_ivp`` method name ("DOP853", "RK45", "Radau"...).
        events: the isolator's event kernel ``ev(theta, dx, dv, z) -> bool`` or None;
            applied at the end of every sample interval (the compiled path applies it
            after every step: the two agree for substeps=1).
    """
    M = np.asarray(M, float)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    a = np.asarray(a_vec, float)
    C = np.asarray(C, float)
    K = np.asarray(K, float)
    theta = np.ascontiguousarray(theta, dtype=float)
    force = np.asarray(force, float)
    N = force.shape[0]
    nz = int(n_states)
    zbuf = np.zeros(max(nz, 1))
    zd = np.zeros(max(nz, 1))
    bf = Minv[:, drive]
    ba = Minv @ a
    Dx = -Minv @ K
    Dv = -Minv @ C

    def f_at(t):
        u = t * fs_hz
        k = min(max(int(u), 0), N - 2)
        w = u - k
        return force[k] * (1.0 - w) + force[k + 1] * w

    def rhs(t, y):
        x = y[:n]
        v = y[n:2 * n]
        zbuf[:nz] = y[2 * n:]
        dx = float(a @ x)
        dv = float(a @ v)
        G = kern(theta, dx, dv, zbuf, zd)
        out = np.empty_like(y)
        out[:n] = v
        out[n:2 * n] = Dx @ x + Dv @ v + bf * f_at(t) - ba * G
        out[2 * n:] = zd[:nz]
        return out

    def ev_x(t, y):
        return max_abs_x - np.max(np.abs(y[:n]))

    def ev_dx(t, y):
        return max_abs_dx - abs(float(a @ y[:n])) if math.isfinite(max_abs_dx) else 1.0

    def ev_tan(t, y):
        zbuf[:nz] = y[2 * n:]
        return tan(theta, float(a @ y[:n]), 0.0, zbuf)[0]

    for ev in (ev_x, ev_dx, ev_tan):
        ev.terminal = True
    y0 = np.concatenate([np.asarray(s0, float), np.asarray(z0, float)])
    t_eval = np.arange(N) / fs_hz
    out = {"status": int(Status.OK), "steps": 0}
    zbuf[:nz] = y0[2 * n:]
    if not np.all(np.isfinite(theta)):
        return _pack(out, np.zeros((0, y0.size)), t_eval, n, nz, Status.DIVERGED, rhs, a,
                     kern, theta)
    kt0 = tan(theta, float(a @ y0[:n]), 0.0, zbuf)[0]
    if kt0 < 0.0 or abs(float(a @ y0[:n])) > max_abs_dx:
        return _pack(out, np.zeros((0, y0.size)), t_eval, n, nz, Status.MULTIVALUED, rhs, a,
                     kern, theta)
    # one solve per sample interval: the force's slope changes at every sample (a kink
    # the error control would otherwise have to find); atol follows the running maximum.
    run_max = np.abs(y0).copy()
    dt = 1.0 / fs_hz
    fmax = float(np.max(np.abs(force)))
    mmax = float(np.max(np.abs(np.diag(M))))
    floor = np.full(y0.size, 1e-20)
    floor[:n] = max(fmax * dt * dt / mmax, 1e-20)
    floor[n:2 * n] = max(fmax * dt / mmax, 1e-20)
    if fmax == 0.0 and not np.any(y0):
        floor[:] = 1.0
    Y = np.zeros((N, y0.size))
    Y[0] = y0
    y = y0.copy()
    status = Status.OK
    steps = 0
    nv = N
    for k in range(N - 1):
        tol = atol if atol is not None else 1e-3 * rtol * np.maximum(run_max, floor)
        sol = solve_ivp(rhs, (t_eval[k], t_eval[k + 1]), y, method=solver, rtol=rtol,
                        atol=tol, events=(ev_x, ev_dx, ev_tan))
        steps += int(len(sol.t) - 1)
        if sol.status == 1:
            hit = [i for i, te in enumerate(sol.t_events) if te.size]
            status = Status.DIVERGED if hit[0] == 0 else Status.MULTIVALUED
            nv = k + 1
            break
        y = sol.y[:, -1]
        if sol.status != 0 or not np.all(np.isfinite(y)):
            status = Status.DIVERGED
            nv = k + 1
            break
        if events is not None and nz:
            zbuf[:nz] = y[2 * n:]
            if events(theta, float(a @ y[:n]), float(a @ y[n:2 * n]), zbuf):
                y = y.copy()
                y[2 * n:] = zbuf[:nz]
        Y[k + 1] = y
        np.maximum(run_max, np.abs(y), out=run_max)
    out["steps"] = steps
    Y = Y[:nv]
    return _pack(out, Y, t_eval, n, nz, status, rhs, a, kern, theta)


def _pack(out, Y, t_eval, n, nz, status, rhs, a, kern, theta):
    N = t_eval.size
    nv = Y.shape[0]
    x = np.zeros((N, n))
    v = np.zeros((N, n))
    acc = np.zeros((N, n))
    z = np.zeros((N, nz))
    dx = np.zeros(N)
    G = np.zeros(N)
    zb = np.zeros(max(nz, 1))
    zd = np.zeros(max(nz, 1))
    for k in range(nv):
        y = Y[k]
        x[k] = y[:n]
        v[k] = y[n:2 * n]
        z[k] = y[2 * n:]
        acc[k] = rhs(t_eval[k], y)[n:2 * n]
        dx[k] = a @ y[:n]
        zb[:nz] = y[2 * n:]
        G[k] = kern(theta, dx[k], float(a @ y[n:2 * n]), zb, zd)
    out.update(x=x, v=v, a=acc, z=z, dx=dx, G=G, status=int(status), n_valid=nv)
    return out
