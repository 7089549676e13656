"""ParameterSpace: order, fixed values, joint prior, transforms, errors."""

import math

import numpy as np
import pytest

from calib.space import ParameterSpace
from sim.effects.base import Param, Prior
from sim.errors import ParameterError

K = Param("k_d", "N/m", "dynamic stiffness", 8e4, (0.0, math.inf),
          Prior("log-uniform", (1e4, 1e6)))
C = Param("c", "N s/m", "viscous damping", 50.0, (0.0, math.inf), Prior("halfnormal", (100.0,)))
ETA = Param("eta", "1", "loss factor", 0.1, (0.0, 1.0), Prior("normal", (0.1, 0.5)))


def test_full_theta_follows_model_order_with_fixed_values():
    sp = ParameterSpace([K, (C, Prior("uniform", (0.0, 200.0)))], fixed={"m1": 2.5},
                        order=["m1", "c", "k_d"])
    theta = np.array([[1e5, 30.0], [2e5, 60.0]])
    full = sp.full_theta(theta)
    assert full.shape == (2, 3)
    assert np.array_equal(full[:, 0], [2.5, 2.5])
    assert np.array_equal(full[:, 1], theta[:, 1])
    assert np.array_equal(full[:, 2], theta[:, 0])
    d = sp.as_dict(theta[0])
    assert d == {"m1": 2.5, "c": 30.0, "k_d": 1e5}
    assert sp.units == ("N/m", "N s/m")


def test_log_prior_is_sum_of_marginals_and_user_prior_overrides_default():
    sp = ParameterSpace([K, (C, Prior("uniform", (0.0, 200.0)))])
    th = np.array([1e5, 30.0])
    expected = -math.log(1e5) - math.log(math.log(100.0)) - math.log(200.0)
    assert sp.log_prior(th) == pytest.approx(expected)
    assert sp.log_prior(np.array([[1e5, 250.0], [1e3, 30.0]])).tolist() == [-np.inf, -np.inf]


def test_param_bounds_truncate_the_prior():
    sp = ParameterSpace([ETA])  # normal(0.1, 0.5) truncated to the admissible [0, 1]
    assert np.array_equal(sp.bounds, [[0.0, 1.0]])
    x = sp.sample_prior(5000, rng=1)
    assert x.min() >= 0.0 and x.max() <= 1.0
    assert sp.log_prior(np.array([[-0.01]]))[0] == -np.inf
    # renormalised: density at the mean exceeds the untruncated one by 1 / mass
    from scipy.stats import norm
    mass = norm.cdf(1.0, 0.1, 0.5) - norm.cdf(0.0, 0.1, 0.5)
    assert sp.log_prior(np.array([[0.1]]))[0] == pytest.approx(norm.logpdf(0.1, 0.1, 0.5)
                                                               - math.log(mass))


def test_unconstrained_round_trip_and_range():
    sp = ParameterSpace([K, C, ETA, ("b", Prior("normal", (0.0, 1.0)))])
    th = sp.sample_prior(200, rng=3)
    z = sp.to_unconstrained(th)
    assert np.all(np.isfinite(z))
    assert np.allclose(sp.from_unconstrained(z), th, rtol=1e-10)
    wild = sp.from_unconstrained(np.random.default_rng(0).normal(0, 30, (100, 4)))
    assert np.all(np.isfinite(sp.log_prior(wild)))


def test_single_items_and_tuples_of_items():
    assert ParameterSpace(K).names == ("k_d",)
    assert ParameterSpace((C, Prior("uniform", (0.0, 1.0)))).priors[0].kind == "uniform"
    assert ParameterSpace((K, C)).names == ("k_d", "c")


def test_sample_prior_is_seeded():
    sp = ParameterSpace([K, C])
    assert np.array_equal(sp.sample_prior(10, 7), sp.sample_prior(10, 7))
    assert not np.array_equal(sp.sample_prior(10, 7), sp.sample_prior(10, 8))


def test_errors_name_the_parameter():
    with pytest.raises(ParameterError, match="k_d"):
        ParameterSpace([K, K])
    with pytest.raises(ParameterError, match="c"):
        ParameterSpace([K, C], fixed={"c": 1.0})
    with pytest.raises(ParameterError, match="m1"):
        ParameterSpace([K], order=["k_d", "m1"])
    with pytest.raises(ParameterError, match="m2"):
        ParameterSpace([K], fixed={"m2": 1.0}, order=["k_d"])
    with pytest.raises(ParameterError, match="m1"):
        ParameterSpace([K], fixed={"m1": float("nan")})
    sp = ParameterSpace([K, C])
    with pytest.raises(ParameterError, match=r"\(\.\.\., 2\)"):
        sp.log_prior(np.zeros((3, 3)))


def test_one_pass_log_prior_equals_the_sum_of_the_priors():
    """The vectorised log_prior equals the sum of each Distribution.logpdf (every kind,
    truncation to bounds, an open bound, NaN and values outside the support)."""
    sp = ParameterSpace([K, C, ETA, ("u", Prior("uniform", (-1.0, 2.0))),
                         ("t", Prior("truncnormal", (1.0, 2.0, 0.0, 3.0))),
                         Param("alpha", "1", "exponent", 2.0, (1.0, math.inf),
                               Prior("uniform", (1.0, 3.0)), (True, False))])
    rng = np.random.default_rng(0)
    x = sp.sample_prior(4000, rng) * (1 + 0.3 * rng.standard_normal((4000, sp.n_free)))
    x[::7, 0] = np.nan
    x[::11, 2] = 1.0  # eta's upper bound, closed
    x[::13, 5] = 1.0  # alpha's lower bound, open: -inf
    x[::17, 1] = np.inf
    ref = sum(p.logpdf(x[:, j]) for j, p in enumerate(sp.priors))
    got = sp.log_prior(x)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref)) and not np.isnan(got).any()
    fin = np.isfinite(ref)
    assert 0.2 < fin.mean() < 0.9
    assert np.allclose(got[fin], ref[fin], rtol=1e-14, atol=0)
    assert np.all(got[13::13 * 17] == -np.inf)
    assert sp.log_prior(x[1]).shape == ()
