"""Periodic-run processing: noise from the between-period variance, BLA, odd/even distortion.

Systems with known answers: white / coloured noise of known variance, a digital resonator
with its exact FRF (scipy.signal.freqz) and a transient from rest, static odd and even
non-linearities after a linear filter (exact parity of the distortion lines).
"""

import numpy as np
import pytest
from scipy import signal, stats

from sim.errors import ParameterError
from sim.excitation import multisine, multisine_lines
from sim.measure.periodic import (
    analyse_periodic,
    best_linear_approximation,
    noise_rms,
    period_spectra,
    steady_periods,
)

FS, N = 1024.0, 1024


def _resonator(f0=60.0, zeta=0.05):
    w0 = 2 * np.pi * f0
    return signal.bilinear([w0**2], [1.0, 2 * zeta * w0, w0**2], fs=FS)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("sigma", [1e-3, 0.05])
def test_noise_rms_of_white_noise_within_10_percent(seed, sigma):
    lines, _ = multisine_lines(N, FS, (5.0, 300.0), "odd")
    x = multisine(N, FS, 1.0, lines, periods=6, rng=seed).f
    noisy = x + sigma * np.random.default_rng(100 + seed).standard_normal(x.size)
    assert noise_rms(noisy, N) == pytest.approx(sigma, rel=0.10)
    # the periodic signal (r.m.s. 1, up to 1000 sigma) does not leak into the estimate
    assert noise_rms(x, N) < 1e-9


def test_noise_rms_of_coloured_noise_by_parseval():
    # FIR-filtered white noise: variance sigma^2 sum(h^2), not flat over the bins
    h = signal.firwin(31, 100.0, fs=FS)
    g = np.random.default_rng(5)
    e = np.convolve(g.standard_normal(8 * N + 30), h, mode="valid")
    assert e.size == 8 * N
    truth = np.sqrt(np.sum(h**2))
    assert noise_rms(e, N) == pytest.approx(truth, rel=0.10)


def test_bla_equals_the_exact_frf_within_its_noise_and_transient_is_discarded():
    b, a = _resonator()
    lines, _ = multisine_lines(N, FS, (2.0, 250.0), "full")
    u0 = multisine(N, FS, 1.0, lines, periods=10, rng=7).f
    y0 = signal.lfilter(b, a, u0)  # from rest: a transient in the first period
    g = np.random.default_rng(8)
    su, sy = 0.01, 0.002
    u = u0 + su * g.standard_normal(u0.size)
    y = y0 + sy * g.standard_normal(y0.size)
    bla = best_linear_approximation(u, y, N, FS, lines, transient_periods=2)
    _, Gt = signal.freqz(b, a, worN=bla.frequency_hz, fs=FS)
    z = np.abs(bla.G - Gt) ** 2 / bla.variance
    # |dG|^2 / (variance estimated from P = 8 periods) ~ F(2, 2(P - 1)): mean 7/6,
    # s.e. of the mean over 248 lines ~ 0.08; about 1 % beyond its 99 % point
    dof = 2 * (bla.periods - 1)
    assert np.mean(z) == pytest.approx(dof / (dof - 2), abs=0.25)
    assert np.mean(z > stats.f.ppf(0.99, 2, dof)) < 0.03
    # the noise estimates per channel come back too
    assert period_spectra(u, N, FS, 2).noise_rms == pytest.approx(su, rel=0.1)
    assert period_spectra(y, N, FS, 2).noise_rms == pytest.approx(sy, rel=0.1)
    # keeping the transient period biases the output noise estimate upwards
    assert period_spectra(y, N, FS, 0).noise_rms > 1.5 * sy


@pytest.mark.parametrize("power,odd_expected", [(3, True), (2, False)])
def test_cubic_excites_odd_and_quadratic_even_detection_lines(power, odd_expected):
    lines, det = multisine_lines(N, FS, (2.0, 120.0), "random-odd", rng=3)
    assert np.any(det % 2 == 1) and np.any(det % 2 == 0)
    u = multisine(N, FS, 1.0, lines, periods=8, rng=4).f
    b, a = _resonator(40.0, 0.1)
    # periodic steady state of the filter: circular response over one period
    one = np.fft.irfft(np.fft.rfft(u[:N]) * signal.freqz(b, a, worN=N // 2 + 1,
                                                          whole=False, include_nyquist=True)[1],
                       N)
    z = np.tile(one, 8)
    z /= np.std(z)
    y = z + 0.1 * z**power + 1e-3 * np.random.default_rng(9).standard_normal(z.size)
    dist = analyse_periodic(u, y, N, FS, lines, detection_lines=det[det < 120]).distortion
    big, small = (dist.odd_ratio, dist.even_ratio) if odd_expected else \
        (dist.even_ratio, dist.odd_ratio)
    assert big > 100.0
    assert small == pytest.approx(1.0, abs=0.5)  # noise only: E|X|^2 = s2 / P


def test_linear_system_shows_no_distortion():
    lines, det = multisine_lines(N, FS, (2.0, 200.0), "odd")
    u = multisine(N, FS, 1.0, lines, periods=8, rng=11).f
    y = u + 1e-3 * np.random.default_rng(12).standard_normal(u.size)
    d = analyse_periodic(u, y, N, FS, lines, detection_lines=det).distortion
    assert d.odd_lines.size == 0 and d.even_ratio == pytest.approx(1.0, abs=0.3)


def test_bad_records_name_the_parameter():
    with pytest.raises(ParameterError) as e:
        steady_periods(np.zeros(N * 3 + 1), N)
    assert e.value.name == "x"
    with pytest.raises(ParameterError) as e:
        steady_periods(np.zeros(N * 3), N, transient_periods=2)
    assert e.value.name == "transient_periods"
