"""Priors: analytic densities, normalisation, inverse CDF, sampling, errors."""

import math

import numpy as np
import pytest
from scipy import integrate, stats

from calib.priors import make_prior
from sim.effects.base import Prior
from sim.errors import ParameterError

CASES = [
    (Prior("uniform", (2.0, 5.0)), None),
    (Prior("log-uniform", (1e3, 1e6)), None),
    (Prior("normal", (1.0, 2.0)), None),
    (Prior("truncnormal", (1.0, 2.0, 0.0, 3.0)), None),
    (Prior("halfnormal", (0.5,)), None),
    (Prior("normal", (1.0, 2.0)), (0.0, math.inf)),  # truncated to Param bounds
    (Prior("log-uniform", (1e3, 1e6)), (1e4, 1e7)),
]


@pytest.mark.parametrize("prior,bounds", CASES)
def test_density_integrates_to_one(prior, bounds):
    d = make_prior("k_d", prior, bounds)
    lo, hi = d.support
    if prior.kind == "log-uniform":  # integrate in log x for accuracy over decades
        val, _ = integrate.quad(lambda s: np.exp(d.logpdf(np.exp(s)) + s), math.log(lo),
                                math.log(hi))
    else:
        val, _ = integrate.quad(lambda x: np.exp(d.logpdf(x)), lo, hi)
    assert val == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("prior,bounds", CASES)
def test_ppf_inverts_cdf_and_samples_follow_cdf(prior, bounds):
    d = make_prior("k_d", prior, bounds)
    u = np.linspace(0.01, 0.99, 41)
    assert np.allclose(d.cdf(d.ppf(u)), u, atol=1e-9)
    x = d.sample(4000, rng=42)
    assert np.all((x >= d.support[0]) & (x <= d.support[1]))
    assert stats.kstest(x, d.cdf).pvalue > 1e-3


def test_analytic_values():
    assert make_prior("a", Prior("uniform", (2, 5))).logpdf(3.0) == pytest.approx(-math.log(3))
    lu = make_prior("k", Prior("log-uniform", (10.0, 1000.0)))
    x = np.array([20.0, 200.0])
    assert np.allclose(lu.logpdf(x), -np.log(x) - math.log(math.log(100.0)))
    hn = make_prior("sigma", Prior("halfnormal", (2.0,)))
    assert hn.logpdf(1.0) == pytest.approx(math.log(2 / (2.0 * math.sqrt(2 * math.pi)))
                                           - 1.0 / 8.0)
    # normal(0, s) truncated to [0, inf) is the half-normal of scale s
    tn = make_prior("sigma", Prior("normal", (0.0, 2.0)), (0.0, math.inf))
    assert np.allclose(tn.logpdf([0.3, 1.0, 4.0]), hn.logpdf([0.3, 1.0, 4.0]))
    # truncated normal: mass renormalised by Phi(b) - Phi(a)
    t = make_prior("x", Prior("truncnormal", (0.0, 1.0, -1.0, 1.0)))
    z = math.erf(1 / math.sqrt(2))
    assert t.logpdf(0.0) == pytest.approx(-0.5 * math.log(2 * math.pi) - math.log(z))


@pytest.mark.parametrize("prior,bounds", CASES)
def test_outside_support_and_nan_give_minus_inf_never_nan(prior, bounds):
    d = make_prior("c", prior, bounds)
    lo, hi = d.support
    probe = np.array([lo - 1.0, hi + 1.0, np.nan, -np.inf, np.inf])
    out = d.logpdf(probe)
    assert not np.any(np.isnan(out))
    finite_probe = [p for p in probe if np.isfinite(p) and lo <= p <= hi]
    assert np.all(out[~np.isin(probe, finite_probe)] == -np.inf)


@pytest.mark.parametrize("prior,match", [
    (Prior("uniform", (5.0, 2.0)), "hi > lo"),
    (Prior("log-uniform", (0.0, 2.0)), "0 < lo"),
    (Prior("normal", (0.0, 0.0)), "sd > 0"),
    (Prior("normal", (0.0, -1.0)), "sd > 0"),
    (Prior("truncnormal", (0.0, 1.0, 2.0, 1.0)), "hi > lo"),
    (Prior("halfnormal", (-1.0,)), "sd > 0"),
    (Prior("uniform", (0.0, float("nan"))), "NaN"),
    (Prior("halfnormal", (1.0, 2.0)), "1 arguments"),
    (Prior("gamma", (1.0, 2.0)), "one of"),
    (Prior("normal", (float("inf"), 1.0)), "finite mean"),
])
def test_bad_arguments_name_the_parameter(prior, match):
    with pytest.raises(ParameterError, match=match) as err:
        make_prior("k_d", prior)
    assert "k_d" in str(err.value)


def test_prior_without_mass_in_bounds_is_an_error():
    with pytest.raises(ParameterError, match="eta"):
        make_prior("eta", Prior("uniform", (0.0, 1.0)), (2.0, 3.0))
    with pytest.raises(ParameterError, match="mass"):
        make_prior("eta", Prior("normal", (0.0, 1e-3)), (1.0, 2.0))


def test_accepted_spellings():
    a = make_prior("k", Prior("loguniform", (1.0, 10.0)))
    b = make_prior("k", Prior("Log-Uniform", (1.0, 10.0)))
    assert a.kind == b.kind == "log-uniform" and a.logpdf(2.0) == b.logpdf(2.0)
    assert make_prior("s", Prior("half-normal", (1.0,))).support == (0.0, math.inf)


def test_not_a_prior_and_strict_bounds():
    with pytest.raises(ParameterError, match="alpha"):
        make_prior("alpha", ("uniform", (1, 2)))
    # alpha > 1 strictly (Param.strict): the bound itself has zero density, never drawn
    d = make_prior("alpha", Prior("uniform", (0.0, 3.0)), (1.0, math.inf), (True, False))
    assert d.logpdf(1.0) == -np.inf
    assert d.logpdf(1.5) == pytest.approx(-math.log(2.0))
    assert d.ppf(0.0) > 1.0
