"""Statuses, never exceptions or NaN, for parameter sets that break the dynamics; internal
states (Maxwell) vs closed form; UNSTABLE_STEP for stiff states (paper §7)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import (
    BoucWen,
    FractionalKelvinVoigt,
    Maxwell,
    linear_model,
    multivalued_displacement,
    paper_model,
)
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


def _image_sum_response(kstar_fn, F, f_hz, t):
    """Steady state at the samples of a sampled sine held piecewise linear (images of the
    hold summed, see test_integrate_linear) for an s.d.o.f. with complex stiffness k*."""
    js = np.arange(-300, 301)
    fr = f_hz + js * FS
    w = 2 * np.pi * fr
    amp = F * np.sum(np.sinc(f_hz / FS + js) ** 2 / (kstar_fn(fr) - w**2 * M1))
    return np.imag(amp * np.exp(2j * np.pi * f_hz * t))


def test_maxwell_state_is_exact_in_the_linear_part():
    """k_d + c + Maxwell (state q, tau = 0.5 ms ~ h): a linear element with memory joins the
    exact linear part, so the steady state equals the FRF with k* = k_d + i w c +
    k_m i w c_m / (k_m + i w c_m) to rounding, and z records q."""
    iso = linear_model() + Maxwell()
    km, cm = 3.0e4, 15.0
    F, f_hz = 1.0, 32.0
    t = np.arange(3 * 2048) / FS

    def kstar(fr):
        iw = 2j * np.pi * fr
        return KD + iw * C + km * cm * iw / (km + iw * cm)

    exact = _image_sum_response(kstar, F, f_hz, t)
    s = simulate(_sdof(), iso, [KD, C, km, cm], F * np.sin(2 * np.pi * f_hz * t), FS)
    keep = t > 2.5
    assert s.ok
    assert np.max(np.abs(s.x[keep, 0] - exact[keep])) / np.max(np.abs(exact)) < 1e-8
    # G includes the Maxwell force k_m (dx - q) with q the recorded state
    np.testing.assert_allclose(s.G, KD * s.dx + C * s.v[:, 0] + km * (s.dx - s.z[:, 0]),
                               rtol=0, atol=1e-10 * np.max(np.abs(s.G)))


def test_fractional_kelvin_voigt_stiff_states_exact_at_one_step_per_sample():
    """7 relaxation states with rates up to 1.8e4 1/s (h r = 8.8, far beyond any explicit
    limit) integrate at fs = 2048 Hz, substeps = 1, matching the realised k*."""
    fkv = FractionalKelvinVoigt(band_hz=(20.0, 500.0), margin_decades=1.0)
    assert fkv.rates.max() / FS > 5.0
    iso = linear_model() + fkv
    th_f = fkv.default_theta()
    F, f_hz = 1.0, 32.0
    t = np.arange(3 * 2048) / FS

    def kstar(fr):
        k = fkv.complex_stiffness(th_f, np.abs(fr), exact=False)
        return KD + 2j * np.pi * fr * C + np.where(fr < 0, np.conj(k), k)

    exact = _image_sum_response(kstar, F, f_hz, t)
    s = simulate(_sdof(), iso, np.r_[KD, C, th_f], F * np.sin(2 * np.pi * f_hz * t), FS)
    keep = t > 2.5  # slowest branch rate ~ 40 1/s: transient < 1e-40
    assert s.ok
    assert np.max(np.abs(s.x[keep, 0] - exact[keep])) / np.max(np.abs(exact)) < 1e-8


def test_stiff_nonlinear_state_is_unstable_step_and_substeps_cure_it():
    """Bouc-Wen (non-linear state, integrated by AB3/AM3 PECE): dz'/dz ~ -(beta + gamma)
    |dv| is stiff for beta = gamma = 1e6 m^-1 at |dv| ~ 5 mm/s: h |dz'/dz| > 1.5."""
    iso = linear_model() + BoucWen()
    th = [KD, C, 4.0e4, 1.0e6, 1.0e6, 1.0]
    f = np.random.default_rng(6).normal(0.0, 1.0, 512)
    s = simulate(_sdof(), iso, th, f, FS)
    assert s.status == Status.UNSTABLE_STEP
    assert np.all(np.isfinite(s.x)) and not np.any(s.x[s.n_valid:])
    s4 = simulate(_sdof(), iso, th, f, FS, substeps=4)
    assert s4.ok and np.all(np.isfinite(s4.x))
    # and the cured run is converged: 4 vs 16 substeps agree
    s16 = simulate(_sdof(), iso, th, f, FS, substeps=16)
    assert np.max(np.abs(s4.x - s16.x)) < 1e-3 * np.max(np.abs(s16.x))
