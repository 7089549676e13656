"""Compiled integrator vs the scipy reference on paper-size cases with Eq. 8 (§4, §7):
s.d.o.f. (m1 = 1.3 kg, k_d = 81 kN/m, c = 7 x 2 pi N s/m, alpha = 2, gamma = 50 MN/m^2) and
the m.d.o.f. rig's FE model (reduced N_be = 4, and unreduced with rotational modes above
the Nyquist frequency). Random force 0-1024 Hz at fs = 2048 Hz."""

from __future__ import annotations

import numpy as np
import pytest

from sim.beam.fe import mdof_structure, natural_frequencies
from sim.effects import multivalued_displacement, paper_model
from sim.integrate import simulate
from sim.rigs import MdofRig, SdofRig
from sim.structure import sdof_structure

FS = 2048.0
KD, C, ALPHA, GAMMA = 81.0e3, 7.0 * 2.0 * np.pi, 2.0, 50.0e6
THETA = np.array([KD, C, ALPHA, GAMMA])


def _mdof_rig():
    """Aluminium beam of §5 (L = 670 mm, w = 100 mm, b = 9.56 mm), m2 = 6.7 kg at a = L/2."""
    return MdofRig(L=0.67, width=0.1, thickness=9.56e-3, E=70e9, rho=2700.0, m1=1.3,
                   k_d=KD, m2=6.7, zeta_beam=0.02)


def _rel_rms(a, b):
    return np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2))


def _white(n, rms, seed):
    """White force, flat 0-1024 Hz at fs = 2048 Hz (independent samples), r.m.s. in N."""
    return np.random.default_rng(seed).normal(0.0, rms, n)


@pytest.fixture(scope="module")
def sdof_case():
    st = sdof_structure(SdofRig(m1=1.3, k_d=KD))
    f = _white(4096, 10.0, 21)  # 2 s; ~11x the paper's highest s.d.o.f. level (884 mN)
    ref = simulate(st, paper_model(), THETA, f, FS, method="reference")
    return st, f, ref


def test_sdof_eq8_compiled_matches_reference(sdof_case):
    st, f, ref = sdof_case
    assert ref.ok
    # the case is single-valued yet strongly non-linear
    assert np.max(np.abs(ref.dx)) < 0.6 * multivalued_displacement(KD, ALPHA, GAMMA)
    lin = simulate(st, paper_model(), [KD, C, ALPHA, 0.0], f, FS)
    assert _rel_rms(lin.x, ref.x) > 0.1
    s = simulate(st, paper_model(), THETA, f, FS)
    assert s.ok
    for name in ("x", "v", "a", "G"):
        assert _rel_rms(getattr(s, name), getattr(ref, name)) < 1e-4, name


def test_sdof_eq8_step_halving_and_measured_order(sdof_case):
    st, f, ref = sdof_case
    xs = {m: simulate(st, paper_model(), THETA, f, FS, substeps=m).x for m in (1, 2, 4)}
    assert _rel_rms(xs[1], xs[2]) < 1e-4
    e1, e2, e4 = (_rel_rms(xs[m], ref.x) for m in (1, 2, 4))
    order = np.log2(np.sqrt(e1 * e2) / np.sqrt(e2 * e4))
    assert 2.5 < order < 3.6  # the scheme is third order
    # self-convergence agrees (no reference needed)
    assert 2.5 < np.log2(_rel_rms(xs[1], xs[2]) / _rel_rms(xs[2], xs[4])) < 3.6


def test_mdof_reduced_nbe4_compiled_matches_reference():
    st = mdof_structure(_mdof_rig(), 4, reduction="rotations")
    assert st.n_dof == 4  # N_T = (N_be - 1) + 1
    f = _white(2048, 10.0, 22)
    ref = simulate(st, paper_model(), THETA, f, FS, method="reference")
    s1 = simulate(st, paper_model(), THETA, f, FS)
    s2 = simulate(st, paper_model(), THETA, f, FS, substeps=2)
    assert ref.ok and s1.ok
    lin = simulate(st, paper_model(), [KD, C, ALPHA, 0.0], f, FS)
    assert _rel_rms(lin.x, ref.x) > 0.03
    for name in ("x", "a", "dx"):
        assert _rel_rms(getattr(s1, name), getattr(ref, name)) < 1e-4, name
    assert _rel_rms(s1.x, s2.x) < 1e-4


@pytest.mark.slow  # its own n = 7 compile plus a stiff reference solve (~5 s unloaded)
def test_mdof_unreduced_modes_above_nyquist_stay_accurate():
    """With rotations kept (N_T = 7) the highest mode is far above f_N = 1024 Hz: the
    paper's explicit RKF45 needs f_max < f_N (§7); the exact linear part does not."""
    st = mdof_structure(_mdof_rig(), 4)
    assert st.n_dof == 7
    assert natural_frequencies(st, KD)[-1] > 2 * FS / 2
    f = _white(512, 10.0, 23)
    ref = simulate(st, paper_model(), THETA, f, FS, method="reference")
    s = simulate(st, paper_model(), THETA, f, FS)
    assert ref.ok and s.ok
    assert _rel_rms(s.x[:, 0], ref.x[:, 0]) < 1e-4
    assert _rel_rms(s.dx, ref.dx) < 1e-4
