"""Eq. 8 power law, |gamma|_m of §7 and the Eq. 3 polynomial stiffness."""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import (
    LinearSpring,
    PolynomialStiffness,
    PowerLawStiffness,
    ViscousDamper,
    equivalent_stiffness,
    multivalued_displacement,
    paper_model,
    single_valued_limit,
)
from sim.errors import ParameterError


@pytest.mark.parametrize("alpha", [1.3, 2.0, 2.7, 3.0])
def test_single_valued_limit_puts_zero_tangent_at_x_max(alpha):
    k_d, x_max = 81.0e3, 0.7e-3
    g_m = single_valued_limit(k_d, alpha, x_max)
    elastic = LinearSpring() + PowerLawStiffness()
    theta = np.array([k_d, alpha, g_m])
    kx, _ = elastic.tangent(theta, x_max, 0.0)
    assert abs(kx) <= 1e-9 * k_d
    kx_neg, _ = elastic.tangent(theta, -x_max, 0.0)
    assert abs(kx_neg) <= 1e-9 * k_d
    # single-valued (strictly increasing) inside, decreasing beyond
    x = np.linspace(-x_max, x_max, 2001)
    f = elastic.force(theta, x, 0.0)
    assert np.all(np.diff(f) > 0)
    assert elastic.tangent(theta, 1.05 * x_max, 0.0)[0] < 0
    # a slightly larger gamma is multi-valued inside the range
    theta2 = np.array([k_d, alpha, 1.01 * g_m])
    assert np.any(np.diff(elastic.force(theta2, x, 0.0)) < 0)


@pytest.mark.parametrize("alpha", [1.5, 2.0, 3.4])
def test_multivalued_displacement_inverts_single_valued_limit(alpha):
    k_d = np.array([5e3, 81e3, 150e3])
    x = np.array([1e-4, 5e-4, 2e-3])
    g = single_valued_limit(k_d, alpha, x)
    np.testing.assert_allclose(multivalued_displacement(k_d, alpha, g), x, rtol=1e-12)


def test_multivalued_displacement_paper_values_and_hardening():
    # alpha = 2, gamma = 50 MN/m^2, k_d = 81 kN/m: k_d - 2 gamma x = 0 at x = 0.81 mm
    assert multivalued_displacement(81e3, 2.0, 50e6) == pytest.approx(0.81e-3, rel=1e-12)
    out = multivalued_displacement(81e3, 2.0, np.array([-1e6, 0.0, 1e6]))
    assert np.isinf(out[0]) and np.isinf(out[1]) and np.isfinite(out[2])


def test_gamma_zero_is_linear_and_signs_soften_or_harden():
    m = paper_model()
    rng = np.random.default_rng(3)
    x = rng.normal(0, 1e-3, 50)
    v = rng.normal(0, 0.1, 50)
    for alpha in (1.2, 2.0, 2.9):
        g = m.force(np.array([81e3, 44.6, alpha, 0.0]), x, v)
        np.testing.assert_allclose(g, 81e3 * x + 44.6 * v, rtol=1e-14)
    elastic = LinearSpring() + PowerLawStiffness()
    amps = np.array([1e-4, 3e-4, 6e-4])
    soft = elastic.force(np.array([81e3, 2.0, 50e6]), amps, 0.0) / amps
    hard = elastic.force(np.array([81e3, 2.0, -50e6]), amps, 0.0) / amps
    assert np.all(np.diff(soft) < 0) and np.all(np.diff(hard) > 0)
    # odd symmetry of Eq. 8 for any real alpha
    th = np.array([81e3, 2.37, 3e7])
    np.testing.assert_allclose(elastic.force(th, -amps, 0.0), -elastic.force(th, amps, 0.0))


def test_bad_power_law_parameters_raise_naming_the_parameter():
    m = paper_model()
    with pytest.raises(ParameterError) as exc:
        m.theta_from({"k_d": 81e3, "c": 40.0, "alpha": 1.0, "gamma": 1e6})
    assert exc.value.name == "alpha"
    with pytest.raises(ParameterError) as exc:
        m.theta_from({"k_d": -1.0, "c": 40.0, "alpha": 2.0, "gamma": 1e6})
    assert exc.value.name == "k_d"
    with pytest.raises(ParameterError) as exc:
        m.check_theta(np.array([81e3, -3.0, 2.0, 0.0]))
    assert exc.value.name == "c"
    with pytest.raises(ParameterError) as exc:
        single_valued_limit(81e3, 0.9, 1e-3)
    assert exc.value.name == "alpha"
    with pytest.raises(ParameterError) as exc:
        single_valued_limit(81e3, 2.0, -1e-3)
    assert exc.value.name == "x_max"
    # for samplers the same sets are statuses, not exceptions
    st = m.validate_theta(np.array([[81e3, 40, 1.0, 1e6], [81e3, 40, 2.0, 1e6],
                                    [np.nan, 40, 2.0, 0.0]]))
    assert st.tolist() == [2, 0, 1]


