"""The composite Isolator: flattening, flat names, theta handling, compiled composite."""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import (
    EFFECTS,
    LinearSpring,
    PolynomialStiffness,
    PowerLawStiffness,
    ViscousDamper,
    get_effect,
    linear_model,
    paper_model,
)
from sim.effects.composite import Isolator
from sim.errors import ParameterError


def test_addition_flattens_and_keeps_order():
    a, b, c, d = LinearSpring(), ViscousDamper(), PowerLawStiffness(), PolynomialStiffness()
    iso = (a + b) + (c + d)
    assert isinstance(iso, Isolator)
    assert [type(e) for e in iso.elements] == [LinearSpring, ViscousDamper,
                                               PowerLawStiffness, PolynomialStiffness]
    assert (a + (b + c)).param_names == ("k_d", "c", "alpha", "gamma")
    assert sum([a, b]).param_names == ("k_d", "c")


def test_name_collisions_resolved_deterministically():
    iso = LinearSpring() + ViscousDamper() + LinearSpring() + LinearSpring()
    assert iso.param_names == ("k_d", "c", "k_d_2", "k_d_3")
    assert (LinearSpring() + LinearSpring()).param_names == ("k_d", "k_d_2")


def test_theta_from_names_unknown_and_missing():
    iso = paper_model()
    th = iso.theta_from({"k_d": 1e5, "c": 10.0, "alpha": 2.5, "gamma": 1e6})
    np.testing.assert_array_equal(th, [1e5, 10.0, 2.5, 1e6])
    with pytest.raises(ParameterError) as exc:
        iso.theta_from({"k_d": 1e5, "kd": 3.0})
    assert exc.value.name == "kd" and "alpha" in str(exc.value)
    with pytest.raises(ParameterError) as exc:
        iso.theta_from({"k_d": 1e5, "c": 10.0})
    assert exc.value.name == "alpha" and "gamma" in str(exc.value)
    th = iso.theta_from({"gamma": [1e6, 2e6]}, fill_defaults=True)
    assert th.shape == (2, 4) and np.all(th[:, 0] == iso.default_theta()[0])
    d = iso.as_dict(th)
    np.testing.assert_array_equal(d["gamma"], [1e6, 2e6])


def test_compiled_composite_equals_numpy_sum_stateless():
    iso = paper_model() + PolynomialStiffness((2, 3)) + LinearSpring()
    rng = np.random.default_rng(11)
    th = iso.default_theta()
    kern, tan = iso.kernel(), iso.tangent_kernel()
    z = np.zeros(0)
    for _ in range(50):
        x, v = rng.normal(0, 5e-4), rng.normal(0, 0.05)
        sum_np = sum(e.force(iso.element_theta(th, k), x, v)
                     for k, e in enumerate(iso.elements))
        assert kern(th, x, v, z, z) == pytest.approx(float(sum_np), rel=1e-12, abs=1e-12)
        kx, kv = tan(th, x, v, z)
        kx_np, kv_np = iso.tangent(th, x, v)
        assert (kx, kv) == pytest.approx((float(kx_np), float(kv_np)), rel=1e-12)


def test_kernel_cache_shared_by_equal_compositions():
    assert paper_model().kernel() is paper_model().kernel()
    assert paper_model().kernel() is not linear_model().kernel()


def test_remainder_kernel_excludes_linear_part():
    iso = LinearSpring() + PowerLawStiffness() + ViscousDamper() + LinearSpring()
    assert iso.linear_indices() == ((0, 4), (3,))
    th = np.array([8e4, 2.0, 3e7, 40.0, 1e4])
    k, c = iso.linear_coefficients(th)
    assert (k, c) == (9e4, 40.0)
    x, v, z = 3e-4, -0.02, np.zeros(0)
    rem = iso.remainder_kernel()(th, x, v, z, z)
    assert rem == pytest.approx(iso.kernel()(th, x, v, z, z) - k * x - c * v, rel=1e-12)
    kx, kv = iso.remainder_tangent_kernel()(th, x, v, z)
    assert kx == pytest.approx(-2 * 3e7 * x) and kv == 0.0


def test_validate_theta_is_vectorised_status():
    iso = paper_model()
    th = np.tile(iso.default_theta(), (3, 2, 1))
    th[0, 1, 0] = -5.0  # negative k_d
    th[2, 0, 2] = 0.5  # alpha < 1
    st = iso.validate_theta(th)
    assert st.shape == (3, 2)
    assert st[0, 1] != 0 and st[2, 0] != 0 and int(np.count_nonzero(st)) == 2


def test_get_effect_unknown_lists_names():
    with pytest.raises(ParameterError) as exc:
        get_effect("maxwel")
    assert exc.value.name == "effect"
    for n in EFFECTS:
        assert n in str(exc.value)


def test_composite_rejects_non_elements():
    with pytest.raises(ParameterError):
        Isolator(LinearSpring(), 3.0)
