"""InferenceData layout, netCDF round trip and consistency with the likelihood."""

import json
import math

import numpy as np
import pytest

from calib.diagnostics import check, import_arviz, rhat_ensembles
from calib.likelihood import GaussianLinearLikelihood
from calib.posterior import LogPosterior
from calib.results import ALL_OBS, ensemble_rhat, load, save, to_inference_data
from calib.sampling import sample
from calib.space import ParameterSpace
from sim.effects.base import Param, Prior
from sim.errors import DatasetFormatError

SIG = 0.25


@pytest.fixture(scope="module")
def run():
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 2.0, 25)
    X = np.c_[np.ones_like(t), t]
    y = X @ np.array([0.5, -1.5]) + SIG * rng.standard_normal(t.size)
    lik = GaussianLinearLikelihood(X, y, SIG, coef_names=("k_d", "c"), x=t)
    sp = ParameterSpace([
        Param("k_d", "N/m", "offset", 0.0, (-math.inf, math.inf), Prior("normal", (0, 5))),
        Param("c", "N s/m", "slope", 0.0, (-math.inf, math.inf), Prior("normal", (0, 5)))])
    res = sample(LogPosterior(sp, lik), n_walkers=12, n_ensembles=3, n_steps=600, burn=100,
                 seed=9)
    return res, lik, sp


def test_groups_dims_and_values(run):
    res, lik, sp = run
    idata = to_inference_data(res, lik, sp, thin=5, keep_all=True)
    assert set(idata.groups()) == {"posterior", "sample_stats", "log_likelihood",
                                   "posterior_predictive", "observed_data", "constant_data"}
    post = idata.posterior
    assert post.sizes["chain"] == 3 * 12 and post.sizes["draw"] == 100
    assert post["k_d"].attrs["units"] == "N/m" and post["c"].attrs["units"] == "N s/m"
    # chain = ensemble * n_walkers + walker, draws = emcee's get_chain(discard, thin)
    chain = res.get_chain(thin=5)
    assert np.array_equal(post["c"].values[2 * 12 + 7], chain[2, :, 7, 1])
    assert np.array_equal(post["ensemble"].values, np.repeat(np.arange(3), 12))
    # pointwise log-likelihood equals the likelihood re-evaluated at the posterior draws
    theta = np.stack([post["k_d"].values.ravel(), post["c"].values.ravel()], axis=1)
    ll = lik.log_likelihood_pointwise(theta).reshape(36, 100, 25)
    assert idata.log_likelihood["y"].dims == ("chain", "draw", "obs")
    assert np.allclose(idata.log_likelihood["y"].values, ll, rtol=1e-12)
    assert np.array_equal(idata.observed_data["y"].values, lik.y)
    assert np.array_equal(idata.observed_data["obs"].values, lik.x)
    assert np.array_equal(idata.constant_data["X"].values, lik.X)
    lp = idata.sample_stats["lp"].values
    assert np.allclose(lp, ll.sum(-1) + sp.log_prior(theta).reshape(36, 100))
    # the "accepted" flag agrees with the acceptance fraction of the run
    acc = idata.sample_stats["accepted"].values.mean()
    assert acc == pytest.approx(res.acceptance_fraction.mean(), abs=0.05)


def test_posterior_predictive_has_the_noise_and_the_fit(run):
    res, lik, sp = run
    idata = to_inference_data(res, lik, sp, thin=5, max_predictive=720, seed=1)
    pp = idata.posterior_predictive["y"]
    assert pp.dims == ("chain", "draw", "obs") and pp.sizes["chain"] * pp.sizes["draw"] <= 720
    # replicate residuals about the posterior-mean line have the noise sd (plus a small
    # parameter-uncertainty term)
    b = np.array([idata.posterior["k_d"].mean(), idata.posterior["c"].mean()])
    resid = pp.values - lik.X @ b
    assert resid.std() == pytest.approx(SIG, rel=0.1)
    assert np.all(np.isin(pp["draw"].values, idata.posterior["draw"].values))


def test_netcdf_round_trip(run, tmp_path):
    res, lik, sp = run
    idata = to_inference_data(res, lik, sp, thin=5)
    path = tmp_path / "post.nc"
    save(idata, path)
    back = load(path)
    assert set(back.groups()) == set(idata.groups())
    for g in idata.groups():
        a, b = idata[g], back[g]
        assert set(a.data_vars) == set(b.data_vars)
        for v in a.data_vars:
            assert a[v].dims == b[v].dims
            assert np.array_equal(a[v].values, b[v].values)
        for c in a.coords:
            assert np.array_equal(a[c].values, b[c].values)
    assert back.posterior.attrs["burn"] == 100
    assert json.loads(back.posterior.attrs["space"])["free"][1]["unit"] == "N s/m"
    assert back.posterior["c"].attrs["units"] == "N s/m"
    # R-hat across ensembles from the file == from the run
    r = ensemble_rhat(back)
    assert r["c"] == pytest.approx(rhat_ensembles(res.get_chain(thin=5))[1], rel=1e-12)
    with pytest.raises(DatasetFormatError, match="missing.nc"):
        load(tmp_path / "missing.nc")


