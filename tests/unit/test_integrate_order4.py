"""``order=4`` of the compiled integrator (cubic force input through the 4 samples around
each interval, exponential Adams-Moulton 4 remainder; ``sim.integrate.compiled``).

Every assertion is a rate or a difference that a wrong scheme fails: an order-3 input
(first-order hold) or remainder rule gives ratios ~4 / ~8 per step halving, not >= 12.
Step halving means the *force* is sampled twice as fast (substeps would re-use the same
interpolant of the coarse samples and could not show the input's order).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from sim.effects import Isolator, LinearSpring, ViscousDamper, paper_model
from sim.integrate import Status, simulate
from sim.rigs import SdofRig
from sim.structure import sdof_structure

M1, KD, C = 1.33, 81.0e3, 44.6  # the bench rig: f_n = 39 Hz, 5 % damping
T_S = 2.0
FREQ = np.array([7.0, 19.0, 31.0, 47.0, 63.0])  # Hz, all well below 256 / 2
AMP = np.array([3.0, 2.0, 2.5, 1.5, 1.0])  # N
PHASE = np.array([0.3, 1.1, 2.0, 0.7, 4.0])


def _force(t, scale=1.0):
    return scale * np.sum(AMP[:, None] * np.sin(2 * np.pi * FREQ[:, None] * t[None, :]
                                                + PHASE[:, None]), axis=0)


def _exact_x(t):
    """Exact x(t) of the linear s.d.o.f. from rest under the continuous sum of sines:
    steady state + the free response that cancels its initial state."""
    A = np.array([[0.0, 1.0], [-KD / M1, -C / M1]])
    B = np.array([0.0, 1.0 / M1])
    ss = np.zeros((2, t.size))
    for F, f, p in zip(AMP, FREQ, PHASE, strict=True):
        w = 2 * np.pi * f
        H = np.linalg.solve(1j * w * np.eye(2) - A, B)
        ss += (H[:, None] * F * np.exp(1j * (w * t[None, :] + p))).imag
    free = np.array([(scipy.linalg.expm(A * tt) @ (-ss[:, 0]))[0] for tt in t])
    return ss[0] + free


def _records(iso, theta, order, levels, fs0=256.0, scale=1.0):
    """x at the fs0 samples for fs = fs0 * 2^j, j < levels (the force sampled at fs)."""
    st = sdof_structure(SdofRig(m1=M1, k_d=KD))
    out = []
    for j in range(levels):
        fs = fs0 * 2 ** j
        t = np.arange(int(T_S * fs) + 1) / fs
        s = simulate(st, iso, theta, _force(t, scale), fs, order=order, record=("x",))
        assert s.status == Status.OK, s.message
        out.append(s.x[:: 2 ** j, 0])
    return out


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


def test_linear_sdof_error_falls_16x_per_halving_at_order_4():
    """Exact analytic solution; measured ratios: order 4 14.1, 15.6, 15.9; order 3 3.9,
    4.0, 4.0 (its first-order-hold input is the limit)."""
    lin = Isolator(LinearSpring(), ViscousDamper())
    th = np.array([KD, C])
    xe = _exact_x(np.arange(int(T_S * 256) + 1) / 256.0)
    err = {o: np.array([_rms(x - xe) for x in _records(lin, th, o, 4)]) for o in (3, 4)}
    r4 = err[4][:-1] / err[4][1:]
    r3 = err[3][:-1] / err[3][1:]
    assert np.all(r4 >= 12.0), r4
    assert np.all((r3 > 3.5) & (r3 < 4.5)), r3
    # and much more accurate at the same step (256 Hz: ~5x; 2048 Hz: ~70x)
    assert err[4][-1] < err[3][-1] / 30.0, (err[4], err[3])


def test_eq8_self_convergence_order_4():
    """Eq. 8 (paper_model, alpha = 2, gamma = 1.2e8: the static tangent falls by up to
    ~45 % at the peaks), step-halving changes from 256 Hz. Measured ratios: order 4 11.9,
    13.1 (they fall towards 8 at finer steps -- the O(h^3) term of the kink of
    dx |dx| at every zero crossing, module doc), order 3 plain ~4, order 3 Richardson-
    extrapolated 10.4, 7.7 (its AM3 remainder)."""
    iso = paper_model()
    th = np.array([KD, C, 2.0, 1.2e8])
    y4 = _records(iso, th, 4, 4, scale=0.8)
    y3 = _records(iso, th, 3, 4, scale=0.8)
    ch4 = np.array([_rms(a - b) for a, b in zip(y4[:-1], y4[1:], strict=True)])
    ch3 = np.array([_rms(a - b) for a, b in zip(y3[:-1], y3[1:], strict=True)])
    r4 = ch4[:-1] / ch4[1:]
    r3 = ch3[:-1] / ch3[1:]
    assert np.all(r4 >= 11.0), r4
    assert np.all(r3 < 5.0), r3
    # a smooth remainder (alpha = 3, C^2 in dx) has no kink term: the full order 4
    # (measured 15.5, 15.9 from 512 Hz)
    th3 = np.array([KD, C, 3.0, 4.0e11])
    y = _records(iso, th3, 4, 4, fs0=512.0, scale=0.8)
    ch = np.array([_rms(a - b) for a, b in zip(y[:-1], y[1:], strict=True)])
    assert np.all(ch[:-1] / ch[1:] >= 14.0), ch[:-1] / ch[1:]


def test_order_4_agrees_with_the_reference_integrator():
    """Against ``method="reference"`` (DOP853, rtol 1e-10) on the same samples. The two
    input models differ: the reference holds the force piecewise linear between samples,
    order 4 the cubic. So the tolerance is the input-model difference plus both
    discretisation errors, bounded from the records themselves: the reference's
    first-order-hold error ~ (4/3) |y_ref(fs) - y_ref(2 fs)| (O(h^2), Richardson), order
    4's error ~ (16/15) |y4(fs) - y4(2 fs)|; the test allows twice their sum, and checks
    that order 4 is closer to the finer reference than to the coarse one (it is the more
    accurate of the two at fs)."""
    iso = paper_model()
    th = np.array([KD, C, 2.0, 1.2e8])
    st = sdof_structure(SdofRig(m1=M1, k_d=KD))
    fs = 1024.0
    T = 0.5

    def run(f_hz, method, order=3):
        t = np.arange(int(T * f_hz) + 1) / f_hz
        s = simulate(st, iso, th, _force(t, 0.8), f_hz, method=method, order=order,
                     record=("x",))
        assert s.ok, s.message
        return s.x[:: int(f_hz / fs), 0]

    x4, x4f = run(fs, "compiled", 4), run(2 * fs, "compiled", 4)
    xr, xrf = run(fs, "reference"), run(2 * fs, "reference")
    budget = 4.0 / 3.0 * _rms(xr - xrf) + 16.0 / 15.0 * _rms(x4 - x4f)
    d = _rms(x4 - xr)
    assert d < 2.0 * budget, (d, budget)
    # the continuous-input solution is approached: order 4 vs the extrapolated reference
    xr_ex = (4.0 * xrf - xr) / 3.0
    assert _rms(x4 - xr_ex) < 0.1 * _rms(x4 - xr), (_rms(x4 - xr_ex), _rms(x4 - xr))
    assert _rms(x4) > 1e-5  # a real response (m), not a trivially small one


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_short_records_and_substeps(n):
    """Records shorter than the 4-sample stencil fall back to the first-order hold
    (n < 4) and run; substeps re-expand the same cubic per substep: for a cubic force the
    result does not depend on substeps beyond the remainder's error (linear isolator:
    exact input, so substeps 1 and 3 agree to rounding)."""
    lin = Isolator(LinearSpring(), ViscousDamper())
    st = sdof_structure(SdofRig(m1=M1, k_d=KD))
    t = np.arange(n) / 256.0
    f = 1.0 + 50.0 * t - 2e3 * t ** 2 + 1e5 * t ** 3  # a cubic: exactly interpolated
    a = simulate(st, lin, np.array([KD, C]), f, 256.0, order=4, substeps=1)
    b = simulate(st, lin, np.array([KD, C]), f, 256.0, order=4, substeps=3)
    assert a.ok and b.ok
    if n >= 4:
        np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-12 * np.abs(a.x).max())


def test_quintic_force_input_is_sixth_order_for_a_linear_isolator():
    """``force_degree=5`` (the quintic through 6 samples): the input error is O(h^6);
    with a linear isolator there is no remainder, so the error falls ~64x per halving
    (measured 54.6, 60.0, 63.0; cubic 14.1, 15.6, 15.9), the same with substeps."""
    lin = Isolator(LinearSpring(), ViscousDamper())
    st = sdof_structure(SdofRig(m1=M1, k_d=KD))
    xe = _exact_x(np.arange(int(T_S * 256) + 1) / 256.0)
    err = []
    for j in range(4):
        fs = 256.0 * 2 ** j
        t = np.arange(int(T_S * fs) + 1) / fs
        s = simulate(st, lin, np.array([KD, C]), _force(t), fs, order=4, force_degree=5,
                     record=("x",), substeps=1 + j % 2)
        assert s.ok
        err.append(_rms(s.x[:: 2 ** j, 0] - xe))
    err = np.array(err)
    assert np.all(err[:-1] / err[1:] >= 40.0), err[:-1] / err[1:]


@pytest.mark.parametrize("kw", [{"order": 3, "force_degree": 5}, {"order": 4,
                                                                   "force_degree": 4}])
def test_force_degree_needs_order_4(kw):
    from sim.errors import ParameterError

    lin = Isolator(LinearSpring(), ViscousDamper())
    st = sdof_structure(SdofRig(m1=M1, k_d=KD))
    with pytest.raises(ParameterError) as exc:
        simulate(st, lin, np.array([KD, C]), np.ones(16), 256.0, **kw)
    assert "force_degree" in str(exc.value)


def test_order_4_on_the_fe_rig_and_with_states_and_events():
    """m.d.o.f. (4-element FE beam, Eq. 8): the first step-halving ratio from 1024 Hz
    (measured 13.2; order 3: 4.1). With internal states and events (Maxwell, Berg
    friction, Bouc-Wen: z by AB3/AM3, non-smooth in dv) order 4 runs and stays within
    the order-3 record's own step-halving change of it (measured 0.79 of it; both
    converge at ~4 there)."""
    from sim.beam.fe import mdof_structure
    from sim.effects import BergFriction, BoucWen, Maxwell
    from sim.rigs import MdofRig

    rig = MdofRig(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=1.3,
                  k_d=8.1e4, m2=0.5, c=40.0)
    st = mdof_structure(rig, 4)
    iso = paper_model()
    th = iso.default_theta()

    def run(structure, isolator, theta, fs, order):
        t = np.arange(int(1.0 * fs) + 1) / fs
        s = simulate(structure, isolator, theta, _force(t), fs, order=order, record=("x",))
        assert s.ok, s.message
        return s.x[:: int(fs / 1024), 0]

    x = [run(st, iso, th, 1024.0 * 2 ** j, 4) for j in range(3)]
    assert _rms(x[0] - x[1]) / _rms(x[1] - x[2]) >= 12.0
    comp = paper_model() + Maxwell() + BergFriction() + BoucWen()
    st1 = sdof_structure(SdofRig(m1=M1, k_d=KD))
    thc = comp.default_theta()
    x3, x3f = run(st1, comp, thc, 1024.0, 3), run(st1, comp, thc, 2048.0, 3)
    x4 = run(st1, comp, thc, 1024.0, 4)
    assert _rms(x4 - x3f) < 2.0 * _rms(x3 - x3f)
