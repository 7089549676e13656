"""Compiled integrator on linear rigs: closed-form step / ramp / impulse / harmonic
responses (to 1e-8), FRF steady state, energy conservation (paper §4, Eq. 7)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import PolynomialStiffness, linear_model
from sim.integrate import simulate
from sim.rigs import SdofRig
from sim.structure import LinearStructure, sdof_structure

FS = 2048.0
M1, KD, C = 1.3, 81.0e3, 7.0 * 2.0 * np.pi  # kg, N/m, N s/m (SI; Table 2 Isolator 1)
WN = np.sqrt(KD / M1)
ZETA = C / (2.0 * np.sqrt(KD * M1))
WD = WN * np.sqrt(1.0 - ZETA**2)


def _sdof():
    return sdof_structure(SdofRig(m1=M1, k_d=KD))


def _chain2(c_beam=0.0):
    """m1 on the isolator over a 2nd mass m2 on a spring k2 to ground (j = 1)."""
    m2, k2 = 6.7, 3.0e5
    M = np.diag([M1, m2])
    K = np.array([[0.0, 0.0], [0.0, k2]])
    Cm = np.array([[0.0, 0.0], [0.0, c_beam]])
    return LinearStructure(M=M, C=Cm, K=K, dofs=("m1", "w"), isolator=(0, 1), drive=0)


def _rel_max(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def test_step_response_matches_closed_form():
    F0 = 2.5
    N = 4096
    t = np.arange(N) / FS
    s = simulate(_sdof(), linear_model(), [KD, C], np.full(N, F0), FS)
    exact = F0 / KD * (1.0 - np.exp(-ZETA * WN * t) * (
        np.cos(WD * t) + ZETA / np.sqrt(1.0 - ZETA**2) * np.sin(WD * t)))
    assert s.ok
    assert _rel_max(s.x[:, 0], exact) < 1e-8
    # the force balance m a + c v + k x = F holds at every sample
    assert _rel_max(M1 * s.a[:, 0] + C * s.v[:, 0] + KD * s.x[:, 0], np.full(N, F0)) < 1e-9
    np.testing.assert_allclose(s.G, KD * s.x[:, 0] + C * s.v[:, 0], rtol=0, atol=1e-12)


def test_ramp_response_matches_closed_form():
    """f = beta t exercises the first-order-hold (slope) part of the exact map."""
    beta = 40.0  # N/s
    N = 2048
    t = np.arange(N) / FS
    s = simulate(_sdof(), linear_model(), [KD, C], beta * t, FS)
    exact = beta / KD * (t - 2 * ZETA / WN + np.exp(-ZETA * WN * t) * (
        2 * ZETA / WN * np.cos(WD * t) - (1 - 2 * ZETA**2) / WD * np.sin(WD * t)))
    assert _rel_max(s.x[:, 0], exact) < 1e-8


def test_impulse_response_matches_closed_form():
    """An impulse I at t = 0 is the initial velocity I / m1."""
    impulse = 0.01  # N s
    N = 2048
    t = np.arange(N) / FS
    s = simulate(_sdof(), linear_model(), [KD, C], np.zeros(N), FS, v0=[impulse / M1])
    exact = impulse / (M1 * WD) * np.exp(-ZETA * WN * t) * np.sin(WD * t)
    assert _rel_max(s.x[:, 0], exact) < 1e-8


def _sampled_steady_state(H, f_hz, F):
    """Closed-form steady state at the samples of a sampled sine held piecewise linear.

    The linear interpolant of samples of F e^{i w t} is sum_j sinc^2(f/fs + j)
    e^{i (w + j ws) t} (Poisson summation of the triangle kernel); at the samples every
    image equals e^{i w t_k}, so x_k = Im(F e^{i w t_k} sum_j H(w + j ws) sinc^2(f/fs + j)).
    """
    js = np.arange(-300, 301)
    w = 2 * np.pi * (f_hz + js * FS)
    return F * np.sum(H(w) * np.sinc(f_hz / FS + js)[:, None] ** 2, axis=0)


@pytest.mark.parametrize("f_hz", [32.0, 128.0])
def test_harmonic_steady_state_sdof(f_hz):
    F = 1.5
    N = 3 * 2048
    t = np.arange(N) / FS
    s = simulate(_sdof(), linear_model(), [KD, C], F * np.sin(2 * np.pi * f_hz * t), FS)

    def H(w):
        return (1.0 / (KD - w**2 * M1 + 1j * w * C))[:, None]

    amp = _sampled_steady_state(H, f_hz, F)[0]
    exact = np.imag(amp * np.exp(2j * np.pi * f_hz * t))
    keep = t > 2.5  # transient e^{-zeta wn t} < 1e-18
    assert _rel_max(s.x[keep, 0], exact[keep]) < 1e-8
    # and the amplitude is |H(w)| F up to the hold's sinc^2 (< 1e-3 at f/fs <= 1/16)
    A = np.abs(np.linalg.lstsq(np.c_[np.sin(2 * np.pi * f_hz * t[keep]),
                                     np.cos(2 * np.pi * f_hz * t[keep])],
                               s.x[keep, 0], rcond=None)[0] @ [1, 1j])
    Hw = abs(1.0 / (KD - (2 * np.pi * f_hz) ** 2 * M1 + 2j * np.pi * f_hz * C))
    assert abs(A / (Hw * F) - 1.0) < 1.5 * (np.pi * f_hz / FS) ** 2 / 3 + 1e-6


def test_harmonic_steady_state_two_dof_frf():
    """Isolator between two DOFs (j not None): +G on i, -G on j, FRF of the full chain."""
    st = _chain2(c_beam=300.0)  # both modes damped: transient < 1e-15 after 2.5 s
    F, f_hz = 2.0, 48.0
    N = 3 * 2048
    t = np.arange(N) / FS
    s = simulate(st, linear_model(), [KD, C], F * np.sin(2 * np.pi * f_hz * t), FS)
    a = st.isolator_vector()
    Kt = st.K + KD * np.outer(a, a)
    Ct = st.C + C * np.outer(a, a)

    def H(w):
        out = np.empty((w.size, 2), complex)
        for i, wi in enumerate(w):
            out[i] = np.linalg.solve(Kt - wi**2 * st.M + 1j * wi * Ct, [1.0, 0.0])
        return out

    amp = _sampled_steady_state(H, f_hz, F)
    exact = np.imag(amp[None, :] * np.exp(2j * np.pi * f_hz * t)[:, None])
    keep = t > 2.5
    assert _rel_max(s.x[keep], exact[keep]) < 1e-8
    np.testing.assert_allclose(s.dx, s.x[:, 0] - s.x[:, 1], rtol=0, atol=1e-18)


def test_energy_conserved_undamped_linear_chain():
    st = _chain2()
    N = 8192
    s = simulate(st, linear_model(), [KD, 0.0], np.zeros(N), FS, x0=[1e-4, -2e-5],
                 v0=[0.0, 0.01])
    a = st.isolator_vector()
    Kt = st.K + KD * np.outer(a, a)
    E = 0.5 * np.einsum("ti,ij,tj->t", s.v, st.M, s.v) + \
        0.5 * np.einsum("ti,ij,tj->t", s.x, Kt, s.x)
    assert np.max(np.abs(E / E[0] - 1.0)) < 1e-10


@pytest.mark.parametrize("order, min_ratio", [(2, 3.5), (3, 7.0)])
def test_energy_conserved_nonlinear_converges_with_step(order, min_ratio):
    """Hardening cubic isolator (potential k3 dx^4 / 4), no damping: the energy error is
    small and falls by ~2^order per halving of the step (measured order of the scheme)."""
    st = _chain2()
    iso = linear_model() + PolynomialStiffness((3,))
    k3 = 5e12  # N/m^3: at dx = 1e-4 m, 3 k3 dx^2 = 150 kN/m, ~2 k_d: strongly non-linear
    N = 4096
    drifts = []
    for m in (1, 2, 4):
        s = simulate(st, iso, [KD, 0.0, k3], np.zeros(N), FS, substeps=m, order=order,
                     x0=[1e-4, 0.0], record=("x", "v"))
        assert s.ok
        E = 0.5 * np.einsum("ti,ij,tj->t", s.v, st.M, s.v) + \
            0.5 * np.einsum("ti,ij,tj->t", s.x, st.K, s.x) + \
            0.5 * KD * s.dx**2 + 0.25 * k3 * s.dx**4
        drifts.append(np.max(np.abs(E / E[0] - 1.0)))
    assert drifts[0] < 0.05
    assert drifts[0] / drifts[1] > min_ratio and drifts[1] / drifts[2] > min_ratio
    assert drifts[0] / drifts[1] < 2.5 * min_ratio  # not a higher order by accident