def test_loo_from_pointwise_log_likelihood(run):
    """PSIS-LOO works on the stored pointwise terms; for a well-specified 2-parameter
    linear model the effective number of parameters p_loo is close to 2."""
    res, lik, sp = run
    az = import_arviz()
    loo = az.loo(to_inference_data(res, lik, sp, thin=5))
    assert 1.0 < loo.p_loo < 3.5
    assert np.all(loo.pareto_k < 0.7)
    d = check(res, warn=False)
    assert np.all(d.rhat < 1.05)


def test_without_blobs_log_likelihood_is_recomputed(run):
    res, lik, sp = run
    res2 = sample(LogPosterior(sp, lik), n_walkers=12, n_ensembles=3, n_steps=600, burn=100,
                  seed=9, store_blobs=False)
    assert res2.get_loglik() is None
    assert np.array_equal(res2.get_chain(), res.get_chain())
    a = to_inference_data(res, lik, sp, thin=5, keep_all=True).log_likelihood["y"].values
    b = to_inference_data(res2, lik, sp, thin=5, keep_all=True).log_likelihood["y"].values
    assert np.allclose(a, b, rtol=1e-12)


def test_lean_default_one_float32_log_likelihood_loo_and_compare_as_is(run, tmp_path):
    """Default (lean): one float32 pointwise variable, the keep-all terms rounded;
    ``az.loo`` needs no var_name and gives the keep-all elpd; ``az.compare`` ranks the
    true 2-parameter model above an intercept-only one (the data have slope -1.5 over
    2 s, i.e. ~12 sd of noise across the record)."""
    res, lik, sp = run
    az = import_arviz()
    lean = to_inference_data(res, lik, sp, thin=5)
    full = to_inference_data(res, lik, sp, thin=5, keep_all=True)
    assert list(lean.log_likelihood.data_vars) == [ALL_OBS]
    v = lean.log_likelihood[ALL_OBS]
    assert v.dtype == np.float32 and lean.posterior_predictive["y"].dtype == np.float32
    assert np.array_equal(v.values, full.log_likelihood["y"].values.astype(np.float32))
    assert str(v.coords["all_obs_id"].values[3]) == f"y:{lik.x[3]:g}"
    a, b = az.loo(lean), az.loo(full, var_name=ALL_OBS)
    assert a.elpd_loo == pytest.approx(b.elpd_loo, abs=1e-3)
    save(lean, tmp_path / "lean.nc")
    back = load(tmp_path / "lean.nc")
    assert az.loo(back).elpd_loo == pytest.approx(a.elpd_loo, abs=1e-6)
    # an intercept-only model on the same data
    X1 = lik.X[:, :1]
    lik1 = GaussianLinearLikelihood(X1, lik.y, SIG, coef_names=("k_d",), x=lik.x)
    sp1 = ParameterSpace([Param("k_d", "N/m", "offset", 0.0, (-math.inf, math.inf),
                                Prior("normal", (0, 5)))])
    res1 = sample(LogPosterior(sp1, lik1), n_walkers=8, n_ensembles=2, n_steps=400,
                  burn=100, seed=2)
    one = to_inference_data(res1, lik1, sp1, thin=5)
    cmp = az.compare({"slope": lean, "intercept": one})
    assert list(cmp.index) == ["slope", "intercept"]
    assert cmp.loc["intercept", "elpd_diff"] > 4 * cmp.loc["intercept", "dse"]


def test_lean_file_keeps_to_its_budget_by_thinning_draws(run, tmp_path):
    res, lik, sp = run
    az = import_arviz()
    full = to_inference_data(res, lik, sp, thin=1, keep_all=True)
    n_ll = full.log_likelihood[ALL_OBS].size * 4  # bytes as float32
    budget = n_ll / 5.0
    lean = to_inference_data(res, lik, sp, thin=1, max_bytes=budget)
    ll = lean.log_likelihood[ALL_OBS]
    assert ll.nbytes <= 0.6 * budget + ll.nbytes / ll.sizes["draw"]
    step = int(lean.log_likelihood.attrs["draws_thinned_by"])
    assert step >= 5 - 1
    # the kept draws are the posterior's draws at the stored indices
    d = ll.coords["draw"].values
    assert np.array_equal(d, np.arange(0, full.posterior.sizes["draw"], step))
    assert np.array_equal(ll.values, full.log_likelihood["y"].values[:, d]
                          .astype(np.float32))
    assert lean.posterior.sizes["draw"] == full.posterior.sizes["draw"]
    assert 1.0 < az.loo(lean).p_loo < 3.5


def test_load_refuses_a_set_whose_manifest_does_not_match(run, tmp_path):
    from calib.outputs import OutputSet
    res, lik, sp = run
    with OutputSet(tmp_path, seed=9) as s:
        save(to_inference_data(res, lik, sp, thin=5), s.path("posterior.nc"))
        s.path("summary.json").write_text("{}")
    assert load(tmp_path / "posterior.nc").posterior.sizes["draw"] == 100
    (tmp_path / "summary.json").write_text('{"seed": 1}')  # another run's summary
    with pytest.raises(DatasetFormatError, match="summary.json.*sha256"):
        load(tmp_path / "posterior.nc")
    assert load(tmp_path / "posterior.nc", verify=False).posterior.sizes["draw"] == 100
    (tmp_path / "manifest.json").unlink()
    with pytest.raises(DatasetFormatError, match="no manifest"):
        load(tmp_path / "posterior.nc", verify=True)