def test_polynomial_stiffness_recovered_by_polynomial_regression_eq3():
    """Sampled static curve of k1 x + k2 x^2 + k3 x^3 -> least-squares fit gives k_j back."""
    k = {"k_d": 51.2e3, "k2": -2.3e6, "k3": 203.6e6}  # Table 1, Isolator 1, Xi_{1,3}
    m = LinearSpring() + PolynomialStiffness((2, 3))
    theta = m.theta_from(k)
    x = np.linspace(-4e-3, 4e-3, 41)
    f = m.force(theta, x, 0.0)
    A = np.stack([x, x**2, x**3], axis=1)
    coef, *_ = np.linalg.lstsq(A, f, rcond=None)
    np.testing.assert_allclose(coef, [k["k_d"], k["k2"], k["k3"]], rtol=1e-9)
    # even term: tension/compression asymmetry G(x) + G(-x) = 2 k2 x^2
    np.testing.assert_allclose(m.force(theta, x, 0.0) + m.force(theta, -x, 0.0),
                               2 * k["k2"] * x**2, rtol=1e-9, atol=1e-12)


def test_polynomial_orders_validation_and_names():
    assert PolynomialStiffness((3,)).param_names == ("k3",)
    assert PolynomialStiffness((2, 3, 5)).param_names == ("k2", "k3", "k5")
    for bad in ((1, 2), (2, 2), (), ("a",)):
        with pytest.raises(ParameterError) as exc:
            PolynomialStiffness(bad)
        assert exc.value.name == "orders"


def test_linear_complex_stiffness():
    f = np.array([0.0, 10.0, 100.0])
    m = LinearSpring() + ViscousDamper()
    ks = m.complex_stiffness(np.array([81e3, 44.6]), f)
    np.testing.assert_allclose(ks, 81e3 + 1j * 2 * np.pi * f * 44.6)
    with pytest.raises(ParameterError) as exc:
        paper_model().complex_stiffness(paper_model().default_theta(), f)
    assert exc.value.name == "power_law_stiffness"


@pytest.mark.parametrize("alpha", [1.05, 1.3, 2.0, 2.7, 3.0, 4.5])
def test_power_law_kernel_equals_numpy_for_any_real_alpha(alpha):
    e = PowerLawStiffness()
    th = np.array([alpha, -3e7])  # hardening sign too
    k, t = e.kernel(), e.tangent_kernel()
    z = np.zeros(0)
    for x in np.linspace(-1.5e-3, 1.5e-3, 13):
        assert k(th, x, 0.0, z, z) == pytest.approx(float(e.force(th, x, 0.0)), rel=1e-13,
                                                    abs=1e-300)
        assert t(th, x, 0.0, z)[0] == pytest.approx(float(e.tangent(th, x, 0.0)[0]),
                                                    rel=1e-13, abs=1e-300)


@pytest.mark.parametrize("alpha", [1.5, 2.0, 2.6, 3.0])
def test_equivalent_stiffness_matches_numerical_linearisation(alpha):
    from scipy.integrate import quad

    k_d, gamma, amp = 81e3, 3e7 * 10 ** (3 * (2.0 - alpha)), 4e-4
    elastic = LinearSpring() + PowerLawStiffness()
    th = np.array([k_d, alpha, gamma])

    def f(x):
        return float(elastic.force(th, x, 0.0))

    # harmonic: first Fourier sine coefficient of f(X sin t) divided by X
    n = 4096
    t = 2 * np.pi * np.arange(n) / n
    k_h = 2 * np.mean(elastic.force(th, amp * np.sin(t), 0.0) * np.sin(t)) / amp
    assert equivalent_stiffness(k_d, alpha, gamma, amp) == pytest.approx(k_h, rel=1e-10)
    # Gaussian: E[x f(x)] / sigma^2 by quadrature
    pdf = lambda x: np.exp(-0.5 * (x / amp) ** 2) / (amp * np.sqrt(2 * np.pi))  # noqa: E731
    num = 2 * quad(lambda x: x * f(x) * pdf(x), 0, 12 * amp, epsabs=0, epsrel=1e-12)[0]
    k_g = num / amp**2
    assert equivalent_stiffness(k_d, alpha, gamma, amp, "gaussian") == pytest.approx(
        k_g, rel=1e-9)
    if alpha == 3.0:  # Duffing classics
        assert k_h == pytest.approx(k_d - 0.75 * gamma * amp**2, rel=1e-12)
        assert k_g == pytest.approx(k_d - 3 * gamma * amp**2, rel=1e-9)


def test_equivalent_stiffness_softens_with_level_like_table_2():
    """Paper Isolator 1 (alpha' = 2, gamma' = 50 MN/m^2): k_eq falls with the level."""
    sig = np.array([1e-5, 5e-5, 1e-4, 2e-4])
    k = equivalent_stiffness(81e3, 2.0, 50e6, sig, "gaussian")
    assert np.all(np.diff(k) < 0) and k[0] == pytest.approx(81e3, rel=2e-2)
    with pytest.raises(ParameterError) as exc:
        equivalent_stiffness(81e3, 2.0, 50e6, 1e-4, "sine")
    assert exc.value.name == "excitation"
