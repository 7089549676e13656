"""Virtual-rig signals: fine-grid excitation = the generator's samples, exact derivatives,
anti-alias filter pass band and stop band, ideal periodic decimation."""

import numpy as np
import pytest

from sim.virtual_rig import RunPlan, acquire
from sim.virtual_rig.waveforms import fine_waveform, run_excitation

FS = 512.0


def run(**kw):
    base = dict(file="r.npz", level=0.7, sample_rate_hz=FS, source=1)
    base.update(kw)
    return RunPlan(**base)


CASES = {
    "random": run(excitation="random", duration_s=2.0, band_hz=(0.0, 200.0)),
    "random-periodic": run(excitation="random", duration_s=2.0, band_hz=(5.0, 100.0),
                           periods=4),
    "sine": run(excitation="sine", duration_s=1.0, frequency_hz=37.3),
    "sweep-lin": run(excitation="sweep-up", start_hz=5.0, stop_hz=105.0,
                     rate_hz_per_s=50.0),
    "sweep-log": run(excitation="sweep-down", start_hz=150.0, stop_hz=10.0,
                     rate_hz_per_s=70.0, law="log"),
    "stepped": run(excitation="sweep-up", start_hz=5.0, stop_hz=25.0, step_hz=5.0,
                   dwell_s=0.25),
}


@pytest.mark.parametrize("name", list(CASES))
def test_fine_grid_reproduces_the_recorded_excitation(name):
    r = CASES[name]
    exc = run_excitation(r, 3)
    wf = fine_waveform(exc, r, 4, 40, 24)
    rec = wf.u[wf.start: wf.start + 4 * wf.n: 4]
    np.testing.assert_allclose(rec, exc.f, rtol=0, atol=1e-9 * r.level)
    if r.excitation == "random":
        assert np.sqrt(np.mean(exc.f**2)) == pytest.approx(r.level, rel=1e-12)


@pytest.mark.parametrize("name", list(CASES))
def test_derivatives_are_the_derivatives(name):
    """u' and u'' against a fourth-order central difference of the fine u."""
    r = CASES[name]
    exc = run_excitation(r, 3)
    rr = 64  # fine enough for finite differences
    wf = fine_waveform(exc, r, rr, 0, 0)
    h = 1.0 / (rr * FS)
    u = wf.u
    d1 = (-u[4:] + 8 * u[3:-1] - 8 * u[1:-3] + u[:-4]) / (12 * h)
    d2 = (-u[4:] + 16 * u[3:-1] - 30 * u[2:-2] + 16 * u[1:-3] - u[:-4]) / (12 * h * h)
    sl = slice(2, -2)
    # skip the points next to a stepped sweep's frequency switches (u'' jumps there)
    ok = np.ones(d1.size, bool)
    if r.stepped:
        j = np.arange(2, u.size - 2) // rr
        ok = np.convolve(np.r_[0, np.diff(exc.frequency_hz[np.minimum(j, wf.n - 1)])] != 0,
                         np.ones(5), "same") == 0
    s1 = np.max(np.abs(wf.du))
    s2 = np.max(np.abs(wf.ddu))
    assert np.max(np.abs(d1 - wf.du[sl])[ok]) < 2e-5 * s1
    assert np.max(np.abs(d2 - wf.ddu[sl])[ok]) < 2e-4 * s2


def test_sweep_is_at_rest_before_and_holds_the_last_frequency_after():
    r = CASES["sweep-lin"]
    exc = run_excitation(r, 0)
    wf = fine_waveform(exc, r, 4, 100, 4000)
    assert np.all(wf.u[:100] == 0.0) and np.all(wf.du[:100] == 0.0)
    tail = wf.u[wf.start + 4 * wf.n:]
    # a sine of the stop frequency: its zero crossings are 1 / (2 f_stop) apart
    z = np.flatnonzero(np.diff(np.signbit(tail)))
    period = 2 * np.mean(np.diff(z)) / (4 * FS)
    assert 1 / period == pytest.approx(105.0 + 50.0 / FS, rel=2e-3)
    assert np.max(np.abs(tail)) == pytest.approx(r.level, rel=1e-3)


def test_fir_is_flat_in_the_pass_band_and_kills_what_would_alias():
    r, n, start = 4, 2048, 600
    t = np.arange(start + r * n + 600) / (r * FS)
    for f, gain, tol in ((0.1 * FS, 1.0, 1e-5), (0.4 * FS, 1.0, 1e-5),
                         (0.62 * FS, 0.0, 1e-5), (1.3 * FS, 0.0, 1e-5)):
        y = np.sin(2 * np.pi * f * (t - start / (r * FS)))
        out = acquire.decimate_fir(y, r, start, n)
        ideal = gain * np.sin(2 * np.pi * f * np.arange(n) / FS)
        assert np.max(np.abs(out - ideal)) < tol, f


def test_periodic_decimation_is_the_ideal_low_pass():
    r, n = 4, 256
    k = np.arange(r * n)
    # in band (bin 30), just below fs/2 (bin 127) and above it (bin 140: must vanish)
    y = (np.cos(2 * np.pi * 30 * k / (r * n) + 0.3) + 0.5 * np.sin(2 * np.pi * 127 * k /
         (r * n)) + 2.0 * np.cos(2 * np.pi * 140 * k / (r * n)))
    out = acquire.decimate_periodic(y, r, n)
    j = np.arange(n)
    ideal = np.cos(2 * np.pi * 30 * j / n + 0.3) + 0.5 * np.sin(2 * np.pi * 127 * j / n)
    np.testing.assert_allclose(out, ideal, atol=1e-12)
