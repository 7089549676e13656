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


def _stateful_model():
    from sim.effects import BergFriction, BoucWen, FractionalKelvinVoigt, Maxwell, PronySeries

    return (paper_model() + Maxwell() + BergFriction() + Maxwell() + BoucWen()
            + PronySeries(2) + FractionalKelvinVoigt(per_decade=1.0))


def test_stateful_composite_names_states_and_slices():
    iso = _stateful_model()
    names = iso.param_names
    assert names[:4] == ("k_d", "c", "alpha", "gamma")
    assert "k_m" in names and "k_m_2" in names and "c_m_2" in names
    assert len(set(names)) == len(names) == iso.n_params
    assert iso.n_states == sum(e.n_states for e in iso.elements)
    assert iso.has_events and iso.dissipative and not iso.linear
    assert len(iso.state_names) == iso.n_states


def test_compiled_stateful_composite_equals_numpy_sum():
    iso = _stateful_model()
    rng = np.random.default_rng(21)
    th = iso.default_theta()
    kern, tan, ev = iso.kernel(), iso.tangent_kernel(), iso.event_kernel()
    for _ in range(12):
        x, v = rng.normal(0, 5e-4), rng.normal(0, 0.05)
        z = rng.normal(0, 1e-4, iso.n_states)
        # Berg states are forces (N) bounded by F_f_max, direction in {-1, 0, 1}
        berg = [i for i, e in enumerate(iso.elements) if e.name == "berg_friction"][0]
        zs = iso.state_slices[berg]
        z[zs] = [rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.choice([-1.0, 0.0, 1.0])]
        zdot = np.zeros(iso.n_states)
        g = kern(th, x, v, z, zdot)
        g_np = float(sum(e.force(iso.element_theta(th, k), x, v,
                                 z[iso.state_slices[k]] if e.n_states else None)
                         for k, e in enumerate(iso.elements)))
        assert g == pytest.approx(g_np, rel=1e-11, abs=1e-12)
        assert g == pytest.approx(float(iso.force(th, x, v, z)), rel=1e-11, abs=1e-12)
        np.testing.assert_allclose(zdot, iso.state_rate(th, x, v, z), rtol=1e-11,
                                   atol=1e-14)
        kx, kv = tan(th, x, v, z)
        kx_np, kv_np = iso.tangent(th, x, v, z)
        assert (kx, kv) == pytest.approx((float(kx_np), float(kv_np)), rel=1e-11)
        z_np = iso.apply_events(th, x, v, z)
        ev(th, x, v, z)
        np.testing.assert_array_equal(z, z_np)


def test_numpy_composite_is_batched():
    iso = paper_model()
    th = np.tile(iso.default_theta(), (5, 1))
    th[:, 3] = np.linspace(0, 5e7, 5)
    g = iso.force(th, 2e-4, 0.01)
    assert g.shape == (5,)
    np.testing.assert_allclose(g, 81e3 * 2e-4 + th[:, 1] * 0.01 - th[:, 3] * (2e-4) ** 2)


def test_linear_composite_complex_stiffness_is_sum():
    from sim.effects import Maxwell

    iso = linear_model() + Maxwell()
    th = iso.default_theta()
    f = np.array([5.0, 50.0])
    expect = (th[0] + 2j * np.pi * f * th[1]
              + Maxwell().complex_stiffness(th[2:], f))
    np.testing.assert_allclose(iso.complex_stiffness(th, f), expect, rtol=1e-13)


def test_generated_composite_source_slices_each_element():
    iso = LinearSpring() + PowerLawStiffness() + ViscousDamper()
    src = iso.kernel().__isocal_source__
    assert "theta[0:1]" in src and "theta[1:3]" in src and "theta[3:4]" in src


def test_isolator_pickles_for_process_pools():
    import pickle

    iso = _stateful_model()
    iso2 = pickle.loads(pickle.dumps(iso))
    th = iso.default_theta()
    z = np.linspace(-1e-5, 1e-5, iso.n_states)
    assert iso2.param_names == iso.param_names
    assert float(iso2.force(th, 1e-4, 0.01, z)) == float(iso.force(th, 1e-4, 0.01, z))


def test_check_theta_names_the_flat_parameter():
    from sim.effects import Maxwell

    iso = linear_model() + Maxwell() + Maxwell()
    th = iso.default_theta()
    th[iso.param_names.index("c_m_2")] = -1.0
    with pytest.raises(ParameterError) as exc:
        iso.check_theta(th)
    assert exc.value.name == "c_m_2"
    with pytest.raises(ParameterError) as exc:
        iso.theta_from({**iso.as_dict(iso.default_theta()), "k_m_2": -5.0})
    assert exc.value.name == "k_m_2"
    with pytest.raises(ParameterError) as exc:
        iso.force(np.zeros(3), 0.0, 0.0)
    assert exc.value.name == "theta"


def test_with_defaults_by_flat_name_survives_composition():
    from sim.effects import Maxwell

    iso = (linear_model() + Maxwell() + Maxwell()).with_defaults(k_d=63.5e3, c_m_2=5.0)
    th = iso.default_theta()
    assert th[0] == 63.5e3 and th[iso.param_names.index("c_m_2")] == 5.0
    assert th[iso.param_names.index("c_m")] == Maxwell().default_theta()[1]
    bigger = iso + PowerLawStiffness().with_defaults(alpha=2.5)
    assert bigger.default_theta()[0] == 63.5e3
    assert bigger.default_theta()[-2] == 2.5
    assert LinearSpring().default_theta()[0] == 81e3  # original untouched
    with pytest.raises(ParameterError) as exc:
        PowerLawStiffness().with_defaults(alpha=0.5)
    assert exc.value.name == "alpha"
    with pytest.raises(ParameterError) as exc:
        iso.with_defaults(k_x=1.0)
    assert exc.value.name == "k_x"
