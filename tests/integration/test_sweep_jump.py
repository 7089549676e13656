"""Acceptance: the up/down stepped-sine jump of a softening isolator (paper §4-5).

Richards & Singh swept a sine up and down (5-105 Hz, 1 Hz steps, §4-5) and saw no jump:
"jump phenomenon is not observed ... likely a result of the high damping of the
isolator". This test checks that the simulation chain reproduces both sides of that
statement on the s.d.o.f. rig (m1 = 1.3 kg, k_d = 81 kN/m, Table 2) with the Eq. 8
softening element at alpha = 3 (a softening Duffing oscillator):

    m1 x'' + c x' + k_d x - gamma x^3 = F sin(w t),        gamma > 0.

Theory (first-harmonic balance, x ~ X cos(w t - phi), u = X^2, a = 3 gamma / 4,
s = k_d - m1 w^2):

    Phi(u, w) = u [(s - a u)^2 + c^2 w^2] = F^2                       (amplitude equation)

* folds (vertical tangents of X(w)) where dPhi/du = 0:
  3 a^2 u^2 - 4 a s u + s^2 + c^2 w^2 = 0  ->  u_+- = (2 s +- sqrt(s^2 - 3 c^2 w^2)) / (3 a);
  real only for s >= sqrt(3) c w, and the two fold curves meet at the cusp
  k_d - m1 w_c^2 = sqrt(3) c w_c, where Phi = (8/27) s_c^3 / a. Hence the response is
  multi-valued (a jump exists) iff  F > F_cusp = sqrt(8 s_c^3 / (27 a)).
* the peak amplitude X_max (discriminant of the quadratic in w^2 vanishes):
  X^2 c^2 (4 m1 (k_d - a X^2) - c^2) = 4 m1^2 F^2, smallest positive root.
* Eq. 8 stays single-valued (|gamma|_m of §7) while k_d - 3 gamma X^2 > 0, i.e.
  X < x* = sqrt(k_d / (3 gamma)).

The same force F = 1.2 N gives F > F_cusp for zeta = 0.5 % (a hysteresis band of ~1.2 Hz
just below f_n = 39.7 Hz) and F << F_cusp for the paper's zeta = 6.8 % (Table 2, Isolator
1). Up and down stepped sines (0.1 Hz steps, phase-continuous, dwell of 8 + 2 time
constants tau = 1 / (zeta w_n) of the low damping, steady part = the last 2) are simulated
with the compiled integrator and analysed with ``stepped_sine_frf`` / ``sweep_difference``.
The settle time is 8 tau, not the usual 4: just past a fold the response creeps past the
"ghost" of the vanished branch (critical slowing down of a saddle-node), and with 4 tau
the step right after the up-jump is still half-way between the branches.

Besides the jumps, every step is compared with the HB branch the sweep must be on (lower
branch below f_R and upper above it going up; upper above f_L and lower below it going
down): the simulated |X/F| agrees within 2 %. (Part of the ~0.4 % residual is the
integrators' first-order-hold input, whose fundamental is the sampled one times
sinc^2(f / fs), -0.43 % at 36 Hz and fs = 1 kHz.)
The paper-damping case is also run at F = 0.75 F_cusp(6.8 %), where the non-linearity is
as strong (relative to x*) as in the low-damping case and shifts the peak by several
steps, to show that the agreement is due to the damping, not to a linear response.

Every expected value comes from the harmonic-balance theory above (no numbers copied
from the code under test). Runtime: ~10 s of numba compilation, < 1 s of simulation.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from sim.effects import LinearSpring, PowerLawStiffness, ViscousDamper
from sim.excitation import stepped_sine
from sim.integrate import Status, simulate_batch
from sim.measure.spectra import stepped_sine_frf, sweep_difference
from sim.rigs import SdofRig
from sim.structure import sdof_structure

M1 = 1.3            # kg (Table 2: m_d)
K_D = 81.0e3        # N/m (Table 2, Isolator 1, lowest level)
ALPHA = 3.0         # Eq. 8 exponent: cubic softening (Duffing)
#: gamma (N/m^3) such that the tangent k_d - 3 gamma X^2 is 16 % below k_d at X = 1 mm
GAMMA = 0.16 * K_D / (3.0 * 1.0e-3**2)
ZETA_LOW = 0.005
ZETA_PAPER = 0.068  # Table 2, Isolator 1
FORCE = 1.2         # N, peak
FS = 1000.0         # Hz (25 samples per period at f_n)
F_LO, F_HI, STEP = 36.0, 40.0, 0.1   # Hz: a band around f_n = 39.7 Hz


def _c(zeta):
    """Viscous c (N s/m) of damping ratio zeta on (M1, K_D): c = 2 zeta sqrt(k m)."""
    return 2.0 * zeta * math.sqrt(K_D * M1)


def _a():
    return 0.75 * GAMMA


def _x_star():
    """Multi-valued displacement of Eq. 8 at alpha = 3 (m): k_d - 3 gamma x*^2 = 0."""
    return math.sqrt(K_D / (3.0 * GAMMA))


def _phi(u, w, c):
    s = K_D - M1 * w * w
    return u * ((s - _a() * u) ** 2 + (c * w) ** 2)


def _cusp(c):
    """(F_cusp (N), w_c (rad/s)) of the harmonic-balance fold curves (module docstring)."""
    w_c = (-math.sqrt(3.0) * c + math.sqrt(3.0 * c * c + 4.0 * M1 * K_D)) / (2.0 * M1)
    s_c = K_D - M1 * w_c**2
    return math.sqrt(8.0 * s_c**3 / (27.0 * _a())), w_c


def _fold_u(w, c, sign):
    s = K_D - M1 * w * w
    d = max(s * s - 3.0 * (c * w) ** 2, 0.0)
    return (2.0 * s + sign * math.sqrt(d)) / (3.0 * _a())


def _folds(force, c):
    """Harmonic-balance fold points below the cusp: ((f_L Hz, X_L m), (f_R Hz, X_R m)).

    f_L (upper/middle branch junction, sign +) is where a down sweep jumps down, f_R
    (lower/middle junction, sign -) where an up sweep jumps up. Each is the first root of
    Phi(u_+-(w), w) = F^2 below w_c (scanned, then bracketed).
    """
    _, w_c = _cusp(c)
    out = []
    for sign in (+1.0, -1.0):
        def g(w, sign=sign):
            return _phi(_fold_u(w, c, sign), w, c) - force**2
        ws = w_c * (1.0 - np.linspace(1e-9, 0.3, 3001))
        gv = np.array([g(w) for w in ws])
        i = int(np.argmax(gv > 0.0))
        assert i > 0, "no fold: F below the cusp force"
        w = brentq(g, ws[i], ws[i - 1], xtol=1e-12)
        out.append((w / (2 * math.pi), math.sqrt(_fold_u(w, c, sign))))
    return tuple(out)


def _amplitudes(force, c, f_hz):
    """All positive harmonic-balance amplitudes X (m) at f_hz: roots of Phi(u) = F^2."""
    w = 2 * math.pi * f_hz
    s = K_D - M1 * w * w
    a = _a()
    # a^2 u^3 - 2 a s u^2 + (s^2 + c^2 w^2) u - F^2 = 0
    r = np.roots([a * a, -2.0 * a * s, s * s + (c * w) ** 2, -(force**2)])
    u = np.sort(r[(np.abs(r.imag) < 1e-9 * np.abs(r.real)) & (r.real > 0)].real)
    return np.sqrt(u)


def _peak_amplitude(force, c):
    """X_max (m): smallest root of X^2 c^2 (4 m (k_d - a X^2) - c^2) = 4 m^2 F^2."""
    a = _a()

    def h(x):
        return x * x * c * c * (4.0 * M1 * (K_D - a * x * x) - c * c) - 4.0 * M1**2 * force**2

    top = math.sqrt((4.0 * M1 * K_D - c * c) / (8.0 * M1 * a))  # maximum of h
    return brentq(h, 1e-12, top, xtol=1e-15)


def _peak_frequency(force, c):
    """Peak frequency (Hz) of X(w): there k_eq - m w^2 = c^2 / (2 m) (double root)."""
    x = _peak_amplitude(force, c)
    w2 = (K_D - _a() * x * x) / M1 - c * c / (2.0 * M1**2)
    return math.sqrt(w2) / (2 * math.pi)


def _sweeps(force, zetas, dwell_s, settle_s, gammas=None):
    """Up and down stepped-sine FRFs X/F (m/N) of each (zeta, gamma) (gamma default
    GAMMA); also max |dx| and statuses, per set."""
    iso = LinearSpring() + ViscousDamper() + PowerLawStiffness()
    assert iso.param_names == ("k_d", "c", "alpha", "gamma")
    gammas = [GAMMA] * len(zetas) if gammas is None else gammas
    thetas = np.array([[K_D, _c(z), ALPHA, g] for z, g in zip(zetas, gammas, strict=True)])
    structure = sdof_structure(SdofRig(m1=M1, k_d=K_D))
    out = {}
    for direction, (a, b) in (("up", (F_LO, F_HI)), ("down", (F_HI, F_LO))):
        ex = stepped_sine(a, b, STEP, dwell_s, FS, force, direction, settle_s=settle_s)
        sims = simulate_batch(structure, iso, thetas, ex.f, FS, record=("x",),
                              max_abs_dx=_x_star(), threads=1)
        frfs = [stepped_sine_frf(ex.f, sims.x[i, :, 0], ex.schedule, FS)
                for i in range(len(zetas))]
        out[direction] = (frfs, np.abs(sims.dx).max(axis=1), sims.status)
    return out


def _tau(zeta):
    """Envelope time constant 1 / (zeta w_n) (s) of the linearised rig."""
    return 1.0 / (zeta * math.sqrt(K_D / M1))


@pytest.fixture(scope="module")
def same_force():
    """Sweeps at FORCE for [ZETA_LOW, ZETA_PAPER]; settle 8 tau_low, steady 2 tau_low."""
    tau = _tau(ZETA_LOW)
    return _sweeps(FORCE, (ZETA_LOW, ZETA_PAPER), dwell_s=10.0 * tau, settle_s=8.0 * tau)


def _jump(frf):
    """(index k, ratio) of the largest |log| change of |H| between adjacent steps k-1, k
    (drive order); frf.f_hz[k] is the first step on the new branch."""
    mag = np.abs(frf.H)
    lr = np.log(mag[1:] / mag[:-1])
    j = int(np.argmax(np.abs(lr)))
    return j + 1, float(np.exp(lr[j]))


# ---------------------------------------------------------------------------------------

def test_harmonic_balance_predicts_a_jump_only_for_low_damping():
    """HB: F above the cusp force for zeta = 0.5 %, below it for 6.8 %; single-valued Eq. 8."""
    f_low, _ = _cusp(_c(ZETA_LOW))
    f_paper, _ = _cusp(_c(ZETA_PAPER))
    assert f_low < FORCE < f_paper
    assert FORCE > 2.0 * f_low          # well inside the bistable region, not at its edge
    (fl, xl), (fr, xr) = _folds(FORCE, _c(ZETA_LOW))
    assert fl < fr < math.sqrt(K_D / M1) / (2 * math.pi)   # softening: below f_n
    assert fr - fl > 5 * STEP            # the hysteresis band spans several steps
    assert xl > xr
    # the fold curves really are folds: 3 amplitudes strictly inside the band, 1 outside
    assert _amplitudes(FORCE, _c(ZETA_LOW), 0.5 * (fl + fr)).size == 3
    assert _amplitudes(FORCE, _c(ZETA_LOW), fl - 0.05).size == 1
    assert _amplitudes(FORCE, _c(ZETA_LOW), fr + 0.05).size == 1
    # the peak amplitude stays in Eq. 8's single-valued range (|gamma|_m of §7)
    x_max = _peak_amplitude(FORCE, _c(ZETA_LOW))
    assert x_max < 0.8 * _x_star()
    assert GAMMA < K_D / (ALPHA * x_max ** (ALPHA - 1.0))   # gamma < |gamma|_m(x_max)
    # and the fold point of the upper branch is essentially the peak (light damping)
    assert xl == pytest.approx(x_max, rel=0.02)


def _hb_branch(force, c, f_hz, upper):
    """|X| (m) of the HB upper (largest) or lower (smallest) branch at each f_hz."""
    return np.array([_amplitudes(force, c, f)[-1 if u else 0]
                     for f, u in zip(f_hz, upper, strict=True)])


def test_low_damping_sweeps_jump_at_the_harmonic_balance_folds(same_force):
    c = _c(ZETA_LOW)
    (fl, xl), (fr, xr) = _folds(FORCE, c)
    frfs_up, dx_up, st_up = same_force["up"]
    frfs_dn, dx_dn, st_dn = same_force["down"]
    assert st_up[0] == Status.OK and st_dn[0] == Status.OK
    x_max = _peak_amplitude(FORCE, c)
    # measured peak amplitude: the HB X_max (within the 3rd harmonic and the step grid)
    # and inside the single-valued range
    assert max(dx_up[0], dx_dn[0]) == pytest.approx(x_max, rel=0.05)
    assert max(dx_up[0], dx_dn[0]) < _x_star()
    up, dn = frfs_up[0], frfs_dn[0]
    d = sweep_difference(up, dn)
    # the down sweep climbs the upper branch to a lower, higher peak
    assert float(d.peak_up_hz) - float(d.peak_down_hz) > 2 * STEP
    assert float(d.peak_ratio) > 0.2
    assert float(d.max_relative_difference) > 0.5

    # up sweep: one jump up, at the first step beyond f_R (within 2 steps) ...
    k, ratio = _jump(up)
    assert ratio > 1.0
    f_expected = F_LO + STEP * math.ceil((fr - F_LO) / STEP - 1e-9)
    assert abs(up.f_hz[k] - f_expected) <= 2 * STEP + 1e-9
    # ... a discontinuity: of the HB size (lower -> upper branch at f_R) and much larger
    # than any step ratio on the smooth branches
    assert math.log(ratio) > 0.5 * math.log(_amplitudes(FORCE, c, fr)[-1] / xr)
    lr = np.abs(np.log(np.abs(up.H[1:]) / np.abs(up.H[:-1])))
    assert math.log(ratio) > 3.0 * np.delete(lr, k - 1).max()
    # down sweep: one jump down, at the first step below f_L (within 2 steps)
    k, ratio = _jump(dn)
    assert ratio < 1.0
    f_expected = F_HI - STEP * math.ceil((F_HI - fl) / STEP - 1e-9)
    assert abs(dn.f_hz[k] - f_expected) <= 2 * STEP + 1e-9
    assert -math.log(ratio) > 0.7 * math.log(xl / _amplitudes(FORCE, c, fl)[0])
    lr = np.abs(np.log(np.abs(dn.H[1:]) / np.abs(dn.H[:-1])))
    assert -math.log(ratio) > 3.0 * np.delete(lr, k - 1).max()

    # every step sits on the HB branch its sweep history selects (2 %), except the two
    # steps next to each fold (the jump may land a step early or late)
    for frf, upper, fold in ((up, up.f_hz > fr, fr), (dn, dn.f_hz > fl, fl)):
        hb = _hb_branch(FORCE, c, frf.f_hz, upper)
        keep = np.abs(frf.f_hz - fold) > 2 * STEP
        np.testing.assert_allclose(np.abs(frf.H[keep]), hb[keep] / FORCE, rtol=0.02)
    # off the hysteresis band both sweeps agree (a unique branch)
    outside = (up.f_hz < fl - 2 * STEP) | (up.f_hz > fr + 2 * STEP)
    rel = np.interp(up.f_hz, d.f_hz, d.relative_difference)
    assert np.all(rel[outside] < 0.02)


def test_paper_damping_sweeps_agree_at_the_same_force(same_force):
    frfs_up, dx_up, st_up = same_force["up"]
    frfs_dn, dx_dn, st_dn = same_force["down"]
    assert st_up[1] == Status.OK and st_dn[1] == Status.OK
    d = sweep_difference(frfs_up[1], frfs_dn[1])
    assert float(d.max_relative_difference) < 0.02
    assert abs(float(d.peak_shift_hz)) < STEP
    assert abs(_jump(frfs_up[1])[1] - 1.0) < 0.05


@pytest.fixture(scope="module")
def strong_paper():
    """Paper damping at 0.75 F_cusp: as non-linear (X_max / x*) as the low-damping case;
    second set: the same rig with gamma = 0 (linear reference)."""
    force = 0.75 * _cusp(_c(ZETA_PAPER))[0]
    tau = _tau(ZETA_PAPER)
    return force, _sweeps(force, (ZETA_PAPER, ZETA_PAPER), dwell_s=20.0 * tau,
                          settle_s=10.0 * tau, gammas=(GAMMA, 0.0))


def test_paper_damping_sweeps_agree_even_when_strongly_softened(strong_paper):
    force, res = strong_paper
    c = _c(ZETA_PAPER)
    x_max = _peak_amplitude(force, c)
    assert x_max < 0.8 * _x_star()
    assert x_max > 0.6 * _peak_amplitude(FORCE, _c(ZETA_LOW))   # comparable softening
    (up, up_lin), dx_up, st_up = res["up"]
    (dn, _), dx_dn, st_dn = res["down"]
    assert np.all(st_up == Status.OK) and np.all(st_dn == Status.OK)
    d = sweep_difference(up, dn)
    # no jump: the sweeps agree within 2 % everywhere ...
    assert float(d.max_relative_difference) < 0.02
    assert abs(float(d.peak_shift_hz)) < STEP
    # ... although the peak has moved well below the linear one, where HB puts it
    f_lin = math.sqrt(K_D / M1 - c * c / (2 * M1**2)) / (2 * math.pi)
    f_hb = _peak_frequency(force, c)
    assert f_lin - f_hb > 5 * STEP
    assert float(d.peak_up_hz) == pytest.approx(f_hb, abs=3 * STEP)
    # measured against the simulated linear rig: the peak moved by > 5 steps
    d_lin = sweep_difference(up_lin, up)
    assert float(d_lin.peak_up_hz) == pytest.approx(f_lin, abs=STEP)
    assert float(d_lin.peak_up_hz) - float(d_lin.peak_down_hz) > 5 * STEP
    assert max(dx_up[0], dx_dn[0]) == pytest.approx(x_max, rel=0.05)


# --- the study (studies/sweep_jump.py) --------------------------------------------------

STUDY = Path(__file__).resolve().parents[2] / "studies" / "sweep_jump.py"


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("sweep_jump_study", STUDY)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


def test_study_harmonic_balance_equals_the_closed_form_duffing_results(study):
    """The study's general-alpha HB (describing function, numeric folds and cusp by
    bisection) reproduces the closed-form alpha = 3 results of this module."""
    for zeta in (ZETA_LOW, ZETA_PAPER):
        osc = study.Oscillator.from_zeta(M1, K_D, zeta, ALPHA, GAMMA)
        assert osc.x_star == pytest.approx(_x_star(), rel=1e-12)
        assert study.cusp_force(osc) == pytest.approx(_cusp(_c(zeta))[0], rel=1e-4)
    low = study.Oscillator.from_zeta(M1, K_D, ZETA_LOW, ALPHA, GAMMA)
    (fl, _), (fr, _) = _folds(FORCE, _c(ZETA_LOW))
    assert study.hb_folds(low, FORCE) == pytest.approx((fl, fr), abs=1e-4)
    cur = study.hb_curve(low, FORCE)
    assert cur["x_max"] == pytest.approx(_peak_amplitude(FORCE, _c(ZETA_LOW)), rel=1e-6)
    # every curve point solves the amplitude equation; the middle branch is unstable
    u, w = cur["x"] ** 2, 2 * np.pi * cur["f_hz"]
    np.testing.assert_allclose(_phi(u, w, _c(ZETA_LOW)), FORCE**2, rtol=1e-8)
    inside = (cur["f_hz"] > fl + 0.01) & (cur["f_hz"] < fr - 0.01)
    assert np.count_nonzero(inside & ~cur["stable"]) > 0
    assert np.all(cur["stable"][~inside & (cur["f_hz"] > fr + 0.01)])
    paper = study.Oscillator.from_zeta(M1, K_D, ZETA_PAPER, ALPHA, GAMMA)
    assert study.hb_folds(paper, FORCE) is None


def test_study_runs_and_reports_the_jump(study, tmp_path, capsys):
    assert study.main(["--out", str(tmp_path), "--step", "0.2", "--strong-fraction", "0"]) == 0
    assert (tmp_path / "sweep_jump.png").stat().st_size > 10_000
    cases = json.loads((tmp_path / "summary.json").read_text())["cases"]
    low, paper = cases
    (fl, _), (fr, _) = _folds(FORCE, _c(ZETA_LOW))
    assert low["hb_multivalued"] and not paper["hb_multivalued"]
    assert abs(low["up_jump_hz"] - fr) < 2 * 0.2 and low["up_jump_ratio"] > 1.5
    assert abs(low["down_jump_hz"] - fl) < 2 * 0.2 and low["down_jump_ratio"] < 0.2
    assert paper["max_relative_difference"] < 0.02
    assert "low damping" in capsys.readouterr().out
