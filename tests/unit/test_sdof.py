"""Linear s.d.o.f. rig of paper §4: FRFs, effective properties, dynamic mass (mass line)."""

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from sim.errors import ParameterError
from sim.rigs import SdofRig
from sim.sdof import (
    asymptote_bias,
    damping_coefficient,
    damping_ratio,
    dynamic_mass_from_accelerance,
    dynamic_to_static_ratio,
    effective_stiffness,
    frf,
    natural_frequency_hz,
)

M, FN, ZETA = 1.33, 39.3, 0.068  # Isolator 1, lowest level (Table 2)
WN = 2 * np.pi * FN
K = M * WN**2
C = 2 * ZETA * M * WN


def _rig(**kw):
    return SdofRig(m1=kw.get("m1", M), k_d=kw.get("k_d", K), c=kw.get("c", C),
                   eta=kw.get("eta", 0.0))


def _peak_hz(rig, quantity):
    res = minimize_scalar(lambda f: -abs(frf(rig, f, quantity)), bounds=(20.0, 60.0),
                          method="bounded", options={"xatol": 1e-10})
    return res.x, -res.fun


def test_effective_properties_round_trip():
    assert natural_frequency_hz(_rig()) == pytest.approx(FN, rel=1e-12)
    assert damping_ratio(_rig()) == pytest.approx(ZETA, rel=1e-12)
    assert effective_stiffness(M, FN) == pytest.approx(K, rel=1e-12)
    assert damping_coefficient(M, FN, ZETA) == pytest.approx(C, rel=1e-12)
    # Table 2, Isolator 1, lowest level: k_d 81.0 kN/m, k_s = 50.9 kN/m (Table 1) -> 1.6
    assert dynamic_to_static_ratio(81.0e3, 50.9e3) == pytest.approx(1.59, abs=0.005)
    with pytest.raises(ParameterError, match="'m_d'"):
        effective_stiffness(-1.0, FN)


@pytest.mark.parametrize("quantity, ratio", [
    ("compliance", np.sqrt(1 - 2 * ZETA**2)),        # displacement resonance
    ("mobility", 1.0),                                # velocity resonance: exactly f_n
    ("accelerance", 1 / np.sqrt(1 - 2 * ZETA**2)),    # acceleration resonance
])
def test_analytic_peak_frequencies(quantity, ratio):
    f_peak, _ = _peak_hz(_rig(), quantity)
    assert f_peak == pytest.approx(FN * ratio, rel=1e-7)


def test_analytic_peak_values():
    _, hc = _peak_hz(_rig(), "compliance")
    assert hc == pytest.approx(1 / (2 * ZETA * np.sqrt(1 - ZETA**2) * K), rel=1e-9)
    _, hv = _peak_hz(_rig(), "mobility")
    assert hv == pytest.approx(1 / C, rel=1e-9)  # mobility at omega_n is 1/c


def test_static_limit_and_mass_line():
    rig = _rig()
    assert frf(rig, 0.0, "compliance") == pytest.approx(1 / K, rel=1e-15)
    for f in (1e-3, 1e-1, 1.0):  # |H k - 1| <= 2 zeta r + O(r^2), r = f / f_n
        r = f / FN
        assert abs(frf(rig, f, "compliance") * K - 1) < 2 * ZETA * r + 2 * r**2
    # mass line: accelerance -> 1/m as f -> infinity, with the r^-2 correction
    for f in (1e3, 1e4, 1e5):
        r = f / FN
        err = abs(abs(frf(rig, f, "accelerance")) * M - 1)
        assert err < 1.1 / r**2
    r = 1e6 / FN  # complex: H m = 1 + 2 i zeta / r + O(r^-2)
    assert abs(frf(rig, 1e6, "accelerance") * M - 1) < 2 * ZETA / r + 2 / r**2
    # mobility is i omega times the compliance
    f = np.linspace(1, 200, 7)
    np.testing.assert_allclose(frf(rig, f, "mobility"),
                               2j * np.pi * f * frf(rig, f, "compliance"), rtol=1e-14)


def test_zeta_from_half_power_bandwidth():
    """Half-power points of |mobility| (exact for viscous damping): zeta = df / (2 f_n)."""
    for zeta in (0.01, 0.068, 0.2):
        rig = _rig(c=2 * zeta * M * WN)
        peak2 = abs(frf(rig, FN, "mobility")) ** 2

        def g(f, rig=rig, peak2=peak2):
            return abs(frf(rig, f, "mobility")) ** 2 - peak2 / 2

        f1 = brentq(g, 1e-3, FN, xtol=1e-13)
        f2 = brentq(g, FN, 10 * FN, xtol=1e-13)
        assert (f2 - f1) / (2 * FN) == pytest.approx(zeta, rel=1e-9)
        assert np.sqrt(f1 * f2) == pytest.approx(FN, rel=1e-9)


