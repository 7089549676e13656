"""Maxwell, Prony and fractional Kelvin-Voigt: complex stiffness, limits, time domain."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim.effects import FractionalKelvinVoigt, Maxwell, PronySeries
from sim.errors import ParameterError

X = 1e-4


def harmonic_complex_stiffness(e, theta, f_hz, n_cycles=None):
    """k* from a time simulation: integrate the state ODE under dx = X sin(w t) and fit
    the steady force G = X (k' sin w t + k'' cos w t) over the last cycle."""
    w = 2 * np.pi * f_hz
    if n_cycles is None:
        n_cycles = 6
    t_end = n_cycles / f_hz
    ts = np.linspace((n_cycles - 1) / f_hz, t_end, 257)[:-1]

    def rhs(t, z):
        return e.state_rate(theta, X * np.sin(w * t), X * w * np.cos(w * t), z)

    # start on the steady-state orbit's neighbourhood: from rest, the transient decays
    # with the slowest relaxation rate, so integrate long enough (n_cycles) in tests.
    sol = solve_ivp(rhs, (0.0, t_end), e.initial_state(), method="LSODA", t_eval=ts,
                    rtol=1e-10, atol=1e-18)
    assert sol.success
    g = e.force(theta, X * np.sin(w * ts), X * w * np.cos(w * ts), sol.y.T)
    A = np.stack([np.sin(w * ts), np.cos(w * ts)], axis=1) * X
    (kr, ki), *_ = np.linalg.lstsq(A, g, rcond=None)
    return kr + 1j * ki


def test_maxwell_limits_from_complex_stiffness():
    k_m, c_m = 2e4, 20.0
    tau = c_m / k_m
    th = np.array([k_m, c_m])
    f_hi = 1e3 / (2 * np.pi * tau)  # w tau = 1000
    f_lo = 1e-3 / (2 * np.pi * tau)
    k_hi = Maxwell().complex_stiffness(th, [f_hi])[0]
    k_lo = Maxwell().complex_stiffness(th, [f_lo])[0]
    assert abs(k_hi - k_m) / k_m < 2e-3  # a spring k_m
    w_lo = 2 * np.pi * f_lo
    assert abs(k_lo - 1j * w_lo * c_m) / (w_lo * c_m) < 2e-3  # a dashpot c_m
    # at the corner w tau = 1: k' = k'' = k_m / 2
    kc = Maxwell().complex_stiffness(th, [1 / (2 * np.pi * tau)])[0]
    assert kc == pytest.approx(0.5 * k_m * (1 + 1j), rel=1e-12)


@pytest.mark.parametrize("wtau", [0.01, 1.0, 100.0])
def test_maxwell_time_simulation_matches_complex_stiffness(wtau):
    k_m, c_m = 2e4, 20.0
    tau = c_m / k_m
    th = np.array([k_m, c_m])
    f = wtau / (2 * np.pi * tau)
    n_cyc = max(6, int(np.ceil(12 * tau * f)) + 2)  # > 12 tau of transient decay
    k_sim = harmonic_complex_stiffness(Maxwell(), th, f, n_cycles=n_cyc)
    k_ana = Maxwell().complex_stiffness(th, [f])[0]
    assert abs(k_sim - k_ana) / abs(k_ana) < 1e-4
    w = 2 * np.pi * f
    if wtau > 10:
        assert abs(k_sim - k_m) / k_m < 0.02
    if wtau < 0.1:
        assert abs(k_sim - 1j * w * c_m) / (w * c_m) < 0.02


def test_prony_equals_sum_of_maxwell_branches_and_time_domain():
    e = PronySeries(3)
    th = e.default_theta()
    f = np.array([1.0, 10.0, 100.0, 1000.0])
    ks = e.complex_stiffness(th, f)
    expect = sum(Maxwell().complex_stiffness(np.array([th[2 * i], th[2 * i] * th[2 * i + 1]]), f)
                 for i in range(3))
    np.testing.assert_allclose(ks, expect, rtol=1e-12)
    # storage modulus grows with frequency, loss peaks between relaxation times
    assert np.all(np.diff(ks.real) > 0)
    k_sim = harmonic_complex_stiffness(e, th, 100.0, n_cycles=8)
    assert abs(k_sim - ks[2]) / abs(ks[2]) < 1e-4


def test_prony_ordering_constraint_and_validation():
    e = PronySeries(2)
    assert e.param_names == ("k_p1", "tau_p1", "k_p2", "tau_p2")
    assert e.validate_theta(np.array([1e4, 1e-4, 1e4, 1e-3])) != 0
    with pytest.raises(ParameterError) as exc:
        e.check_theta(np.array([1e4, 1e-4, 1e4, 1e-3]))
    assert exc.value.name == "tau_p2"
    with pytest.raises(ParameterError) as exc:
        PronySeries(0)
    assert exc.value.name == "n_branches"


@pytest.mark.parametrize("q", [0.05, 0.2, 0.5, 0.8, 0.95])
def test_fractional_prony_approximation_matches_exact_law_over_band(q):
    e = FractionalKelvinVoigt()  # band 1-200 Hz
    th = np.array([5e4, 2e3, q])
    f = np.logspace(0, np.log10(200), 120)
    exact = e.complex_stiffness(th, f)
    approx = e.complex_stiffness(th, f, exact=False)
    np.testing.assert_allclose(exact, 5e4 + 2e3 * (2j * np.pi * f) ** q, rtol=1e-13)
    # springpot part alone: relative error of c_f (i w)^q
    sp_exact = exact - 5e4
    sp_approx = approx - 5e4
    assert np.max(np.abs(sp_approx / sp_exact - 1)) < 2e-3
    # the loss angle of a springpot is q pi / 2, independent of frequency
    np.testing.assert_allclose(np.angle(sp_approx), q * np.pi / 2, atol=2e-3)


def test_fractional_accuracy_improves_with_more_branches():
    th = np.array([0.0, 1.0, 0.5])
    f = np.logspace(0, np.log10(200), 60)
    errs = []
    for per_dec, margin in ((1.0, 1.0), (2.0, 2.0), (3.0, 3.0)):
        e = FractionalKelvinVoigt(per_decade=per_dec, margin_decades=margin)
        ex = e.complex_stiffness(th, f)
        errs.append(np.max(np.abs(e.complex_stiffness(th, f, exact=False) / ex - 1)))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-4


def test_fractional_time_domain_realises_its_complex_stiffness():
    e = FractionalKelvinVoigt()
    th = np.array([5e4, 2e3, 0.5])
    f = 40.0
    k_sim = harmonic_complex_stiffness(e, th, f, n_cycles=6)
    k_app = e.complex_stiffness(th, [f], exact=False)[0]
    k_ex = e.complex_stiffness(th, [f])[0]
    # slow branches (rates < w) keep a small transient after 6 cycles: 1e-3 tolerance
    assert abs(k_sim - k_app) / abs(k_app) < 1e-3
    assert abs(k_sim - k_ex) / abs(k_ex) < 2e-3


def test_fractional_q_bounds():
    with pytest.raises(ParameterError) as exc:
        FractionalKelvinVoigt().check_theta(np.array([1e4, 1e3, 1.0]))
    assert exc.value.name == "q"
    with pytest.raises(ParameterError) as exc:
        FractionalKelvinVoigt(band_hz=(100.0, 10.0))
    assert exc.value.name == "band_hz"


def test_composite_complex_stiffness_forwards_exact_flag():
    from sim.effects import LinearSpring

    iso = LinearSpring() + FractionalKelvinVoigt()
    th = iso.default_theta()
    f = np.array([10.0, 100.0])
    e = FractionalKelvinVoigt()
    np.testing.assert_allclose(iso.complex_stiffness(th, f, exact=False),
                               th[0] + e.complex_stiffness(th[1:], f, exact=False))
    np.testing.assert_allclose(iso.complex_stiffness(th, f),
                               th[0] + th[1] + th[2] * (2j * np.pi * f) ** th[3])
