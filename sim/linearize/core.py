"""``equivalent_linearization``: the self-consistent Gaussian linearisation (package doc)."""

from __future__ import annotations

import numpy as np

from .._validate import as_param
from ..effects import Element, Isolator
from ..errors import ParameterError
from ..structure import LinearStructure
from ._fast import sdof_fixed_point
from .quadrature import gaussian_moments, split_gauss_hermite, structure_of, wen_coefficients
from .result import LIN_STATUS_MESSAGES, EquivalentLinear, LinStatus
from .spectral import RankOneVariance, StateSpace, band_variance, modes
from .support import classify

__all__ = ["LinStatus", "LIN_STATUS_MESSAGES", "EquivalentLinear", "equivalent_linearization"]


def _with_hysteresis(ve_blocks, bw, theta):
    """Append one linearised state q' = C_e dv + K_e q per Bouc-Wen element (G = k_bw q);
    C_e = 1, K_e = -1 1/s to start (a spring k_bw above ~0.2 Hz)."""
    N = theta.shape[0]
    kb = np.stack([theta[:, ps][:, 0] for _, ps, _ in bw], axis=-1)  # (N, n_h)
    nh = kb.shape[1]
    if ve_blocks is None:
        z = np.zeros((N, 0))
        ve_blocks = (np.zeros(N), np.zeros(N), z, z, z, np.zeros((N, 0, 0)))
    gx, gv, gq, aqx, aqv, aqq = ve_blocks
    nq = gq.shape[1]
    aqq2 = np.zeros((N, nq + nh, nq + nh))
    aqq2[:, :nq, :nq] = aqq
    aqq2[:, np.arange(nq, nq + nh), np.arange(nq, nq + nh)] = -1.0
    blocks = (gx, gv, np.concatenate([gq, kb], 1), np.concatenate([aqx, np.zeros((N, nh))], 1),
              np.concatenate([aqv, np.ones((N, nh))], 1), aqq2)
    return blocks, tuple(range(nq, nq + nh))


def _viscoelastic(ve, theta):
    """Probe the linear stateful elements: (g_x, g_v, g_q, A_qx, A_qv, A_qq, k_static)."""
    N = theta.shape[0]
    nq = sum(zs.stop - zs.start for _, _, zs in ve)
    gx, gv = np.zeros(N), np.zeros(N)
    gq, aqx, aqv = np.zeros((N, nq)), np.zeros((N, nq)), np.zeros((N, nq))
    aqq = np.zeros((N, nq, nq))
    off = 0
    for e, ps, zs in ve:
        m = zs.stop - zs.start
        P = 2 + m
        dx = np.zeros(P)
        dv = np.zeros(P)
        dx[0], dv[1] = 1.0, 1.0
        z = np.zeros((P, m))
        z[2:] = np.eye(m)
        t = theta[:, None, ps]
        F = np.broadcast_to(e.force(t, dx, dv, z), (N, P))
        R = np.broadcast_to(e.state_rate(t, dx, dv, z), (N, P, m))
        sl = slice(off, off + m)
        gx += F[:, 0]
        gv += F[:, 1]
        gq[:, sl] = F[:, 2:]
        aqx[:, sl] = R[:, 0]
        aqv[:, sl] = R[:, 1]
        aqq[:, sl, sl] = np.swapaxes(R[:, 2:], -1, -2)
        off += m
    with np.errstate(all="ignore"):
        try:
            qs = np.linalg.solve(aqq, aqx[..., None])[..., 0]  # static q = -A_qq^-1 A_qx
            k_static = gx - np.sum(gq * qs, axis=-1)
        except np.linalg.LinAlgError:
            k_static = np.full(N, np.nan)
    return (gx, gv, gq, aqx, aqv, aqq), k_static


