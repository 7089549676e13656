"""simulate_component: isolator force under an imposed displacement (component test)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import BoucWen, Maxwell, linear_model, multivalued_displacement, paper_model
from sim.errors import ParameterError
from sim.integrate import Status, simulate_component

FS = 2048.0
KD, C = 81.0e3, 44.0
T = np.arange(4096) / FS


def test_stateless_force_and_spline_velocity():
    f, X = 10.0, 1e-4
    w = 2 * np.pi * f
    dx = X * np.sin(w * T)
    s = simulate_component(linear_model(), [KD, C], dx, FS)
    assert s.ok
    # cubic-spline derivative of a well-sampled sine: error ~ (w dt)^4, away from the ends
    inner = slice(8, -8)
    np.testing.assert_allclose(s.dv[inner], X * w * np.cos(w * T[inner]), rtol=0,
                               atol=1e-7 * X * w)
    np.testing.assert_allclose(s.G, KD * dx + C * s.dv, rtol=1e-13, atol=1e-13)
    # a supplied velocity is used as is
    v = X * w * np.cos(w * T)
    s2 = simulate_component(linear_model(), [KD, C], dx, FS, dv=v)
    np.testing.assert_allclose(s2.G, KD * dx + C * v, rtol=1e-13, atol=1e-13)


def test_maxwell_state_matches_complex_stiffness():
    """G = Im(k* X e^{i w t}) with k* = k_d + i w c + k_m i w c_m / (k_m + i w c_m)."""
    iso = linear_model() + Maxwell()
    km, cm = 3.0e4, 15.0
    f, X = 8.0, 1e-4  # 256 samples per period
    w = 2 * np.pi * f
    s = simulate_component(iso, [KD, C, km, cm], X * np.sin(w * T), FS)
    kstar = KD + 1j * w * C + km * cm * 1j * w / (km + 1j * w * cm)
    exact = np.imag(kstar * X * np.exp(1j * w * T))
    keep = T > 0.1  # the state's transient e^{-t / tau}, tau = 0.5 ms, is gone
    assert s.ok
    assert np.max(np.abs(s.G[keep] - exact[keep])) / np.max(np.abs(exact)) < 1e-6
    # the loss part: energy dissipated per cycle = pi X^2 Im k*
    n = int(FS / f)
    cyc = slice(len(T) - 1 - n, len(T))
    work = np.trapezoid(s.G[cyc] * s.dv[cyc], T[cyc])
    assert work == pytest.approx(np.pi * X**2 * kstar.imag, rel=1e-4)


def test_bouc_wen_states_converge_and_dissipate():
    """Bouc-Wen hysteresis (state z): RK4 self-convergence with substeps, and the loop
    G(dx) of a cyclic motion encloses positive area (energy dissipated)."""
    iso = linear_model() + BoucWen()
    th = iso.default_theta()
    th[1] = 0.0  # no viscous part: all dissipation is hysteretic
    f, X = 8.0, 3e-4
    t = T[:1024]
    dx = X * np.sin(2 * np.pi * f * t)
    G = {m: simulate_component(iso, th, dx, FS, substeps=m).G for m in (1, 16, 64)}
    # |dv| switches the rate at every reversal: convergence is real but not smooth-order
    d1, d16 = (np.max(np.abs(G[m] - G[64])) for m in (1, 16))
    assert d1 > 50.0 * d16 > 0
    assert d16 / np.max(np.abs(G[64])) < 1e-5
    n = int(FS / f)
    cyc = slice(len(t) - 1 - n, len(t))
    s = simulate_component(iso, th, dx, FS, substeps=16)
    work = np.trapezoid(s.G[cyc] * s.dv[cyc], t[cyc])
    # |dx| = 300 um >> z_max = 50 um: nearly rectangular loop, area ~ 4 F_y X (F_y = 2 N)
    F_y = th[2] / (th[3] + th[4])
    assert 0.5 * 4 * F_y * X < work < 4 * F_y * X


def test_eq8_component_beyond_xstar_is_multivalued():
    gamma = 5e8
    xstar = multivalued_displacement(KD, 2.0, gamma)
    dx = 2 * xstar * np.sin(2 * np.pi * 5.0 * T[:1024])
    s = simulate_component(paper_model(), [KD, C, 2.0, gamma], dx, FS)
    assert s.status == Status.MULTIVALUED
    assert np.all(np.abs(dx[: s.n_valid]) < xstar) and abs(dx[s.n_valid]) >= xstar
    assert not np.any(s.G[s.n_valid:]) and np.all(np.isfinite(s.G))


def test_component_validation_names_fields():
    with pytest.raises(ParameterError) as exc:
        simulate_component(linear_model(), [KD, C], np.array([0.0, np.nan, 0.0]), FS)
    assert exc.value.name == "dx"
    with pytest.raises(ParameterError) as exc:
        simulate_component(linear_model(), [KD, C], np.zeros(8), FS, dv=np.zeros(7))
    assert exc.value.name == "dv"
    with pytest.raises(ParameterError) as exc:
        simulate_component(linear_model(), [KD, C], np.zeros(8), 0.0)
    assert exc.value.name == "fs_hz"
