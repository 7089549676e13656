"""Quasi-static completion of the restoring-force likelihood: the motion below the band
for stateless non-linear laws (:func:`completed_force`; the model and its measured cost in
:mod:`calib.likelihood.restoring_force`)."""

from __future__ import annotations

import numpy as np

from ._rf_data import _dct, _mirror_irfft

__all__ = ["completed_force"]

# bins where the band window passes >= 99 % of the motion count as measured (see
# completed_force: completing them adds noise-sized model force at the band edge,
# measured on null data 2026-12-13)
_QS_L_MIN = 1e-2


def completed_force(lik, t, kl, cl, r: int, n_iter: int):
    """Stateless model force along the measured motion completed below the band.

    The motion below f_lo is not measurable, but a non-linear law still feels it (an
    asymmetric stiffness shifts the mean position by ~ -k2 <dx^2> / k_d and the slow
    envelope of dx^2 modulates the stiffness). S.d.o.f.: the missing part x_s (the
    complement L = 1 - W of the band window below f_lo, DC included) solves the
    low-frequency force balance of the model with the measured force f1,

        L [f1 - m1 (a_W + a_s) - g(dx + x_s, dv + v_s)] = 0,

    a_W the in-band acceleration (-w^2 dx: in the window's transition lo/2..lo both
    the measured and the completed motion are present). Unknowns: the m real DCT-II
    coefficients of x_s below f_lo (the mirrored record's spectrum is real up to a
    known phase, ``_mirror_rfft``; a complex update would leave that form and drift).
    Newton steps with the diagonal Jacobian L (k_t - m1 w^2), k_t the law's mean
    static tangent along the measured motion (Price's theorem, as the BLA). The
    former update divided by (k - m1 w^2) but not by L: a contraction factor 1 - L,
    -> 1 towards f_lo, hence the slow, not-converged completion at 2 iterations (and
    without the in-band inertia it drifted to a wrong fixed point). Now the factor is
    the neglected coupling (tangent fluctuation, damping: ~1e-2 at the
    hidden_polynomial_stiffness truth). Bins with L <= ``_QS_L_MIN`` (the window
    passes >= 99 % of the motion) are not completed: there x_s would be ~ the
    accelerometer noise of dx (it replaces the measured motion by the force-derived
    one) while the unmeasured motion L X is small, and on null data (linear truth,
    8-s runs) completing them cost 14.8 in log-likelihood at the first in-band bin
    (1e-3: 1.6, 1e-2: 0.16; the cause is not understood: not the damping term, which
    the DCT form does not diagonalise -- without the completed velocity the loss is the
    same). A set stops when max_k |residual_k| / L_k is
    below ``quasi_static_tol`` x the noise of that coefficient, sqrt(2n) (sigma_f^2 +
    W^2 sigma_a^2 |m1 - k / w^2|^2)^(1/2), or after ``n_iter`` steps; a step that
    raises a set's residual is halved (at most 4 times). Component test: x_s is the
    measured displacement itself
    (:meth:`RestoringForceLikelihood._measured_completion`).
    """
    run, p = lik.runs[r], lik._prep[r]
    rf = run.rf
    n = rf.n
    f2 = np.fft.rfftfreq(2 * n, 1.0 / rf.fs_hz)
    m = int(np.searchsorted(f2, rf.band_hz[0]))  # bins below f_lo: the only ones of x_s
    W = p.W2n[:m]
    L = 1.0 - W
    w = 2.0 * np.pi * f2[:m]
    ph = np.exp(1j * np.pi * np.arange(m) / (2 * n))  # DCT-II -> mirrored rfft
    if p.FL is None or p.FL.shape[0] != m:
        # constant part of the residual: L [f1 - m1 a_W] (DCT-II coefficients)
        p.FL = L * (_dct(run.raw, m) + run.m1 * w**2 * _dct(rf.dx, m))
    x, v = rf.dx[None, :], rf.dv[None, :]
    ns = t.shape[0]
    g, ok, kt = lik._stateless(t, np.broadcast_to(x, (ns, n)),
                                np.broadcast_to(v, (ns, n)), check=True,
                                mean_tangent=True)
    ks = np.where(np.isfinite(kt), kt, kl)
    Kr = ks[:, None] - run.m1 * w**2
    Kr[np.abs(Kr) == 0] = np.inf  # no static stiffness at all: no completion
    upd = L > _QS_L_MIN
    Ld = np.where(upd, L, np.inf)
    with np.errstate(all="ignore"):
        amp = np.where(W > 0, np.abs(run.m1 - kl[:, None] / w**2), 0.0)
    tol = lik.quasi_static_tol * np.sqrt(2 * n) * np.sqrt(
        run.sigma_f**2 + W**2 * run.accel_noise_power(w) * amp**2 + 1e-300)
    A = np.zeros((t.shape[0], m))  # DCT-II coefficients of x_s
    step = np.zeros_like(A)
    err = np.full(t.shape[0], np.inf)
    frac = np.ones(t.shape[0])
    act = np.arange(t.shape[0])
    lik.quasi_static_iterations = 0
    for it in range(n_iter + 1):
        if it:
            X = A[act] * ph
            ga, oka = lik._stateless(t[act], x + _mirror_irfft(X, n),
                                      v + _mirror_irfft(1j * w * X, n), check=True)
            g[act], ok[act] = ga, oka
        res = p.FL - L * _dct(g[act], m) + run.m1 * w**2 * L * A[act]
        with np.errstate(all="ignore"):
            e = np.max(np.where(upd, np.abs(res) / (Ld * tol[act]), 0.0), axis=-1)
        e[~ok[act] | ~np.isfinite(e)] = 0.0  # invalid (-inf anyway): stop it there
        worse = (e > err[act]) & (frac[act] > 1 / 16)  # overshoot: halve the step
        if np.any(worse) and it < n_iter:
            b = act[worse]
            frac[b] *= 0.5
            A[b] -= 0.5 * step[b]
            step[b] *= 0.5
            keep = ~worse
            act_next = np.concatenate([act[keep & (e > 1.0)], b])
        else:
            keep = np.ones(act.size, bool)
            act_next = act[e > 1.0]
        err[act[keep]] = e[keep]
        stepping = act[keep & (e > 1.0)]
        if it == n_iter or act_next.size == 0:
            break
        with np.errstate(all="ignore"):
            d = res[keep & (e > 1.0)] / (Ld * Kr[stepping])
        d[~np.isfinite(d)] = 0.0
        step[stepping] = frac[stepping, None] * d
        A[stepping] += step[stepping]
        act = np.sort(act_next)
        lik.quasi_static_iterations = it + 1
    lik._qs_err = err
    return g, ok
