"""Excitation signals: exact levels, band limits, phase continuity, instantaneous frequency."""

import numpy as np
import pytest
from scipy import signal

from sim.errors import ParameterError
from sim.excitation import fixed_sine, random_force, step_schedule, stepped_sine, swept_sine


@pytest.mark.parametrize("amplitudes", ["gaussian", "flat"])
def test_random_force_exact_rms_and_no_energy_outside_band(amplitudes):
    e = random_force(8.0, 2048.0, 0.0134, band_hz=(10.0, 300.0), rng=1, amplitudes=amplitudes)
    assert e.t.size == 8 * 2048 and e.t[1] == pytest.approx(1 / 2048)
    assert e.rms_n == pytest.approx(0.0134, rel=1e-12)
    X = np.abs(np.fft.rfft(e.f))
    fk = np.fft.rfftfreq(e.f.size, 1 / 2048)
    inside = (fk >= 10.0) & (fk <= 300.0)
    assert X[~inside].max() < 1e-10 * X[inside].max()
    if amplitudes == "flat":  # random-phase multisine: every in-band line the same height
        assert np.ptp(X[inside]) < 1e-9 * X[inside].mean()


def test_random_force_spectrum_flat_in_band_at_expected_level():
    # paper: white 0-1024 Hz at 2048 Hz; Welch PSD = level^2 / bandwidth, flat
    level, fs = 0.3, 2048.0
    e = random_force(64.0, fs, level, rng=2)
    f, p = signal.welch(e.f, fs=fs, nperseg=1024)
    band = (f > 20) & (f < 1000)
    expected = level**2 / (fs / 2)
    # 127 Hann segments at 50 % overlap: each bin's relative std ~ 1/sqrt(120) ~ 9 %
    assert np.mean(p[band]) == pytest.approx(expected, rel=0.01)
    assert np.all(np.abs(p[band] / expected - 1) < 0.5)
    # no trend across the band: the two halves have equal mean level
    lo, hi = p[band][: band.sum() // 2], p[band][band.sum() // 2:]
    assert np.mean(lo) / np.mean(hi) == pytest.approx(1.0, abs=0.03)
    # Gaussian amplitude distribution (kurtosis 3) for the noise-like generator
    k = np.mean((e.f - e.f.mean()) ** 4) / np.var(e.f) ** 2
    assert k == pytest.approx(3.0, abs=0.1)


def test_random_force_seeded():
    a = random_force(1.0, 512.0, 1.0, rng=7).f
    b = random_force(1.0, 512.0, 1.0, rng=np.random.default_rng(7)).f
    c = random_force(1.0, 512.0, 1.0, rng=8).f
    assert np.array_equal(a, b) and not np.allclose(a, c)


@pytest.mark.parametrize("kwargs,field", [
    (dict(duration_s=1.0, fs_hz=1000.0, level_rms_n=1.0, band_hz=(0, 600.0)), "fs_hz"),
    (dict(duration_s=-1.0, fs_hz=1000.0, level_rms_n=1.0), "duration_s"),
    (dict(duration_s=1.0, fs_hz=1000.0, level_rms_n=-0.1), "level_rms_n"),
    (dict(duration_s=1.0, fs_hz=1000.0, level_rms_n=1.0, band_hz=(300, 100)), "band_hz"),
])
def test_random_force_bad_input_names_field(kwargs, field):
    with pytest.raises(ParameterError) as ei:
        random_force(**kwargs)
    assert ei.value.name == field


def test_fixed_sine_amplitude_frequency():
    e = fixed_sine(40.0, 1.0, 2048.0, 2.5)
    assert np.max(np.abs(e.f)) == pytest.approx(2.5, rel=1e-3)
    assert e.rms_n == pytest.approx(2.5 / np.sqrt(2), rel=1e-9)  # integer number of periods
    X = np.abs(np.fft.rfft(e.f))
    assert np.fft.rfftfreq(e.f.size, 1 / 2048)[np.argmax(X)] == pytest.approx(40.0)
    with pytest.raises(ParameterError, match="fs_hz"):
        fixed_sine(1100.0, 1.0, 2048.0, 1.0)


def test_stepped_sine_schedule_and_phase_continuity():
    fs = 1024.0
    e = stepped_sine(5.0, 105.0, 1.0, 0.5, fs, 1.0, direction="up", settle_s=0.2)
    s = e.schedule
    assert len(s) == 101
    assert np.allclose(s.frequency_hz, np.arange(5.0, 106.0))
    assert np.all(s.steady_start - s.start == round(0.2 * fs))
    assert np.all(s.stop - s.start == round(0.5 * fs)) and s.stop[-1] == e.f.size
    # phase continuity: no sample-to-sample jump larger than the max slope allows
    assert np.max(np.abs(np.diff(e.f))) <= 2 * np.pi * 105.0 / fs * 1.0001
    # inside each dwell the signal is a pure sine at that step's frequency
    for k in (0, 50, 100):
        seg = e.f[s.start[k]:s.stop[k]]
        t = np.arange(seg.size) / fs
        A = np.column_stack([np.cos(2 * np.pi * s.frequency_hz[k] * t),
                             np.sin(2 * np.pi * s.frequency_hz[k] * t)])
        coef, *_ = np.linalg.lstsq(A, seg, rcond=None)
        assert np.hypot(*coef) == pytest.approx(1.0, rel=1e-9)
        assert np.max(np.abs(A @ coef - seg)) < 1e-9


def test_stepped_sine_down_and_direction_errors():
    e = stepped_sine(105.0, 5.0, 1.0, 0.1, 512.0, 1.0, direction="down")
    assert e.schedule.frequency_hz[0] == 105.0 and e.schedule.frequency_hz[-1] == 5.0
    with pytest.raises(ParameterError) as ei:
        stepped_sine(105.0, 5.0, 1.0, 0.1, 512.0, 1.0, direction="up")
    assert ei.value.name == "stop_hz"
    with pytest.raises(ParameterError) as ei:
        step_schedule(5.0, 105.0, 1.0, 0.1, 512.0, settle_s=0.2)
    assert ei.value.name == "settle_s"
    with pytest.raises(ParameterError, match="fs_hz"):
        stepped_sine(5.0, 105.0, 1.0, 0.1, 200.0, 1.0)


@pytest.mark.parametrize("law", ["linear", "log"])
@pytest.mark.parametrize("direction", ["up", "down"])
def test_swept_sine_instantaneous_frequency(law, direction):
    fs, fa, fb = 2048.0, 5.0, 105.0
    if direction == "down":
        fa, fb = fb, fa
    e = swept_sine(fa, fb, 10.0, fs, 1.0, direction=direction, law=law)
    T = abs(fb - fa) / 10.0
    assert e.t.size == round(T * fs)
    # independent check: frequency from the phase of the analytic signal (Hilbert)
    ph = np.unwrap(np.angle(signal.hilbert(e.f)))
    f_meas = np.gradient(ph, 1 / fs) / (2 * np.pi)
    if law == "linear":
        f_law = fa + (fb - fa) * e.t / T
    else:
        f_law = fa * (fb / fa) ** (e.t / T)
    mid = slice(int(0.1 * e.t.size), int(0.9 * e.t.size))
    assert np.median(np.abs(f_meas[mid] / f_law[mid] - 1)) < 2e-3
    assert np.allclose(e.frequency_hz, f_law, rtol=1e-12)
    assert np.max(np.abs(e.f)) <= 1.0


def test_swept_sine_bad_rate():
    with pytest.raises(ParameterError) as ei:
        swept_sine(5.0, 105.0, 0.0, 1024.0, 1.0)
    assert ei.value.name == "rate_hz_per_s"
    with pytest.raises(ParameterError) as ei:
        swept_sine(5.0, 105.0, 1.0, 1024.0, 1.0, law="cubic")
    assert ei.value.name == "law"
