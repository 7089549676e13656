"""Statuses, never exceptions or NaN, for parameter sets that break the dynamics; internal
states (Maxwell) vs closed form; UNSTABLE_STEP for stiff states (paper §7)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import Maxwell, linear_model, multivalued_displacement, paper_model
from sim.integrate import Status, simulate
from sim.rigs import SdofRig
from sim.structure import sdof_structure

FS = 2048.0
M1, KD, C = 1.3, 81.0e3, 7.0 * 2.0 * np.pi


def _sdof():
    return sdof_structure(SdofRig(m1=M1, k_d=KD))


def _check_failed_record(s, N):
    arrays = [s.x, s.v, s.a, s.dx[:, None], s.G[:, None]]
    for arr in arrays:
        assert np.all(np.isfinite(arr))
        assert not np.any(arr[s.n_valid:])  # zero after the failure point
    assert 0 < s.n_valid < N


@pytest.mark.parametrize("method", ["compiled", "reference"])
def test_negative_damping_diverges_with_status(method):
    N = 2048
    f = np.random.default_rng(3).normal(0.0, 1.0, N)
    bound = 1e-3
    s = simulate(_sdof(), linear_model(), [KD, -40.0], f, FS, method=method,
                 max_abs_x=bound)
    assert s.status == Status.DIVERGED and s.status_name == "DIVERGED"
    _check_failed_record(s, N)
    assert np.max(np.abs(s.x[: s.n_valid])) <= bound
    # growth rate of the negatively damped mode: |x| ~ e^{-c t / 2 m}
    env = np.abs(s.x[: s.n_valid, 0])
    t = s.t[: s.n_valid]
    late = t > 0.5 * t[-1]
    rate = np.polyfit(t[late], np.log(np.maximum.accumulate(env[late])), 1)[0]
    assert rate == pytest.approx(40.0 / (2 * M1), rel=0.15)


def test_multivalued_beyond_gamma_m_both_methods_agree():
    """gamma well beyond |gamma|_m for this level: Eq. 8 turns multi-valued at
    |dx| = x* = k_d / (alpha gamma) (§7); both integrators stop there."""
    N = 2048
    gamma = 5.0e8
    xstar = multivalued_displacement(KD, 2.0, gamma)
    f = np.random.default_rng(4).normal(0.0, 10.0, N)
    th = [KD, C, 2.0, gamma]
    res = [simulate(_sdof(), paper_model(), th, f, FS, method=m)
           for m in ("compiled", "reference")]
    for s in res:
        assert s.status == Status.MULTIVALUED
        _check_failed_record(s, N)
        assert np.max(np.abs(s.dx[: s.n_valid])) < xstar
        # it stopped because |dx| reached x*, within one sample of motion
        step = np.max(np.abs(np.diff(s.dx[: s.n_valid])))
        assert np.max(np.abs(s.dx[: s.n_valid])) > xstar - 2 * step
    assert abs(res[0].n_valid - res[1].n_valid) <= 1


def test_max_abs_dx_bound_gives_multivalued():
    N = 1024
    f = np.random.default_rng(5).normal(0.0, 10.0, N)
    free = simulate(_sdof(), linear_model(), [KD, C], f, FS)
    bound = 0.5 * np.max(np.abs(free.dx))
    s = simulate(_sdof(), linear_model(), [KD, C], f, FS, max_abs_dx=bound)
    assert free.ok and s.status == Status.MULTIVALUED
    first = int(np.argmax(np.abs(free.dx) > bound))
    assert s.n_valid == first
    np.testing.assert_array_equal(s.x[:first], free.x[:first])


def test_negative_stiffness_is_multivalued_at_start():
    s = simulate(_sdof(), linear_model(), [-1.0e3, C], np.ones(64), FS)
    assert s.status == Status.MULTIVALUED and s.n_valid == 0
    assert not np.any(s.x)


def test_maxwell_state_harmonic_matches_complex_stiffness():
    """k_d + c + Maxwell (state q): steady state equals the FRF with the element's complex
    stiffness k_m i w c_m / (k_m + i w c_m); the state path converges at order ~3."""
    iso = linear_model() + Maxwell()
    km, cm = 3.0e4, 15.0  # tau = 0.5 ms: h / tau ~ 1
    th = [KD, C, km, cm]
    F, f_hz = 1.0, 32.0
    N = 3 * 2048
    t = np.arange(N) / FS
    js = np.arange(-300, 301)
    w = 2 * np.pi * (f_hz + js * FS)
    kstar = KD + 1j * w * C + km * cm * 1j * w / (km + 1j * w * cm)
    amp = F * np.sum(np.sinc(f_hz / FS + js) ** 2 / (kstar - w**2 * M1))
    exact = np.imag(amp * np.exp(2j * np.pi * f_hz * t))
    keep = t > 2.5
    errs = []
    for m in (1, 2):
        s = simulate(_sdof(), iso, th, F * np.sin(2 * np.pi * f_hz * t), FS, substeps=m)
        assert s.ok
        errs.append(np.max(np.abs(s.x[keep, 0] - exact[keep])) / np.max(np.abs(exact)))
        # G includes the Maxwell force k_m (dx - q)
        np.testing.assert_allclose(s.G, KD * s.dx + C * s.v[:, 0] + km * (s.dx - s.z[:, 0]),
                                   rtol=1e-12, atol=1e-12 * np.max(np.abs(s.G)))
    assert errs[0] < 1e-4
    assert errs[0] / errs[1] > 5.0


def test_stiff_state_is_unstable_step_and_substeps_cure_it():
    iso = linear_model() + Maxwell()
    th = [KD, C, 3.0e4, 3.0]  # tau = 0.1 ms: h / tau = 4.9 > 1.5
    f = np.random.default_rng(6).normal(0.0, 1.0, 512)
    s = simulate(_sdof(), iso, th, f, FS)
    assert s.status == Status.UNSTABLE_STEP
    assert np.all(np.isfinite(s.x)) and not np.any(s.x[s.n_valid:])
    s4 = simulate(_sdof(), iso, th, f, FS, substeps=4)  # h / tau = 1.2
    assert s4.ok and np.all(np.isfinite(s4.x))
