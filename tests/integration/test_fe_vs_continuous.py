"""FE model (sim.beam.fe) against the exact continuous model (sim.beam.continuous).

Two independent discretisations of paper Eq. 1-2 / 5-6: Hermite cubic elements (consistent
mass, N_be >= 16) and the exact dynamic stiffness. Their first four natural frequencies
must agree within 0.1 % for the paper's three isolators on the paper's clamped-clamped rig,
for an off-centre mount and for compliant (finite-spring) supports. The FE error at
N_be = 16 is O(h^4) (~1e-5 on mode 4, measured in tests/unit/test_fe.py), far inside 0.1 %,
so a failure points at a modelling difference (mesh, supports, m2/I2, isolator coupling).
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.beam import continuous, fe
from sim.rigs import MdofRig

L = 0.670
PAPER = dict(L=L, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=1.3, m2=6.7,
             I2=0.03)
KD = (81.0e3, 148.7e3, 12.3e3)  # Isolators 1, 2, 3 (Table 2), N/m

CASES = {
    "paper, centred": {},
    "off-centre mount": dict(a=0.31 * L, a2=0.62 * L),
    "compliant clamps": dict(k_t0=5.0e7, k_r0=2.0e4, k_tL=8.0e7, k_rL=3.5e4),
    "off-centre on springs": dict(a=0.27 * L, a2=0.5 * L, k_t0=5.0e7, k_r0=2.0e4,
                                  k_tL=8.0e7, k_rL=3.5e4),
}


@pytest.mark.parametrize("k_d", KD)
@pytest.mark.parametrize("case", list(CASES))
def test_first_four_frequencies_agree_within_0p1_percent(case, k_d):
    rig = MdofRig(**PAPER, k_d=k_d, **CASES[case])
    f_fe = fe.natural_frequencies(fe.mdof_structure(rig, 16), k_d, 4)
    f_ex = np.asarray(continuous.natural_frequencies(rig, 4))
    np.testing.assert_allclose(f_fe, f_ex, rtol=1e-3)
    # consistent conforming FE is a Rayleigh-Ritz model: it can only be stiffer
    assert np.all(f_fe >= f_ex * (1 - 3e-8))  # margin: eigen-solver round-off ~5e-9


def test_batched_rigs_agree():
    """A batch of k_d values and beam moduli through both models at once."""
    k_d = np.array(KD)
    E = np.array([[66e9], [70e9]])
    rig = MdofRig(**dict(PAPER, E=E), k_d=k_d, a=0.4 * L, a2=0.5 * L)
    f_fe = fe.natural_frequencies(fe.mdof_structure(rig, 20), k_d, 4)
    f_ex = np.asarray(continuous.natural_frequencies(rig, 4))
    assert f_fe.shape == f_ex.shape == (2, 3, 4)
    np.testing.assert_allclose(f_fe, f_ex, rtol=1e-3)


@pytest.mark.parametrize("k_d", KD)
def test_paper_reduced_model_error_against_exact(k_d):
    """The paper's N_be = 4 'rotations' model: its f1, f2 lie in the residual bounds of the
    converged FE model, and that converged model matches the exact one to 1e-5, so the
    bounds hold against the exact frequencies up to that margin."""
    rig = MdofRig(**PAPER, k_d=k_d)
    red = fe.mdof_structure(rig, 4, reduction="rotations")
    ref = fe.mdof_structure(rig, 32)
    _, lo, hi = fe.residual_frequency_bounds(red, ref, k_d, 2)
    f_ex = np.asarray(continuous.natural_frequencies(rig, 2))
    f_ref = fe.natural_frequencies(ref, k_d, 2)
    np.testing.assert_allclose(f_ref, f_ex, rtol=1e-5)
    assert np.all((lo * (1 - 1e-5) <= f_ex) & (f_ex <= hi * (1 + 1e-5)))
