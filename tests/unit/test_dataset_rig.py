"""rig_from_dataset: the rig dataclasses of sim.rigs built from a data set's [rig] table."""

from __future__ import annotations

import numpy as np
import pytest

from sim.dataset import Beam, Dataset, Isolator, Mass, ModalTable, Rig, rig_from_dataset
from sim.errors import ParameterError
from sim.rigs import MdofRig, SdofRig

MODAL = ModalTable([0.0134], [1], [26.0], [0.023])


def _ds(rig: Rig) -> Dataset:
    return Dataset("r", rig, modal=MODAL)


CYLINDER = Mass(6.7, 0.30, radius_m=0.05, height_m=0.109)


def _mdof(m2=CYLINDER, k=None, m1=1.331) -> Rig:
    return Rig("mdof", m1_kg=m1, beam=Beam(0.670, 0.100, 0.00956, 70e9, 2700.0,
                                           "pinned-pinned"),
               m2=m2, isolator=Isolator(location_m=0.335, stiffness_n_per_m=k))


def test_mdof_rig_takes_every_value_from_the_file():
    rig = rig_from_dataset(_ds(_mdof(k=12.3e3)))
    assert isinstance(rig, MdofRig)
    assert (rig.L, rig.width, rig.thickness, rig.E, rig.rho) == (0.670, 0.100, 0.00956, 70e9,
                                                                2700.0)
    assert (rig.m1, rig.k_d, rig.m2, rig.a, rig.a2) == (1.331, 12.3e3, 6.7, 0.335, 0.30)
    assert rig.boundary == "pinned-pinned"
    # pinned ends: translation rigid, rotation free
    assert (rig.k_t0, rig.k_r0, rig.k_tL, rig.k_rL) == (np.inf, 0.0, np.inf, 0.0)
    m, r, h = 6.7, 0.05, 0.109
    assert rig.I2 == pytest.approx(m * (r**2 / 4 + h**2 / 12 + h**2 / 4), rel=1e-12)
    # bare-beam mass rho * w * t * L, from the file's numbers
    assert rig.beam_mass == pytest.approx(2700.0 * 0.1 * 0.00956 * 0.670, rel=1e-12)


def test_overrides_win_and_may_be_batches():
    k = np.array([60e3, 81e3, 100e3])
    rig = rig_from_dataset(_ds(_mdof(k=12.3e3)), k_d=k, c=7.1, zeta_beam=0.01)
    assert np.array_equal(rig.k_d, k) and rig.batch_shape == (3,)
    assert rig.c == 7.1 and rig.zeta_beam == 0.01


def test_missing_k_d_says_how_to_give_it():
    with pytest.raises(ParameterError) as info:
        rig_from_dataset(_ds(_mdof()))
    msg = str(info.value)
    assert info.value.name == "k_d"
    assert "--set k_d=" in msg and "stiffness_n_per_m" in msg


def test_missing_m1_and_unknown_i2_are_errors_not_guesses():
    with pytest.raises(ParameterError) as info:
        rig_from_dataset(_ds(_mdof(m1=None, k=1e4)))
    assert info.value.name == "m1" and "m1_kg" in str(info.value)
    assert rig_from_dataset(_ds(_mdof(m1=None, k=1e4)), m1=1.3).m1 == 1.3
    with pytest.raises(ParameterError) as info:
        rig_from_dataset(_ds(_mdof(m2=Mass(6.7, 0.335), k=1e4)))
    assert info.value.name == "I2" and "rotary_inertia_kg_m2" in str(info.value)
    explicit = _mdof(m2=Mass(6.7, 0.335, rotary_inertia_kg_m2=0.031), k=1e4)
    assert rig_from_dataset(_ds(explicit)).I2 == 0.031


def test_no_m2_means_no_added_mass():
    rig = rig_from_dataset(_ds(_mdof(m2=None, k=1e4)))
    assert rig.m2 == 0.0 and rig.I2 == 0.0


def test_sdof_and_component():
    sd = Rig("sdof", m1_kg=1.3, isolator=Isolator(stiffness_n_per_m=81.0e3))
    rig = rig_from_dataset(_ds(sd), c=7.1)
    assert isinstance(rig, SdofRig) and (rig.m1, rig.k_d, rig.c) == (1.3, 81.0e3, 7.1)
    with pytest.raises(ParameterError) as info:
        rig_from_dataset(_ds(sd), L=0.5)
    assert info.value.name == "L"
    with pytest.raises(ParameterError) as info:
        rig_from_dataset(_ds(Rig("component")))
    assert "component" in str(info.value)
