"""The compiled batch driver is specialised once per isolator composition: calling
simulate_batch with 1 parameter set, then with several (and with a read-only force) reuses
the same machine code -- numba's dispatcher holds exactly one signature.

(Before the fix, the initial-state arrays were read-only views for n_sets == 1 and writable
copies otherwise: two numba types, a second ~2 s compilation at the first batched call.)
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import BoucWen, Isolator, LinearSpring, ViscousDamper, paper_model
from sim.integrate import Status, simulate, simulate_batch
from sim.integrate.compiled import get_core
from sim.integrate.linear_part import split_linear
from sim.rigs import SdofRig
from sim.structure import sdof_structure

FS = 2048.0


def _core(iso, structure):
    parts = split_linear(iso)
    return get_core(parts.kern, parts.tan, parts.n_states, structure.n_dof, parts.events,
                    parts.lin_state_idx.size)


@pytest.mark.parametrize("make_iso", [paper_model, lambda: Isolator(
    LinearSpring(), ViscousDamper(), BoucWen())], ids=["stateless", "bouc_wen"])
def test_one_signature_for_one_and_many_sets(make_iso):
    iso = make_iso()
    st = sdof_structure(SdofRig(m1=1.3, k_d=81.0e3))
    th = iso.default_theta()
    f = np.random.default_rng(3).normal(0.0, 2.0, 128)
    T8 = th * (1.0 + 0.02 * np.arange(8))[:, None]
    b1 = simulate_batch(st, iso, th[None, :], f, FS, threads=1)
    b8 = simulate_batch(st, iso, T8, f, FS, threads=2)
    f_ro = f.copy()
    f_ro.flags.writeable = False
    s = simulate(st, iso, th, f_ro, FS)
    assert np.all(b8.status == Status.OK) and b1.ok[0] and s.ok
    # the same set gives the same record in every call shape (set 0 of T8 is th)
    np.testing.assert_array_equal(b8.x[0], b1.x[0])
    np.testing.assert_array_equal(s.x, b1.x[0])
    assert len(_core(iso, st).signatures) == 1
