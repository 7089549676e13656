"""Sensor noise estimated from random-run data (sim.measure.noise_estimate).

Against the known noise of hand-made linear s.d.o.f. records (white and coloured, periodic
and not) and against the virtual rig's true noise (sdof and component plans, several seeds
and levels, linear and non-linear isolators): within 10 %. The degrees of freedom are
checked by Monte Carlo (the scatter of the estimate over seeds).
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from _virtual import PLANS
from scipy import signal

from sim.dataset.schema import Dataset
from sim.errors import DatasetFormatError, ParameterError
from sim.measure.noise_estimate import (
    NoiseEstimate,
    estimate_noise,
    estimate_run_noise,
    lpm,
    pool_estimates,
)
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

M1, K, C = 1.33, 81e3, 20.0  # kg, N/m, N s/m (f_n = 39.3 Hz, zeta = 3 %)


def _sdof(n, fs, seed, band, s_f, s_a, level=0.5, coloured_fc=None):
    """Periodic random force white in ``band`` and the exact s.d.o.f. accelerance
    response (frequency domain), plus white noise (or, with coloured_fc, the acceleration
    noise first-order low-passed at coloured_fc Hz; its PSD is returned)."""
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, 1 / fs)
    w = 2 * np.pi * f
    F = np.fft.rfft(rng.standard_normal(n))
    F[(f < band[0]) | (f > band[1])] = 0
    fo = np.fft.irfft(F, n)
    fo *= level / fo.std()
    a = np.fft.irfft(-w**2 / (K - M1 * w**2 + 1j * w * C) * np.fft.rfft(fo), n)
    lp = np.ones_like(f) if coloured_fc is None else 1 / (1 + 1j * f / coloured_fc)
    na = s_a * np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * lp, n)
    psd_a = 2 * s_a**2 / fs * np.abs(lp) ** 2
    return {"f1": fo + s_f * rng.standard_normal(n), "a1": a + na}, f, psd_a


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_white_noise_band_below_nyquist(seed):
    """Band 0-200 Hz at 512 Hz: force from the out-of-band floor, acceleration from the
    in-band LPM residual, both within 10 % of the true r.m.s."""
    d, _, _ = _sdof(4096, 512.0, seed, (0, 200), 1e-3, 0.05)
    e = estimate_run_noise(d, 512.0, input="f1", band_hz=(0, 200))
    assert e["f1"].method == "out-of-band" and e["a1"].method == "lpm"
    assert e["f1"].band_hz[0] > 200
    assert abs(e["f1"].rms / 1e-3 - 1) < 0.1
    assert abs(e["a1"].rms / 0.05 - 1) < 0.1


def test_degrees_of_freedom_match_the_scatter():
    """Over 40 seeds the relative s.d. of rms^2 is sqrt(2 / dof) within 25 % (the
    chi-square dof of the overlapping LPM windows, computed exactly), and the estimate
    is unbiased within 3 s.e. of the Monte Carlo mean."""
    r2, dof = {"f1": [], "a1": []}, {}
    truth = {"f1": 1e-3, "a1": 0.05}
    for seed in range(40):
        d, _, _ = _sdof(4096, 512.0, 100 + seed, (0, 200), 1e-3, 0.05)
        e = estimate_run_noise(d, 512.0, input="f1", band_hz=(0, 200))
        for k in r2:
            r2[k].append((e[k].rms / truth[k]) ** 2)
            dof[k] = e[k].dof
    for k, v in r2.items():
        v = np.array(v)
        pred = np.sqrt(2 / dof[k])
        assert 0.75 < v.std(ddof=1) / pred < 1.25, (k, v.std(ddof=1), pred)
        assert abs(v.mean() - 1) < 3 * pred / np.sqrt(v.size) + 0.02, (k, v.mean())


def test_band_filling_nyquist_input_not_identifiable():
    """A band to fs/2 leaves no input-only region: the force noise is None with the
    reason and an upper bound above the truth; the acceleration is still estimated."""
    d, _, _ = _sdof(4096, 512.0, 5, (0, 256), 1e-3, 0.05)
    e = estimate_run_noise(d, 512.0, input="f1", band_hz=(0, 256))
    assert e["f1"].rms is None and e["f1"].method is None
    assert "not identifiable" in e["f1"].note and "noise_rms" in e["f1"].note
    assert e["f1"].upper_rms > 1e-3
    assert abs(e["a1"].rms / 0.05 - 1) < 0.1


def test_undeclared_band_detected():
    """No band_hz: an excitation edge with the input's spectrum >= 10x a floor above it is
    detected (the force's noise then from that floor, within 10 %); a flat excitation to
    fs/2 has no edge and the force noise stays None (its "floor" would be the signal)."""
    d, _, _ = _sdof(8192, 512.0, 8, (10, 120), 1e-3, 0.05)
    e = estimate_run_noise(d, 512.0, input="f1")
    assert e["f1"].method == "out-of-band" and "detected" in e["f1"].note
    assert 120 < e["f1"].band_hz[0] < 140
    assert abs(e["f1"].rms / 1e-3 - 1) < 0.1 and abs(e["a1"].rms / 0.05 - 1) < 0.1
    d, _, _ = _sdof(8192, 512.0, 8, (0, 256), 1e-3, 0.05)
    e = estimate_run_noise(d, 512.0, input="f1")
    assert e["f1"].rms is None and "no band edge detected" in e["f1"].note


def test_coloured_noise_psd_per_band():
    """Acceleration noise low-passed at 30 Hz (its PSD falls 45x over 0-200 Hz): flagged
    not white; the sub-band PSDs follow the true PSD (within 15 % outside the resonance
    band, where the LPM's interpolation bias adds); rms is the band's mean-PSD white
    equivalent within 10 %."""
    d, f, psd = _sdof(8192, 512.0, 4, (0, 200), 1e-3, 0.05, coloured_fc=30.0)
    e = estimate_run_noise(d, 512.0, input="f1", band_hz=(0, 200))["a1"]
    assert not e.white and "coloured" in e.note
    ratios = []
    for lo, hi, p in e.bands:
        m = (f >= lo) & (f <= hi)
        if not lo <= 39.3 <= hi:
            ratios.append(p / psd[m].mean())
    assert np.all(np.abs(np.array(ratios) - 1) < 0.15), ratios
    m = (f > 0) & (f <= 200)
    assert abs(e.rms / np.sqrt(psd[m].mean() * 256.0) - 1) < 0.1


def test_non_periodic_lsim_record_with_filtered_band():
    """Not from the virtual rig: scipy.signal.lsim of the s.d.o.f. (non-periodic: leakage)
    driven by white noise through an 8th-order Butterworth low-pass at 100 Hz (its
    roll-off leaves true force above the band). The LPM absorbs the leakage, the plateau
    rule finds the flat floor above the roll-off: both sensors within 10 %."""
    fs, n = 1024.0, 8192
    rng = np.random.default_rng(11)
    sos = signal.butter(8, 100.0, fs=fs, output="sos")
    f_true = signal.sosfilt(sos, rng.standard_normal(n + 2048))[2048:]
    f_true *= 0.5 / f_true.std()
    t = np.arange(n) / fs
    # acceleration per force: s^2 / (m s^2 + c s + k)
    _, acc, _ = signal.lsim(signal.lti([1.0, 0.0, 0.0], [M1, C, K]), f_true, t)
    d = {"f1": f_true + 1e-4 * rng.standard_normal(n), "a1": acc + 2e-3 * rng.standard_normal(n)}
    e = estimate_run_noise(d, fs, input="f1", band_hz=(0, 100))
    assert e["f1"].method == "out-of-band" and e["f1"].band_hz[0] > 150
    assert abs(e["f1"].rms / 1e-4 - 1) < 0.1
    assert abs(e["a1"].rms / 2e-3 - 1) < 0.1


def test_quiet_segment():
    """A declared quiet segment (first 2 s before the excitation starts) gives every
    channel's noise directly (method "quiet"), within 10 %."""
    d, _, _ = _sdof(4096, 512.0, 7, (0, 256), 1e-3, 0.05)
    rng = np.random.default_rng(70)
    quiet = {"f1": 1e-3 * rng.standard_normal(1024), "a1": 0.05 * rng.standard_normal(1024)}
    d = {k: np.concatenate([quiet[k], d[k]]) for k in d}
    e = estimate_run_noise(d, 512.0, input="f1", band_hz=(0, 256), quiet_s=(0.0, 1.99))
    for k, s in (("f1", 1e-3), ("a1", 0.05)):
        assert e[k].method == "quiet"
        assert abs(e[k].rms / s - 1) < 0.1


def test_lpm_recovers_frf_and_noise_variance():
    """LPM on a smooth FRF: G at the centre bins equals the true FRF within noise (median
    error 1e-2 for a 1 % noise-to-input ratio), and the residual variance is N s^2."""
    n, fs = 4096, 512.0
    rng = np.random.default_rng(3)
    f = np.fft.rfftfreq(n, 1 / fs)
    H = 1 / (1 + 1j * f / 50.0)
    u = rng.standard_normal(n)
    y = np.fft.irfft(H * np.fft.rfft(u), n) + 0.01 * rng.standard_normal(n)
    c, v, G, q = lpm(np.fft.rfft(u)[1:-1], np.fft.rfft(y)[1:-1])
    assert q == 3
    assert np.median(np.abs(G - H[1:-1][c])) < 0.01
    assert abs(np.mean(v) / (n * 0.01**2) - 1) < 0.05


def test_pool_leaves_out_a_level_dependent_run():
    def e(r, dof=2000.0):
        return NoiseEstimate("a1", r, "lpm", dof, (1.0, 200.0), "x")

    p = pool_estimates("a1", [e(1.0), e(1.01), e(1.5)], [0.1, 0.3, 1.0])
    assert p.rms == pytest.approx(np.sqrt((1.0 + 1.01**2) / 2))
    assert "levels 1 left out" in p.note
    p = pool_estimates("a1", [e(1.0), e(2.0)], [0.1, 1.0])
    assert p.rms is None and p.upper_rms == 1.0 and "distortion" in p.note


def test_input_errors():
    d, _, _ = _sdof(1024, 512.0, 0, (0, 200), 1e-3, 0.05)
    with pytest.raises(ParameterError, match="input"):
        estimate_run_noise(d, 512.0, input="force")
    with pytest.raises(ParameterError, match="quiet_s"):
        estimate_run_noise(d, 512.0, input="f1", quiet_s=(1.0, 0.5))


# virtual rig --------------------------------------------------------------------------
def _strip(ds):
    """The data set with every declared noise_rms removed (what most exports look like)."""
    sens = tuple(dataclasses.replace(s, noise_rms=None) for s in ds.sensors)
    runs = tuple(dataclasses.replace(r, sensors=()) for r in ds.runs)
    return Dataset(name=ds.name, rig=ds.rig, sensors=sens, runs=runs)


def _simulate(tmp, plan, seed, levels, duration, noise=None, run_keys=None):
    doc = tomllib.loads((PLANS / f"{plan}.toml").read_text())
    doc["seed"] = seed
    doc["runs"] = [r for r in doc["runs"] if r["type"] == "random"][:1]
    r = doc["runs"][0]
    r.pop("level", None)
    r["levels"], r["duration_s"] = list(levels), duration
    r.update(run_keys or {})
    for s in doc["sensors"]:
        if noise and s["name"] in noise:
            s["noise_rms"] = noise[s["name"]]
    doc.setdefault("simulation", {})["oversample"] = 4
    ds, _ = simulate_plan(Plan.from_dict(doc), tmp / f"{plan}-{seed}")
    return ds


@pytest.mark.parametrize("plan,seed,levels,noise", [
    ("hidden_none", 1, (0.1, 0.6, 2.0), None),
    ("hidden_none", 2, (0.05, 0.3), {"f1": 1e-3, "a1": 0.01}),
    ("hidden_cubic_damping", 3, (0.1, 0.6, 2.0), None),
])
def test_virtual_sdof_true_noise(tmp_path, plan, seed, levels, noise):
    """s.d.o.f. virtual rig (band 0-200 Hz at 512 Hz), linear and cubic damping, two
    noise levels: every sensor's estimate within 10 % of the true noise_rms."""
    ds = _simulate(tmp_path, plan, seed, levels, 8.0, noise)
    est = estimate_noise(_strip(ds))
    for s in ds.sensors:
        e = est[s.name]
        assert e.rms is not None, e.note
        assert abs(e.rms / s.noise_rms - 1) < 0.1, (s.name, e.rms, s.noise_rms, e.note)
    assert est["f1"].method == "out-of-band" and est["a1"].method == "lpm"


def test_virtual_sdof_full_band(tmp_path):
    """The paper-like plan (white to fs/2): a1 within 10 %; f1 not identifiable, with an
    upper bound above the truth (never a guess)."""
    ds = _simulate(tmp_path, "sdof-isolator-1-eq8", 4, (0.0128, 0.2937), 4.0)
    est = estimate_noise(_strip(ds))
    assert abs(est["a1"].rms / ds.sensor("a1").noise_rms - 1) < 0.1
    assert est["f1"].rms is None and est["f1"].upper_rms > ds.sensor("f1").noise_rms


@pytest.mark.parametrize("seed", [1, 2])
def test_virtual_component_true_noise(tmp_path, seed):
    """Component test (band 1-100 Hz at 2048 Hz, power-law stiffness + Maxwell): the base
    displacement and the force cell out of band (the force's in-band residual is
    distortion that grows with the level, and is rejected), both within 10 %."""
    ds = _simulate(tmp_path, "component-isolator-1", seed, (1e-5, 3e-5, 1e-4), 4.0)
    est = estimate_noise(_strip(ds))
    for s in ds.sensors:
        e = est[s.name]
        assert e.method == "out-of-band", e.note
        assert abs(e.rms / s.noise_rms - 1) < 0.1, (s.name, e.rms, s.noise_rms, e.note)
    assert "distortion" in est["f_cell"].note


def test_virtual_mdof_true_noise(tmp_path):
    """m.d.o.f. plan (beam, m1 and two beam accelerometers), its band narrowed to 0-800 Hz
    at 2048 Hz: the force out of band, every accelerometer by the LPM, within 10 %."""
    doc_runs = {"band_hz": [0.0, 800.0]}
    ds = _simulate(tmp_path, "mdof-isolator-1-nbe4", 7, (0.0134, 0.1611), 4.0,
                   run_keys=doc_runs)
    est = estimate_noise(_strip(ds))
    assert est["f1"].method == "out-of-band"
    for s in ds.sensors:
        assert abs(est[s.name].rms / s.noise_rms - 1) < 0.1, (s.name, est[s.name].note)


def test_declared_noise_kept_and_bad_quiet_key(tmp_path):
    ds = _simulate(tmp_path, "hidden_none", 5, (0.3,), 2.0)
    est = estimate_noise(ds)
    assert est["a1"].method == "declared" and est["a1"].rms == ds.sensor("a1").noise_rms
    import json

    doc = json.loads(json.dumps(est["a1"].to_dict(), allow_nan=False))
    assert doc["dof"] is None and doc["method"] == "declared"
    doc = json.loads(json.dumps(estimate_noise(_strip(ds))["f1"].to_dict(), allow_nan=False))
    assert doc["method"] == "out-of-band" and len(doc["bands"]) >= 2
    bad = dataclasses.replace(ds.runs[0], sensors=(), meta={"quiet_s": 3.0})
    with pytest.raises(DatasetFormatError, match="quiet_s"):
        estimate_noise(Dataset(name="x", rig=ds.rig, sensors=_strip(ds).sensors, runs=(bad,)))


def test_quiet_segment_declared_in_dataset_toml(tmp_path):
    """``quiet_s`` in a run's table survives write/read (Run.meta) and makes every sensor's
    estimate "quiet": a virtual-rig run with 2 s of sensor noise only in front."""
    from sim.dataset import read_dataset
    from sim.dataset.records import Run
    from sim.dataset.writer import write_dataset

    ds = _simulate(tmp_path, "hidden_none", 6, (0.3,), 4.0)
    run = ds.runs[0]
    rng = np.random.default_rng(60)
    n0 = int(2 * run.sample_rate_hz)
    data = {s.name: np.concatenate([s.noise_rms * rng.standard_normal(n0), run.data[s.name]])
            for s in ds.sensors}
    quiet = Run(file="quiet.npz", excitation="random", sample_rate_hz=run.sample_rate_hz,
                data=data, band_hz=run.band_hz, meta={"quiet_s": [0.0, 1.99]})
    stripped = _strip(ds)
    path = write_dataset(Dataset(name="q", rig=ds.rig, sensors=stripped.sensors,
                                 runs=(quiet,)), tmp_path / "q")
    est = estimate_noise(read_dataset(path))
    for s in ds.sensors:
        assert est[s.name].method == "quiet", est[s.name].note
        assert abs(est[s.name].rms / s.noise_rms - 1) < 0.1


def test_bad_quiet_segment_names_the_run(tmp_path):
    """A quiet_s outside the record is an error naming the run's field (not clipped)."""
    ds = _simulate(tmp_path, "hidden_none", 5, (0.3,), 2.0)
    for q in ([1.0, 9.0], [1.0, 0.5], ["a", 1.0]):
        bad = dataclasses.replace(ds.runs[0], sensors=(), meta={"quiet_s": q})
        with pytest.raises(DatasetFormatError, match=r'runs\["01_random_300mN.npz"\].quiet_s'):
            estimate_noise(Dataset(name="x", rig=ds.rig, sensors=_strip(ds).sensors,
                                   runs=(bad,)))
