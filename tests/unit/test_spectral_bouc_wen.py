"""Bouc-Wen through the spectral likelihood's "linearized" FRF (Wen's linearisation).

Ground truth: the virtual rig of studies/plans/hidden_bouc_wen.toml (the discrepancy
loop's hidden Bouc-Wen case): m1 = 1.33 kg on k_d = 81 kN/m, c = 20 N s/m and a Bouc-Wen
element k_bw = 4 kN/m, beta = 2e4 1/m, gamma_bw = 1e4 1/m, n = 1 (z_max = 1/(beta +
gamma_bw) = 33 um), random force white to 200 Hz at 0.1-2 N r.m.s., 32-s records at
512 Hz, time-simulated by the compiled integrator (sim.virtual_rig). The model side is the
linear+viscous+Bouc-Wen isolator linearised by Wen's method per level.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize

from calib.likelihood.spectral import SpectralLikelihood
from sim.effects import BergFriction, BoucWen, Isolator, LinearSpring, ViscousDamper
from sim.errors import ParameterError
from sim.measure import fit_modes
from sim.virtual_rig import load_plan, simulate_plan

PLAN = Path(__file__).resolve().parents[2] / "studies" / "plans" / "hidden_bouc_wen.toml"
TRUTH = np.array([81.0e3, 20.0, 4000.0, 2.0e4, 1.0e4, 1.0])  # k_d, c, k_bw, beta, gamma, n
ISO = Isolator(LinearSpring(), ViscousDamper(), BoucWen())


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    ds, _ = simulate_plan(load_plan(PLAN), tmp_path_factory.mktemp("vr") / "bw")
    return ds


def _modes(f, h):
    fit = fit_modes(f, h, band_hz=(20.0, 60.0), n_modes=1, max_order=12,
                    quantity="accelerance")
    assert fit.n_modes == 1
    return fit.frequencies_hz[0], fit.damping_ratios[0]


def test_linearised_frf_modes_match_the_simulated_h1_at_every_level(dataset):
    # the same LSCF/LSFD modal fit on the model FRF and on the simulated H1 (every bin):
    # f_n within 0.1 Hz and zeta within 5 % at every level, while the hysteresis moves
    # f_n by > 0.4 Hz and zeta by > 15 % over the levels (so a level-independent model
    # would fail the tolerance)
    lik = SpectralLikelihood.from_dataset(dataset, ISO, bin_stride=1)
    H, ok = lik.predict_frf(TRUTH[None])
    assert ok.all()
    fd, zd, fm, zm = [], [], [], []
    for run, sp in zip(lik.runs, lik.spectra, strict=True):
        f_m, z_m = _modes(sp.f_hz, H[f"H_a1_{run.label}"][0])
        f_d, z_d = _modes(sp.f_hz, sp.h1[0])
        fm.append(f_m), zm.append(z_m), fd.append(f_d), zd.append(z_d)
    fd, zd, fm, zm = map(np.array, (fd, zd, fm, zm))
    assert fd[0] - fd[-1] > 0.4 and zd[-1] / zd[0] - 1 > 0.15  # the effect is resolved
    np.testing.assert_array_less(np.abs(fm - fd), 0.1)
    np.testing.assert_array_less(np.abs(zm / zd - 1), 0.05)
    # at the lowest level sigma_dx = 2.7 um << z_max: Bouc-Wen is nearly the spring k_bw
    # (f_n just below that of k_d + k_bw, ~1 Hz above that of k_d alone)
    f_small = math.sqrt((TRUTH[0] + TRUTH[2]) / 1.33) / (2 * math.pi)
    assert f_small - 0.05 < fm[0] < f_small


def _log_lik(lik):
    """log-likelihood of (log k_d, log c, log k_bw, log beta, gamma_bw / beta), n = 1."""
    def f(x):
        x = np.atleast_2d(x)
        beta = np.exp(x[:, 3])
        th = np.column_stack([np.exp(x[:, :3]), beta, x[:, 4] * beta, np.ones(len(x))])
        return lik.log_likelihood(th)
    return f


def _hessian(f, x, h):
    """Central-difference Hessian of f ((M, P) -> (M,)) in one batched call."""
    P = x.size
    E = np.eye(P) * h
    pairs = [(i, j) for i in range(P) for j in range(i + 1, P)]
    pts = [x] + [x + s * E[i] for i in range(P) for s in (1, -1)]
    pts += [x + a * E[i] + b * E[j] for i, j in pairs for a, b in
            ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    v = f(np.array(pts))
    H = np.empty((P, P))
    for i in range(P):
        H[i, i] = (v[1 + 2 * i] - 2 * v[0] + v[2 + 2 * i]) / h[i] ** 2
    for k, (i, j) in enumerate(pairs):
        a, b, c, d = v[1 + 2 * P + 4 * k: 5 + 2 * P + 4 * k]
        H[i, j] = H[j, i] = (a - b - c + d) / (4 * h[i] * h[j])
    return H


def test_map_recovers_k_bw_from_the_unsaturated_levels(dataset):
    # levels 0.1-0.6 N: sigma_dx <= 15 um <= z_max / 2, where Wen's Gaussian closure holds;
    # MAP from a start 33 % low in k_bw, Laplace covariance at the MAP: every parameter
    # within 3 sd of the truth and k_bw determined to better than 10 % (1 sd)
    lik = SpectralLikelihood.from_dataset(dataset, ISO, runs=[0, 1, 2])
    assert max(r.level_rms_n for r in lik.runs) < 0.61
    f = _log_lik(lik)
    x_true = np.array([*np.log(TRUTH[:4]), TRUTH[4] / TRUTH[3]])
    x0 = x_true + np.array([0.02, 0.1, -0.4, 0.3, -0.2])
    P, h = x0.size, 1e-5

    def fg(x):
        v = f(np.vstack([x, x + np.eye(P) * h, x - np.eye(P) * h]))
        if not np.isfinite(v[0]):
            return 1e300, np.zeros(P)
        return -v[0], -(v[1:P + 1] - v[P + 1:]) / (2 * h)

    r = optimize.minimize(fg, x0, jac=True, method="BFGS",
                          options={"gtol": 1e-4, "maxiter": 300})
    x = r.x
    assert f(x)[0] >= f(x_true)[0] - 1e-6  # the optimiser reached the maximum
    step = np.full(P, 1e-3)
    for _ in range(2):  # FD steps refined to 0.2 posterior sd
        H = _hessian(f, x, step)
        assert np.all(np.linalg.eigvalsh(-H) > 0), "MAP is not a local maximum"
        cov = np.linalg.inv(-H)
        step = 0.2 * np.sqrt(np.diag(cov))
    sd = np.sqrt(np.diag(cov))
    z = (x - x_true) / sd
    assert np.all(np.abs(z) < 3.0), z
    assert sd[2] < 0.1  # sd of log k_bw: k_bw is identified, not just "within 3 sd"
    assert abs(math.exp(x[2]) / TRUTH[2] - 1) < 3 * sd[2]


def test_batched_sets_equal_single_sets_and_invalid_sets_are_minus_inf(dataset):
    lik = SpectralLikelihood.from_dataset(dataset, ISO, runs=[0, 4])
    th = np.array([TRUTH,
                   [81e3, 20.0, 6000.0, 5e4, -2e4, 1.5],   # fine: n = 1.5, gamma < 0
                   [81e3, 20.0, 4000.0, 2e4, -2e4, 1.0],   # beta + gamma_bw <= 0
                   [81e3, 20.0, 4000.0, 2e4, 3e4, 1.0],    # gamma_bw > beta
                   [81e3, 20.0, 4000.0, 0.0, 0.0, 1.0],    # beta = 0 (strict bound)
                   [81e3, 20.0, 4000.0, 2e4, 1e4, 0.5],    # n < 1
                   [81e3, 20.0, np.nan, 2e4, 1e4, 1.0],    # NaN
                   [0.0, 20.0, 4000.0, 2e4, 1e4, 1.0]])    # no static stiffness
    ll = lik.log_likelihood_pointwise(th)
    assert not np.any(np.isnan(ll))
    assert np.all(np.isfinite(ll[:2]))
    assert np.all(ll[2:] == -np.inf)
    H, ok = lik.predict_frf(th)
    for i in range(2):  # vectorised over sets: the same FRFs as one set at a time
        Hi, oki = lik.predict_frf(th[i:i + 1])
        assert oki[0]
        for k in H:
            np.testing.assert_allclose(H[k][i], Hi[k][0], rtol=1e-9)


def test_berg_friction_is_refused_with_a_reason(dataset):
    iso = Isolator(LinearSpring(), ViscousDamper(), BergFriction())
    with pytest.raises(ParameterError, match="berg_friction"):
        SpectralLikelihood.from_dataset(dataset, iso)
    # the exact (simulated) FRF method accepts it
    lik = SpectralLikelihood.from_dataset(dataset, iso, runs=[0], frf_method="simulated")
    assert lik.model.method == "simulated"
