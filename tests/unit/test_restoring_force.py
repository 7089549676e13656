"""Restoring-force reconstruction (sim.measure.restoring_force).

References are independent of the code under test: closed-form motions (sums of sines with
analytic derivatives), the integrators' own isolator force G, and the white-noise variance
of a linear filter computed here by Monte Carlo.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.beam import fe
from sim.effects import CubicDamping, LinearSpring, ViscousDamper
from sim.errors import ParameterError
from sim.excitation import random_force
from sim.integrate import simulate
from sim.measure import anti_alias, decimate
from sim.measure.restoring_force import (
    band_apply,
    band_integrate,
    band_window,
    component_restoring_force,
    mdof_restoring_force,
    restoring_force_from_run,
    sdof_restoring_force,
)
from sim.rigs import MdofRig, SdofRig
from sim.structure import sdof_structure

M1, K, C = 1.3, 81.0e3, 44.6
BAND = (8.0, 150.0)


def _sines(n, fs, rng, f_lo=10.0, f_hi=140.0, m=40):
    """x(t) = sum A sin(w t + p), non-periodic in the record, with exact v and a."""
    t = np.arange(n) / fs
    fr = rng.uniform(f_lo, f_hi, m)
    ph = rng.uniform(0, 2 * np.pi, m)
    am = 1e-5 * (fr[0] / fr) ** 2
    w = 2 * np.pi * fr
    arg = w[None, :] * t[:, None] + ph
    x = np.sum(am * np.sin(arg), axis=1)
    v = np.sum(am * w * np.cos(arg), axis=1)
    a = -np.sum(am * w**2 * np.sin(arg), axis=1)
    return x, v, a


def test_band_integration_of_sines_is_exact_inside_the_record():
    fs, n = 512.0, 4096
    x, v, a = _sines(n, fs, np.random.default_rng(1))
    xi, vi, ai = band_integrate(a, fs, BAND)
    k = int(4 / BAND[0] * fs)  # the default edge
    sl = slice(k, n - k)
    # every component lies inside the pass band: the band-limited integral is x itself
    assert np.std((xi - x)[sl]) < 1e-3 * np.std(x)
    assert np.std((vi - v)[sl]) < 1e-3 * np.std(v)
    assert np.std((ai - a)[sl]) < 1e-3 * np.std(a)


def test_band_window_shape():
    f, W = band_window(4096, 512.0, BAND)
    assert np.all(W[(f >= 8) & (f <= 150)] == 1.0)
    assert np.all(W[f < 4] == 0.0) and np.all(W[f > 187.5] == 0.0)
    assert np.all((W >= 0) & (W <= 1))


def test_noise_propagation_matches_monte_carlo():
    """sigma_G, sigma_dx, sigma_dv of pure sensor noise equal the sample scatter."""
    fs, n = 512.0, 8192
    rng = np.random.default_rng(7)
    sf, sa = 2e-3, 5e-3
    r = sdof_restoring_force(sf * rng.standard_normal(n), sa * rng.standard_normal(n), fs,
                             M1, band_hz=BAND, noise_force=sf, noise_accel=sa)
    m = r.valid
    assert np.std(r.G[m]) == pytest.approx(r.sigma_G, rel=0.05)
    assert np.std(r.dx[m]) == pytest.approx(r.sigma_dx, rel=0.1)
    assert np.std(r.dv[m]) == pytest.approx(r.sigma_dv, rel=0.05)
    # the analytic forms: sigma_G^2 = (sf^2 + m^2 sa^2) x (fraction of bins passed)
    f, W = band_window(n, fs, BAND)
    frac = np.sum(W**2) / f.size
    assert r.sigma_G == pytest.approx(np.sqrt((sf**2 + (M1 * sa) ** 2) * frac), rel=0.01)


def test_unknown_noise_gives_nan_uncertainty():
    fs, n = 512.0, 4096
    x, v, a = _sines(n, fs, np.random.default_rng(2))
    r = sdof_restoring_force(M1 * a + K * x, a, fs, M1, band_hz=BAND)
    assert np.isnan(r.sigma_G) and np.isnan(r.sigma_dx)


def test_analytic_nonlinear_law_recovered_within_noise():
    """f = m a + k x + c v + k3 x^3 + c3 v^3 from closed-form motion plus sensor noise."""
    fs, n = 512.0, 6144
    rng = np.random.default_rng(3)
    x, v, a = _sines(n, fs, rng)
    k3, c3 = 1e13, 1e5
    G_true = K * x + C * v + k3 * x**3 + c3 * v**3
    sf, sa = 1e-3, 1e-3
    f = M1 * a + G_true + sf * rng.standard_normal(n)
    am = a + sa * rng.standard_normal(n)
    r = sdof_restoring_force(f, am, fs, M1, band_hz=BAND, noise_force=sf, noise_accel=sa)
    m = r.valid
    eG = (r.G - band_apply(G_true, fs, BAND))[m]
    assert np.std(eG) == pytest.approx(r.sigma_G, rel=0.15)
    assert abs(np.mean(eG)) < 4 * r.sigma_G / np.sqrt(m.sum() / 20)
    ex = (r.dx - x)[m]
    assert np.std(ex) < 1.5 * r.sigma_dx + 1e-3 * np.std(x)
    # the law evaluated on the reconstructed motion reproduces the measured force
    G_law = band_apply(K * r.dx + C * r.dv + k3 * r.dx**3 + c3 * r.dv**3, fs, BAND)
    assert np.std((r.G - G_law)[m]) < 2.0 * r.sigma_G + 2e-3 * np.std(G_true)


def _decimated(st, iso, theta, level, seed, fs=512.0, R=8, T=6.0):
    fsim = fs * R
    exc = random_force(T, fsim, level, (1.0, 150.0), rng=seed)
    s = simulate(st, iso, np.asarray(theta, float), exc.f, fsim)
    assert s.ok
    dec = {k: decimate(anti_alias(v, fsim, 200.0, 8), R) for k, v in
           (("f", exc.f), ("G", s.G), ("dx", s.dx))}
    dec["a"] = decimate(anti_alias(s.a, fsim, 200.0, 8, axis=0), R, axis=0)
    return dec, fs


def test_sdof_simulated_cubic_damping_force_recovered_within_noise():
    st = sdof_structure(SdofRig(m1=M1, k_d=K, c=C))
    iso = LinearSpring() + ViscousDamper() + CubicDamping()
    d, fs = _decimated(st, iso, [K, C, 2e5], 0.9, seed=11)
    rng = np.random.default_rng(12)
    sf = sa = 2e-3
    r = sdof_restoring_force(d["f"] + sf * rng.standard_normal(d["f"].size),
                             d["a"][:, 0] + sa * rng.standard_normal(d["f"].size), fs, M1,
                             band_hz=BAND, noise_force=sf, noise_accel=sa)
    m = r.valid
    eG = (r.G - band_apply(d["G"], fs, BAND))[m]
    assert np.std(eG) == pytest.approx(r.sigma_G, rel=0.2)
    ex = (r.dx - band_apply(d["dx"], fs, BAND))[m]
    assert np.std(ex) < 1.5 * r.sigma_dx + 2e-3 * np.std(d["dx"])


def test_mdof_simulated_force_recovered_within_noise_nearest_and_interpolated():
    rig = MdofRig(L=0.670, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=M1,
                  k_d=K, m2=6.7, zeta_beam=0.01)
    st = fe.mdof_structure(rig, 4, reduction="rotations")
    iso = LinearSpring() + ViscousDamper() + CubicDamping()  # one compiled composite
    d, fs = _decimated(st, iso, [K, C, 2e5], 0.9, seed=21)
    i, j = st.isolator
    rng = np.random.default_rng(22)
    sf = sa = 2e-3
    n = d["f"].size
    f = d["f"] + sf * rng.standard_normal(n)
    a1 = d["a"][:, i] + sa * rng.standard_normal(n)
    beam_dofs = [k for k, name in enumerate(st.dofs) if name.startswith("w")]
    ys = np.array([st.nodes[int(st.dofs[k][1:])] for k in beam_dofs])
    ab = np.stack([d["a"][:, k] + sa * rng.standard_normal(n) for k in beam_dofs])
    a_loc = float(st.nodes[int(st.dofs[j][1:])])
    r = mdof_restoring_force(f, a1, ab, ys, a_loc, fs, M1, band_hz=BAND, noise_force=sf,
                             noise_accel=sa)
    assert r.beam_offset_m == 0.0
    m = r.valid
    eG = (r.G - band_apply(d["G"], fs, BAND))[m]
    assert np.std(eG) == pytest.approx(r.sigma_G, rel=0.2)
    ex = (r.dx - band_apply(d["dx"], fs, BAND))[m]
    assert np.std(ex) < 1.5 * r.sigma_dx + 2e-3 * np.std(d["dx"])
    # without the sensor under the isolator, interpolation between its neighbours is
    # worse than the exact sensor but still follows dx (beam curvature error)
    keep = ys != a_loc
    ri = mdof_restoring_force(f, a1, ab[keep], ys[keep], a_loc, fs, M1, band_hz=BAND,
                              beam_at="interpolate", noise_force=sf, noise_accel=sa)
    ei = (ri.dx - band_apply(d["dx"], fs, BAND))[m]
    assert np.std(ex) < np.std(ei) < 0.5 * np.std(d["dx"])


def test_component_test_linear_law_exact():
    fs, n = 512.0, 4096
    x, v, _ = _sines(n, fs, np.random.default_rng(5))
    r = component_restoring_force(K * x + C * v, x, fs, band_hz=BAND)
    m = r.valid
    assert np.std((r.dv - v)[m]) < 1e-3 * np.std(v)
    assert np.std((r.G - K * r.dx - C * r.dv)[m]) < 1e-3 * np.std(r.G)


def test_validation_names_the_parameter():
    fs, n = 512.0, 4096
    a = np.zeros(n)
    with pytest.raises(ParameterError, match="band_hz"):
        sdof_restoring_force(a, a, fs, M1, band_hz=(200.0, 100.0))
    with pytest.raises(ParameterError, match="accel"):
        sdof_restoring_force(a, a[:-1], fs, M1)
    with pytest.raises(ParameterError, match="m1"):
        sdof_restoring_force(a, a, fs, -1.0)
    with pytest.raises(ParameterError, match="beam_at"):
        mdof_restoring_force(a, a, a[None], [0.1], 0.3, fs, M1, beam_at="spline")
    with pytest.raises(ParameterError, match="edge_s"):
        sdof_restoring_force(a, a, fs, M1, band_hz=BAND, edge_s=100.0)


def test_auto_band_keeps_the_acceleration_well_above_its_noise():
    from scipy import signal

    from sim.measure.restoring_force import auto_band

    fs, n = 512.0, 8192
    rng = np.random.default_rng(9)
    f = np.fft.rfftfreq(n, 1 / fs)
    w = 2 * np.pi * f
    F = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * (f < 200)
    a = np.fft.irfft(F * -(w**2) / (K - M1 * w**2 + 1j * w * C), n)
    sa = 1e-3 * np.std(a)
    lo, hi = auto_band(a + sa * rng.standard_normal(n), fs, sa, snr=100.0)
    fw, S = signal.welch(a, fs=fs, nperseg=1024)
    fn = np.sqrt(K / M1) / (2 * np.pi)
    assert lo < fn < hi
    inside = (fw >= lo) & (fw <= hi)
    assert np.all(S[inside] > 30.0 * 2 * sa**2 / fs)  # ~snr, Welch scatter allowed
    # a ten times noisier sensor narrows the band around the resonance
    lo2, hi2 = auto_band(a + 10 * sa * rng.standard_normal(n), fs, 10 * sa, snr=100.0)
    assert lo2 > lo and hi2 < hi and lo2 < fn < hi2


def test_restoring_force_from_a_virtual_rig_dataset(tmp_path):
    """Sensors read back from disk (one accelerometer mounted -x): the law holds."""
    from sim.virtual_rig import simulate_plan

    plan = {
        "name": "rf-sdof", "seed": 3,
        "rig": {"kind": "sdof", "m1_kg": M1, "isolator": {"name": "cubic"}},
        "isolator": {"effects": ["linear_spring", "viscous_damper", "cubic_damping"],
                     "params": {"k_d": K, "c": C, "c3": 2e5}},
        "sensors": [
            {"name": "f1", "quantity": "force", "at": "m1", "noise_rms": 1e-3},
            {"name": "a1", "quantity": "acceleration", "at": "m1", "direction": "-x",
             "noise_rms": 1e-3},
        ],
        "runs": [{"type": "random", "levels": [0.9], "duration_s": 8.0,
                  "sample_rate_hz": 512.0, "band_hz": [0.0, 150.0]}],
    }
    ds, truth = simulate_plan(plan, tmp_path / "ds")
    r = restoring_force_from_run(ds, ds.runs[0])
    assert r.band_hz[0] > 2.0 and r.noise_ratio < 0.05 and r.kind == "sdof"
    m = r.valid
    law = band_apply(K * r.dx + C * r.dv + 2e5 * r.dv**3, r.fs_hz, r.band_hz)
    assert np.std((r.G - law)[m]) < 0.02 * np.std(r.G[m])
    assert np.corrcoef(r.G[m], law[m])[0, 1] > 0.999
