"""Closed-form path kernels in the component integrators (Berg friction): agreement with
the reference ODE solution, RK4 converging to them, Berg's analytic branches, the split
with RK4-integrated elements, batch == single, statuses."""

from __future__ import annotations

import numpy as np
import pytest
from _virtual import random_motion

from sim.effects import BergFriction, BoucWen, LinearSpring, ViscousDamper, berg_branch
from sim.effects.composite import Isolator
from sim.integrate import Status, simulate_component
from sim.integrate.component import _split, component_force_batch

FS = 512.0
_random_motion = random_motion  # 512 Hz: FS
TH_BERG = [81e3, 20.0, 0.05, 2e-5]


def _friction(sim, th):
    return sim.G - th[0] * sim.dx - th[1] * sim.dv


def test_berg_closed_form_matches_the_reference_solution():
    dx, dv = _random_motion(1024, 3)
    iso = LinearSpring() + ViscousDamper() + BergFriction()
    ref = simulate_component(iso, TH_BERG, dx, FS, dv=dv, method="reference")
    cf = simulate_component(iso, TH_BERG, dx, FS, dv=dv)
    assert ref.ok and cf.ok and cf.steps == 0  # no state integration at all
    sc = np.max(np.abs(_friction(ref, TH_BERG)))
    assert np.max(np.abs(cf.G - ref.G)) < 2e-6 * sc
    # states: force and reversal force to the same accuracy, the direction exactly
    np.testing.assert_allclose(cf.z[:, :2], ref.z[:, :2], rtol=0, atol=2e-6 * sc)
    np.testing.assert_array_equal(cf.z[:, 2], ref.z[:, 2])
    assert np.sum(np.diff(cf.z[:, 2]) != 0) > 100  # many reversals exercised


def test_rk4_states_converge_to_the_closed_form_at_fourth_order():
    dx, dv = _random_motion(1024, 4)
    iso = LinearSpring() + ViscousDamper() + BergFriction()
    cf = simulate_component(iso, TH_BERG, dx, FS, dv=dv).G
    err = {m: np.max(np.abs(simulate_component(iso, TH_BERG, dx, FS, dv=dv, substeps=m,
                                               path_kernels=False).G - cf))
           for m in (4, 16)}
    assert err[4] < 2e-5 * np.max(np.abs(cf))  # the RK4 path's documented accuracy
    assert err[16] < err[4] / 64  # 4x the substeps: ~256x smaller (4th order)


def test_berg_alone_follows_its_analytic_branches_under_harmonic_motion():
    """x = X sin(w t) from rest (off-grid peaks): virgin curve to the peak, then Berg's
    branch from the reversal point (X, F_1), then from (-X, F_2) -- Berg (1998) directly,
    not the state equation."""
    fm, x2, X, f0 = 1.5, 3e-5, 1e-4, 3.7
    t = np.arange(int(1.1 * FS / f0)) / FS
    w = 2 * np.pi * f0
    x, v = X * np.sin(w * t), X * w * np.cos(w * t)
    s = simulate_component(BergFriction(), [fm, x2], x, FS, dv=v)
    assert s.ok
    ph = w * t
    f1 = berg_branch(fm, x2, 0.0, X)
    f2 = berg_branch(fm, x2, f1, -2 * X)
    want = np.where(ph <= np.pi / 2, berg_branch(fm, x2, 0.0, x),
                    np.where(ph <= 3 * np.pi / 2, berg_branch(fm, x2, f1, x - X),
                             berg_branch(fm, x2, f2, x + X)))
    # the interpolant's reversal lies within O((w h)^4 X) of the true peak
    np.testing.assert_allclose(s.G, want, rtol=0, atol=1e-6 * fm)
    assert s.z[-1, 1] == pytest.approx(f2, abs=1e-6 * fm)


def test_path_elements_split_from_rk4_elements():
    """Berg (closed form) + Bouc-Wen (RK4) and two Berg elements: against the reference
    (at 32 substeps for Bouc-Wen's own RK4 error, 1.5e-4 of max |G| at 4 on this motion;
    measured 2026-12-13), and the batch rows equal the single simulations."""
    dx, dv = _random_motion(512, 5)
    cases = [(LinearSpring() + ViscousDamper() + BoucWen() + BergFriction(),
              [81e3, 20.0, 4000.0, 2e4, 1e4, 1.0, 0.05, 2e-5]),
             (LinearSpring() + BergFriction() + BergFriction(),
              [81e3, 0.05, 2e-5, 0.2, 1e-5])]
    for iso, th in cases:
        assert _split(iso, True).paths is not None
        ref = simulate_component(iso, th, dx, FS, dv=dv, method="reference")
        sc = np.max(np.abs(ref.G))
        mixed = simulate_component(iso, th, dx, FS, dv=dv, substeps=32)
        assert np.max(np.abs(mixed.G - ref.G)) < 1e-5 * sc
        zs = np.max(np.abs(ref.z), axis=0)
        assert np.all(np.max(np.abs(mixed.z - ref.z), axis=0) <= 1e-3 * zs)  # columns
        T = np.array([th, th])
        T[1, 0] *= 1.1
        G, st, nv = component_force_batch(iso, T, dx, dv, FS)
        for j in range(2):
            s = simulate_component(iso, T[j], dx, FS, dv=dv)
            np.testing.assert_allclose(G[j], s.G, rtol=1e-12, atol=1e-12 * sc)
            assert st[j] == s.status == Status.OK and nv[j] == s.n_valid == dx.size


def test_statuses_match_the_rk4_path():
    dx, dv = _random_motion(512, 6)
    iso = LinearSpring() + ViscousDamper() + BergFriction()
    mdx = 0.8 * np.max(np.abs(dx))
    T = np.array([TH_BERG, [81e3, 20.0, np.nan, 2e-5]])
    for kw in ({}, {"max_abs_dx": mdx}):
        G, st, nv = component_force_batch(iso, T, dx, dv, FS, **kw)
        G4, st4, nv4 = component_force_batch(iso, T, dx, dv, FS, path_kernels=False, **kw)
        np.testing.assert_array_equal(nv, nv4)
        assert st[0] == st4[0]
        # NaN parameter: non-finite force (the RK4 path's finite-difference stability
        # check may see the NaN first and say UNSTABLE_STEP)
        assert st[1] == Status.DIVERGED and st4[1] in (Status.DIVERGED, Status.UNSTABLE_STEP)
        assert np.all(G[0, nv[0]:] == 0.0) and np.all(G[1, nv[1]:] == 0.0)
    k = int(np.argmax(np.abs(dx) > mdx))
    assert st[0] == Status.MULTIVALUED and nv[0] == k


def test_only_a_standard_isolator_is_split():
    class Coupled(Isolator):  # a composition the dispatcher cannot vouch for
        pass

    iso = LinearSpring() + BergFriction()
    assert _split(iso, True).paths is not None
    assert _split(iso, False).paths is None
    assert _split(Coupled(*iso.elements), True).paths is None
