"""Modal curve fit (LSCF + stabilisation + LSFD) on analytic and simulated-test FRFs."""

import numpy as np
import pytest

from sim.errors import ParameterError
from sim.excitation import random_force
from sim.measure import (
    add_sensor_noise,
    fit_modes,
    frf_estimate,
    mac,
    process_paper_chain,
)

F = np.arange(0.0, 128.0, 0.125)  # the paper's decimated band, 0.125 Hz lines


def modal_system(fn_hz, zeta, masses=(1.0, 2.0, 1.5), seed=0):
    """M, C, K with prescribed modes: K = M Phi W^2 Phi^T M, C = M Phi 2 Z W Phi^T M."""
    g = np.random.default_rng(seed)
    m = np.asarray(masses)
    Q, _ = np.linalg.qr(g.standard_normal((m.size, m.size)))
    Phi = Q / np.sqrt(m)[:, None]  # Phi^T M Phi = I
    w = 2 * np.pi * np.asarray(fn_hz)
    M = np.diag(m)
    K = M @ Phi @ np.diag(w**2) @ Phi.T @ M
    C = M @ Phi @ np.diag(2 * np.asarray(zeta) * w) @ Phi.T @ M
    return M, C, K, Phi


def receptance_column(M, C, K, f, drive=0):
    """Exact compliance H_o,drive(f) = [(K - w^2 M + i w C)^-1]_o,drive, shape (n, n_f)."""
    w = 2 * np.pi * np.asarray(f)[:, None, None]
    e = np.broadcast_to(np.eye(M.shape[0])[:, drive, None], (w.shape[0], M.shape[0], 1))
    return np.linalg.solve(K - w**2 * M + 1j * w * C, e)[..., 0].T


def with_noise(H, rel, seed):
    g = np.random.default_rng(seed)
    return H * (1 + rel * (g.standard_normal(H.shape) + 1j * g.standard_normal(H.shape))
                / np.sqrt(2))


@pytest.mark.parametrize("noise,tol_f,tol_z", [(0.0, 1e-6, 1e-6), (0.01, 1e-3, 0.02)])
def test_three_dof_frequencies_damping_shapes(noise, tol_f, tol_z):
    fn, zeta = np.array([25.0, 50.0, 80.0]), np.array([0.02, 0.03, 0.05])
    M, C, K, Phi = modal_system(fn, zeta)
    Ha = -((2 * np.pi * F) ** 2) * receptance_column(M, C, K, F)
    fit = fit_modes(F, with_noise(Ha, noise, 5), band_hz=(5.0, 110.0), drive_index=0)
    assert fit.n_modes == 3  # found automatically from the stabilisation diagram
    assert np.allclose(fit.frequencies_hz, fn, rtol=tol_f, atol=0)
    assert np.allclose(fit.damping_ratios, zeta, rtol=tol_z, atol=0)
    assert np.all(np.diag(mac(fit.mode_shapes, Phi)) > 0.99)
    # mass-normalised from the driving point: |phi| equals the analytic eigenvector
    ratio = np.abs(fit.mode_shapes) / np.abs(Phi)
    assert np.allclose(ratio, 1.0, rtol=max(1e-6, 5 * noise))
    # each physical mode is stable over most model orders
    assert np.all(fit.n_stable_orders >= 0.5 * len(fit.stabilisation))
    if noise == 0.0:
        assert fit.normalised_residual < 1e-8
        band = (F >= 5) & (F <= 110)
        assert np.allclose(fit.synthesize(F[band]), Ha[:, band], rtol=1e-6)
    else:  # residual at the noise level: the model explains everything but the noise
        assert fit.normalised_residual == pytest.approx(noise, rel=0.2)


def test_closely_spaced_modes_are_separated():
    fn, zeta = np.array([40.0, 40.8, 70.0]), np.array([0.02, 0.02, 0.03])
    # half-power bandwidths 1.6 Hz > 0.8 Hz spacing: one merged peak in |H|
    M, C, K, Phi = modal_system(fn, zeta, seed=3)
    Ha = -((2 * np.pi * F) ** 2) * receptance_column(M, C, K, F)
    fit = fit_modes(F, with_noise(Ha, 0.01, 9), band_hz=(20.0, 100.0), drive_index=0)
    assert fit.n_modes == 3
    assert np.allclose(fit.frequencies_hz, fn, rtol=1e-3, atol=0)
    assert np.allclose(fit.damping_ratios, zeta, rtol=0.02, atol=0)
    assert np.all(np.diag(mac(fit.mode_shapes, Phi)) > 0.99)
    assert np.max(mac(fit.mode_shapes, Phi)[0, 1:]) < 0.9  # two distinct shapes


