"""The virtual rig's measurement chain ([chain]): each imperfection measured in the data.

A clean data set and one with imperfections are simulated from the same plan and seed, so
their difference is the imperfection itself (the physics and the sensor noise are the
same). Offsets are mean differences, gains ratios, hum a DFT line at 50 Hz, drift a ramp or
a random walk of known increment s.d., clipping at the range, quantisation on the ADC
step; the coloured-noise PSD slope is measured on long noise-only records. Off = the same
bytes; truth.json records every setting and draw; errors name the plan field.
"""

import copy
import glob
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from sim.dataset import read_dataset
from sim.errors import DatasetFormatError
from sim.measure.imperfections import adc, coloured_noise, range_125
from sim.virtual_rig import Plan, load_plan, simulate_plan

FS = 512.0
SIG = 1e-4          # m/s^2, accelerometer noise
PLAN = {
    "name": "chain", "seed": 5,
    "rig": {"kind": "sdof", "m1_kg": 1.33, "isolator": {"name": "linear"}},
    "isolator": {"effects": ["linear_spring", "viscous_damper"],
                 "params": {"k_d": 81.0e3, "c": 44.6}},
    "simulation": {"oversample": 4},
    "sensors": [
        {"name": "f1", "quantity": "force", "at": "m1", "noise_rms": 1e-3},
        {"name": "a1", "quantity": "acceleration", "at": "m1", "noise_rms": SIG},
        {"name": "a2", "quantity": "acceleration", "at": "m1", "noise_rms": SIG,
         "direction": "-x"},
        {"name": "a3", "quantity": "acceleration", "at": "m1", "noise_rms": SIG},
        {"name": "a4", "quantity": "acceleration", "at": "m1", "noise_rms": 1e-2},
        {"name": "a5", "quantity": "acceleration", "at": "m1", "noise_rms": SIG},
        {"name": "d1", "quantity": "displacement", "at": "m1", "noise_rms": 0.0},
    ],
    "runs": [
        {"type": "random", "level": 1.0, "duration_s": 4.0, "sample_rate_hz": FS,
         "band_hz": [0.0, 200.0], "file": "random.npz"},
        {"type": "sine", "level": 0.5, "frequency_hz": 30.0, "duration_s": 2.0,
         "sample_rate_hz": FS, "file": "sine.npz"},
        {"type": "sweep-up", "level": 0.5, "start_hz": 5.0, "stop_hz": 60.0,
         "rate_hz_per_s": 55.0, "sample_rate_hz": FS, "file": "sweep.npz"},
        {"type": "multisine", "level": 1.0, "periods": 4, "samples_per_period": 512,
         "band_hz": [1.0, 200.0], "sample_rate_hz": FS, "file": "ms.npz"},
    ],
}
GAIN, OFFSET_SD, HUM, RAMP, WALK = 0.05, 0.3, 0.2, 0.01, 0.02
CHAIN = {
    "declare_noise": False, "declare_m1": False,
    "sensors": {
        "a1": {"gain_error": GAIN},
        "a2": {"offset_sd": OFFSET_SD, "hum": [HUM]},
        "a3": {"drift_per_s": RAMP},
        "a4": {"noise_shape": "pink", "noise_corner_hz": 20.0, "noise_exponent": 2.0},
        "a5": {"drift_per_sqrt_s": WALK},
    },
}


def _with(chain):
    p = copy.deepcopy(PLAN)
    if chain is not None:
        p["chain"] = chain
    return p


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("chain")
    clean = simulate_plan(_with(None), root / "clean")
    off = simulate_plan(_with({"sensors": {"a1": {"offset": 0.0, "gain_error": 0.0,
                                                   "hum": [0.0], "drift_per_s": 0.0}}}),
                        root / "off")
    imp = simulate_plan(_with(CHAIN), root / "imp")
    return {"clean": clean, "off": off, "imp": imp}


def _pairs(sets, name):
    (a, _), (b, tb) = sets["clean"], sets["imp"]
    return [(ra.data[name], rb.data[name], ib) for ra, rb, ib in
            zip(a.runs, b.runs, tb["runs"], strict=True)]


def test_existing_plans_have_no_chain():
    for f in glob.glob(str(Path(__file__).parents[2] / "studies/plans/hidden_*.toml")):
        assert load_plan(f).chain is None


