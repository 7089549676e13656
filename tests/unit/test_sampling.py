"""LogPosterior, MAP, initial balls, determinism and NaN handling of the sampler."""

import math
import pickle

import numpy as np
import pytest

from calib.diagnostics import IsocalSamplingWarning, check
from calib.likelihood import GaussianLinearLikelihood
from calib.posterior import LogPosterior
from calib.sampling import find_map, initial_ball, sample
from calib.space import ParameterSpace
from sim.effects.base import Param, Prior
from sim.errors import ParameterError

SIG = 0.3
PRIOR_SD = 10.0


def _line(seed=1, n=20):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    X = np.c_[np.ones_like(t), t]
    y = X @ np.array([1.0, 2.0]) + SIG * rng.standard_normal(n)
    return X, y


def _closed_form(X, y, sig, prior_sd):
    prec = X.T @ X / sig**2 + np.eye(X.shape[1]) / prior_sd**2
    cov = np.linalg.inv(prec)
    return cov @ (X.T @ y / sig**2), cov


def _space():
    return ParameterSpace([("b0", Prior("normal", (0.0, PRIOR_SD))),
                           ("b1", Prior("normal", (0.0, PRIOR_SD)))])


class NanAbove(GaussianLinearLikelihood):
    """The linear model, but the 'simulator' breaks down (NaN) for b0 > cut."""

    cut = 1.2

    def log_likelihood_pointwise(self, theta_full):
        out = super().log_likelihood_pointwise(theta_full)
        out[theta_full[:, 0] > self.cut, 3] = np.nan
        return out


def test_log_posterior_is_prior_plus_likelihood_and_picklable():
    X, y = _line()
    lik = GaussianLinearLikelihood(X, y, SIG)
    lp = LogPosterior(_space(), lik)
    th = np.array([[1.0, 2.0], [0.5, 1.0], [3.0, -1.0]])
    val, blobs = lp(th)
    r = (y[None] - th @ X.T) / SIG
    ll = -0.5 * r**2 - math.log(SIG) - 0.5 * math.log(2 * math.pi)
    prior = (-0.5 * (th / PRIOR_SD) ** 2 - math.log(PRIOR_SD) - 0.5 * math.log(2 * math.pi)
             ).sum(1)
    assert np.allclose(val, prior + ll.sum(1))
    assert blobs.dtype == lp.blobs_dtype and np.allclose(blobs["loglik"], ll)
    assert lp.counts.n_evals == 3
    lp2 = pickle.loads(pickle.dumps(lp))
    assert np.array_equal(lp2.evaluate(th)[0], val)


def test_log_posterior_checks_parameter_coverage():
    X, y = _line()
    lik = GaussianLinearLikelihood(X, y, "sigma")
    with pytest.raises(ParameterError, match="sigma"):
        LogPosterior(_space(), lik)
    sp = ParameterSpace([("sigma", Prior("halfnormal", (1.0,))), ("b1", Prior("normal", (0, 1)))],
                        fixed={"b0": 1.0})
    lp = LogPosterior(sp, lik)  # order differs from the model's: permuted internally
    v = lp.evaluate(np.array([[0.3, 2.0]]))[0]
    ref = GaussianLinearLikelihood(X, y, 0.3).log_likelihood(np.array([[1.0, 2.0]]))
    assert v[0] == pytest.approx(ref[0] + sp.log_prior(np.array([0.3, 2.0])))


def test_nan_region_becomes_minus_inf_and_is_counted():
    X, y = _line()
    lp = LogPosterior(_space(), NanAbove(X, y, SIG))
    val, blobs = lp(np.array([[1.0, 2.0], [1.5, 2.0], [2.0, 2.0]]))
    assert val[0] > -np.inf and np.all(val[1:] == -np.inf)
    assert not np.any(np.isnan(val)) and not np.any(np.isnan(blobs["loglik"]))
    assert lp.counts.n_nan == 2

    res = sample(lp, n_walkers=16, n_ensembles=2, n_steps=250, seed=4)
    chain = res.get_chain(discard=0)
    assert not np.any(np.isnan(chain))
    assert chain[..., 0].max() <= NanAbove.cut
    assert not np.any(np.isnan(res.get_log_prob(discard=0)))
    assert res.counts.n_nan > 0 and res.counts.n_nan < res.counts.n_evals
    with pytest.warns(IsocalSamplingWarning, match="NaN"):
        check(res)


def test_find_map_equals_closed_form_mode():
    X, y = _line()
    lp = LogPosterior(_space(), GaussianLinearLikelihood(X, y, SIG))
    mean, _ = _closed_form(X, y, SIG, PRIOR_SD)
    m = find_map(lp, rng=0, n_starts=4)
    assert np.allclose(m.theta, mean, rtol=1e-4, atol=1e-5)
    assert m.log_prob == pytest.approx(lp.evaluate(mean[None])[0][0], abs=1e-6)


def test_find_map_from_given_starts_reaches_the_mode_and_checks_them():
    # one explicit start (a cheaper likelihood's MAP in calibrate's time-domain path)
    # replaces the prior draws; a start outside the prior support is an error naming it
    X, y = _line()
    lp = LogPosterior(_space(), GaussianLinearLikelihood(X, y, SIG))
    mean, _ = _closed_form(X, y, SIG, PRIOR_SD)
    m = find_map(lp, starts=(mean + 0.5)[None])
    assert m.starts.shape == (1, mean.size)
    assert np.allclose(m.theta, mean, rtol=1e-4, atol=1e-5)
    with pytest.raises(ParameterError, match="starts"):
        find_map(lp, starts=np.zeros((1, mean.size + 1)))