def test_out_of_band_modes_absorbed_by_residuals():
    fn, zeta = np.array([25.0, 50.0, 80.0]), np.array([0.02, 0.03, 0.05])
    M, C, K, Phi = modal_system(fn, zeta)
    Hc = receptance_column(M, C, K, F)
    fit = fit_modes(F, Hc, band_hz=(35.0, 65.0), quantity="compliance", n_modes=1,
                    drive_index=0)
    assert fit.frequencies_hz[0] == pytest.approx(50.0, rel=1e-3)
    assert fit.damping_ratios[0] == pytest.approx(0.03, rel=0.02)
    assert mac(fit.mode_shapes, Phi[:, 1])[0, 0] > 0.99
    assert np.all(fit.upper_residual != 0) and np.all(fit.lower_residual != 0)


def test_quantity_consistency():
    fn, zeta = np.array([25.0, 50.0, 80.0]), np.array([0.02, 0.03, 0.05])
    M, C, K, _ = modal_system(fn, zeta)
    Hc = receptance_column(M, C, K, F)
    s = 2j * np.pi * F
    fits = [fit_modes(F, Hc * s**d, band_hz=(5.0, 110.0), quantity=q)
            for d, q in enumerate(("compliance", "mobility", "accelerance"))]
    for fit in fits[1:]:
        assert np.allclose(fit.poles, fits[0].poles, rtol=1e-6)
        assert np.allclose(fit.residues, fits[0].residues, rtol=1e-5)
    band = (F >= 5) & (F <= 110)
    assert np.allclose(fits[2].synthesize(F[band], "compliance"), Hc[:, band], rtol=1e-5)


def test_sdof_random_test_through_the_chain():
    """Paper §4 end to end: random force, chain, H1 (47 averages), curve fit (Table 2)."""
    m, k, zeta = 1.3, 81.0e3, 0.068
    c = 2 * zeta * np.sqrt(k * m)
    fs = 2048.0
    e = random_force(192.0, fs, 0.0128, rng=21)
    X = np.fft.rfft(e.f)
    w = 2 * np.pi * np.fft.rfftfreq(e.f.size, 1 / fs)
    a = np.fft.irfft(-(w**2) / (k - m * w**2 + 1j * w * c) * X, e.f.size)
    # accelerometer noise at 20 % of the response r.m.s., force cell noise 2 %
    a = add_sensor_noise(a, 0.2 * np.std(a), rng=22)
    f_meas = add_sensor_noise(e.f, 0.02 * 0.0128, rng=23)
    (fd, ad), fs_d = process_paper_chain(np.stack([f_meas, a]), fs)
    est = frf_estimate(fd, ad, fs_d, nperseg=2048)
    fit = fit_modes(est.f_hz, est.h1, band_hz=(5.0, 100.0), n_modes=1, drive_index=0,
                    weights=1 / np.maximum(est.h1_std, 1e-3 * np.abs(est.h1)))
    fn = np.sqrt(k / m) / (2 * np.pi)
    assert fit.frequencies_hz[0] == pytest.approx(fn, abs=0.1)
    assert fit.damping_ratios[0] == pytest.approx(zeta, abs=0.002)
    # dynamic mass from the driving-point modal constant: A = 1 / m
    assert 1 / fit.modal_constants[0, 0].real == pytest.approx(m, rel=0.03)


def test_stabilisation_diagram_contents():
    fn, zeta = np.array([25.0, 50.0, 80.0]), np.array([0.02, 0.03, 0.05])
    M, C, K, _ = modal_system(fn, zeta)
    Hc = receptance_column(M, C, K, F)
    fit = fit_modes(F, Hc, band_hz=(5.0, 110.0), quantity="compliance", max_order=20)
    assert [d.order for d in fit.stabilisation] == list(range(1, 21))
    top = fit.stabilisation[-1]
    for f0 in fn:  # every true mode appears, stable, at the highest order
        j = np.argmin(np.abs(top.frequency_hz - f0))
        assert abs(top.frequency_hz[j] / f0 - 1) < 1e-4 and top.stable[j]
    assert all(np.all(d.damping_ratio > 0) for d in fit.stabilisation)