def test_hysteretic_damping_half_power():
    """Compliance of k(1+i eta) - w^2 m: half-power points at w^2 = wn^2 (1 +- eta)."""
    eta = 0.05
    rig = _rig(c=0.0, eta=eta)
    peak2 = abs(frf(rig, FN, "compliance")) ** 2  # peak of |H_c| is exactly at f_n
    assert abs(frf(rig, FN, "compliance")) == pytest.approx(1 / (eta * K), rel=1e-12)
    for s in (-1, 1):
        f = FN * np.sqrt(1 + s * eta)
        assert abs(frf(rig, f, "compliance")) ** 2 == pytest.approx(peak2 / 2, rel=1e-12)
    assert damping_ratio(rig) == pytest.approx(eta / 2)


def test_batched_frf_matches_scalar_calls():
    k = K * np.array([[0.8], [1.0], [1.3]])  # batch shape (3, 1)
    c = C * np.array([0.5, 1.0])             # broadcast to (3, 2)
    rig = SdofRig(m1=M, k_d=k, c=c)
    f = np.linspace(0, 128, 33)
    H = frf(rig, f)
    assert H.shape == (3, 2, 33)
    for i in range(3):
        for j in range(2):
            np.testing.assert_allclose(H[i, j], frf(SdofRig(m1=M, k_d=k[i, 0], c=c[j]), f),
                                       rtol=1e-14)
    np.testing.assert_allclose(natural_frequency_hz(rig)[:, 0],
                               np.sqrt(k[:, 0] / M) / (2 * np.pi), rtol=1e-14)
    with pytest.raises(ParameterError, match="'quantity'"):
        frf(rig, f, "receptance")
    with pytest.raises(ParameterError, match="'rig'"):
        frf("rig", f)


def _measured_accelerance(seed, noise=0.01, n=2049, fmax=1024.0):
    rng = np.random.default_rng(seed)
    f = np.linspace(0, fmax, n)
    H = frf(_rig(), f)
    sd = noise / M  # complex noise, a fixed fraction of the mass line
    H = H + sd * (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / np.sqrt(2)
    return f, H


def test_dynamic_mass_fit_is_exact_without_noise():
    f = np.linspace(0, 1024, 2049)
    H = frf(_rig(), f)
    assert dynamic_mass_from_accelerance(f, H, 300.0) == pytest.approx(M, rel=1e-9)
    # from magnitudes only, too
    assert dynamic_mass_from_accelerance(f, np.abs(H), 300.0) == pytest.approx(M, rel=1e-6)


def test_asymptote_bias_matches_its_formula():
    f = np.linspace(0, 1024, 2049)
    H = frf(_rig(), f)
    band = f >= 300.0
    m_asym = dynamic_mass_from_accelerance(f, H, 300.0, method="asymptote")
    bias = m_asym / M - 1
    predicted = asymptote_bias(f[band], FN, ZETA)
    assert bias < 0 and predicted < 0
    assert bias == pytest.approx(predicted, rel=0.02)  # O(r^-4) terms: r >= 7.6 here
    # independent check of the formula: exact apparent mass |m - k/w^2 - i c/w| averaged
    w = 2 * np.pi * f[band]
    exact = np.mean(np.abs(M - K / w**2 - 1j * C / w)) / M - 1
    assert bias == pytest.approx(exact, rel=1e-10)


def test_dynamic_mass_recovered_from_noisy_accelerance():
    """Fit estimates scatter around m (unbiased); the asymptote sits ~0.5 % low."""
    fits, asym = [], []
    for seed in range(40):
        f, H = _measured_accelerance(seed)
        fits.append(dynamic_mass_from_accelerance(f, H, 300.0))
        asym.append(dynamic_mass_from_accelerance(f, H, 300.0, method="asymptote"))
    fits, asym = np.array(fits), np.array(asym)
    sem = fits.std(ddof=1) / np.sqrt(fits.size)
    assert abs(fits.mean() - M) < 4 * sem
    assert np.all(np.abs(fits / M - 1) < 0.01)
    band = np.linspace(0, 1024, 2049) >= 300.0
    bias = asymptote_bias(np.linspace(0, 1024, 2049)[band], FN, ZETA)
    sem_asym = asym.std(ddof=1) / np.sqrt(asym.size)
    assert asym.mean() / M - 1 == pytest.approx(bias, abs=4 * sem_asym / M)


def test_dynamic_mass_batched_and_validated():
    f = np.linspace(0, 1024, 1025)
    rig = SdofRig(m1=np.array([1.0, 1.33, 2.0]), k_d=K, c=C)
    m = dynamic_mass_from_accelerance(f, frf(rig, f), 400.0)
    np.testing.assert_allclose(m, [1.0, 1.33, 2.0], rtol=1e-8)
    with pytest.raises(ParameterError, match="'f_min_hz'"):
        dynamic_mass_from_accelerance(f, frf(rig, f), 2000.0)
    with pytest.raises(ParameterError, match="'H'"):
        dynamic_mass_from_accelerance(f, frf(rig, f)[:, :-1], 400.0)
