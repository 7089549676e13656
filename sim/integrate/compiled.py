"""Compiled (numba) integrator of Eq. 7 with any composition of isolator effects.

Scheme (per step h = 1 / (fs_hz * substeps)):

* the linear structure plus the isolator's linear elements are advanced *exactly* by the
  discrete state-space matrices of :mod:`sim.integrate.discrete` (matrix exponential; the
  piecewise-linear force is exact) -- no stability limit from stiff k_d or from the beam's
  high (rotational) modes, unlike the explicit RKF45 of the paper (§7);
* the isolator's non-linear remainder r = G - k_lin dx - c_lin dv (the composite's
  ``remainder_kernel``: every element but LinearSpring / ViscousDamper) is an input to that
  exact map, interpolated over the step by the quadratic through r_{k-1}, r_k, r_{k+1}
  (``order=3``, exponential Adams-Moulton 3, global error O(h^3)) or the line through
  r_k, r_{k+1} (``order=2``, exponential trapezoid: A-stable, no energy drift, O(h^2)).
  The implicit equation for r_{k+1} (a scalar, since the isolator acts along one vector)
  is solved by one Newton step from a quadratic extrapolation, with the tangent kernel.
  For ``order=3`` the step is UNSTABLE_STEP when h^2 |dG_r/d(dx)| a.M^-1.a > 1 (the
  AM3 rule's growth for stiff hardening remainders, ~0.013 (w_r h)^4 per step, is no
  longer negligible there);
* ``order=4``: the force is the cubic through the four samples u_{i-1} .. u_{i+2} around
  each sample interval [t_i, t_{i+1}] (one-sided at the ends: u_0 .. u_3 on the first
  interval, u_{N-4} .. u_{N-1} on the last; interpolation error O(h^4) on every interval,
  the one-sided ones only with a larger constant, so the global order stays 4; records of
  N < 4 samples fall back to the first-order hold), integrated exactly through the
  4-block exponential of :mod:`sim.integrate.discrete` (with substeps the same cubic is
  re-expanded on every substep). ``force_degree=5``: the quintic through the 6 samples
  u_{i-2} .. u_{i+3} instead (one-sided at the ends; N < 6 -> first-order hold), input
  error O(h^6) -- the cubic's error constant (its step integral is off by
  11/720 h^5 u'''') is ~20x that of the Richardson-extrapolated first-order hold, so with
  the cubic the input, not the remainder, can dominate. The remainder is interpolated by
  the cubic through r_{k-2}, r_{k-1}, r_k, r_{k+1} (exponential Adams-Moulton 4, O(h^4));
  r_{k+1} by one Newton step from the cubic extrapolation 4 r_k - 6 r_{k-1} + 4 r_{k-2}
  - r_{k-3} (quadratic while only 3 values exist). Start-up (and after an event): trapezoid on
  the 1st step, AM3 on the 2nd, AM4 from the 3rd (their local errors are a one-off
  O(h^3) term, negligible from rest, where r and its first derivatives vanish). States
  z stay at AB3/AM3 PECE (order 3; the target of order 4 is stateless Eq. 8). Measured:
  linear s.d.o.f. under a sum of sines, error / 14-16 per step halving (order 3: / 4,
  its first-order-hold input). A remainder that is only C^1 in time -- Eq. 8's
  -gamma dx |dx| (alpha = 2) has a jump of d^2 r/dt^2 at every zero crossing of dx --
  adds an O(h^3) term per crossing (the interpolant straddles the kink) with a small
  constant: measured ratios 12-13 at coarse steps falling towards 8 at fine ones
  (alpha = 3: 14-16). UNSTABLE_STEP when h^2 dG_r/d(dx) a.M^-1.a > 0.5 for hardening
  (``AM4_STEP_LIMIT``) or < -1 for softening remainders (as AM3). Derivation (as for AM3): linear
  test problem, one DOF, the linear part k_lin = m w0^2 exact and the remainder a
  hardening spring m w_r^2 through the rule; the spectral radius rho of the step's
  companion matrix gives the spurious growth rho - 1 per step. Pure remainder (w0 = 0):
  AM3 ~0.020 (w_r h)^4, AM4 ~0.011 (w_r h)^6 -- AM4 grows less than AM3 for every
  w_r h <= 1 while w0 h <= 1. For w0 h in (1, 20] (a stiff linear part near the step's
  Nyquist rate) AM4 grows more: the worst growth over w0 h at the AM3 limit w_r h = 1 is
  0.111 per step for AM3 but 0.169 for AM4 (undamped; 0.050 / 0.108 at 2 % damping), and
  at (w_r h)^2 = 0.5 it is 0.088 (0.027) -- below AM3's budget, hence 0.5 (w_r h <= 0.71).
  Softening remainders (w_r^2 < 0, w_r < w0: else MULTIVALUED) damp instead: the worst
  growth over w0 h in (0, 20], |w_r h| <= 1 is 0.019 per step for AM4, 0.036 for AM3,
  so AM4 keeps AM3's limit 1 there (Eq. 8 with gamma > 0 at fs = 256 Hz reaches 0.55);
* internal states z (hysteresis, relaxation) are integrated alongside by the AB3/AM3
  predictor-corrector in PECE mode (order 3; stable for h |dz'/dz| < 1.73);
* elements with discrete events (``event_kernel``) update z after every step; when one
  fires, the remainder is re-evaluated and the multistep history restarts.

Each step costs one force-kernel and one tangent-kernel call for stateless isolators (two
force-kernel calls with states). The static tangent from the same call gives the
MULTIVALUED check (dG/d(dx) at dv = 0, Richards & Singh §7, Eq. 8).

Batches loop over parameter sets in compiled code (``nogil``: the API runs chunks of sets on
threads); every set writes only its own slice and the arithmetic is the same as a single
call, so results are deterministic and identical to a loop of single calls. (A serial
driver on Python threads compiles ~3x faster than a ``parallel=True`` prange driver.)
The driver of each composition is cached on disk across processes
(``sim.jit.cached_closure``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..jit import cached_closure
from .status import Status

__all__ = ["get_core", "Z_STIFFNESS_LIMIT", "Z_CHECK_EVERY", "NEWTON_MIN_DENOMINATOR",
           "AM3_STEP_LIMIT", "AM4_STEP_LIMIT"]

#: h |dz'/dz| above this flags UNSTABLE_STEP (PECE AB3/AM3 real stability limit is 1.728).
Z_STIFFNESS_LIMIT = 1.5
#: the state stiffness is estimated by finite differences every this many steps.
Z_CHECK_EVERY = 16
#: the implicit remainder equation 1 - dR/dr must stay above this (else UNSTABLE_STEP).
NEWTON_MIN_DENOMINATOR = 0.5

_OK = int(Status.OK)
_DIV = int(Status.DIVERGED)
_MV = int(Status.MULTIVALUED)
_UNST = int(Status.UNSTABLE_STEP)

#: step test of the remainder's interpolation rule: UNSTABLE_STEP when
#: h^2 |dG_r/d(dx)| a.M^-1.a exceeds this (AM3, order 3, and AM4 for softening remainders;
#: AM4, order 4, for hardening ones, dG_r/d(dx) > 0: module doc).
AM3_STEP_LIMIT = 1.0
AM4_STEP_LIMIT = 0.5

#: (3, 4, 4) monomial coefficients (rows 1, sigma, sigma^2, sigma^3) of the cubic through
#: 4 force samples (columns) at sigma = -c, 1 - c, 2 - c, 3 - c for c = 0, 1, 2 (c: the
#: interval's position in its stencil; 1 = centred, 0 = first interval, 2 = last one)
_FCUB = np.ascontiguousarray(np.stack([
    np.linalg.inv(np.vander(np.arange(4.0) - c, 4, increasing=True)) for c in range(3)]))
#: (5, 6, 6) the same for the quintic through 6 samples (``force_degree=5``; c = 2 centred)
_FQUI = np.ascontiguousarray(np.stack([
    np.linalg.inv(np.vander(np.arange(6.0) - c, 6, increasing=True)) for c in range(5)]))
#: binomial coefficients C(q, p) (re-expanding the force polynomial on a substep)
_BINOM = np.array([[math.comb(q, p) for p in range(6)] for q in range(6)], dtype=float)

_CORES: dict = {}


@njit
def _no_event(theta, dx, dv, z):
    return False


def get_core(kern, tan, n_states: int, n_dof: int, events=None, n_lin_states: int = 0):
    """The compiled batch driver for one isolator composition and DOF count (cached).

    Args:
        kern, tan: the isolator's remainder force and tangent kernels (full theta, z).
        n_states, n_dof: compile-time constants of the driver (fixed-length loops that
            LLVM unrolls and vectorises).
        events: the event kernel ``ev(theta, dx, dv, z) -> bool`` or None (no events).
        n_lin_states: linear internal states carried in the exact part (s = [x, v, z_lin]);
            only whether it is > 0 is a compile-time constant (one core serves every count).
    """
    key = (kern, tan, int(n_states), int(n_dof), events, int(n_lin_states) > 0)
    core = _CORES.get(key)
    if core is None:
        core = _make_core(kern, tan, int(n_states), int(n_dof), events, int(n_lin_states))
        _CORES[key] = core
    return core


#: fast-math flags that keep IEEE NaN/inf semantics (the status checks rely on them):
#: fused multiply-add and reassociation (vectorised dot products). Deterministic for a
#: given build; batch and single calls run the same machine code.
_FASTMATH = {"contract", "reassoc", "nsz", "arcp"}


def _make_core(kern, tan, n_states, n_dof, events, n_lin):  # noqa: C901 - one loop
    has_ev = events is not None
    ev = events if has_ev else _no_event
    nz = n_states
    n = n_dof
    has_lin = n_lin > 0
    S_const = 2 * n
    nzb = max(nz, 1)
    has_z = nz > 0
    zlim = Z_STIFFNESS_LIMIT
    zevery = Z_CHECK_EVERY
    dmin = NEWTON_MIN_DENOMINATOR
    lim3 = AM3_STEP_LIMIT
    lim4 = AM4_STEP_LIMIT

    @njit(cache=False, fastmath=_FASTMATH, error_model="numpy")
    def run_one(theta, Phi, gf0, gf1, grn, grc, grp, grn1, grc1, gf2, gf3, gf4, gf5, g4n,
                g4c, g4p, g4pp, Ds, gs, bf, br, avec, kl, force, m, h, s0, z0, max_x, max_dx,
                order, fdeg,
                rec_x, rec_v, rec_a, X, V, Acc, DX, GG, Z, ZL):
        N = force.shape[0]
        S = s0.shape[0] if has_lin else S_const
        nzl = S - 2 * n
        s = s0.copy()
        sn = np.empty(S)
        fv = np.zeros(S)
        z = np.zeros(nzb)
        zp = np.zeros(nzb)
        zd0 = np.zeros(nzb)
        zd1 = np.zeros(nzb)
        zd2 = np.zeros(nzb)
        zdn = np.zeros(nzb)
        zt = np.zeros(nzb)
        zdt = np.zeros(nzb)
        zscale = np.zeros(nzb)
        for i in range(nz):
            z[i] = z0[i]
            zscale[i] = max(abs(z0[i]), 1e-300)
        # scalar sensitivities of dx, dv to r_{k+1}
        gxq = 0.0
        gvq = 0.0
        gxl = 0.0
        gvl = 0.0
        gx4 = 0.0
        gv4 = 0.0
        for i in range(n):
            gxq += avec[i] * grn[i]
            gvq += avec[i] * grn[n + i]
            gxl += avec[i] * grn1[i]
            gvl += avec[i] * grn1[n + i]
            gx4 += avec[i] * g4n[i]
            gv4 += avec[i] * g4n[n + i]
        dx = 0.0
        dv = 0.0
        for i in range(n):
            dx += avec[i] * s[i]
            dv += avec[i] * s[n + i]
        r0 = kern(theta, dx, dv, z, zd0)
        r1 = 0.0
        r2 = 0.0
        r3 = 0.0
        status = _OK
        kr, cr = tan(theta, dx, 0.0, z)
        kt = kl + kr
        if not (math.isfinite(r0) and math.isfinite(kt)):
            status = _DIV
        elif kt < 0.0 or abs(dx) > max_dx:
            status = _MV
        for i in range(S):
            for q in range(S):
                if not math.isfinite(Phi[i, q]):
                    return _DIV, 0, 0
        for i in range(theta.shape[0]):
            if not math.isfinite(theta[i]):
                return _DIV, 0, 0
        nhist = 1
        quad = order >= 3
        quart = order == 4
        nmax = 4 if quart else 3
        nf = fdeg + 1  # force stencil: 4 (cubic) or 6 (quintic) samples
        cub = quart and N >= nf  # polynomial force input (else first-order hold)
        cc = np.zeros(6)
        dd = np.zeros(6)
        wr2 = 0.0  # a . M^-1 . a (1/kg): w_r^2 = |dG_r/d(dx)| wr2
        for i in range(n):
            wr2 -= avec[i] * br[i]
        steps = 0
        n_valid = 0
        for k in range(N):
            if k > 0:
                fa0 = force[k - 1]
                dfk = force[k] - fa0
                if cub:
                    # cubic (quintic) through 4 (6) force samples around the interval
                    # [t_{k-1}, t_k]: monomial coefficients in sigma = (t - t_{k-1}) fs
                    i0 = min(max(k - nf // 2, 0), N - nf)
                    ci = k - 1 - i0
                    for p in range(6):
                        cc[p] = 0.0
                    if nf == 4:
                        for q in range(4):
                            fq = force[i0 + q]
                            for p in range(4):
                                cc[p] += _FCUB[ci, p, q] * fq
                    else:
                        for q in range(6):
                            fq = force[i0 + q]
                            for p in range(6):
                                cc[p] += _FQUI[ci, p, q] * fq
                for j in range(m):
                    fa = fa0 + dfk * (j / m)
                    fb = fa0 + dfk * ((j + 1) / m)
                    df = fb - fa
                    if quart:
                        if cub and m == 1:
                            for p in range(6):
                                dd[p] = cc[p]
                        elif cub:
                            # the polynomial over substep j in s = sigma m - j (0 <= s <= 1):
                            # d_p = m^-p sum_q C(q, p) (j / m)^(q - p) c_q
                            ta = j / m
                            tb = 1.0 / m
                            tp = 1.0
                            for p in range(6):
                                acc = 0.0
                                w = 1.0
                                for q in range(p, 6):
                                    acc += _BINOM[q, p] * w * cc[q]
                                    w *= ta
                                dd[p] = tp * acc
                                tp *= tb
                        else:
                            for p in range(6):
                                dd[p] = 0.0
                            dd[0] = fa
                            dd[1] = df
                        for i in range(S):
                            fv[i] = (gf0[i] * dd[0] + gf1[i] * dd[1] + gf2[i] * dd[2]
                                     + gf3[i] * dd[3] + gf4[i] * dd[4] + gf5[i] * dd[5])
                    # exact linear part + known inputs
                    use_q = quad and nhist >= 2
                    use4 = quart and nhist >= 3
                    if use4:
                        # exponential AM4: cubic through r_{k-2}, r_{k-1}, r_k, r_{k+1}
                        for i in range(S):
                            acc = fv[i] + g4c[i] * r0 + g4p[i] * r1 + g4pp[i] * r2
                            for q in range(S):
                                acc += Phi[i, q] * s[q]
                            sn[i] = acc
                        gx = gx4
                        gv = gv4
                        if nhist >= 4:
                            rp = 4.0 * r0 - 6.0 * r1 + 4.0 * r2 - r3
                        else:
                            rp = 3.0 * r0 - 3.0 * r1 + r2
                    elif use_q and quart:
                        for i in range(S):
                            acc = fv[i] + grc[i] * r0 + grp[i] * r1
                            for q in range(S):
                                acc += Phi[i, q] * s[q]
                            sn[i] = acc
                        gx = gxq
                        gv = gvq
                        rp = 2.0 * r0 - r1
                    elif quart:
                        for i in range(S):
                            acc = fv[i] + grc1[i] * r0
                            for q in range(S):
                                acc += Phi[i, q] * s[q]
                            sn[i] = acc
                        gx = gxl
                        gv = gvl
                        rp = r0
                    elif use_q:
                        for i in range(S):
                            acc = gf0[i] * fa + gf1[i] * df + grc[i] * r0 + grp[i] * r1
                            for q in range(S):
                                acc += Phi[i, q] * s[q]
                            sn[i] = acc
                        gx = gxq
                        gv = gvq
                        if nhist >= 3:
                            rp = 3.0 * r0 - 3.0 * r1 + r2
                        else:
                            rp = 2.0 * r0 - r1
                    else:
                        for i in range(S):
                            acc = gf0[i] * fa + gf1[i] * df + grc1[i] * r0
                            for q in range(S):
                                acc += Phi[i, q] * s[q]
                            sn[i] = acc
                        gx = gxl
                        gv = gvl
                        if nhist >= 3:
                            rp = 3.0 * r0 - 3.0 * r1 + r2
                        elif nhist == 2:
                            rp = 2.0 * r0 - r1
                        else:
                            rp = r0
                    dxs = 0.0
                    dvs = 0.0
                    for i in range(n):
                        dxs += avec[i] * sn[i]
                        dvs += avec[i] * sn[n + i]
                    # predictor for the states (AB3 / AB2 / Euler)
                    if has_z:
                        for i in range(nz):
                            if quad and nhist >= 3:
                                zp[i] = z[i] + h * (23.0 * zd0[i] - 16.0 * zd1[i]
                                                    + 5.0 * zd2[i]) / 12.0
                            elif nhist == 2:
                                zp[i] = z[i] + h * (1.5 * zd0[i] - 0.5 * zd1[i])
                            else:
                                zp[i] = z[i] + h * zd0[i]
                    dxp = dxs + gx * rp
                    dvp = dvs + gv * rp
                    Rp = kern(theta, dxp, dvp, zp, zdn)
                    kr, cr = tan(theta, dxp, 0.0, zp)
                    kt = kl + kr
                    den = 1.0 - (kr * gx + cr * gv)
                    steps += 1
                    if not (math.isfinite(Rp) and math.isfinite(kr) and math.isfinite(cr)):
                        status = _DIV
                        break
                    if kt < 0.0 or abs(dxp) > max_dx:
                        status = _MV
                        break
                    # AM4: the tighter limit for hardening remainders only (module doc)
                    ulim = lim4 if (quart and kr > 0.0) else lim3
                    if den < dmin or (quad and h * h * abs(kr) * wr2 > ulim):
                        status = _UNST
                        break
                    rn = rp + (Rp - rp) / den
                    if has_z:
                        # corrector (AM3 / trapezoid), then re-evaluate (PECE)
                        for i in range(nz):
                            if use_q:
                                z[i] = z[i] + h * (5.0 * zdn[i] + 8.0 * zd0[i]
                                                   - zd1[i]) / 12.0
                            else:
                                z[i] = z[i] + 0.5 * h * (zdn[i] + zd0[i])
                        dxc = dxs + gx * rn
                        dvc = dvs + gv * rn
                        Rc = kern(theta, dxc, dvc, z, zdn)
                        if steps % zevery == 1:
                            # finite-difference diagonal state stiffness dz_i'/dz_i
                            for i in range(nz):
                                zscale[i] = max(zscale[i], abs(z[i]))
                            for i in range(nz):
                                for q in range(nz):
                                    zt[q] = z[q]
                                eps = 1.5e-8 * zscale[i]
                                zt[i] = z[i] + eps
                                kern(theta, dxc, dvc, zt, zdt)
                                lam = (zdt[i] - zdn[i]) / eps
                                if not (h * abs(lam) <= zlim):
                                    status = _UNST
                            if status != _OK:
                                break
                        rn = rn + (Rc - rn) / den
                        for i in range(nz):
                            zd2[i] = zd1[i]
                            zd1[i] = zd0[i]
                            zd0[i] = zdn[i]
                    if use4:
                        for i in range(S):
                            s[i] = sn[i] + g4n[i] * rn
                    else:
                        for i in range(S):
                            s[i] = sn[i] + grn[i] * rn if use_q else sn[i] + grn1[i] * rn
                    r3 = r2
                    r2 = r1
                    r1 = r0
                    r0 = rn
                    if nhist < nmax:
                        nhist += 1
                    if has_ev:
                        # discrete events (e.g. friction reversal memory) update z at the
                        # end of the step: re-evaluate and restart the multistep history
                        dxe = 0.0
                        dve = 0.0
                        for i in range(n):
                            dxe += avec[i] * s[i]
                            dve += avec[i] * s[n + i]
                        if ev(theta, dxe, dve, z):
                            r0 = kern(theta, dxe, dve, z, zd0)
                            nhist = 1
                    bad = False
                    for i in range(S):
                        if not math.isfinite(s[i]):
                            bad = True
                    for i in range(n):
                        if abs(s[i]) > max_x:
                            bad = True
                    for i in range(nz):
                        if not math.isfinite(z[i]):
                            bad = True
                    if bad or not math.isfinite(rn):
                        status = _DIV
                        break
            if status != _OK:
                break
            # record sample k
            dx = 0.0
            dv = 0.0
            for i in range(n):
                dx += avec[i] * s[i]
                dv += avec[i] * s[n + i]
            if abs(dx) > max_dx:
                status = _MV
                break
            DX[k] = dx
            g = r0
            for q in range(S):
                g += gs[q] * s[q]
            GG[k] = g
            for i in range(nz):
                Z[k, i] = z[i]
            for i in range(nzl):
                ZL[k, i] = s[2 * n + i]
            if rec_x:
                for i in range(n):
                    X[k, i] = s[i]
            if rec_v:
                for i in range(n):
                    V[k, i] = s[n + i]
            if rec_a:
                for i in range(n):
                    acc = bf[i] * force[k] + br[i] * r0
                    for q in range(S):
                        acc += Ds[i, q] * s[q]
                    Acc[k, i] = acc
            n_valid = k + 1
        return status, n_valid, steps

    @cached_closure("integrator_core", nogil=True, fastmath=_FASTMATH, error_model="numpy")
    def run_batch(thetas, Phi, gf0, gf1, grn, grc, grp, grn1, grc1, gf2, gf3, gf4, gf5,
                  g4n, g4c, g4p, g4pp, Ds, gs, bf, br, avec, kl, force, m, h, s0, z0, max_x,
                  max_dx, order, fdeg,
                  rec_x, rec_v, rec_a, X, V, Acc, DX, GG, Z, ZL, status, n_valid, steps):
        n_sets = thetas.shape[0]
        for b in range(n_sets):
            st, nv, ns = run_one(
                thetas[b], Phi[b], gf0[b], gf1[b], grn[b], grc[b], grp[b], grn1[b],
                grc1[b], gf2[b], gf3[b], gf4[b], gf5[b], g4n[b], g4c[b], g4p[b], g4pp[b],
                Ds[b], gs[b], bf[b], br[b], avec, kl[b], force, m, h,
                s0[b], z0[b], max_x, max_dx, order, fdeg, rec_x, rec_v, rec_a,
                X[b], V[b], Acc[b], DX[b], GG[b], Z[b], ZL[b])
            status[b] = st
            n_valid[b] = nv
            steps[b] = ns

    return run_batch