def test_off_is_bit_identical(sets):
    a, b = sets["clean"][0].path, sets["off"][0].path
    for f in sorted(Path(a).iterdir()):
        assert f.read_bytes() == (Path(b) / f.name).read_bytes(), f.name


def test_gain_error_is_the_ratio_to_the_clean_run(sets):
    for xa, xb, _ in _pairs(sets, "a1"):
        ratio = np.dot(xb, xa) / np.dot(xa, xa)
        assert ratio == pytest.approx(1 + GAIN, rel=1e-6)
    assert sets["imp"][1]["chain"]["sensors"]["a1"]["gain"] == 1 + GAIN


def test_offset_is_the_mean_difference_and_hum_the_50hz_line(sets):
    off = sets["imp"][1]["chain"]["sensors"]["a2"]["offset_value"]
    assert 0 < abs(off) < 4 * OFFSET_SD  # drawn N(0, 0.3^2), recorded
    for xa, xb, info in _pairs(sets, "a2"):
        d = xb - xa  # the -x sensor: the offset and hum add to the raw signal
        n = d.size
        assert np.mean(d) == pytest.approx(off, abs=1e-9)
        X = np.fft.rfft(d - off) / n * 2
        k50 = round(50.0 * n / FS)
        assert abs(X[k50]) == pytest.approx(HUM, rel=1e-9)
        phi = info["chain"]["a2"]["hum_phases_rad"][0]  # A sin(wt + phi) -> -i A e^(i phi)
        assert abs(X[k50] - (-1j) * HUM * np.exp(1j * phi)) < 1e-9
        rest = np.delete(np.abs(X), k50)
        assert rest.max() < 1e-9
        assert info["chain"]["a2"]["hum_lines_hz"] == [50.0]


def test_drift_ramp_and_random_walk(sets):
    for xa, xb, _ in _pairs(sets, "a3"):
        t = np.arange(xa.size) / FS
        np.testing.assert_allclose(xb - xa, RAMP * t, atol=1e-12)
    inc = np.concatenate([np.diff(xb - xa) for xa, xb, _ in _pairs(sets, "a5")])
    n = inc.size
    assert np.std(inc) == pytest.approx(WALK / math.sqrt(FS), rel=4 / math.sqrt(2 * n))
    assert abs(np.mean(inc)) < 4 * WALK / math.sqrt(FS * n)


def test_coloured_noise_in_the_rig_keeps_its_rms_and_shape(sets):
    low = tot = 0.0
    for xa, xb, info in _pairs(sets, "a4"):
        w = np.random.default_rng(info["seeds"]["noise"]["a4"]).standard_normal(xa.size)
        e = xb - (xa - 1e-2 * w)  # the clean signal's coloured noise
        assert np.sqrt(np.mean(e**2)) == pytest.approx(1e-2, rel=0.3)
        P = np.abs(np.fft.rfft(e)) ** 2
        f = np.fft.rfftfreq(e.size, 1 / FS)
        low += P[f < 20.0].sum()
        tot += P.sum()
    # flat to 20 Hz, f^-2 above up to 256 Hz: 20 / (20 + 20 (1 - 20/256)) = 0.52 below
    assert low / tot == pytest.approx(0.52, abs=0.12)


def test_undeclared_noise_and_unknown_m1_are_in_the_truth_only(sets):
    ds, truth = sets["imp"]
    back = read_dataset(ds.path)
    assert back.rig.m1_kg is None
    assert all(s.noise_rms is None for s in back.sensors)
    ch = truth["chain"]
    assert ch["m1_kg"] == 1.33 and not ch["declare_noise"] and not ch["declare_m1"]
    for s in PLAN["sensors"]:
        assert ch["sensors"][s["name"]]["noise_rms"] == s["noise_rms"]
    assert ch["sensors"]["a4"]["noise_shape"] == "pink"
    assert ch["sensors"]["a3"]["drift_per_s"] == RAMP
    assert ch["sensors"]["a5"]["drift_per_sqrt_s"] == WALK
    assert ch["sensors"]["a2"]["hum"] == [HUM] and ch["sensors"]["a2"]["offset_sd"] == OFFSET_SD
    assert ch["sensors"]["f1"]["gain"] == 1.0 and ch["sensors"]["f1"]["offset_value"] == 0.0
    assert sets["clean"][0].rig.m1_kg == 1.33


