"""The paper's chain (§4): Chebyshev I low-pass at 100 Hz, decimation 2048 -> 256 Hz; noise."""

import numpy as np
import pytest

from sim.errors import ParameterError
from sim.measure import (
    add_sensor_noise,
    anti_alias,
    anti_alias_response,
    anti_alias_sos,
    decimate,
    process_paper_chain,
    sine_phasors,
)

FS = 2048.0
RP = 0.05  # default ripple, dB


def _tone(f0, seconds=4.0, fs=FS, phase=0.3):
    t = np.arange(int(seconds * fs)) / fs
    return t, np.sin(2 * np.pi * f0 * t + phase)


def test_design_is_eighth_order_with_ripple_at_cutoff():
    sos = anti_alias_sos(FS)
    assert sos.shape == (4, 6)  # 8th order = 4 second-order sections
    g = np.abs(anti_alias_response(np.array([100.0]), FS, zero_phase=False))
    assert 20 * np.log10(g[0]) == pytest.approx(-RP, abs=1e-6)
    f = np.linspace(0, 100, 2001)
    gdb = 20 * np.log10(np.abs(anti_alias_response(f, FS, zero_phase=False)))
    assert gdb.max() <= 1e-9 and gdb.min() >= -RP - 1e-9  # equiripple pass band


@pytest.mark.parametrize("zero_phase,expected_db", [(False, -RP), (True, -2 * RP)])
def test_measured_gain_at_cutoff(zero_phase, expected_db):
    _, x = _tone(100.0)
    y = anti_alias(x, FS, zero_phase=zero_phase)
    steady = slice(int(FS), int(3 * FS))  # away from start-up and (filtfilt) end effects
    a_in = np.abs(sine_phasors(x[steady], FS, [100.0]))[0]
    a_out = np.abs(sine_phasors(y[steady], FS, [100.0]))[0]
    assert 20 * np.log10(a_out / a_in) == pytest.approx(expected_db, abs=2e-4)


def test_alias_protection_after_decimation():
    """Power folding into 0-100 Hz from the bands 256 k +/- 100 Hz, white input."""
    f = np.linspace(0.0, FS / 2, 400001)
    ratios = {}
    for zp in (False, True):
        g2 = np.abs(anti_alias_response(f, FS, zero_phase=zp)) ** 2
        inband = np.trapezoid(g2[f <= 100], f[f <= 100])
        alias = sum(np.trapezoid(g2[(f >= 256 * k - 100) & (f <= 256 * k + 100)],
                                 f[(f >= 256 * k - 100) & (f <= 256 * k + 100)])
                    for k in range(1, 5))
        ratios[zp] = alias / inband
    assert ratios[False] < 1e-4  # causal paper filter: < -40 dB (1 % amplitude)
    assert ratios[True] < 1e-8   # zero-phase: attenuation doubled
    # the lowest frequency that folds onto 100 Hz is 156 Hz: attenuated by > 40 dB
    assert np.abs(anti_alias_response(np.array([156.0]), FS, zero_phase=False))[0] < 1e-2


def test_tone_above_nyquist_aliases_at_the_filter_gain():
    # 180 Hz folds to 256 - 180 = 76 Hz after decimation by 8; its size is |H(180)|
    _, x = _tone(180.0)
    y, fs_dec = process_paper_chain(x, FS, zero_phase=False)
    assert fs_dec == 256.0
    a = np.abs(sine_phasors(y[256:768], fs_dec, [76.0]))[0]
    g = np.abs(anti_alias_response(np.array([180.0]), FS, zero_phase=False))[0]
    assert a == pytest.approx(g, rel=0.02)
    assert a < 2e-3


def test_40hz_tone_passes_chain_unchanged():
    t, x = _tone(40.0)
    y, fs_dec = process_paper_chain(x, FS)
    assert y.size == int(np.ceil(x.size / 8))
    td = t[::8]
    core = slice(64, y.size - 64)
    # zero-phase: same waveform at the decimated instants, within the pass-band ripple
    worst = 1 - 10 ** (-2 * RP / 20)
    assert np.max(np.abs(y[core] - np.sin(2 * np.pi * 40.0 * td[core] + 0.3))) <= worst + 1e-4
    X = sine_phasors(y[core], fs_dec, [40.0])[0]
    X0 = sine_phasors(x[::8][core], fs_dec, [40.0])[0]
    assert abs(X / X0) == pytest.approx(1.0, abs=worst + 1e-4)
    assert abs(np.angle(X / X0)) < 1e-5
    # causal (paper's analyser) filter: same amplitude, phase lag of the filter at 40 Hz
    yc, _ = process_paper_chain(x, FS, zero_phase=False)
    Xc = sine_phasors(yc[core], fs_dec, [40.0])[0]
    Hc = anti_alias_response(np.array([40.0]), FS, zero_phase=False)[0]
    assert abs(Xc / X0) == pytest.approx(1.0, abs=1 - 10 ** (-RP / 20) + 1e-4)
    assert np.angle(Xc / X0) == pytest.approx(np.angle(Hc), abs=1e-4)
    assert np.angle(Hc) < -0.5  # the causal filter's phase is not negligible


def test_chain_on_mapping_and_batch():
    _, x = _tone(20.0, seconds=1.0)
    out, fs_dec = process_paper_chain({"f1": x, "a1": 2 * x}, FS)
    assert set(out) == {"f1", "a1"} and fs_dec == 256.0
    assert np.allclose(out["a1"], 2 * out["f1"])
    both, _ = process_paper_chain(np.stack([x, 2 * x]), FS)
    assert np.allclose(both[0], out["f1"]) and both.shape == (2, out["f1"].size)
    assert np.array_equal(decimate(np.arange(20), 8), [0, 8, 16])


def test_chain_bad_input():
    with pytest.raises(ParameterError) as ei:
        process_paper_chain(np.zeros(100), 1024.0, factor=8)  # 128 Hz < 2 x 100 Hz
    assert ei.value.name == "factor"
    with pytest.raises(ParameterError) as ei:
        anti_alias(np.zeros(100), 150.0)
    assert ei.value.name == "cutoff_hz"
    with pytest.raises(ParameterError) as ei:
        decimate(np.zeros(10), 0)
    assert ei.value.name == "factor"
    with pytest.raises(ParameterError) as ei:  # too short for filtfilt's edge padding
        anti_alias(np.zeros(20), FS)
    assert ei.value.name == "x"


def test_sensor_noise_level_per_channel_and_seed():
    x = np.zeros((2, 200000))
    y = add_sensor_noise(x, np.array([0.002, 0.5]), rng=3)
    assert np.std(y, axis=1) == pytest.approx([0.002, 0.5], rel=0.01)
    assert abs(np.corrcoef(y)[0, 1]) < 0.01
    assert np.array_equal(y, add_sensor_noise(x, np.array([0.002, 0.5]), rng=3))
    assert np.all(x == 0)
    with pytest.raises(ParameterError) as ei:
        add_sensor_noise(x, -1.0)
    assert ei.value.name == "noise_rms"
