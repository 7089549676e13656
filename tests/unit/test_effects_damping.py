"""Non-linear damping: energy per cycle against the closed-form equivalent viscous damping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.effects import (
    CubicDamping,
    PowerDamping,
    QuadraticDamping,
    ViscousDamper,
    equivalent_viscous,
)
from sim.errors import ParameterError

X, F = 0.4e-3, 30.0
W = 2 * np.pi * F
V = X * W


def _work(e, theta, n=200_001):
    t = np.linspace(0.0, 1.0 / F, n)[:-1]
    v = V * np.cos(W * t)
    return np.sum(e.force(theta, X * np.sin(W * t), v) * v) * (t[1] - t[0])


@pytest.mark.parametrize("e, theta, c_eq", [
    (QuadraticDamping(), np.array([150.0]), 8 * 150.0 * V / (3 * math.pi)),
    (CubicDamping(), np.array([3000.0]), 0.75 * 3000.0 * V**2),
    (ViscousDamper(), np.array([44.6]), 44.6),
])
def test_energy_per_cycle_matches_textbook_equivalent_damping(e, theta, c_eq):
    # viscous energy per cycle pi c w X^2
    assert _work(e, theta) == pytest.approx(math.pi * c_eq * W * X**2, rel=1e-9)


@pytest.mark.parametrize("p", [0.5, 1.0, 1.7, 2.0, 2.5, 3.0])
def test_power_damping_energy_and_special_cases(p):
    e = PowerDamping()
    th = np.array([20.0, p])
    c_eq = equivalent_viscous(20.0, p, V)
    assert _work(e, th) == pytest.approx(math.pi * c_eq * W * X**2, rel=1e-6)
    v = np.linspace(-0.2, 0.2, 41)
    if p == 2.0:
        np.testing.assert_allclose(e.force(th, 0.0, v),
                                   QuadraticDamping().force(np.array([20.0]), 0.0, v))
    if p == 3.0:
        np.testing.assert_allclose(e.force(th, 0.0, v),
                                   CubicDamping().force(np.array([20.0]), 0.0, v))
    if p == 1.0:
        np.testing.assert_allclose(e.force(th, 0.0, v),
                                   ViscousDamper().force(np.array([20.0]), 0.0, v))


def test_equivalent_viscous_known_ratios():
    assert equivalent_viscous(1.0, 2.0, 1.0) == pytest.approx(8 / (3 * math.pi), rel=1e-12)
    assert equivalent_viscous(1.0, 3.0, 1.0) == pytest.approx(0.75, rel=1e-12)
    assert equivalent_viscous(1.0, 1.0, 7.0) == pytest.approx(1.0, rel=1e-12)


def test_negative_damping_rejected_by_name():
    for e, name in ((QuadraticDamping(), "c2"), (CubicDamping(), "c3"),
                    (PowerDamping(), "c_p")):
        th = e.default_theta()
        th[0] = -1.0
        with pytest.raises(ParameterError) as exc:
            e.check_theta(th)
        assert exc.value.name == name
        assert e.validate_theta(th) != 0
    with pytest.raises(ParameterError) as exc:
        PowerDamping().check_theta(np.array([1.0, 0.0]))
    assert exc.value.name == "p"
