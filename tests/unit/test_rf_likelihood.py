"""Restoring-force likelihood (calib.likelihood.restoring_force).

Synthetic data from the virtual rig (independent of the likelihood: exponential
integrator of the rig, anti-alias/decimation, white sensor noise of declared r.m.s.);
the tests check the *statistics* the noise model predicts (|z|^2 ~ Exp(1) per bin, block
sums ~ Gamma(n_b, 1)) and the invalid-set / bad-input answers.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
from pathlib import Path

import numpy as np
import pytest
from _virtual import make_dataset
from scipy import stats

from calib.likelihood.restoring_force import RestoringForceLikelihood
from sim.effects import BoucWen, LinearSpring, PolynomialStiffness, ViscousDamper
from sim.errors import DatasetFormatError, ParameterError
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

PLANS = Path(__file__).resolve().parents[2] / "studies" / "plans"
TRUE = np.array([81.0e3, 20.0])  # k_d N/m, c N s/m of hidden_none.toml


@pytest.fixture(scope="module")
def linear_data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("rf"))


@pytest.fixture(scope="module")
def linear_lik(linear_data):
    ds, _ = linear_data
    return RestoringForceLikelihood.from_dataset(ds, LinearSpring() + ViscousDamper())


def test_standardised_residuals_at_truth_are_unit_complex_gaussian(linear_lik):
    z = linear_lik.residuals(TRUE[None])
    all2 = np.concatenate([np.abs(v[0]) ** 2 for v in z.values()])
    n = all2.size
    assert n > 1500
    # E|z|^2 = 1, sd of the mean 1/sqrt(n) for Exp(1) variables
    assert abs(all2.mean() - 1.0) < 4.0 / np.sqrt(n)
    for v in z.values():
        a = np.abs(v[0]) ** 2
        assert abs(a.mean() - 1.0) < 4.5 / np.sqrt(a.size)
        # circular: real and imaginary parts equally loaded, uncorrelated
        re, im = v[0].real, v[0].imag
        assert abs(np.mean(re**2) - np.mean(im**2)) < 5.0 / np.sqrt(a.size)
        assert abs(np.mean(re * im)) < 3.0 / np.sqrt(a.size)
    # |z|^2 ~ Exp(1) per bin (KS on the pooled bins)
    assert stats.kstest(all2, "expon").pvalue > 1e-3


def test_block_terms_follow_gamma_of_the_block_size(linear_lik):
    t = TRUE[None]
    ll = linear_lik.split_pointwise(linear_lik.log_likelihood_pointwise(t))
    z = linear_lik.residuals(t)
    var = linear_lik.noise_variance(t)
    pit = []
    for name in linear_lik.obs_names:
        f, blk = linear_lik.bins(name)
        S = var[name][0]
        T = -ll[name][0] - np.bincount(blk, np.log(np.pi * S))   # = sum_b |z|^2
        n_b = np.bincount(blk).astype(float)
        assert np.allclose(T, np.bincount(blk, np.abs(z[name][0]) ** 2), rtol=1e-9)
        pit.append(stats.gamma.cdf(T, n_b))
    pit = np.concatenate(pit)
    assert pit.size > 60
    assert stats.kstest(pit, "uniform").pvalue > 1e-3


def test_wrong_stiffness_is_seen_and_noise_scale_enters_as_predicted(linear_data):
    ds, _ = linear_data
    iso = LinearSpring() + ViscousDamper()
    lik = RestoringForceLikelihood.from_dataset(ds, iso)
    ll0 = lik.log_likelihood(TRUE[None])[0]
    ll1 = lik.log_likelihood((TRUE * [1.01, 1.0])[None])[0]
    assert ll0 - ll1 > 100.0  # 1 % in k_d at > 60 dB SNR
    # doubling the declared accelerometer noise (the dominant one) divides |z|^2 by ~4
    lik2 = RestoringForceLikelihood.from_dataset(ds, iso, noise_rms={"a1": 0.1})
    a = np.concatenate([np.abs(v[0]) ** 2 for v in lik2.residuals(TRUE[None]).values()])
    assert abs(a.mean() - 0.25) < 0.25 * 5.0 / np.sqrt(a.size)


def test_observables_shapes_and_coordinates(linear_lik):
    lik = linear_lik
    obs = lik.observed()
    assert set(obs) == set(lik.obs_names)
    pred = lik.predict(np.stack([TRUE, TRUE * 1.001]), rng=1)
    cs = lik.coords()
    for n in lik.obs_names:
        (d,) = lik.obs_dims()[n]
        assert pred[n].shape == (2,) + obs[n].shape == (2, cs[d].size)
        # a replicated force spectrum scatters around the measured one
        rel = pred[n][0] / obs[n]
        assert 0.5 < np.median(rel) < 2.0
    assert lik.n_obs == sum(v.size for v in obs.values())
    assert lik.n_obs <= 1000


def test_invalid_sets_give_minus_inf_rows_never_nan(linear_data, linear_lik):
    t = np.array([TRUE, [-81.0e3, 20.0], [np.nan, 20.0], TRUE * 1.0001])
    ll = linear_lik.log_likelihood_pointwise(t)
    assert not np.any(np.isnan(ll))
    assert np.all(np.isfinite(ll[[0, 3]]))
    assert np.all(ll[[1, 2]] == -np.inf)
    ds, _ = linear_data
    # asymmetric stiffness with a negative static tangent inside the motion: MULTIVALUED
    iso = LinearSpring() + ViscousDamper() + PolynomialStiffness()
    lik = RestoringForceLikelihood.from_dataset(ds, iso, runs=[2])
    th = np.array([[81.0e3, 20.0, 0.0, 0.0], [81.0e3, 20.0, -5.0e10, 0.0]])
    ll = lik.log_likelihood_pointwise(th)
    assert np.all(np.isfinite(ll[0])) and np.all(ll[1] == -np.inf)
    # hysteresis: violated constraint (gamma_bw > beta) and a stiff, unstable state step
    iso = LinearSpring() + ViscousDamper() + BoucWen()
    lik = RestoringForceLikelihood.from_dataset(ds, iso, runs=[2])
    th = np.array([[81.0e3, 20.0, 4.0e3, 2.0e4, 1.0e4, 1.0],
                   [81.0e3, 20.0, 4.0e3, 2.0e4, 3.0e4, 1.0],
                   [81.0e3, 20.0, 4.0e3, 1.0e12, 0.0, 1.0]])
    ll = lik.log_likelihood_pointwise(th)
    assert not np.any(np.isnan(ll))
    assert np.all(np.isfinite(ll[0])) and np.all(ll[1:] == -np.inf)


def test_bad_input_errors_name_what_is_wrong(linear_data):
    ds, _ = linear_data
    iso = LinearSpring() + ViscousDamper()
    mdof = types.SimpleNamespace(rig=types.SimpleNamespace(kind="mdof"), sensors=(),
                                 runs=())
    with pytest.raises(ParameterError, match="spectral"):
        RestoringForceLikelihood.from_dataset(mdof, iso)
    keep = tuple(s for s in ds.sensors if s.quantity != "acceleration")
    no_acc = dataclasses.replace(ds, sensors=keep, runs=tuple(
        dataclasses.replace(r, data={s.name: r.data[s.name] for s in keep}, sensors=keep)
        for r in ds.runs))
    with pytest.raises(DatasetFormatError, match="acceleration"):
        RestoringForceLikelihood.from_dataset(no_acc, iso)
    undeclared = dataclasses.replace(ds, sensors=tuple(
        dataclasses.replace(s, noise_rms=None) if s.name == "a1" else s
        for s in ds.sensors))
    with pytest.raises(DatasetFormatError, match=r"sensors\[a1\]\.noise_rms"):
        RestoringForceLikelihood.from_dataset(undeclared, iso)
    # a supplied value replaces the missing declaration
    lik = RestoringForceLikelihood.from_dataset(undeclared, iso, noise_rms={"a1": 0.05})
    assert np.all(np.isfinite(lik.log_likelihood(TRUE[None])))
    with pytest.raises(ParameterError, match="noise_rms"):
        RestoringForceLikelihood.from_dataset(ds, iso, noise_rms={"acc": 0.05})
    with pytest.raises(ParameterError, match="theta_full"):
        RestoringForceLikelihood.from_dataset(ds, iso).log_likelihood(np.ones((2, 3)))


def test_component_test_noise_calibration_with_measured_low_band(tmp_path):
    """Component plan (Eq. 8 + Maxwell, displacement imposed at the base sensor)."""
    doc = tomllib.loads((PLANS / "component-isolator-1.toml").read_text())
    doc["runs"][0]["levels"] = [3e-4]  # one 2-s, 10-Hz sine run
    doc["runs"][1]["duration_s"] = 6.0
    plan = Plan.from_dict(doc)
    ds, _ = simulate_plan(plan, tmp_path / "comp")
    lik = RestoringForceLikelihood.from_dataset(ds, plan.isolator)
    # default band: the mean removed only, ends of two drive periods -- the short sine
    # record is kept, and at the truth both runs' residuals are at the noise level
    assert len(lik.runs) == 2 and lik.skipped == {}
    for z in lik.residuals(plan.theta[None]).values():
        a = np.abs(z[0]) ** 2
        assert abs(a.mean() - 1.0) < 4.0 / np.sqrt(a.size)
    # a band from 2 Hz (random run): the law still feels the motion below it -- evaluated
    # along the whole measured displacement it fits; along the band-limited one it misfits
    band = (2.0, 0.8 * ds.runs[1].sample_rate_hz / 2.0)
    lik1 = RestoringForceLikelihood.from_dataset(ds, plan.isolator, runs=[1], band_hz=band)
    (z1,) = lik1.residuals(plan.theta[None]).values()
    a = np.abs(z1[0]) ** 2
    assert abs(a.mean() - 1.0) < 4.0 / np.sqrt(a.size)
    lik0 = RestoringForceLikelihood.from_dataset(ds, plan.isolator, runs=[1], band_hz=band,
                                                 quasi_static=0)
    (z0,) = lik0.residuals(plan.theta[None]).values()
    assert np.mean(np.abs(z0[0]) ** 2) > 3.0


def test_maxwell_frequency_domain_force_equals_integrated_states(linear_data):
    """The linear-state path (W K(w) DX, steady state) against RK4 integration of the
    Maxwell state along the measured motion: the same log-likelihood to 1e-4 of its
    misfit, the same ranking of parameter sets to 1e-3."""
    from sim.effects import Maxwell

    ds, _ = linear_data
    iso = LinearSpring() + ViscousDamper() + Maxwell()
    th = np.array([[81.0e3, 20.0, 300.0, 1.5], [81.0e3, 19.0, 1.0e3, 5.0],
                   [81.0e3, 20.0, 0.0, 1.0]])  # k_m = 0: the nested linear model
    spec = RestoringForceLikelihood.from_dataset(ds, iso, runs=[1])
    rk4 = RestoringForceLikelihood.from_dataset(ds, iso, runs=[1])
    rk4._linear = False  # force the time-integration path
    a, b = spec.log_likelihood(th), rk4.log_likelihood(th)
    lin = RestoringForceLikelihood.from_dataset(ds, LinearSpring() + ViscousDamper(),
                                                runs=[1])
    ll0 = lin.log_likelihood(TRUE[None])[0]
    assert np.all(np.isfinite(a)) and abs(a[2] - ll0) < 1e-6 * abs(ll0)
    assert np.all(np.abs(a - b) < 1e-4 * np.abs(a - ll0) + 1.0), (a, b, ll0)
    assert abs((a[0] - a[1]) - (b[0] - b[1])) < 1e-3 * abs(a[0] - a[1]), (a, b)


def test_log_posterior_of_a_model_spec_uses_the_likelihood(linear_lik):
    """The calibration machinery: spec space + LogPosterior, pointwise blobs per block."""
    from calib.models import builtin_spec
    from calib.posterior import LogPosterior

    spec = builtin_spec("linear", model_error=False, gamma_ref_m=None)
    lp = LogPosterior(spec.space(()), linear_lik)
    val, blobs = lp(np.array([TRUE, TRUE * [1.0, 1.05], [-1.0, 20.0]]))
    assert np.isfinite(val[0]) and val[0] > val[1] and val[2] == -np.inf
    assert blobs["loglik"].shape == (3, linear_lik.n_obs)
    assert np.allclose(blobs["loglik"][0].sum(), linear_lik.log_likelihood(TRUE[None])[0])


def test_quasi_static_completion_converges_at_a_polynomial_stiffness_truth(tmp_path):
    """hidden_polynomial_stiffness (k2 = -4e7 N/m^2), its 2-N run: the Newton completion
    of the motion below the band reaches its tolerance in a few steps, and the run's
    log-likelihood at truth is then that of the tightly converged completion (before:
    +44 / +78 / +97 at 3 / 5 / 8 fixed-point iterations, not converged); the residuals
    at truth are unit complex Gaussian, without the completion they are not."""
    doc = tomllib.loads((PLANS / "hidden_polynomial_stiffness.toml").read_text())
    doc["runs"][0]["levels"] = [2.0]
    plan = Plan.from_dict(doc)
    ds, _ = simulate_plan(plan, tmp_path / "poly")
    th = plan.theta[None]
    lik = RestoringForceLikelihood.from_dataset(ds, plan.isolator)
    ll = lik.log_likelihood(th)[0]
    assert 1 <= lik.quasi_static_iterations <= 6
    tight = RestoringForceLikelihood.from_dataset(ds, plan.isolator, quasi_static=40,
                                                  quasi_static_tol=1e-4)
    ll_tight = tight.log_likelihood(th)[0]
    assert tight.quasi_static_iterations < 40  # converged, not capped
    assert abs(ll - ll_tight) < 0.05
    loose = RestoringForceLikelihood.from_dataset(ds, plan.isolator, quasi_static_tol=1.0)
    assert abs(loose.log_likelihood(th)[0] - ll_tight) < 0.5
    (z,) = lik.residuals(th).values()
    a = np.abs(z[0]) ** 2
    assert abs(a.mean() - 1.0) < 3.0 / np.sqrt(a.size)
    (z0,) = RestoringForceLikelihood.from_dataset(ds, plan.isolator, quasi_static=0) \
        .residuals(th).values()
    assert np.mean(np.abs(z0[0]) ** 2) > 3.0
    with pytest.raises(ParameterError, match="quasi_static_tol"):
        RestoringForceLikelihood.from_dataset(ds, plan.isolator, quasi_static_tol=0.0)