def test_clipping_at_the_range_and_quantisation_step(sets, tmp_path):
    a = sets["clean"][0]
    peak = max(float(np.max(np.abs(r.data["d1"]))) for r in a.runs)
    fs_d = 0.6 * peak
    bits = 10
    auto = {"full_scale": "auto"}
    ch = {"adc_bits": bits, "sensors": {s["name"]: auto for s in PLAN["sensors"]}}
    ch["sensors"]["d1"] = {"full_scale": fs_d}
    ds, truth = simulate_plan(_with(ch), tmp_path / "adc")
    q = 2 * fs_d / 2**bits
    clipped = 0
    for ra, rb, info in zip(a.runs, ds.runs, truth["runs"], strict=True):
        x, y = ra.data["d1"], rb.data["d1"]
        assert np.max(np.abs(y / q - np.rint(y / q))) < 1e-6  # on the ADC grid
        assert np.max(y) <= fs_d - q * (1 - 1e-9) and np.min(y) >= -fs_d * (1 + 1e-12)
        inside = (x < fs_d - q) & (x > -fs_d)
        assert np.max(np.abs(y[inside] - x[inside])) <= q / 2 * (1 + 1e-9)
        np.testing.assert_allclose(y[x > fs_d], fs_d - q)
        np.testing.assert_allclose(y[x < -fs_d - q / 2], -fs_d)
        n_clip = int(np.sum((x > fs_d - q / 2) | (x < -fs_d - q / 2)))
        assert info["chain"]["d1"]["n_clipped"] == n_clip
        assert info["chain"]["d1"]["quantisation_step"] == pytest.approx(q)
        clipped += n_clip
        # auto range: the 1-2-5 range above twice the peak, 1 step of 2.5 at most
        fa = info["chain"]["a1"]["full_scale"]
        pk = np.max(np.abs(rb.data["a1"]))
        assert 2 * pk <= fa < 2.5 * 2 * pk * (1 + 1e-6)
        steps = np.diff(np.unique(rb.data["a1"]))
        assert np.min(steps) == pytest.approx(2 * fa / 2**bits, rel=1e-9)
    assert clipped > 0


def test_coloured_noise_psd_slope_and_rms_from_a_long_record():
    fs, n = 1000.0, 2**18
    for shape, a in (("pink", 1.5), ("lowpass", 2.0)):
        x = coloured_noise(n, fs, 0.3, shape, corner_hz=10.0, exponent=a, rng=1)
        assert np.sqrt(np.mean(x**2)) == pytest.approx(0.3, rel=0.03)
        f, p = signal.welch(x, fs, nperseg=4096)
        band = (f > 50) & (f < 400)
        slope = np.polyfit(np.log(f[band]), np.log(p[band]), 1)[0]
        # lowpass 1/(1 + (f/fc)^2): local slope -2 (f/fc)^2/(1 + (f/fc)^2) ~ -1.97 at 50+
        assert slope == pytest.approx(-a, abs=0.08)
    x = coloured_noise(n, fs, 1.0, "flicker", corner_hz=50.0, exponent=1.0, rng=2)
    f, p = signal.welch(x, fs, nperseg=8192)
    lo, hi = p[np.argmin(abs(f - 2.0))], np.median(p[(f > 300) & (f < 450)])
    assert lo / hi == pytest.approx((50 / 2 + 1) / 1.0, rel=0.35)  # 1/f below 50 Hz
    w = coloured_noise(1000, fs, 0.5, "white", rng=3)
    np.testing.assert_array_equal(w, 0.5 * np.random.default_rng(3).standard_normal(1000))


def test_adc_and_ranges():
    x = np.linspace(-2, 2, 4001)
    y, n = adc(x, 1.0, 4)
    assert set(np.round(np.diff(np.unique(y)), 12)) == {0.125}
    assert y.max() == 1.0 - 0.125 and y.min() == -1.0 and n > 0
    y, n = adc(x, 1.0)
    assert y.max() == 1.0 and n == int(np.sum(np.abs(x) > 1.0))
    assert [range_125(v) for v in (0.3, 1.0, 1.01, 4.9, 7e-4)] == [0.5, 1.0, 2.0, 5.0, 1e-3]