def _run_sdof_compiled(iso, idx, T, mats, k_lin, c_lin, G0, flo, fhi, rule,
                       flags, tol, max_iter, msig, k, c, sig, err2, iters, status, lam):
    """Run :func:`sim.linearize._fast.sdof_fixed_point` on sets idx; fill outputs in place."""
    run = sdof_fixed_point(iso.remainder_kernel(), iso.remainder_tangent_kernel())
    M, C, K = (np.ascontiguousarray(A[idx, 0, 0]) for A in mats)
    m_i = idx.size
    ko, co = k_lin[idx].copy(), c_lin[idx].copy()
    sx, sv, er = np.zeros(m_i), np.zeros(m_i), np.zeros(m_i)
    it, st = np.zeros(m_i, np.int64), np.zeros(m_i, np.int8)
    u, w = rule
    run(np.ascontiguousarray(T[idx]), M, K, C, np.ascontiguousarray(k_lin[idx]),
        np.ascontiguousarray(c_lin[idx]), np.ascontiguousarray(G0[idx]),
        2 * np.pi * flo[idx], 2 * np.pi * fhi[idx], u, w, flags[1], flags[2], tol,
        max_iter, msig, ko, co, sx, sv, er, it, st)
    k[idx], c[idx], err2[idx], iters[idx], status[idx] = ko, co, er, it, st
    sig[idx, 0], sig[idx, 1] = sx, sv
    with np.errstate(all="ignore"):
        kt, ct = K + np.nan_to_num(ko), C + np.nan_to_num(co)
        disc = np.sqrt(ct**2 - 4 * M * kt + 0j)
        lam[idx] = np.stack([(-ct + disc) / (2 * M), (-ct - disc) / (2 * M)], axis=-1)


def _as_isolator(isolator) -> Isolator:
    if isinstance(isolator, Isolator):
        return isolator
    if isinstance(isolator, Element):
        return Isolator(isolator)
    raise ParameterError("isolator", "a sim.effects Element or Isolator (e.g. paper_model())",
                         type(isolator).__name__)


def _band(band_hz):
    try:
        lo, hi = (float(b) for b in band_hz)
    except (TypeError, ValueError):
        raise ParameterError("band_hz", "a pair (f_lo, f_hi) in Hz", band_hz) from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
        raise ParameterError("band_hz", "finite 0 <= f_lo < f_hi (Hz)", band_hz)
    return lo, hi


def _int_arg(name, value, lo, text):
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
        raise ParameterError(name, text, value)
    return int(value)


