"""Recovery and discrimination with the restoring-force likelihood on virtual-rig data.

MAP by Newton steps on a batched finite-difference Hessian (one likelihood call per step),
Laplace sd = sqrt(diag(-H^-1)). The truth is the plan's; nothing is copied from the code
under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from _virtual import make_dataset

from calib.likelihood.restoring_force import RestoringForceLikelihood
from sim.effects import BoucWen, LinearSpring, PolynomialStiffness, ViscousDamper

LIN = LinearSpring() + ViscousDamper()
POLY = LIN + PolynomialStiffness()
BW = LIN + BoucWen()


def _stencil(u, h):
    P = u.size
    pts = [u.copy()]
    for i in range(P):
        for s in (1, -1):
            v = u.copy()
            v[i] += s * h[i]
            pts.append(v)
    for i in range(P):
        for j in range(i + 1, P):
            for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                v = u.copy()
                v[i] += si * h[i]
                v[j] += sj * h[j]
                pts.append(v)
    return np.array(pts)


def _grad_hess(f, h):
    P = h.size
    g = np.zeros(P)
    H = np.zeros((P, P))
    for i in range(P):
        fp, fm = f[1 + 2 * i], f[2 + 2 * i]
        g[i] = (fp - fm) / (2 * h[i])
        H[i, i] = (fp - 2 * f[0] + fm) / h[i] ** 2
    k = 1 + 2 * P
    for i in range(P):
        for j in range(i + 1, P):
            pp, pm, mp, mm = f[k:k + 4]
            k += 4
            H[i, j] = H[j, i] = (pp - pm - mp + mm) / (4 * h[i] * h[j])
    return g, H


def fit_map(lik, to_theta, u0, h0, n_iter=25):
    """Maximise lik over u (theta = to_theta(u) rows); returns (u, sd, ll_max)."""
    u, h = np.asarray(u0, float).copy(), np.asarray(h0, float).copy()
    ll_u = lik.log_likelihood(to_theta(u[None]))[0]
    sd = h
    for _ in range(n_iter):
        pts = _stencil(u, h)
        f = lik.log_likelihood(to_theta(pts))
        if not np.all(np.isfinite(f)):  # a stencil point outside the support
            h = h / 4.0
            continue
        g, H = _grad_hess(f, h)
        try:
            cov = np.linalg.inv(-H)
        except np.linalg.LinAlgError:
            cov = None
        if cov is None or not np.all(np.diag(cov) > 0) or not np.all(np.isfinite(cov)):
            step = h * np.sign(g)  # not concave here: gradient direction, small step
        else:
            step = cov @ g
            sd = np.sqrt(np.diag(cov))
        t = 1.0
        while t > 1e-3:
            ll_new = lik.log_likelihood(to_theta((u + t * step)[None]))[0]
            if np.isfinite(ll_new) and ll_new >= ll_u - 1e-9:
                break
            t /= 2.0
        else:
            break
        u = u + t * step
        done = cov is not None and np.all(np.abs(t * step) < 1e-3 * sd)
        ll_u = ll_new
        if cov is not None:
            h = np.clip(0.5 * sd, 1e-6 * np.abs(u) + 1e-300, None)
        if done:
            break
    return u, sd, ll_u


def _fixed(n_extra=0, fixed=()):
    """theta rows from u rows: u = (k_d, c, free extras), then fixed values appended."""
    fx = np.asarray(fixed, float)

    def to_theta(U):
        U = np.atleast_2d(U)
        return np.concatenate([U, np.broadcast_to(fx, (U.shape[0], fx.size))], axis=1)
    return to_theta


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rfrec")
    return {n: make_dataset(tmp, n, duration=8.0, seed=5)
            for n in ("none", "polynomial_stiffness")}


def test_linear_map_recovers_k_and_c(data):
    ds, plan = data["none"]
    lik = RestoringForceLikelihood.from_dataset(ds, LIN)
    u, sd, _ = fit_map(lik, _fixed(), [80.0e3, 21.0], [50.0, 0.1])
    truth = np.array([81.0e3, 20.0])
    assert np.all(np.abs(u - truth) < 3.0 * sd), (u, sd)
    assert sd[0] < 1e-3 * truth[0] and sd[1] < 0.02 * truth[1]  # informative data


def test_asymmetric_stiffness_recovered_and_discriminated(data):
    ds, plan = data["polynomial_stiffness"]
    k2 = plan.params["k2"]
    poly = RestoringForceLikelihood.from_dataset(ds, POLY)
    lin = RestoringForceLikelihood.from_dataset(ds, LIN)
    u, sd, ll_poly = fit_map(poly, _fixed(), [81.0e3, 20.0, 0.0, 0.0],
                             [50.0, 0.1, 1.0e6, 1.0e10])
    truth = np.array([81.0e3, 20.0, k2, 0.0])
    assert np.all(np.abs(u - truth) < 3.0 * sd), (u, sd)
    assert sd[2] < 0.1 * abs(k2)
    _, _, ll_lin = fit_map(lin, _fixed(), [81.0e3, 20.0], [50.0, 0.1])
    # far more than the noise: the likelihood-ratio statistic of 2 extra parameters is
    # chi^2_2 / 2 (mean 1) under the linear model
    assert ll_poly - ll_lin > 100.0, (ll_poly, ll_lin)


def test_null_data_gain_from_an_extra_effect_is_noise_sized(data):
    ds, _ = data["none"]
    poly = RestoringForceLikelihood.from_dataset(ds, POLY)
    lin = RestoringForceLikelihood.from_dataset(ds, LIN)
    _, _, ll_lin = fit_map(lin, _fixed(), [81.0e3, 20.0], [50.0, 0.1])
    _, _, ll_poly = fit_map(poly, _fixed(), [81.0e3, 20.0, 0.0, 0.0],
                            [50.0, 0.1, 1.0e6, 1.0e10])
    # chi^2_2 / 2: P(gain > 6) = exp(-6) = 0.25 %
    assert -1e-6 < ll_poly - ll_lin < 6.0, (ll_poly, ll_lin)


@pytest.mark.slow
def test_bouc_wen_stiffness_recovered_and_discriminated(tmp_path):
    ds, plan = make_dataset(tmp_path, "bouc_wen", duration=8.0, seed=5)
    p = plan.params
    bw = RestoringForceLikelihood.from_dataset(ds, BW)
    lin = RestoringForceLikelihood.from_dataset(ds, LIN)

    def to_theta(U):  # u = (k_d, c, k_bw, log beta, gamma_bw / beta), n = 1
        U = np.atleast_2d(U)
        beta = np.exp(U[:, 3])
        return np.stack([U[:, 0], U[:, 1], U[:, 2], beta, U[:, 4] * beta,
                         np.ones(U.shape[0])], axis=1)

    # start 15 % off (from 30 % off the local Newton search can end in a local optimum at
    # the boundary gamma_bw -> beta: the hysteretic MAP search needs multi-starts)
    u0 = [81.0e3, 20.0, 0.85 * p["k_bw"], np.log(1.15 * p["beta"]), 0.4]
    u, sd, ll_bw = fit_map(bw, to_theta, u0, [50.0, 0.1, 100.0, 0.05, 0.05])
    truth = np.array([81.0e3, 20.0, p["k_bw"], np.log(p["beta"]), p["gamma_bw"] / p["beta"]])
    assert np.all(np.abs(u - truth) < 3.0 * sd), (u, sd, truth)
    assert sd[2] < 0.05 * p["k_bw"] and sd[4] < 0.2  # k_bw and gamma_bw / beta identified
    _, _, ll_lin = fit_map(lin, _fixed(), [81.0e3, 20.0], [50.0, 0.1])
    assert ll_bw - ll_lin > 100.0, (ll_bw, ll_lin)
