"""H1/H2/coherence against analytic FRFs, the B&P random error, harmonics, stepped sine."""

import numpy as np
import pytest
from scipy import signal

from sim.errors import ParameterError
from sim.excitation import random_force, stepped_sine
from sim.measure import (
    add_sensor_noise,
    effective_averages,
    frf_estimate,
    h1,
    harmonics,
    process_paper_chain,
    stepped_sine_frf,
    sweep_difference,
)

# s.d.o.f. rig of Table 2 (Isolator 1, lowest level): m_d = 1.3 kg, f_n ~ 39.7 Hz, zeta 6.8 %
M, K, ZETA = 1.3, 81.0e3, 0.068
C = 2 * ZETA * np.sqrt(K * M)


def accelerance(f_hz, m=M, k=K, c=C):
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    return -(w**2) / (k - m * w**2 + 1j * w * c)


def periodic_response(x, fs, H):
    """Exact steady-state response of a linear system to a periodic input record."""
    X = np.fft.rfft(x)
    return np.fft.irfft(H(np.fft.rfftfreq(x.size, 1 / fs)) * X, x.size)


def test_h1_matches_analytic_accelerance_through_paper_chain():
    # paper §4: white 0-1024 Hz at 2048 Hz for 192 s, chain to 256 Hz, H1, Hann, ~48 avg
    e = random_force(192.0, 2048.0, 0.0128, rng=11)
    a = periodic_response(e.f, 2048.0, accelerance)
    (f_d, a_d), fs_d = process_paper_chain(np.stack([e.f, a]), 2048.0)
    est = frf_estimate(f_d, a_d, fs_d, nperseg=2048)
    assert est.n_averages == 47
    band = (est.f_hz >= 5) & (est.f_hz <= 100)
    ratio = est.h1[band] / accelerance(est.f_hz[band])
    assert np.max(np.abs(np.abs(ratio) - 1)) < 0.01
    assert np.max(np.abs(np.angle(ratio))) < np.deg2rad(1.0)
    assert np.min(est.coherence[band]) > 0.998  # noise-free linear: ~1 (leakage only)


def test_h1_two_dof_accelerance():
    # 2-DOF chain: drive on mass 1; transfer accelerance to mass 2 as well
    m = np.diag([1.3, 6.7])
    k = np.array([[8.0e4, -8.0e4], [-8.0e4, 8.0e4 + 9.0e5]])
    c = 2e-4 * k + 1.0 * m

    def H(f, row):
        w = 2 * np.pi * np.asarray(f)[:, None, None]
        e = np.broadcast_to(np.array([[1.0], [0.0]]), (w.shape[0], 2, 1))
        return -(w[:, 0, 0] ** 2) * np.linalg.solve(k - w**2 * m + 1j * w * c, e)[:, row, 0]

    fs = 256.0
    e = random_force(512.0, fs, 1.0, band_hz=(0.0, 120.0), rng=4)
    y = np.stack([periodic_response(e.f, fs, lambda f, r=r: H(f, r)) for r in (0, 1)])
    est = frf_estimate(e.f, y, fs, nperseg=2048)
    band = (est.f_hz >= 5) & (est.f_hz <= 100)
    for r in (0, 1):
        ratio = est.h1[r, band] / H(est.f_hz[band], r)
        assert np.max(np.abs(np.abs(ratio) - 1)) < 0.01


def _noisy_runs(noise_on, snr_rms, seed, n_seg=64, nperseg=256, fs=256.0):
    n = int(nperseg / 2 * (n_seg + 1))
    e = random_force(n / fs, fs, 1.0, band_hz=(0.0, 128.0), rng=seed)
    a = periodic_response(e.f, fs, accelerance)
    rng = np.random.default_rng(10_000 + seed)
    if noise_on == "output":
        a = add_sensor_noise(a, snr_rms * np.std(a), rng)
        x = e.f
    else:
        x = add_sensor_noise(e.f, snr_rms, rng)
    return frf_estimate(x, a, fs, nperseg=nperseg)


def test_h1_h2_bias_with_output_noise():
    est = _noisy_runs("output", 0.3, seed=1, n_seg=400)
    band = (est.f_hz >= 5) & (est.f_hz <= 100)
    Ht = accelerance(est.f_hz[band])
    # true coherence: |H|^2 Gxx / (|H|^2 Gxx + Gnn), white force and white noise
    gxx = 1.0 / 128.0
    gnn = (0.3 * np.std(periodic_response(random_force(50.0, 256.0, 1.0, rng=1).f, 256.0,
                                          accelerance))) ** 2 / 128.0
    gamma2 = np.abs(Ht) ** 2 * gxx / (np.abs(Ht) ** 2 * gxx + gnn)
    r1 = np.abs(est.h1[band]) / np.abs(Ht)
    r2 = np.abs(est.h2[band]) / (np.abs(Ht) / gamma2)
    assert np.median(r1) == pytest.approx(1.0, abs=0.02)  # H1 unbiased
    assert np.median(r2) == pytest.approx(1.0, abs=0.03)  # H2 = H / gamma^2
    assert np.median(np.abs(est.h2[band]) / np.abs(Ht)) > 1.05
    assert np.all(np.abs(est.h1) <= np.abs(est.h2) * (1 + 1e-12))


def test_h1_h2_bias_with_input_noise():
    est = _noisy_runs("input", 0.5, seed=2, n_seg=400)  # force noise rms 0.5 N vs 1 N
    band = (est.f_hz >= 5) & (est.f_hz <= 100)
    Ht = accelerance(est.f_hz[band])
    # both white over the band: H1 = H Gff / (Gff + Gnn) = H / (1 + 0.25); H2 = H
    assert np.median(np.abs(est.h1[band]) / np.abs(Ht)) == pytest.approx(1 / 1.25, abs=0.02)
    assert np.median(np.abs(est.h2[band]) / np.abs(Ht)) == pytest.approx(1.0, abs=0.02)


