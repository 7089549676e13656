"""Rig effects: ClampCompliance sets the m.d.o.f. beam's rotational clamp springs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.effects import EFFECTS, ClampCompliance, Isolator, LinearSpring, RigEffect
from sim.errors import ParameterError
from sim.rigs import MdofRig, SdofRig


def _rig(**kw):
    return MdofRig(L=0.67, width=0.1, thickness=9.56e-3, E=70e9, rho=2700.0, m1=1.3,
                   k_d=81e3, m2=6.7, **kw)


def test_apply_sets_both_rotational_springs_and_keeps_translation_rigid():
    rig = _rig()
    assert math.isinf(rig.k_r0) and math.isinf(rig.k_rL)
    out = ClampCompliance().apply(rig, np.array([3e4]))
    assert out.k_r0 == 3e4 and out.k_rL == 3e4
    assert math.isinf(out.k_t0) and math.isinf(out.k_tL)
    assert out.k_d == rig.k_d and out.L == rig.L
    # batch of theta -> batched rig
    outb = ClampCompliance().apply(rig, np.array([[1e3], [1e4], [np.inf]]))
    np.testing.assert_array_equal(outb.k_r0, [1e3, 1e4, np.inf])
    assert outb.batch_shape == (3,)


def test_rig_effect_errors_and_registry():
    with pytest.raises(ParameterError) as exc:
        ClampCompliance().apply(SdofRig(m1=1.3, k_d=81e3))
    assert exc.value.name == "rig"
    with pytest.raises(ParameterError) as exc:
        ClampCompliance().apply(_rig(), np.array([-5.0]))
    assert exc.value.name == "k_r"
    assert issubclass(EFFECTS["clamp_compliance"], RigEffect)
    with pytest.raises(ParameterError):
        Isolator(LinearSpring(), ClampCompliance())
