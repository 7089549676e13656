"""Bouc-Wen: positive loop area, saturation, elastic-perfectly-plastic limit, constraints."""

from __future__ import annotations

import numpy as np
import pytest
from test_effects_elements import F_HZ, X_AMP, integrate_harmonic

from sim.effects import THETA_CONSTRAINT, BoucWen
from sim.errors import ParameterError


def _loop(theta, n_cycles=3, x_amp=X_AMP):
    period = 1.0 / F_HZ
    ts = np.linspace((n_cycles - 1) * period, n_cycles * period, 401)
    z, w = integrate_harmonic(BoucWen(), theta, ts, x_amp=x_amp, rtol=1e-10)
    return ts, z[:, 0], w[-1] - w[0]


def test_loop_area_positive_and_force_saturates():
    rng = np.random.default_rng(2)
    e = BoucWen()
    for _ in range(4):
        n = rng.uniform(1.0, 3.0)
        z_max = rng.uniform(5e-5, 3e-4)
        r = rng.uniform(-0.9, 1.0)  # gamma_bw / beta, admissible range (-1, 1]
        beta = 1.0 / (z_max**n * (1.0 + r))  # so that beta + gamma_bw = z_max^-n
        th = np.array([4e4, beta, r * beta, n])
        assert e.validate_theta(th) == 0
        _, z, w = _loop(th)
        assert w > 0
        assert BoucWen.z_max(th[1], th[2], n) == pytest.approx(z_max, rel=1e-12)
        assert np.all(np.abs(z) <= z_max * (1 + 1e-6))


@pytest.mark.parametrize("x_amp", [3 * 5e-5, 10 * 5e-5])
def test_large_n_tends_to_elastic_perfectly_plastic(x_amp):
    k, z_y = 4e4, 5e-5
    f_y = k * z_y
    w_epp = 4 * f_y * (x_amp - z_y)  # EPP loop area at amplitude X > z_y
    errs = []
    for n in (2.0, 8.0, 32.0):
        b = 0.5 / z_y**n
        _, z, w = _loop(np.array([k, b, b, n]), x_amp=x_amp)
        errs.append(abs(w - w_epp) / w_epp)
        assert np.max(np.abs(k * z)) <= f_y * (1 + 1e-6)
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.03


def test_small_amplitude_is_nearly_elastic():
    """X << z_max: z ~ dx (unit post-reversal slope), little dissipation."""
    th = np.array([4e4, 1e4, 1e4, 1.0])  # z_max = 50 um
    x_amp = 1e-6
    ts, z, w = _loop(th, x_amp=x_amp)
    x = x_amp * np.sin(2 * np.pi * F_HZ * ts)
    np.testing.assert_allclose(z, x, atol=0.02 * x_amp)
    assert 0 < w < 0.01 * 4 * 4e4 * x_amp**2


def test_constraint_is_a_status_and_a_named_error():
    e = BoucWen()
    bad = np.array([[4e4, 1e4, 2e4, 1.0], [4e4, 1e4, -1e4, 1.0], [4e4, 1e4, 0.0, 1.0]])
    st = e.validate_theta(bad)
    assert st.tolist() == [THETA_CONSTRAINT, THETA_CONSTRAINT, 0]
    with pytest.raises(ParameterError) as exc:
        e.check_theta(bad[0])
    assert exc.value.name == "gamma_bw"
    with pytest.raises(ParameterError) as exc:
        e.check_theta(np.array([4e4, 1e4, 0.0, 0.5]))
    assert exc.value.name == "n"
