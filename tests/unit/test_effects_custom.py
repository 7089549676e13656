"""CustomElement: a user's callable as an element, compiled when numba can."""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import CompiledFallbackWarning, CustomElement, Param, Prior, paper_model
from sim.errors import ParameterError

_LOOKUP = {"scale": 2.0}


def _cubic(dx, dv, k3):
    return -k3 * dx**3


def _not_numba(dx, dv, k):
    return k * dx * _LOOKUP["scale"] + 0.1 * np.tanh(dv)


def test_numpy_and_compiled_paths_agree_with_the_callable():
    e = CustomElement(_cubic, params=[("k3", "N/m^3", 1e9)])
    th = np.array([2e9])
    x = np.linspace(-1e-3, 1e-3, 11)
    np.testing.assert_allclose(e.force(th, x, 0.0), -2e9 * x**3)
    kx, kv = e.tangent(th, x, 0.0)
    np.testing.assert_allclose(kx, -6e9 * x**2, rtol=1e-6, atol=1e-3)
    k, t = e.kernel(), e.tangent_kernel()
    assert e.compiled_mode == "nopython"
    z = np.zeros(0)
    for xi in x:
        assert k(th, xi, 0.0, z, z) == pytest.approx(-2e9 * xi**3, rel=1e-14, abs=1e-18)
        assert t(th, xi, 0.0, z)[0] == pytest.approx(-6e9 * xi**2, rel=1e-6, abs=1e-3)


def test_fallback_warns_and_stays_correct():
    e = CustomElement(_not_numba, params=["k"], name="odd")
    with pytest.warns(CompiledFallbackWarning, match="odd"):
        k = e.kernel()
    assert e.compiled_mode == "object"
    th = np.array([3.0])
    z = np.zeros(0)
    assert k(th, 1e-3, 0.5, z, z) == pytest.approx(6e-3 + 0.1 * np.tanh(0.5), rel=1e-14)


def test_custom_element_in_a_compiled_composite():
    e = CustomElement(_cubic, params=[Param("k3", "N/m^3", "cubic", 1e9, (-1e12, 1e12),
                                            Prior("uniform", (-1e12, 1e12)))])
    iso = paper_model() + e
    th = iso.default_theta()
    z = np.zeros(0)
    x, v = 4e-4, 0.02
    assert iso.kernel()(th, x, v, z, z) == pytest.approx(float(iso.force(th, x, v)),
                                                         rel=1e-13)
    assert float(iso.force(th, x, v)) == pytest.approx(
        81e3 * x + th[1] * v - th[3] * x * abs(x) - 1e9 * x**3, rel=1e-13)


def test_custom_declaration_errors():
    with pytest.raises(ParameterError) as exc:
        CustomElement(3.0, params=["k"])
    assert exc.value.name == "force"
    with pytest.raises(ParameterError) as exc:
        CustomElement(_cubic, params=["k", "k"])
    assert exc.value.name == "params"
    e = CustomElement(_cubic, params=[("k3", "N/m^3", 1e9, (0.0, 1e12))])
    with pytest.raises(ParameterError) as exc:
        e.check_theta(np.array([-1.0]))
    assert exc.value.name == "k3"
