"""Template of the compiled integrator's batch driver (``sim.integrate.compiled``).

Read as text, never compiled from here: ``compiled._make_core`` prepends the compile-time
constants of one isolator composition and DOF count (the names bound below to
placeholders) and loads the result through ``sim._jit.load_generated``, so numba caches
the driver on disk (a closure over the kernels could not be cached). The scheme is
documented in ``sim.integrate.compiled``.
"""
# ruff: noqa: C901

import math

import numpy as np

from sim._jit import cached_njit

# placeholders (the generated module binds the real values before the body)
kern = tan = ev = None
has_ev = has_lin = has_z = False
nz = n = S_const = nzb = zevery = 0
zlim = dmin = lim3 = lim4 = 0.0
_OK = _DIV = _MV = _UNST = 0
_FASTMATH: set = set()
_FCUB = _FQUI = _BINOM = np.zeros((1, 1, 1))

# --- body ---
@cached_njit(fastmath=_FASTMATH, error_model="numpy")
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

@cached_njit(nogil=True, fastmath=_FASTMATH, error_model="numpy")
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