def test_h1_random_error_matches_bendat_piersol():
    """std of |H1| over seeds vs |H| sqrt(1-g^2) / (|g| sqrt(2 n_d)) (Bendat & Piersol)."""
    mags, preds = [], []
    for seed in range(60):
        est = _noisy_runs("output", 1.0, seed=seed)
        mags.append(np.abs(est.h1))
        preds.append(est.h1_std)
    band = (est.f_hz >= 10) & (est.f_hz <= 100)
    emp = np.std(mags, axis=0, ddof=1)[band]
    pred = np.mean(preds, axis=0)[band]
    coh = est.coherence[band]
    assert 0.2 < np.median(coh) < 0.95  # the test is in the regime the formula is about
    assert np.median(emp / pred) == pytest.approx(1.0, abs=0.2)
    assert est.n_averages == 64
    assert est.n_effective == pytest.approx(64 / (1 + 2 * (1 - 1 / 64) * (1 / 6) ** 2),
                                             rel=1e-3)


def test_effective_averages_no_overlap_is_count():
    assert effective_averages(10, 256, 0) == 10.0
    assert effective_averages(10, 256, 128) < 10.0


def test_h1_function_and_bad_segment():
    e = random_force(8.0, 256.0, 1.0, rng=0)
    f, H, n = h1(e.f, 2.0 * e.f, 256.0, nperseg=256)
    assert n == 15 and np.allclose(H[1:-1], 2.0)
    with pytest.raises(ParameterError) as ei:
        h1(e.f, e.f, 256.0, nperseg=10**6)
    assert ei.value.name == "nperseg"


def test_harmonics_recovers_amplitudes_and_phases():
    fs, f0 = 256.0, 13.7  # non-integer number of periods in the record
    t = np.arange(int(7.3 * fs)) / fs
    amps = np.array([2.0, 0.02, 0.005, 0.0, 0.001])
    phases = np.array([0.1, -1.0, 2.0, 0.0, 0.5])
    x = 0.3 + sum(a * np.cos(2 * np.pi * (k + 1) * f0 * t + p)
                  for k, (a, p) in enumerate(zip(amps, phases, strict=True)))
    h = harmonics(x, fs, f0, n=5)
    assert np.allclose(h.frequency_hz, f0 * np.arange(1, 6))
    assert np.allclose(h.amplitude, amps, atol=1e-10)
    assert np.allclose(np.angle(h.phasor[:3]), phases[:3], atol=1e-9)
    assert h.relative[1] == pytest.approx(0.01)  # "2 orders of magnitude below"
    with pytest.raises(ParameterError) as ei:
        harmonics(x, fs, f0, n=10)  # 10 x 13.7 Hz > 128 Hz
    assert ei.value.name == "n"


def _discrete_sdof(fs):
    """FOH discretisation of the accelerance m a + c v + k x = f -> exact for PL input."""
    num, den = [1.0 / M, 0.0, 0.0], [1.0, C / M, K / M]
    bd, ad, _ = signal.cont2discrete((num, den), 1 / fs, method="foh")
    return np.ravel(bd), np.ravel(ad)


@pytest.mark.parametrize("direction", ["up", "down"])
def test_stepped_sine_frf_equals_steady_state_response(direction):
    fs = 1024.0
    lo, hi = (5.0, 105.0) if direction == "up" else (105.0, 5.0)
    e = stepped_sine(lo, hi, 5.0, 1.0, fs, 1.0, direction=direction, settle_s=0.6)
    b, a = _discrete_sdof(fs)
    y = signal.lfilter(b, a, e.f)
    frf = stepped_sine_frf(e.f, y, e.schedule, fs)
    _, Hd = signal.freqz(b, a, worN=frf.f_hz, fs=fs)
    assert np.max(np.abs(frf.H / Hd - 1)) < 1e-3
    # and the discrete model is the continuous accelerance to < 1 % below 105 Hz
    assert np.max(np.abs(frf.H / accelerance(frf.f_hz) - 1)) < 0.01


def test_sweep_difference_linear_vs_softened():
    fs = 1024.0
    b, a = _discrete_sdof(fs)
    up = stepped_sine(5.0, 105.0, 1.0, 1.0, fs, 1.0, "up", settle_s=0.6)
    dn = stepped_sine(105.0, 5.0, 1.0, 1.0, fs, 1.0, "down", settle_s=0.6)
    fu = stepped_sine_frf(up.f, signal.lfilter(b, a, up.f), up.schedule, fs)
    fd = stepped_sine_frf(dn.f, signal.lfilter(b, a, dn.f), dn.schedule, fs)
    d = sweep_difference(fu, fd)
    assert d.max_relative_difference < 1e-3  # linear: no up/down discrepancy
    assert abs(d.peak_shift_hz) < 0.01
    # the |accelerance| peak of a viscous s.d.o.f. is at f_n / sqrt(1 - 2 zeta^2)
    f_peak = np.sqrt(K / M) / (2 * np.pi) / np.sqrt(1 - 2 * ZETA**2)
    assert d.peak_up_hz == pytest.approx(f_peak, abs=0.1)
    # a softer "down" system (k - 6 %): peak moves down by ~3 %, detected
    f = np.arange(5.0, 106.0)
    soft = sweep_difference((f, accelerance(f)), (f, accelerance(f, k=0.94 * K)))
    assert soft.peak_shift_hz == pytest.approx(f_peak * (np.sqrt(0.94) - 1), abs=0.1)
    assert soft.max_relative_difference > 0.1