def test_preset_realistic_and_overrides():
    p = Plan.from_dict(_with({"preset": "realistic",
                              "sensors": {"a1": {"hum": [0.0], "gain_error_sd": 0.0}}}))
    c = p.chain
    assert c.adc_bits == 24 and not c.declare_noise and c.declare_m1 and c.mains_hz == 50
    f1 = c.sensors["f1"]
    assert f1.full_scale == "auto" and f1.noise_shape == "flicker"
    assert f1.hum[0] == pytest.approx(2 * 1e-3) and f1.gain_error_sd == 0.01
    assert c.sensors["a1"].hum == (0.0,) and c.sensors["a1"].gain_error_sd == 0.0


@pytest.mark.parametrize("chain, field", [
    ({"preset": "ideal"}, "chain.preset"),
    ({"foo": 1}, "chain.foo"),
    ({"declare_noise": "no"}, "chain.declare_noise"),
    ({"sensors": {"zz": {}}}, "chain.sensors.zz"),
    ({"sensors": {"a1": {"gain_error": "x"}}}, "chain.sensors.a1.gain_error"),
    ({"sensors": {"a1": {"gain_error": -1.0}}}, "chain.sensors.a1.gain_error"),
    ({"sensors": {"a1": {"offset_sd": -1.0}}}, "chain.sensors.a1.offset_sd"),
    ({"sensors": {"a1": {"hum": [0.1, -2]}}}, "chain.sensors.a1.hum[2]"),
    ({"sensors": {"a1": {"hum": [0.0] * 65}}}, "chain.sensors.a1.hum"),
    ({"sensors": {"a1": {"noise_shape": "blue"}}}, "chain.sensors.a1.noise_shape"),
    ({"sensors": {"a1": {"full_scale": 0.0}}}, "chain.sensors.a1.full_scale"),
    ({"sensors": {"a1": {"bits": 3}}}, "chain.sensors.a1.bits"),
    ({"adc_bits": 40}, "chain.adc_bits"),
    ({"adc_bits": 16}, "chain.sensors.f1.full_scale"),
    ({"mains_hz": -50}, "chain.mains_hz"),
])
def test_errors_name_the_plan_field(chain, field):
    with pytest.raises(DatasetFormatError) as e:
        Plan.from_dict(_with(chain))
    assert e.value.field == field


def test_realistic_study_plans_use_the_preset():
    files = sorted(glob.glob(str(Path(__file__).parents[2] / "studies/plans/realistic_*.toml")))
    assert len(files) == 2
    kinds = set()
    for f in files:
        p = load_plan(f)
        assert p.chain.preset == "realistic" and not p.chain.declare_noise
        assert len(p.isolator.elements) > 2  # a hidden effect beyond k_d and c
        kinds.add(p.rig.kind)
    assert kinds == {"sdof", "component"}


def test_component_runs_get_the_chain_too(tmp_path):
    comp = {
        "name": "component", "seed": 2,
        "rig": {"kind": "component", "isolator": {"name": "linear"}},
        "isolator": {"effects": ["linear_spring", "viscous_damper"],
                     "params": {"k_d": 81.0e3, "c": 44.6}},
        "sensors": [
            {"name": "x", "quantity": "displacement", "at": "base", "noise_rms": 0.0},
            {"name": "f", "quantity": "force", "at": "m1", "noise_rms": 1e-3},
        ],
        "runs": [{"type": "sine", "level": 1e-4, "frequency_hz": 10.0, "duration_s": 1.0,
                  "sample_rate_hz": 2048.0}],
    }
    a, _ = simulate_plan(comp, tmp_path / "a")
    comp["chain"] = {"sensors": {"f": {"offset": 0.5, "gain_error": -0.02}}}
    b, _ = simulate_plan(comp, tmp_path / "b")
    fa, fb = a.runs[0].data["f"], b.runs[0].data["f"]
    assert np.mean(fb - fa) == pytest.approx(0.5, abs=1e-6)  # whole cycles: mean(x) = 0
    d = fb - 0.5
    assert np.dot(d, fa) / np.dot(fa, fa) == pytest.approx(0.98, rel=1e-6)
