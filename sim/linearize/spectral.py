"""Linearised rig as a state-space model: exact band-limited white-noise variances, modes.

State s = [x (n), v (n), q (n_q)] of the rig (M, C, K of a
:class:`sim.structure.LinearStructure`, n DOFs) with the isolator replaced by its
equivalent linear force along a (dx = a . x, dv = a . v)

    G = k dx + c dv + g_x dx + g_v dv + g_q . q,     q' = A_qx dx + A_qv dv + A_qq q,

where (k, c) is the memoryless part (linear springs/dampers plus the statistically
linearised non-linear elements) and (g_x, g_v, g_q, A_q*) the *linear elements with
internal states* (Maxwell, Prony series, the Prony realisation of fractional Kelvin-Voigt)
-- exactly the model the time integrator solves, so their complex stiffness
k*(w) = g_x + i w g_v + g_q . (i w - A_qq)^-1 (A_qx + i w A_qv) enters the FRF exactly.

    s' = A s + b f1(t),   dx = c_x . s,  dv = c_v . s.

Variance for a force with flat one-sided PSD G0 (N^2/Hz) on [f_lo, f_hi] (Hz):

    sigma_y^2 = int_{f_lo}^{f_hi} G0 |H_y(f)|^2 df = G0/(2 pi) int_{w_lo}^{w_hi} |H_y(w)|^2 dw.

With the eigen-decomposition A = V diag(lambda) V^-1 (stable: Re lambda < 0),
H_y(w) = sum_r R_r / (i w - lambda_r), R_r = (c_y . V_r) (V^-1 b)_r, and

    |H_y|^2 = sum_{r,q} R_r conj(R_q) [1/(i w - lambda_r) + 1/(-i w - conj lambda_q)]
              / (-(lambda_r + conj lambda_q)),

whose terms integrate in closed form, int dw / (i w - lambda) = -i Log(i w - lambda)
(continuous: Re(i w - lambda) > 0). The band-limited variance is therefore *exact* (no
frequency grid, no truncation of the band, whatever the damping or the band edges); its
only error is rounding amplified by the condition number of V (reported by the caller's
status if non-finite). Defective (repeated-eigenvalue) systems are not handled.

Modes: complex eigenvalues lambda = -zeta w_n + i w_n sqrt(1 - zeta^2) with Im > 0 give
f_n = |lambda| / 2 pi and zeta = -Re lambda / |lambda| (the quantities the modal fit of a
measured FRF returns); real eigenvalues (relaxation of viscoelastic states, overdamped
motion) are not modes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["StateSpace", "band_variance", "RankOneVariance", "modes"]


class StateSpace:
    """Builder of A (N, S, S) for a batch of N sets (fixed structure, viscoelastic part).

    Args:
        M, C, K: (N, n, n) structure matrices; avec (n,); drive: index of f1's DOF.
        ve: None or (g_x, g_v, g_q, A_qx, A_qv, A_qq) with shapes (N,), (N,), (N, n_q),
            (N, n_q), (N, n_q), (N, n_q, n_q).
    """

    def __init__(self, M, C, K, avec, drive, ve=None):
        self.n = n = M.shape[-1]
        self.nq = nq = 0 if ve is None else ve[2].shape[-1]
        self.S = S = 2 * n + nq
        Minv = np.linalg.inv(M)
        self.Minv_a = Minv @ avec  # (N, n)
        self.avec = avec
        N = M.shape[0]
        A0 = np.zeros((N, S, S))
        A0[:, :n, n:2 * n] = np.eye(n)
        A0[:, n:2 * n, :n] = -Minv @ K
        A0[:, n:2 * n, n:2 * n] = -Minv @ C
        self.aa = np.outer(avec, avec)
        gx = gv = 0.0
        if ve is not None:
            gx, gv, gq, aqx, aqv, aqq = ve
            A0[:, n:2 * n, 2 * n:] = -self.Minv_a[:, :, None] * gq[:, None, :]
            A0[:, 2 * n:, :n] = aqx[:, :, None] * avec
            A0[:, 2 * n:, n:2 * n] = aqv[:, :, None] * avec
            A0[:, 2 * n:, 2 * n:] = aqq
        self.A0 = A0
        self.gx = np.broadcast_to(np.asarray(gx, float), (N,))
        self.gv = np.broadcast_to(np.asarray(gv, float), (N,))
        b = np.zeros((N, S))
        b[:, n:2 * n] = Minv[:, :, drive]
        self.p = np.zeros((N, S))  # dA/dk = -p c_x^T, dA/dc = -p c_v^T
        self.p[:, n:2 * n] = self.Minv_a
        self.b = b
        cx = np.zeros(S)
        cx[:n] = avec
        cv = np.zeros(S)
        cv[n:2 * n] = avec
        self.cx, self.cv = cx, cv

    def state_output(self, q):
        """Output vector (S,) reading the element state q (index among the q states)."""
        e = np.zeros(self.S)
        e[2 * self.n + q] = 1.0
        return e

    def matrix(self, idx, k, c, hyst=None):
        """A for sets ``idx`` with memoryless isolator stiffness k (N/m), damping c.

        hyst: None or (q indices (n_h,), C_e (m, n_h), K_e (m, n_h)): linearised
        hysteretic states q' = C_e dv + K_e q (Wen's method for Bouc-Wen).
        """
        n = self.n
        A = self.A0[idx].copy()
        if hyst is not None:
            for h, q in enumerate(hyst[0]):
                A[:, 2 * n + q, n:2 * n] = hyst[1][:, h, None] * self.avec
                A[:, 2 * n + q, 2 * n + q] = hyst[2][:, h]
        Ma = self.Minv_a[idx]  # (m, n)
        kk = k + self.gx[idx]
        cc = c + self.gv[idx]
        A[:, n:2 * n, :n] -= (kk[:, None, None] * Ma[:, :, None]) * self.avec[None, None, :]
        A[:, n:2 * n, n:2 * n] -= (cc[:, None, None] * Ma[:, :, None]) * self.avec[None, None, :]
        return A


def _eig(A):
    """(lambda (m, S), V (m, S, S), V^-1): closed form for S = 2, else LAPACK."""
    if A.shape[-1] == 2:
        a, b, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
        half = 0.5 * (a + d)
        disc = np.sqrt((0.5 * (a - d)) ** 2 + b * c + 0j)
        lam = np.stack([half + disc, half - disc], axis=-1)
        # eigenvector (b, lam - a) or (lam - d, c), whichever is larger
        v1 = np.stack([np.broadcast_to(b[:, None], lam.shape) + 0j, lam - a[:, None]], axis=-2)
        v2 = np.stack([lam - d[:, None], np.broadcast_to(c[:, None], lam.shape) + 0j], axis=-2)
        n1 = np.sum(np.abs(v1) ** 2, axis=-2, keepdims=True)
        n2 = np.sum(np.abs(v2) ** 2, axis=-2, keepdims=True)
        V = np.where(n1 >= n2, v1, v2)
        det = V[:, 0, 0] * V[:, 1, 1] - V[:, 0, 1] * V[:, 1, 0]
        Vinv = np.stack([np.stack([V[:, 1, 1], -V[:, 0, 1]], -1),
                         np.stack([-V[:, 1, 0], V[:, 0, 0]], -1)], -2) / det[:, None, None]
        return lam, V, Vinv
    lam, V = np.linalg.eig(A)
    try:
        Vinv = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        Vinv = np.full(V.shape, np.nan + 0j)
        for i in range(V.shape[0]):
            try:
                Vinv[i] = np.linalg.inv(V[i])
            except np.linalg.LinAlgError:
                pass
    return lam, V, Vinv


def _log_integral(lam, w_lo, w_hi):
    """int_{w_lo}^{w_hi} dw / (i w - lam) = -i [Log(i w_hi - lam) - Log(i w_lo - lam)]."""
    return -1j * (np.log(1j * w_hi[:, None] - lam) - np.log(1j * w_lo[:, None] - lam))


def band_variance(A, b, outputs, G0, f_lo, f_hi, cross=()):
    """Exact variances of outputs for a flat force PSD on a band (module docstring).

    Args:
        A: (m, S, S) state matrices; b: (m, S) input vectors.
        outputs: sequence of (S,) output vectors (e.g. c_x, c_v).
        G0: (m,) one-sided force PSD (N^2/Hz); f_lo, f_hi: (m,) band edges (Hz).

    Returns:
        (variances (m, n_outputs), eigenvalues (m, S), stable (m,) bool). Sets whose A is
        unstable (max Re lambda >= 0) or whose eigenvectors are singular get 0 and
        stable=False.
    """
    m, S = b.shape
    out = np.zeros((m, len(outputs)))
    with np.errstate(all="ignore"):
        finite = np.all(np.isfinite(A), axis=(-2, -1))
        A = np.where(finite[:, None, None], A, 0.0)
        lam, V, Vinv = _eig(A)
        scale = np.max(np.abs(lam), axis=-1) + 1e-300
        stable = finite & np.all(lam.real < -1e-12 * scale[:, None], axis=-1)
        beta = np.einsum("mrs,ms->mr", Vinv, b)
        Rs = [(cvec @ V) * beta for cvec in outputs]
        out = _pole_variances(lam, Rs, G0, f_lo, f_hi)
        good = stable & np.all(np.isfinite(out), axis=-1) & np.all(out > 0, axis=-1)
        if cross:
            cov = _pole_variances(lam, Rs, G0, f_lo, f_hi, cross)
            good &= np.all(np.isfinite(cov), axis=-1)
            cov[~good] = 0.0
    out[~good] = 0.0
    if cross:
        return out, lam, good, cov
    return out, lam, good


def _pole_variances(lam, Rs, G0, f_lo, f_hi, pairs=None):
    """G0/(2 pi) Re int H_a conj(H_b) dw over the band, H = sum_r R_r/(i w - lam_r).

    Per output a = b (variances, (m, n_out)) or, with ``pairs`` [(a, b), ...], the
    covariances E[y_a y_b] (m, n_pairs).
    """
    w_lo, w_hi = 2 * np.pi * f_lo, 2 * np.pi * f_hi
    I1 = _log_integral(lam, w_lo, w_hi)  # (m, S)
    D = -1.0 / (lam[:, :, None] + np.conj(lam)[:, None, :])
    T = D * (I1[:, :, None] + np.conj(I1)[:, None, :])
    pairs = [(j, j) for j in range(len(Rs))] if pairs is None else list(pairs)
    out = np.empty((lam.shape[0], len(pairs)))
    for j, (a, b) in enumerate(pairs):
        out[:, j] = G0 / (2 * np.pi) * np.real(np.einsum("mr,mrq,mq->m", Rs[a], T,
                                                         np.conj(Rs[b])))
    return out


class RankOneVariance:
    """Fast variances when only the isolator's (k, c) change: rank-one pole updates.

    With A(k, c) = A_b - p q^T, p = d s'/d G (the isolator force's column, -M^-1 a in the
    velocity rows), q = dk c_x + dc c_v and A_b = V diag(lambda) V^-1 decomposed once, the
    poles mu of A are the roots of the secular equation 1 + sum_r g_r / (s - lambda_r) = 0,
    g_r = (q^T V)_r (V^-1 p)_r, found by Newton's method on (s - lambda_j) f(s) from the
    previous poles; by Sherman-Morrison the residues of H_y are
    -[sum_r e_r u_r/(mu - lambda_r)][sum_r w_r beta_r/(mu - lambda_r)] / f'(mu). O(S^2) per
    set instead of the O(S^3) eigen-decomposition. Sets whose roots fail the checks
    (Newton converged, distinct, sum mu = trace A) are returned with ok = False so the
    caller can fall back to :func:`band_variance`.
    """

    def __init__(self, A_base, p, b, outputs):
        self.p, self.b, self.outputs = p, b, outputs
        with np.errstate(all="ignore"):
            self.lam, V, Vinv = _eig(A_base)
            self.u = np.einsum("mrs,ms->mr", Vinv, p)
            self.beta = np.einsum("mrs,ms->mr", Vinv, b)
            self.e = [c @ V for c in outputs]

    def rebase(self, idx, A_base):
        """Decompose a new base system for the sets idx."""
        with np.errstate(all="ignore"):
            lam, V, Vinv = _eig(A_base)
            self.lam[idx] = lam
            self.u[idx] = np.einsum("mrs,ms->mr", Vinv, self.p[idx])
            self.beta[idx] = np.einsum("mrs,ms->mr", Vinv, self.b[idx])
            for e, c in zip(self.e, self.outputs, strict=True):
                e[idx] = c @ V

    def variance(self, idx, dk, dc, G0, f_lo, f_hi, mu0=None):
        """(variances (m, n_out), poles (m, S), ok (m,)) for sets idx and increments."""
        lam, u, beta = self.lam[idx], self.u[idx], self.beta[idx]
        w = dk[:, None] * self.e[0][idx] + dc[:, None] * self.e[1][idx]
        g = w * u
        S = lam.shape[1]
        if not np.any(w):  # the base system itself
            with np.errstate(all="ignore"):
                out = _pole_variances(lam, [e[idx] * beta for e in self.e], G0, f_lo, f_hi)
                ok = np.all(lam.real < -1e-12 * np.max(np.abs(lam), -1)[:, None], axis=-1)
                ok &= np.all(np.isfinite(out), -1) & np.all(out > 0, -1)
            out[~ok] = 0.0
            return out, lam.copy(), ok
        off = ~np.eye(S, dtype=bool)
        s = lam.copy() if mu0 is None else mu0.copy()
        with np.errstate(all="ignore"):
            act = np.arange(s.shape[0])
            for _ in range(40):  # Newton on g_j(s) = (s - lambda_j) f(s), unconverged sets
                sa, la, gg = s[act], lam[act], g[act]
                inv = np.where(off, 1.0 / (sa[:, :, None] - la[:, None, :]), 0.0)
                ig = inv * gg[:, None, :]
                t1 = ig.sum(-1)
                dj = sa - la
                step = (dj * (1.0 + t1) + gg) / (1.0 + t1 - dj * (ig * inv).sum(-1))
                s[act] = sa - step
                done = np.all(~(np.abs(step) > 1e-12 * np.abs(sa)), axis=-1)
                act = act[~done]
                if act.size == 0:
                    break
            conv = np.ones(s.shape[0], dtype=bool)
            conv[act] = False
            d = s[:, :, None] - lam[:, None, :]
            d = np.where(d == 0, 1e-300, d)
            inv = 1.0 / d
            fp = -np.einsum("mjr,mr->mj", inv**2, g)
            wb = np.einsum("mjr,mr->mj", inv, w * beta)
            Rs = [-np.einsum("mjr,mr->mj", inv, e[idx] * u) * wb / fp for e in self.e]
            # poles the isolator does not couple to (g_j = 0, e.g. a mode with a node at
            # the isolator) keep lambda_j and their base residue when u_j and w_j vanish
            ga = np.abs(g)
            unc = ga <= 1e-13 * np.sum(ga, -1, keepdims=True)
            wa, ua = np.abs(w), np.abs(u)
            wmax = np.max(wa, -1, keepdims=True)
            unc_ok = (wa <= 1e-10 * wmax) & ((ua <= 1e-10 * np.max(ua, -1, keepdims=True))
                                             | (wmax == 0))
            s = np.where(unc, lam, s)
            Rs = [np.where(unc, e[idx] * beta, R) for e, R in zip(self.e, Rs, strict=True)]
            conv &= np.all(~unc | unc_ok, axis=-1)
            scale = np.sum(np.abs(lam), axis=-1)
            trace_ok = np.abs(np.sum(s, -1) - (np.sum(lam, -1) - np.sum(g, -1))) \
                <= 1e-9 * scale
            sep = np.where(np.eye(S, dtype=bool), np.inf, np.abs(s[:, :, None] - s[:, None, :]))
            distinct = np.all(sep > 1e-9 * scale[:, None, None], axis=(-2, -1))
            stable = np.all(s.real < -1e-12 * np.max(np.abs(s), -1)[:, None], axis=-1)
            out = _pole_variances(s, Rs, G0, f_lo, f_hi)
            ok = conv & trace_ok & distinct & stable & np.all(np.isfinite(out), -1) & \
                np.all(out > 0, -1)
        out[~ok] = 0.0
        return out, s, ok


def modes(lam, n_modes):
    """(f_n Hz, zeta) of the complex eigenvalues, (m, n_modes), ascending |lambda|.

    Pairs with Im lambda > 1e-9 |lambda| are modes; missing modes (overdamped) are
    reported as f_n = 0, zeta = 1 (finite by design).
    """
    m = lam.shape[0]
    f = np.zeros((m, n_modes))
    z = np.ones((m, n_modes))
    mag = np.abs(lam)
    osc = lam.imag > 1e-9 * mag
    key = np.where(osc, mag, np.inf)
    order = np.argsort(key, axis=-1)[:, :n_modes]
    sel = np.take_along_axis(lam, order, -1)
    ok = np.take_along_axis(osc, order, -1)
    with np.errstate(all="ignore"):
        fm = np.abs(sel) / (2 * np.pi)
        zm = -sel.real / np.abs(sel)
    f[:, :sel.shape[1]] = np.where(ok, fm, 0.0)
    z[:, :sel.shape[1]] = np.where(ok, zm, 1.0)
    return f, z
