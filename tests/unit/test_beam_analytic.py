"""Textbook beam roots, uniform-beam frequencies, the 2-DOF closed form, rigid-beam limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sl

from sim.beam.analytic import (
    beta_l_roots,
    rigid_beam_frequencies,
    two_dof_frequencies,
    uniform_beam_frequencies,
)
from sim.errors import ParameterError
from sim.rigs import MdofRig

# Literature values (Blevins, "Formulas for natural frequency and mode shape", Table 8-1)
BLEVINS = {
    "clamped-clamped": [4.73004074, 7.85320462, 10.9956078, 14.1371655],
    "free-free": [4.73004074, 7.85320462, 10.9956078, 14.1371655],
    "clamped-free": [1.87510407, 4.69409113, 7.85475744, 10.9955407],
    "clamped-pinned": [3.92660231, 7.06858275, 10.2101761, 13.3517688],
    "pinned-pinned": [math.pi, 2 * math.pi, 3 * math.pi, 4 * math.pi],
}


def _hermite_fe_frequencies(EI, rhoA, L, n_el, fixed, n):
    """Independent oracle: consistent-mass Hermite FE beam, DOFs (w, theta) per node."""
    h = L / n_el
    h2 = h * h
    k = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h2, -6 * h, 2 * h2],
                              [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h2, -6 * h, 4 * h2]])
    m = rhoA * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h2, 13 * h, -3 * h2],
                                   [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h2, -22 * h, 4 * h2]])
    nd = 2 * (n_el + 1)
    K, M = np.zeros((nd, nd)), np.zeros((nd, nd))
    for e in range(n_el):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += k
        M[s, s] += m
    free = [d for d in range(nd) if d not in fixed]
    w2 = sl.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True)
    return np.sqrt(np.abs(w2[:n])) / (2 * np.pi)


@pytest.mark.parametrize("boundary", sorted(BLEVINS))
def test_beta_l_roots_match_literature_and_solve_their_equation(boundary):
    x = beta_l_roots(boundary, 4)
    np.testing.assert_allclose(x, BLEVINS[boundary], rtol=2e-8)
    assert np.all(np.diff(x) > 0)

    def eq(x):
        c, ch = np.cos(x), np.cosh(x)
        return {
            "clamped-clamped": c - 1 / ch,
            "free-free": c - 1 / ch,
            "clamped-free": c + 1 / ch,
            "clamped-pinned": np.sin(x) - c * np.tanh(x),
            "pinned-pinned": np.sin(x),
        }[boundary]

    # machine precision: the equation changes sign within +-4 ulp of each root
    ulp = np.spacing(x)
    assert np.all(eq(x - 4 * ulp) * eq(x + 4 * ulp) < 0)


def test_beta_l_roots_high_order_asymptotics():
    """cos x cosh x = 1 -> x_n -> (n + 1/2) pi with an exponentially small error."""
    x = beta_l_roots("clamped-clamped", 30)
    n = np.arange(1, 31)
    err = np.abs(x - (n + 0.5) * np.pi)
    assert np.all(err[5:] < 4 * np.exp(-x[5:]) + 1e-13)
    x = beta_l_roots("clamped-free", 30)
    assert np.all(np.abs(x[5:] - (n[5:] - 0.5) * np.pi) < 4 * np.exp(-x[5:]) + 1e-13)


@pytest.mark.parametrize("boundary,fixed", [("clamped-clamped", (0, 1, -2, -1)),
                                            ("pinned-pinned", (0, -2)),
                                            ("clamped-free", (0, 1))])
def test_uniform_beam_frequencies_match_converged_fe(boundary, fixed):
    EI, rhoA, L = 509.7, 2.581, 0.67
    n_el = 120
    nd = 2 * (n_el + 1)
    fe = _hermite_fe_frequencies(EI, rhoA, L, n_el, {d % nd for d in fixed}, 4)
    an = uniform_beam_frequencies(EI, rhoA, L, boundary, 4)
    np.testing.assert_allclose(an, fe, rtol=1e-6)


def test_uniform_beam_frequencies_scaling_and_batch():
    EI = np.array([100.0, 400.0])
    f = uniform_beam_frequencies(EI, 2.0, 0.5, "clamped-clamped", 3)
    assert f.shape == (2, 3)
    np.testing.assert_allclose(f[1] / f[0], 2.0, rtol=1e-14)  # sqrt(EI)
    g = uniform_beam_frequencies(100.0, 2.0, 1.0, "clamped-clamped", 3)
    np.testing.assert_allclose(f[0] / g, 4.0, rtol=1e-14)  # 1/L^2


def test_two_dof_closed_form_roots_and_limits():
    m1, kd, M, K = 1.3, 8.1e4, 8.4, 2.5e6
    f = two_dof_frequencies(m1, kd, M, K)
    w2 = (2 * np.pi * f) ** 2
    det = (K + kd - w2 * M) * (kd - w2 * m1) - kd**2
    assert np.all(np.abs(det) < 1e-9 * (K * kd))
    # K -> 0: a free-floating pair, roots 0 and sqrt(kd (1/m1 + 1/M))
    f0 = two_dof_frequencies(m1, kd, M, 0.0)
    assert f0[0] == 0.0
    np.testing.assert_allclose(f0[1], np.sqrt(kd * (1 / m1 + 1 / M)) / (2 * np.pi), rtol=1e-14)
    # K -> inf: m1 on kd over a rigid base
    fi = two_dof_frequencies(m1, kd, M, 1e15)
    np.testing.assert_allclose(fi[0], np.sqrt(kd / m1) / (2 * np.pi), rtol=1e-9)


def _elastic_rig(**kw):
    p = dict(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=1.3, k_d=8.1e4,
             m2=6.7, I2=0.02, boundary="free-free", k_t0=1.5e5, k_tL=1.5e5)
    p.update(kw)
    return MdofRig(**p)


def test_rigid_beam_symmetric_case_is_two_dof_plus_rocking():
    rig = _elastic_rig()
    f = rigid_beam_frequencies(rig)
    trans = two_dof_frequencies(rig.m1, rig.k_d, rig.beam_mass + rig.m2, 3.0e5)
    # rocking about the centre: (k_t0 + k_tL) (L/2)^2 on I_beam,centre + I2
    i_c = rig.beam_mass * rig.L**2 / 12 + rig.I2
    rock = np.sqrt(3.0e5 * (rig.L / 2) ** 2 / i_c) / (2 * np.pi)
    np.testing.assert_allclose(np.sort(f), np.sort(np.r_[trans, rock]), rtol=1e-12)


def test_rigid_beam_rigid_supports_leave_m1_on_kd():
    rig = MdofRig(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=1.3, k_d=8.1e4,
                  m2=6.7)
    f = rigid_beam_frequencies(rig)
    np.testing.assert_allclose(f, [np.sqrt(8.1e4 / 1.3) / (2 * np.pi)], rtol=1e-12)
    # pinned at y = 0 only (rotational springs 0, k_tL = 0): one rigid rotation about 0
    rig = _elastic_rig(boundary="free-free", k_t0=np.inf, k_tL=0.0, k_r0=0.0, k_rL=0.0)
    f = rigid_beam_frequencies(rig)
    assert f.shape == (2,) and f[0] == 0.0


def test_bad_inputs_name_the_parameter():
    with pytest.raises(ParameterError, match="boundary"):
        beta_l_roots("simply-supported", 3)
    with pytest.raises(ParameterError, match="'n'"):
        beta_l_roots("clamped-clamped", 0)
    with pytest.raises(ParameterError, match="EI"):
        uniform_beam_frequencies(-1.0, 2.0, 1.0, "clamped-clamped", 2)
    with pytest.raises(ParameterError, match="rhoA"):
        uniform_beam_frequencies(1.0, np.nan, 1.0, "clamped-clamped", 2)
    with pytest.raises(ParameterError, match="k_d"):
        two_dof_frequencies(1.0, 0.0, 1.0, 1.0)
    with pytest.raises(ParameterError, match="rig"):
        rigid_beam_frequencies("not a rig")