def test_find_map_respects_bounds():
    """A noise scale whose likelihood would prefer sigma -> 0 is held inside (0, inf)."""
    X, y = _line()
    k = Param("sigma", "1", "noise", 0.3, (0.0, math.inf), Prior("halfnormal", (1.0,)))
    sp = ParameterSpace([("b0", Prior("normal", (0, 10))), ("b1", Prior("normal", (0, 10))),
                         k])
    lp = LogPosterior(sp, GaussianLinearLikelihood(X, y, "sigma"))
    m = find_map(lp, rng=1, n_starts=3)
    resid = y - X @ m.theta[:2]
    # MAP of sigma with a half-normal prior: d/ds [-n log s - S/(2 s^2) - s^2/2] = 0
    n, S = y.size, float(resid @ resid)
    s = m.theta[2]
    assert -n / s + S / s**3 - s == pytest.approx(0.0, abs=1e-3 * n / s)


def test_initial_ball_stays_inside_support():
    eta = Param("eta", "1", "loss factor", 0.1, (0.0, 1.0), Prior("uniform", (0.0, 1.0)))
    sp = ParameterSpace([eta, ("b", Prior("normal", (0.0, 1.0)))])
    ball = initial_ball([1e-3, 0.0], [0.01, 0.01], 200, rng=2, space=sp)
    assert ball.shape == (200, 2)
    assert np.all(np.isfinite(sp.log_prior(ball)))
    assert np.std(ball[:, 1]) == pytest.approx(0.01, rel=0.2)


def test_same_seed_same_chain_different_seed_different_chain():
    X, y = _line()
    lp = LogPosterior(_space(), GaussianLinearLikelihood(X, y, SIG))
    kw = dict(n_walkers=8, n_ensembles=2, n_steps=50)
    a = sample(lp, seed=11, **kw).get_chain(discard=0)
    b = sample(lp, seed=11, **kw).get_chain(discard=0)
    c = sample(lp, seed=12, **kw).get_chain(discard=0)
    g1 = sample(lp, seed=np.random.default_rng(3), **kw).get_chain(discard=0)
    g2 = sample(lp, seed=np.random.default_rng(3), **kw).get_chain(discard=0)
    assert np.array_equal(a, b) and np.array_equal(g1, g2)
    assert not np.array_equal(a, c)
    assert not np.array_equal(a[0], a[1])  # ensembles have independent streams


def test_bad_settings_are_rejected_by_name():
    X, y = _line()
    lp = LogPosterior(_space(), GaussianLinearLikelihood(X, y, SIG))
    with pytest.raises(ParameterError, match="n_walkers"):
        sample(lp, n_walkers=3, n_steps=10)
    with pytest.raises(ParameterError, match="init"):
        sample(lp, n_walkers=8, n_ensembles=2, n_steps=10, init=np.zeros((1, 8, 2)))


def test_fast_tau_and_rhat_equal_emcee_and_arviz_and_ar1_theory():
    """The stopping rule's tau (one FFT for all walkers) equals emcee's integrated_time,
    and both give the AR(1) value (1 + phi) / (1 - phi); the rank R-hat across ensembles
    equals arviz's (ties included: rejected moves repeat states)."""
    import emcee

    from calib.diagnostics import import_arviz, rhat_ensembles
    from calib.sampling import _integrated_time

    rng = np.random.default_rng(4)
    phi, n, w = 0.9, 20000, 8
    e = rng.standard_normal((n, w, 2))
    x = np.empty_like(e)
    x[0] = e[0]
    for t in range(1, n):
        x[t] = phi * x[t - 1] + e[t]
    tau = _integrated_time(x)
    assert np.allclose(tau, emcee.autocorr.integrated_time(x, c=5, tol=0, quiet=True),
                       rtol=1e-10)
    assert np.allclose(tau, (1 + phi) / (1 - phi), rtol=0.1)
    az = import_arviz()
    chain = np.round(x[:4000].reshape(4, 1000, w, 2), 1)  # 4 "ensembles", many ties
    chain[1] += 2.0  # one shifted ensemble (~1 sd): R-hat well above 1
    ref = [float(az.rhat(chain.reshape(4, -1, 2)[..., j], method="rank")) for j in range(2)]
    got = rhat_ensembles(chain)
    assert np.allclose(got, ref, rtol=1e-12) and np.all(got > 1.01)
    # bulk / tail ESS (walkers as chains) equal arviz's; AR(1): ESS ~ N (1 - phi) / (1 + phi)
    from calib.diagnostics import ess

    ch = x[None]  # one ensemble of 8 walkers
    for m in ("bulk", "tail"):
        ref = [float(az.ess(x[..., j].T, method=m)) for j in range(2)]
        assert np.allclose(ess(ch, m), ref, rtol=1e-10)
    assert np.allclose(ess(ch, "bulk"), n * w * (1 - phi) / (1 + phi), rtol=0.15)
