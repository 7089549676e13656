"""Compiled fixed point for the common case: one-DOF structure, memoryless isolator.

Same algorithm as :func:`sim.linearize.core.equivalent_linearization` (split
Gauss-Hermite moments of the additive memoryless law, exact band-limited variances from the
two poles of m s^2 + c s + k, fixed-point iteration, MULTIVALUED tangent check), written
as one numba loop over the parameter sets that calls the isolator's compiled *remainder*
kernels (``Isolator.remainder_kernel``: every element except LinearSpring and
ViscousDamper). Used when the structure has one DOF, the isolator has no internal states
and its non-linear part is additive in (dx, dv); results agree with the numpy path to
rounding (tested).
"""

from __future__ import annotations

import cmath
import functools
import math

import numpy as np

from ..jit import cached_closure, cached_njit

__all__ = ["sdof_fixed_point"]


@cached_njit
def _variances(m, k, c, G0, wlo, whi):
    """(ok, sigma_x^2, sigma_v^2) of m x'' + c x' + k x = f, flat PSD G0 on [wlo, whi]."""
    disc = cmath.sqrt(complex(c * c - 4.0 * m * k))
    l1 = (-c + disc) / (2.0 * m)
    l2 = (-c - disc) / (2.0 * m)
    scale = abs(l1) + abs(l2)
    if not (l1.real < -1e-12 * scale and l2.real < -1e-12 * scale) or \
            abs(l1 - l2) <= 1e-12 * scale:
        return False, 0.0, 0.0
    lam = (l1, l2)
    r1 = 1.0 / (m * (l1 - l2))
    rx = (r1, -r1)
    rv = (l1 * r1, -l2 * r1)
    I1 = [0j, 0j]
    for r in range(2):
        I1[r] = -1j * (cmath.log(1j * whi - lam[r]) - cmath.log(1j * wlo - lam[r]))
    sx = 0j
    sv = 0j
    for r in range(2):
        for q in range(2):
            t = -(I1[r] + I1[q].conjugate()) / (lam[r] + lam[q].conjugate())
            sx += rx[r] * rx[q].conjugate() * t
            sv += rv[r] * rv[q].conjugate() * t
    vx = G0 / (2.0 * math.pi) * sx.real
    vv = G0 / (2.0 * math.pi) * sv.real
    if not (vx > 0.0 and vv > 0.0 and math.isfinite(vx) and math.isfinite(vv)):
        return False, 0.0, 0.0
    return True, vx, vv


@functools.cache
def sdof_fixed_point(force, tangent):
    """The compiled loop for remainder kernels (force, tangent); cached per pair."""

    @cached_closure("linearize_sdof", nogil=True)
    def run(T, m, kS, cS, k_lin, c_lin, G0, wlo, whi, u, w, dep_x, dep_v, tol, max_iter,
            msig, k_out, c_out, sx_out, sv_out, err_out, it_out, st_out):
        N = T.shape[0]
        nq = u.size
        z = np.zeros(0)
        zd = np.zeros(0)
        rx = np.empty(nq)
        rv = np.empty(nq)
        nmv = 4 * int(math.ceil(msig)) + 1
        for i in range(N):
            if st_out[i] != 0:
                continue
            th = T[i]
            k = k_lin[i]
            c = c_lin[i]
            ok, vx, vv = _variances(m[i], kS[i] + k, cS[i] + c, G0[i], wlo[i], whi[i])
            if not ok:
                tx, tv = tangent(th, 0.0, 0.0, z)
                k0 = k + (tx if math.isfinite(tx) else 0.0)
                c0 = c + (tv if math.isfinite(tv) else 0.0)
                ok, vx, vv = _variances(m[i], kS[i] + k0, cS[i] + c0, G0[i], wlo[i],
                                        whi[i])
                if not ok:
                    st_out[i] = 2
                    continue
            sx = math.sqrt(vx)
            sv = math.sqrt(vv)
            g0 = force(th, 0.0, 0.0, z, zd)
            conv = False
            err = 0.0
            for it in range(max_iter):
                kn = 0.0
                cn = 0.0
                m1 = m2 = e1 = e2 = 0.0
                if dep_x:
                    for q in range(nq):
                        rx[q] = force(th, sx * u[q], 0.0, z, zd) - g0
                        kn += w[q] * u[q] * rx[q]
                    kn /= sx
                    for q in range(nq):
                        r = rx[q] - kn * sx * u[q]
                        m1 += w[q] * r
                        e1 += w[q] * r * r
                if dep_v:
                    for q in range(nq):
                        rv[q] = force(th, 0.0, sv * u[q], z, zd) - g0
                        cn += w[q] * u[q] * rv[q]
                    cn /= sv
                    for q in range(nq):
                        r = rv[q] - cn * sv * u[q]
                        m2 += w[q] * r
                        e2 += w[q] * r * r
                err = g0 * g0 + e1 + e2 + 2.0 * (g0 * m1 + g0 * m2 + m1 * m2)
                k = k_lin[i] + kn
                c = c_lin[i] + cn
                it_out[i] = it + 1
                if not (math.isfinite(kn) and math.isfinite(cn)) or k <= 0.0:
                    st_out[i] = 2
                    break
                ok, vx, vv = _variances(m[i], kS[i] + k, cS[i] + c, G0[i], wlo[i], whi[i])
                if not ok:
                    st_out[i] = 2
                    break
                sx2 = math.sqrt(vx)
                sv2 = math.sqrt(vv)
                change = max(abs(math.log(sx2 / sx)), abs(math.log(sv2 / sv)))
                sx = sx2
                sv = sv2
                if change < tol:
                    conv = True
                    break
            k_out[i] = k
            c_out[i] = c
            err_out[i] = err
            if st_out[i] != 0:
                continue
            sx_out[i] = sx
            sv_out[i] = sv
            if not conv:
                st_out[i] = 1
                continue
            for j in range(nmv):
                x = sx * (-msig + 2.0 * msig * j / (nmv - 1))
                kt = k_lin[i] + tangent(th, x, 0.0, z)[0]
                if not kt > 0.0:
                    st_out[i] = 3
                    break

    return run