def test_no_mode_in_band_is_an_answer_and_bad_input_names_field():
    f = np.linspace(1.0, 100.0, 400)
    fit = fit_modes(f, 1e-5 * np.ones_like(f) + 0j, quantity="compliance")
    assert fit.n_modes == 0 and fit.mode_shapes.shape == (1, 0)
    with pytest.raises(ParameterError) as ei:
        fit_modes(f, np.ones(3))
    assert ei.value.name == "H"
    with pytest.raises(ParameterError) as ei:
        fit_modes(f, np.ones_like(f), quantity="receptance")
    assert ei.value.name == "quantity"
    with pytest.raises(ParameterError) as ei:
        fit_modes(f, np.ones_like(f), band_hz=(50.0, 50.1))
    assert ei.value.name == "band_hz"
    H_nan = receptance_column(*modal_system([25.0, 50.0, 80.0], [0.02, 0.03, 0.05])[:3], F)
    H_nan[:, 0] = np.nan  # e.g. 0/0 at DC: outside the band, ignored ...
    assert fit_modes(F, H_nan, band_hz=(5.0, 110.0), quantity="compliance").n_modes == 3
    H_nan[:, 100] = np.nan  # ... but not inside it
    with pytest.raises(ParameterError) as ei:
        fit_modes(F, H_nan, band_hz=(5.0, 110.0), quantity="compliance")
    assert ei.value.name == "H"
    with pytest.raises(ParameterError) as ei:  # a dead channel
        fit_modes(f, np.stack([np.ones_like(f), np.zeros_like(f)]))
    assert ei.value.name == "H" and "[1]" in str(ei.value)


def test_weak_mode_dropped_by_participation_unless_asked_for():
    # a mode with 0.3 % of the main mode's peak (e.g. the stepped-sine "ghost" one step
    # above a resonance when the settle time is too short) is stable but negligible
    f = np.arange(5.0, 106.0, 1.0)
    s = 2j * np.pi * f

    def mode(fn, z, A):
        w = 2 * np.pi * fn
        return A / (s**2 + 2 * z * w * s + w**2)

    Hc = mode(37.7, 0.016, 0.73) + mode(38.7, 0.016, 0.73 * 0.003)
    auto = fit_modes(f, Hc, quantity="compliance")
    assert auto.n_modes == 1 and auto.frequencies_hz[0] == pytest.approx(37.7, rel=1e-4)
    both = fit_modes(f, Hc, quantity="compliance", min_participation=0.0)
    assert both.n_modes == 2
    assert np.allclose(both.frequencies_hz, [37.7, 38.7], rtol=1e-6)
    assert np.allclose(both.modal_constants[0].real, [0.73, 0.73 * 0.003], rtol=1e-5)


def test_standard_errors_match_scatter_over_noise_realisations():
    """frequency_sd_hz / damping_ratio_sd vs the scatter of the estimates over 30 seeds,
    with the weights a measured H1 would carry (1 / std of the noise)."""
    fn, zeta = np.array([25.0, 50.0, 80.0]), np.array([0.02, 0.03, 0.05])
    M, C, K, _ = modal_system(fn, zeta)
    Ha = -((2 * np.pi * F) ** 2) * receptance_column(M, C, K, F)
    W = np.zeros(Ha.shape)
    W[:, 1:] = 1 / np.abs(Ha[:, 1:])
    est, sd = [], []
    for seed in range(30):
        fit = fit_modes(F, with_noise(Ha, 0.01, 100 + seed), band_hz=(5.0, 110.0), n_modes=3,
                        weights=W)
        est.append(np.concatenate([fit.frequencies_hz, fit.damping_ratios]))
        sd.append(np.concatenate([fit.frequency_sd_hz, fit.damping_ratio_sd]))
    est, sd = np.array(est), np.mean(sd, axis=0)
    ratio = np.std(est, axis=0, ddof=1) / sd
    assert np.all((ratio > 0.6) & (ratio < 1.4)), ratio  # std of a 30-sample std: ~13 %
    truth = np.concatenate([fn, zeta])
    assert np.all(np.abs(est.mean(axis=0) - truth) < 4 * sd / np.sqrt(30))  # unbiased
