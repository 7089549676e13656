"""Signatures of missing physics (calib.discrepancy.signatures) against analytic results.

Data are component-type records built here: Gaussian random motion with the s.d.o.f.
rig's spectral shape, or pure sines, and forces from closed-form laws. References:
statistical linearisation of Gaussian motion (E[v v^3] = 3 sigma^4, E[|x|^3] =
2 sqrt(2/pi) sigma^3, E[v sign v] = sqrt(2/pi) sigma), harmonic balance of x^2 and x^3,
energy per cycle of viscous (pi c w X^2) and Coulomb (4 F_c X) damping, the Maxwell
complex stiffness, and the modal-sensitivity law d(w^2)/w^2 = e_r dk/k.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.discrepancy import plots
from calib.discrepancy import signatures as S
from calib.discrepancy.term_search import fit_linear_baseline
from sim.errors import ParameterError
from sim.excitation import step_schedule
from sim.measure import SineFRF
from sim.measure.restoring_force import component_restoring_force

FS, T, BAND = 512.0, 8.0, (8.0, 150.0)
K, C, M1 = 81.0e3, 44.6, 1.3
LEVELS = (2e-6, 5e-6, 1.2e-5, 2.4e-5)


def _spectral_motion(x_rms, seed, n=None):
    n = int(FS * T) if n is None else n
    f = np.fft.rfftfreq(n, 1 / FS)
    g = np.random.default_rng(seed)
    F = (g.standard_normal(f.size) + 1j * g.standard_normal(f.size)) * ((f > 10) & (f < 140))
    H = 1.0 / (K - M1 * (2 * np.pi * f) ** 2 + 2j * np.pi * f * C)
    X = F * H
    s = x_rms / np.std(np.fft.irfft(X, n))
    return X * s, f, n


def _random_runs(law, seed=0, noise=2e-3, spectral_law=None):
    """law(x, v) -> G in the time domain; spectral_law(X, f) -> G spectrum (linear laws)."""
    out = []
    g = np.random.default_rng(500 + seed)
    for i, lev in enumerate(LEVELS):
        X, f, n = _spectral_motion(lev, 10 * seed + i)
        x = np.fft.irfft(X, n)
        v = np.fft.irfft(2j * np.pi * f * X, n)
        G = law(x, v) if spectral_law is None else np.fft.irfft(spectral_law(X, f), n)
        out.append(component_restoring_force(G + noise * g.standard_normal(n), x, FS,
                                             band_hz=BAND, noise_force=noise,
                                             noise_displacement=0.0, excitation="random"))
    return out


def _baseline(runs):
    k, c = fit_linear_baseline(runs)
    return [k * r.dx + c * r.dv for r in runs]


def lin(x, v):
    return K * x + C * v


def test_null_data_has_no_significant_signature():
    runs = _random_runs(lin)
    Gm = _baseline(runs)
    sigs = [S.amplitude_trend(runs, Gm), S.asymmetry(runs, Gm),
            S.frequency_dependence(runs, Gm)]
    assert not any(s.significant for s in sigs)
    assert all(s.family is None for s in sigs)
    assert S.summarize(sigs) == []


def test_cubic_damping_amplitude_trend_matches_statistical_linearisation():
    c3 = 2e5
    runs = _random_runs(lambda x, v: lin(x, v) + c3 * v**3)
    tr = S.amplitude_trend(runs)  # no model: k_eq, c_eq of the data
    expected = C + 3 * c3 * np.array([r.v_rms for r in runs]) ** 2
    np.testing.assert_allclose(tr.c_eq, expected, rtol=0.02)
    np.testing.assert_allclose(tr.k_eq, K, rtol=2e-3)
    tr_m = S.amplitude_trend(runs, _baseline(runs))
    assert tr_m.family == "nonlinear_damping" and tr_m.significant
    assert "damping rises" in tr_m.reading


def test_coulomb_friction_amplitude_trend_falls_like_one_over_amplitude():
    Fc = 0.05
    runs = _random_runs(lambda x, v: lin(x, v) + Fc * np.tanh(v / 2e-6))
    tr = S.amplitude_trend(runs, _baseline(runs))
    assert tr.family == "friction" and tr.z_c < 0
    c_meas = tr.c_eq + tr.c_model
    expected = C + np.sqrt(2 / np.pi) * Fc / np.array([r.v_rms for r in runs])
    np.testing.assert_allclose(c_meas, expected, rtol=0.05)


def test_softening_power_law_amplitude_trend():
    gamma = 5e7
    runs = _random_runs(lambda x, v: lin(x, v) - gamma * x * np.abs(x))
    tr = S.amplitude_trend(runs, _baseline(runs))
    assert tr.family == "power_stiffness" and "softening" in tr.reading
    k_meas = tr.k_eq + tr.k_model
    expected = K - gamma * 2 * np.sqrt(2 / np.pi) * np.array([r.x_rms for r in runs])
    np.testing.assert_allclose(k_meas, expected, rtol=2e-3)


def test_asymmetry_recovers_quadratic_coefficient():
    k2 = 1.5e8
    runs = _random_runs(lambda x, v: lin(x, v) + k2 * x**2)
    a = S.asymmetry(runs, _baseline(runs))
    assert a.significant and a.family == "asymmetric_stiffness"
    assert a.k2 == pytest.approx(k2, abs=4 * a.k2_se)
    assert a.k2 == pytest.approx(k2, rel=0.05)
    X = 2 * np.sqrt(np.mean(np.concatenate([r.dx[r.valid] for r in runs]) ** 2))
    assert a.stiffness_ratio == pytest.approx((K + k2 * X) / (K - k2 * X), rel=0.01)
    # the even part of the binned misfit grows like k2 dx^2
    assert np.corrcoef(a.bin_dx**2, a.even_part)[0, 1] > 0.95


def test_maxwell_frequency_dependence_matches_complex_stiffness():
    km, tau = 1.5e4, 1.0 / (2 * np.pi * 40.0)

    def law(X, f):
        iw = 2j * np.pi * f
        return X * (K + iw * C + km * iw * tau / (1 + iw * tau))

    runs = _random_runs(None, spectral_law=law)
    Gm = _baseline(runs)
    fd = S.frequency_dependence(runs, Gm)
    assert fd.family == "viscoelastic" and fd.storage_slope > 0
    # analytic misfit: Maxwell k* minus the least-squares linear part's k*
    k, c = fit_linear_baseline(runs)
    iw = 2j * np.pi * fd.f_hz
    expected = K + iw * C + km * iw * tau / (1 + iw * tau) - (k + iw * c)
    sel = (fd.f_hz >= fd.fit_band_hz[0]) & (fd.f_hz <= fd.fit_band_hz[1])
    err = np.abs(fd.dk[sel] - expected[sel]) / fd.dk_se[sel]
    assert np.median(err) < 2.0


def _sine_run(law, f0, X, seed, dur=4.0):
    n = int(FS * dur)
    t = np.arange(n) / FS
    w = 2 * np.pi * f0
    x = X * np.sin(w * t)
    v = X * w * np.cos(w * t)
    g = np.random.default_rng(seed)
    G = law(x, v) + 1e-3 * g.standard_normal(n)
    return component_restoring_force(G, x, FS, band_hz=BAND, noise_force=1e-3,
                                     noise_displacement=0.0, excitation="fixed-sine",
                                     frequency_hz=f0)


def test_harmonic_content_odd_even_and_amplitude():
    X = 3e-5
    k2, k3 = 1e8, 1e13
    r2 = _sine_run(lambda x, v: lin(x, v) + k2 * x**2, 20.0, X, 1)
    r3 = _sine_run(lambda x, v: lin(x, v) + k3 * x**3, 20.0, X, 2)
    r0 = _sine_run(lin, 20.0, X, 3)
    h2 = S.harmonic_content([r2], [K * r2.dx + C * r2.dv])
    h3 = S.harmonic_content([r3], [K * r3.dx + C * r3.dv])
    h0 = S.harmonic_content([r0], [K * r0.dx + C * r0.dv])
    assert h2.family == "asymmetric_stiffness" and h2.z_even > 10
    assert h3.family == "power_stiffness" and h3.z_even < S.Z_CRIT
    assert not h0.significant
    # harmonic balance: x^2 -> X^2/2 at 2 f0; x^3 -> 3 X^3/4 at f0 and X^3/4 at 3 f0
    wC = 2j * np.pi * 20.0 * C
    G1 = X * abs(K + wC)
    G1_3 = abs(K * X + 0.75 * k3 * X**3 + wC * X)
    assert h2.relative[0, 1] == pytest.approx(k2 * X**2 / 2 / G1, rel=0.02)
    assert h3.relative[0, 2] == pytest.approx(k3 * X**3 / 4 / G1_3, rel=0.02)


def test_loop_energy_viscous_and_coulomb_exponents():
    Fc = 0.05
    runs_v, runs_c = [], []
    for i, (f0, X) in enumerate([(20, 1e-5), (20, 3e-5), (40, 1e-5), (40, 3e-5), (80, 1e-5)]):
        runs_v.append(_sine_run(lin, f0, X, 10 + i))
        runs_c.append(_sine_run(lambda x, v: lin(x, v) + Fc * np.tanh(v / 1e-6), f0, X,
                                20 + i))
    ev = S.loop_energy(runs_v)
    np.testing.assert_allclose(ev.energy_j, np.pi * C * 2 * np.pi * ev.frequency_hz
                               * ev.amplitude_m**2, rtol=0.01)
    assert ev.p == pytest.approx(2.0, abs=0.05) and ev.q == pytest.approx(1.0, abs=0.05)
    assert not ev.significant
    ec = S.loop_energy(runs_c, [lin(r.dx, r.dv) for r in runs_c])
    np.testing.assert_allclose(ec.energy_j, 4 * Fc * ec.amplitude_m, rtol=0.03)
    assert ec.family == "friction" and abs(ec.q) < 0.1 and ec.p == pytest.approx(1, abs=0.1)


def _sdof_frf(f, fn):
    w, wn = 2 * np.pi * f, 2 * np.pi * fn
    return 1.0 / (M1 * (wn**2 - w**2 + 2j * 0.03 * wn * w))


def test_sweep_jump_softening_and_agreement():
    sch = step_schedule(20.0, 60.0, 0.5, 0.5, FS)
    f = sch.frequency_hz
    up = SineFRF(f, _sdof_frf(f, 40.0))
    down = SineFRF(f[::-1], _sdof_frf(f[::-1], 39.0))
    j = S.sweep_jump(up, down, rel_noise=0.01)
    assert j.significant and "softening" in j.reading and j.peak_shift_hz < -0.5
    same = S.sweep_jump(up, SineFRF(f[::-1], _sdof_frf(f[::-1], 40.0)), rel_noise=0.01)
    assert not same.significant


def test_mode_selective_misfit_separates_isolator_and_boundary():
    e = np.array([0.6, 0.3, 0.0])
    f_model = np.array([[26.0, 45.0, 63.0], [25.8, 44.5, 63.0]])
    se = np.full(f_model.shape, 0.02)
    s = np.array([[-0.04], [-0.06]])  # isolator stiffness error per level
    f_iso = f_model * np.sqrt(1 + e * s)
    m = S.mode_selective_misfit(f_iso, se, f_model, e)
    assert not m.significant
    np.testing.assert_allclose(m.dk_rel, s[:, 0], rtol=0.05)
    f_bnd = f_iso.copy()
    f_bnd[:, 2] *= 0.97  # a mode without isolator participation is 3 % low
    m2 = S.mode_selective_misfit(f_bnd, se, f_model, e)
    assert m2.significant and m2.family == "boundary" and m2.worst_mode == 2
    assert "mode 3" in m2.reading
    assert S.summarize([m, m2])[0].endswith(m2.reading)


def test_validation_and_plots(tmp_path):
    runs = _random_runs(lin)
    with pytest.raises(ParameterError, match="samples"):
        S.amplitude_trend(runs[:2])
    with pytest.raises(ParameterError, match="G_model"):
        S.asymmetry(runs, [np.zeros(3)])
    with pytest.raises(ParameterError, match="n_blocks"):
        S.amplitude_trend(runs, n_blocks=2)
    with pytest.raises(ParameterError, match="f_model"):
        S.mode_selective_misfit([1.0, 2.0], [0.1, 0.1], [1.0], [0.5, 0.5])
    Gm = _baseline(runs)
    tr = S.amplitude_trend(runs, Gm)
    for fig in (plots.plot_hysteresis(runs, Gm), plots.plot_residual_force(runs, Gm),
                plots.plot_amplitude_trend(tr, m1=M1),
                plots.plot_residual_map([0.1, 0.3], [10.0, 20.0, 30.0], np.ones((2, 3)),
                                        path=tmp_path / "map.png")):
        assert len(fig.axes) >= 1
    assert (tmp_path / "map.png").stat().st_size > 0
    from calib.discrepancy.term_search import term_search

    ts = term_search(runs, n_bootstrap=10, rng=0)
    fig = plots.plot_term_search(ts, path=tmp_path / "terms.png")
    assert len(fig.axes[0].patches) == min(12, len(ts.ranked))
    with pytest.raises(ParameterError, match="residual"):
        plots.plot_residual_map([0.1], [10.0], np.ones((2, 3)))