def equivalent_linearization(structure: LinearStructure, isolator, theta, *, level_rms_n,
                             band_hz=(0.0, 1024.0), tol: float = 1e-7, max_iter: int = 200,
                             n_quad: int = 8, n_modes: int | None = None,
                             multivalued_sigmas: float = 5.0,
                             engine: str = "numpy") -> EquivalentLinear:
    """Gaussian (statistical) equivalent linearisation of an isolator in a rig.

    Solves, per parameter set and force level, the fixed point (package docstring)

        k_eq = k_lin + E[dx G_nl]/sigma_dx^2,  c_eq = c_lin + E[dv G_nl]/sigma_dv^2,
        sigma_dx^2 = int G0 |H_dx,F|^2 df,   sigma_dv^2 = int G0 |H_dv,F|^2 df,

    with H from the structure + isolator (k_eq, c_eq, linear viscoelastic elements
    exactly), G0 = level_rms_n^2 / (f_hi - f_lo) (one-sided N^2/Hz, flat on band_hz),
    iterated from the linear part (k_lin, c_lin) until the relative change of sigma_dx
    and sigma_dv is below ``tol``.

    Args:
        structure: :class:`sim.structure.LinearStructure` (``sdof_structure(rig)``, the FE
            model ``sim.beam.fe.mdof_structure(...)``), batch shape () or broadcasting
            with theta's batch shape; must be supported (no rigid-body mode).
        isolator: ``sim.effects`` Element/Isolator: LinearSpring, ViscousDamper, any
            stateless element (power law Eq. 8, polynomial, non-linear damping, Coulomb
            friction, custom), and linear elements with states (Maxwell, Prony,
            fractional Kelvin-Voigt), Bouc-Wen (Wen's method). Berg friction raises
            ParameterError.
        theta: B_sets + (n_params,), in ``isolator.param_names`` order (SI).
        level_rms_n: force r.m.s. (N), scalar or 1-D array of levels -> trailing axis.
        band_hz: (f_lo, f_hi) of the flat force spectrum (Hz); the paper's (0, 1024).
        tol: relative tolerance on sigma_dx and sigma_dv (and on the correlation of dv
            with each Bouc-Wen state).
        max_iter: maximum number of fixed-point iterations.
        n_quad: Gauss nodes per half line of the split Gauss-Hermite rule (quadrature);
            the default 8 is exact for piecewise polynomial laws up to degree 15 and
            within 5e-6 of E|dx|^(alpha+1) for non-integer alpha >= 1.2.
        n_modes: number of modes reported (default: the structure's DOF count).
        multivalued_sigmas: the MULTIVALUED check range in standard deviations of dx
            (the tangent is checked every 0.25 sigma).
        engine: ``"numpy"`` (default: vectorised numpy, every case) or ``"compiled"``:
            a numba loop (:mod:`sim.linearize._fast`, ~1 us per set and level) for a
            one-DOF structure with a stateless isolator whose non-linear part is additive
            in (dx, dv); other cases silently use numpy. It compiles once per isolator
            composition and process (a few seconds), so it pays off in samplers and large
            batches. Both engines give the same results to rounding.

    Returns:
        :class:`EquivalentLinear` with batch shape B = broadcast(theta batch, structure
        batch) + shape(level_rms_n). Never raises for parameter *values*: invalid or
        non-physical sets get a status and finite outputs.

    Raises:
        ParameterError: wrong types/shapes, non-positive levels, an invalid band, an
            unsupported element, an unsupported structure.
    """
    if not isinstance(structure, LinearStructure):
        raise ParameterError("structure", "a sim.structure.LinearStructure (e.g. "
                             "sdof_structure(SdofRig(...)) or mdof_structure(...))",
                             type(structure).__name__)
    iso = _as_isolator(isolator)
    nl, ve, bw = classify(iso)
    try:
        th = np.asarray(theta, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("theta", "real numbers", type(theta).__name__) from None
    if th.ndim == 0 or th.shape[-1] != iso.n_params:
        raise ParameterError("theta", f"shape B + ({iso.n_params},) for parameters "
                             f"{iso.param_names}", th.shape)
    lv = np.asarray(as_param("level_rms_n", level_rms_n, unit="N"), dtype=float)
    if lv.ndim > 1:
        raise ParameterError("level_rms_n", "a scalar or 1-D array of r.m.s. forces (N)",
                             lv.shape)
    lo, hi = _band(band_hz)
    tol = float(as_param("tol", tol))
    max_iter = _int_arg("max_iter", max_iter, 1, "an integer >= 1")
    rule = split_gauss_hermite(n_quad)
    n = structure.n_dof
    nm = n if n_modes is None else _int_arg("n_modes", n_modes, 1, "an integer >= 1")
    msig = float(as_param("multivalued_sigmas", multivalued_sigmas))
    if engine not in ("numpy", "compiled"):
        raise ParameterError("engine", "'numpy' or 'compiled'", engine)

    Bs = np.broadcast_shapes(th.shape[:-1], structure.batch_shape)
    B = Bs + lv.shape
    Ns = int(np.prod(Bs))
    Nl = int(np.prod(lv.shape))
    N = Ns * Nl
    T = np.broadcast_to(th, Bs + (iso.n_params,)).reshape(Ns, iso.n_params)
    T = np.repeat(T, Nl, axis=0)
    mats = [np.repeat(np.broadcast_to(A, Bs + (n, n)).reshape(Ns, n, n), Nl, axis=0)
            for A in (structure.M, structure.C, structure.K)]
    levels = np.tile(lv.reshape(Nl), Ns)
    G0 = levels**2 / (hi - lo)
    flo, fhi = np.full(N, lo), np.full(N, hi)

    status = np.zeros(N, dtype=np.int8)
    with np.errstate(all="ignore"):
        valid = iso.validate_theta(T) == 0
    status[~valid] = LinStatus.INVALID_THETA
    Tq = np.where(valid[:, None], T, iso.default_theta())  # finite stand-in for invalid sets
    k_lin, c_lin = (np.asarray(a, float).reshape(N) for a in iso.linear_coefficients(Tq))
    ve_blocks, k_ve = _viscoelastic(ve, Tq) if ve else (None, np.zeros(N))
    hq = ()
    if bw:
        ve_blocks, hq = _with_hysteresis(ve_blocks, bw, Tq)
        bw_par = [(Tq[:, ps][:, 1], Tq[:, ps][:, 2], Tq[:, ps][:, 3]) for _, ps, _ in bw]
        k_bw = sum(Tq[:, ps][:, 0] for _, ps, _ in bw)
    try:
        ss = StateSpace(*mats, structure.isolator_vector(), structure.drive, ve_blocks)
    except np.linalg.LinAlgError:
        raise ParameterError("structure", "a positive definite mass matrix M (every DOF "
                             "with mass; condense massless DOFs first)") from None
    outs = (ss.cx, ss.cv) + tuple(ss.state_output(q) for q in hq)
    nh = len(hq)
    cross = tuple((1, 2 + h) for h in range(nh))  # E[dv q_h]
    C_e, K_e = np.ones((N, nh)), -np.ones((N, nh))

    def solve(idx, kk, cc, Ce=None, Ke=None):
        """(variances (m, 2 + nh), poles, ok, E[dv q] (m, nh)) by eigen-decomposition."""
        hy = None if not nh else (hq, C_e[idx] if Ce is None else Ce,
                                  K_e[idx] if Ke is None else Ke)
        res = band_variance(ss.matrix(idx, kk, cc, hy), ss.b[idx], outs, G0[idx],
                            flo[idx], fhi[idx], cross)
        return res if nh else res + (np.zeros((idx.size, 0)),)

    k = k_lin.copy()
    c = c_lin.copy()
    all_idx = np.arange(N)
    iters = np.zeros(N, dtype=np.int64)
    err2 = np.zeros(N)
    lam = np.zeros((N, ss.S), dtype=complex)
    fast = False
    if engine == "compiled" and n == 1 and nl and not ve and not nh:
        # probe scales: white-noise r.m.s. of the linear part (or 1 um, 1 mm/s)
        with np.errstate(all="ignore"):
            kt, ct = mats[2][:, 0, 0] + k_lin, mats[1][:, 0, 0] + c_lin
            sx0 = np.sqrt(G0 / (4 * kt * ct))
            sv0 = np.sqrt(G0 / (4 * mats[0][:, 0, 0] * ct))
        sx0 = np.where(np.isfinite(sx0) & (sx0 > 0), sx0, 1e-6)
        sv0 = np.where(np.isfinite(sv0) & (sv0 > 0), sv0, 1e-3)
        active = status == 0
        flags = structure_of(nl, Tq[active], sx0[active], sv0[active]) if np.any(active) \
            else (True, True, True)
        if flags[0]:
            fast = True
            sig = np.zeros((N, 2))
            _run_sdof_compiled(iso, np.flatnonzero(active), Tq, mats, k_lin,
                               c_lin, G0, flo, fhi, rule, flags, tol, max_iter, msig, k, c,
                               sig, err2, iters, status, lam)
    if not fast:
        # S > 2 with non-linear elements: rank-one pole updates (spectral.RankOneVariance)
        r1 = None
        if nl and ss.S > 2 and not nh:
            r1 = RankOneVariance(ss.matrix(all_idx, k, c), ss.p, ss.b, outs)
            var, lam, good = r1.variance(all_idx, np.zeros(N), np.zeros(N), G0, flo, fhi)
            rvq = np.zeros((N, 0))
        else:
            var, lam, good, rvq = solve(all_idx, k, c)
        k_base, c_base = k.copy(), c.copy()
        retry = ~good & valid
        if nl and np.any(retry):  # start from the small-amplitude tangent of the whole law
            idx = np.flatnonzero(retry)
            k2, c2 = k[idx].copy(), c[idx].copy()
            with np.errstate(all="ignore"):
                for e, ps in nl:
                    tx, tv = e.tangent(Tq[idx][:, ps], np.zeros(idx.size),
                                       np.zeros(idx.size))
                    k2 += np.nan_to_num(tx, nan=0.0, posinf=0.0, neginf=0.0)
                    c2 += np.nan_to_num(tv, nan=0.0, posinf=0.0, neginf=0.0)
            v2, l2, g2, q2 = solve(idx, k2, c2)
            var[idx], lam[idx], good[idx], rvq[idx] = v2, l2, g2, q2
            k_base[idx], c_base[idx] = k2, c2
            if r1 is not None:
                r1.rebase(idx, ss.matrix(idx, k2, c2))
        status[(status == 0) & ~good] = LinStatus.NON_PHYSICAL
        sig = np.sqrt(var)
    if (nl or nh) and not fast:
        active = status == 0
        sx_probe = np.where(active, sig[:, 0], 1.0)
        sv_probe = np.where(active, sig[:, 1], 1.0)
        shape_flags = structure_of(nl, Tq[active], sx_probe[active], sv_probe[active]) \
            if (nl and np.any(active)) else (True, True, True)
        conv = np.zeros(N, dtype=bool)
        for _ in range(max_iter):
            idx = np.flatnonzero(active & ~conv)
            if idx.size == 0:
                break
            iters[idx] += 1
            with np.errstate(all="ignore"):
                if nl:
                    kn, cn, e2 = gaussian_moments(nl, Tq[idx], sig[idx, 0], sig[idx, 1],
                                                  rule, *shape_flags)
                else:
                    kn = cn = e2 = np.zeros(idx.size)
                for h, (bb, gg, nn) in enumerate(bw_par if nh else ()):
                    C_e[idx, h], K_e[idx, h] = wen_coefficients(
                        bb[idx], gg[idx], nn[idx], sig[idx, 1], sig[idx, 2 + h],
                        rvq[idx, h], rule)
            k[idx], c[idx], err2[idx] = k_lin[idx] + kn, c_lin[idx] + cn, e2
            k_chk = k[idx] + k_ve[idx] + (k_bw[idx] if nh else 0.0)
            bad = ~(np.isfinite(kn) & np.isfinite(cn)) | (k_chk <= 0.0)
            if nh:
                bad |= ~np.all(np.isfinite(C_e[idx]) & np.isfinite(K_e[idx]), axis=-1)
            kk, cc = np.nan_to_num(k[idx]), np.nan_to_num(c[idx])
            q_new = np.zeros((idx.size, nh))
            if nh:
                v, lm, g, q_new = solve(idx, kk, cc, np.nan_to_num(C_e[idx]),
                                        np.nan_to_num(K_e[idx]))
            elif r1 is not None:
                v, lm, g = r1.variance(idx, kk - k_base[idx], cc - c_base[idx], G0[idx],
                                       flo[idx], fhi[idx], mu0=lam[idx])
                fb = np.flatnonzero(~g & ~bad)
                if fb.size:
                    v[fb], lm[fb], g[fb] = band_variance(
                        ss.matrix(idx[fb], kk[fb], cc[fb]), ss.b[idx[fb]], outs,
                        G0[idx[fb]], flo[idx[fb]], fhi[idx[fb]])
            else:
                v, lm, g = band_variance(ss.matrix(idx, kk, cc), ss.b[idx], outs, G0[idx],
                                         flo[idx], fhi[idx])
            bad |= ~g
            s_new = np.sqrt(v)
            with np.errstate(all="ignore"):
                change = np.max(np.abs(np.log(s_new / sig[idx])), axis=-1)
                if nh:  # correlation E[dv q] / (sigma_v sigma_q)
                    dq = np.abs(q_new - rvq[idx]) / (s_new[:, 1:2] * s_new[:, 2:])
                    change = np.maximum(change, np.max(dq, axis=-1))
            conv[idx] = ~bad & (change < tol)
            status[idx[bad]] = LinStatus.NON_PHYSICAL
            active[idx[bad]] = False
            ok = ~bad
            sig[idx[ok]] = s_new[ok]
            rvq[idx[ok]] = q_new[ok]
            lam[idx[ok]] = lm[ok]
        status[active & ~conv] = LinStatus.NOT_CONVERGED
    elif not fast:
        iters[status == 0] = 1
        k_static_chk = k + k_ve
        status[(status == 0) & (k_static_chk <= 0)] = LinStatus.NON_PHYSICAL

    f_n, zeta = modes(lam, nm)
    good = (status == LinStatus.OK) | (status == LinStatus.NOT_CONVERGED)
    # diagnostics: residual ratio and the multivalued (negative tangent) check
    with np.errstate(all="ignore"):
        geq = np.sqrt(k**2 * sig[:, 0] ** 2 + c**2 * sig[:, 1] ** 2)
        has = good | (status == LinStatus.MULTIVALUED)
        resid = np.where(has & (geq > 0), np.sqrt(np.clip(err2, 0, None)) / geq, 0.0)
    if nl and np.any(good) and not fast:
        idx = np.flatnonzero(good)
        u = np.linspace(-msig, msig, 4 * int(np.ceil(msig)) + 1)  # 0.25 sigma steps
        x = sig[idx, 0][:, None] * u
        kt = 0.0
        with np.errstate(all="ignore"):
            for e, ps in nl:
                kt = kt + e.tangent(Tq[idx][:, None, ps], x, 0.0 * x)[0]
            kt = k_lin[idx][:, None] + k_ve[idx][:, None] + kt
            multi = np.any(~(kt > 0.0), axis=-1)
        status[idx[multi & (status[idx] == LinStatus.OK)]] = LinStatus.MULTIVALUED
    dead = (status == LinStatus.NON_PHYSICAL) | (status == LinStatus.INVALID_THETA)
    sig[dead] = 0.0
    f_n[dead] = 0.0
    zeta[dead] = 0.0
    resid[dead] = 0.0
    k[status == LinStatus.INVALID_THETA] = 0.0
    c[status == LinStatus.INVALID_THETA] = 0.0
    k_static = k + k_ve
    # Wen's coefficients per Bouc-Wen element; dead sets: no hysteretic force
    bw_k = np.stack([Tq[:, ps][:, 0] for _, ps, _ in bw], -1) if nh else np.zeros((N, 0))
    C_e[dead], K_e[dead] = 0.0, -1.0

    def fin(a):
        return np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)

    return EquivalentLinear(
        k_eq=fin(k).reshape(B), c_eq=fin(c).reshape(B), k_static=fin(k_static).reshape(B),
        sigma_dx=sig[:, 0].reshape(B), sigma_dv=sig[:, 1].reshape(B),
        f_n=f_n.reshape(B + (nm,)), zeta=zeta.reshape(B + (nm,)),
        residual_ratio=fin(resid).reshape(B), status=status.reshape(B),
        iterations=iters.reshape(B), level_rms_n=lv, band_hz=(lo, hi),
        bw_k=bw_k.reshape(B + (nh,)), bw_c_e=fin(C_e).reshape(B + (nh,)),
        bw_k_e=np.nan_to_num(K_e, nan=-1.0, posinf=-1.0, neginf=-1.0).reshape(B + (nh,)))
