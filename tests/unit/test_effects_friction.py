"""Smoothed Coulomb friction and Berg (1998) friction: limits, closed-form loops, events."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from test_effects_elements import F_HZ, X_AMP, integrate_harmonic

from sim.effects import BergFriction, CoulombFriction, berg_branch
from sim.errors import ParameterError

W = 2 * np.pi * F_HZ
V_AMP = X_AMP * W


def _coulomb_work(v_eps, f_c=1.5, n=400_001):
    """oint G d(dx) for dx = X sin(w t): quadrature over one period (periodic trapezoid)."""
    t = np.linspace(0.0, 1.0 / F_HZ, n)[:-1]
    v = V_AMP * np.cos(W * t)
    g = CoulombFriction(v_eps).force(np.array([f_c]), 0.0, v)
    return np.sum(g * v) * (t[1] - t[0])


def test_coulomb_tends_to_ideal_friction_as_v_eps_vanishes():
    f_c = 1.5
    ideal = 4 * f_c * X_AMP  # energy per cycle of F_c sign(v)
    errs = [abs(_coulomb_work(eps, f_c) - ideal) / ideal for eps in (1e-2, 1e-3, 1e-4)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 2e-3
    assert all(_coulomb_work(eps, f_c) < ideal for eps in (1e-2, 1e-3, 1e-4))
    # pointwise: |G| < F_c everywhere, G -> F_c sign(v) for |v| >> v_eps
    e = CoulombFriction(1e-3)
    v = np.array([-0.1, -0.02, 0.02, 0.1])
    g = e.force(np.array([f_c]), 0.0, v)
    np.testing.assert_allclose(g, f_c * np.sign(v), rtol=1e-7)
    assert np.all(np.abs(e.force(np.array([f_c]), 0.0, np.linspace(-1, 1, 101))) <= f_c)


def test_coulomb_v_eps_validated():
    with pytest.raises(ParameterError) as exc:
        CoulombFriction(v_eps=0.0)
    assert exc.value.name == "v_eps"


def _berg_closed_form(fm, x2, x_amp):
    """Steady symmetric loop: reversal force -F_a at -X, branch reaches +F_a at +X."""
    fa = brentq(lambda f: berg_branch(fm, x2, -f, 2 * x_amp) - f, 0.0, fm)
    s = -fa
    b = x2 * (1 - s / fm)
    half = s * 2 * x_amp + (fm - s) * (2 * x_amp - b * np.log((b + 2 * x_amp) / b))
    return fa, 2 * half  # (F_a, loop area = 2 int_{-X}^{X} F_up dx)


def test_berg_virgin_curve_reaches_half_force_at_x2():
    e = BergFriction()
    fm, x2 = 3.0, 4e-5
    th = np.array([fm, x2])
    # virgin loading x = X sin(w t) from rest, first quarter period: F(x) = Berg branch
    ts = np.linspace(0.0, 0.25 / F_HZ, 41)[1:]
    z, _ = integrate_harmonic(e, th, ts, rtol=1e-11)
    x = X_AMP * np.sin(W * ts)
    np.testing.assert_allclose(z[:, 0], berg_branch(fm, x2, 0.0, x), rtol=1e-6)
    assert berg_branch(fm, x2, 0.0, x2) == pytest.approx(fm / 2, rel=1e-14)


@pytest.mark.parametrize("fm, x2", [(2.0, 2e-5), (0.5, 1e-4), (5.0, 5e-6)])
def test_berg_steady_loop_shape_and_area_match_closed_form(fm, x2):
    e = BergFriction()
    th = np.array([fm, x2])
    fa, w_closed = _berg_closed_form(fm, x2, X_AMP)
    period = 1.0 / F_HZ
    n_cyc = 6
    # last cycle: increasing branch from -X (t = (n - 1/4) P) to +X (t = (n + 1/4) P)
    t_up = np.linspace((n_cyc - 0.25) * period, (n_cyc + 0.25) * period, 33)
    ts = np.concatenate([[(n_cyc - 1) * period, n_cyc * period], t_up[1:]])
    order = np.argsort(ts)
    z, w = integrate_harmonic(e, th, ts[order], rtol=1e-11)
    z, w = z[np.argsort(order)], w[np.argsort(order)]
    assert w[1] - w[0] == pytest.approx(w_closed, rel=1e-6)
    x = X_AMP * np.sin(W * t_up[1:])
    np.testing.assert_allclose(z[2:, 0], berg_branch(fm, x2, -fa, x + X_AMP),
                               rtol=1e-6, atol=1e-7 * fm)
    # the force stays inside (-F_f_max, F_f_max) and the loop area is positive
    assert 0 < w_closed < 4 * fm * X_AMP and np.all(np.abs(z[:, 0]) < fm)


def test_berg_tends_to_coulomb_as_x2_vanishes():
    fm = 2.0
    ideal = 4 * fm * X_AMP
    ratios = []
    for x2 in (1e-4, 1e-5, 1e-6):
        _, w = integrate_harmonic(BergFriction(), np.array([fm, x2]),
                                  [2.0 / F_HZ, 3.0 / F_HZ], rtol=1e-10)
        ratios.append((w[1] - w[0]) / ideal)
    assert ratios[0] < ratios[1] < ratios[2] < 1.0
    assert ratios[2] > 0.97
    # the force itself tends to F_f_max sign(v) away from the reversals
    ts = np.linspace(2.05 / F_HZ, 2.2 / F_HZ, 5)  # moving up, far from a reversal
    z, _ = integrate_harmonic(BergFriction(), np.array([fm, 1e-7]), ts, rtol=1e-10)
    np.testing.assert_allclose(z[:, 0], fm * np.sign(np.cos(W * ts)), rtol=2e-3)


def test_compiled_berg_with_event_kernel_reproduces_closed_form_loop():
    """An RK4 fixed-step loop calling kern + ev after every step (the integrator contract)."""
    e = BergFriction()
    fm, x2 = 2.0, 2e-5
    th = np.array([fm, x2])
    kern, ev = e.kernel(), e.event_kernel()
    period = 1.0 / F_HZ
    dt = period / 4000
    z = e.initial_state()
    zd = np.zeros(3)
    work, w_start = 0.0, 0.0
    n_steps = 4 * 4000

    def rate(t, zz):
        x, v = X_AMP * np.sin(W * t), V_AMP * np.cos(W * t)
        kern(th, x, v, zz, zd)
        return zd.copy()

    for i in range(n_steps):
        t = i * dt
        if i == 3 * 4000:
            w_start = work
        k1 = rate(t, z)
        k2 = rate(t + dt / 2, z + dt / 2 * k1)
        k3 = rate(t + dt / 2, z + dt / 2 * k2)
        k4 = rate(t + dt, z + dt * k3)
        g0 = z[0]
        z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        work += 0.5 * (g0 + z[0]) * (X_AMP * np.sin(W * (t + dt)) - X_AMP * np.sin(W * t))
        ev(th, X_AMP * np.sin(W * (t + dt)), V_AMP * np.cos(W * (t + dt)), z)
    _, w_closed = _berg_closed_form(fm, x2, X_AMP)
    assert work - w_start == pytest.approx(w_closed, rel=2e-3)


def test_berg_event_kernel_equals_numpy_events():
    e = BergFriction()
    th = e.default_theta()
    ev = e.event_kernel()
    rng = np.random.default_rng(5)
    for d in (-1.0, 0.0, 1.0):
        for v in (-0.01, 0.0, 0.02):
            z = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), d])
            z_np = e.apply_events(th, 0.0, v, z)
            changed = ev(th, 0.0, v, z)
            np.testing.assert_array_equal(z, z_np)
            assert changed == (v != 0.0 and d != np.sign(v))
            if changed and d != 0.0:
                assert z[1] == z[0] and z[2] == np.sign(v)


def test_berg_bad_parameters():
    with pytest.raises(ParameterError) as exc:
        BergFriction().theta_from({"F_f_max": 1.0, "x_2": 0.0})
    assert exc.value.name == "x_2"
    with pytest.raises(ParameterError) as exc:
        BergFriction().check_theta(np.array([-1.0, 1e-5]))
    assert exc.value.name == "F_f_max"
