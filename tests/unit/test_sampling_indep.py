"""The independence-t move (calib.sampling.indep) in calib.sampling.sample: a correct MH
kernel (acceptance 1 when the target is the proposal), the closed-form moments of a
correlated Gaussian within Monte-Carlo error with a far smaller tau than the stretch
move, a heavy-tailed and a bimodal target still sampled, the kept window after the last
refit, and a killed run resumed from HDF5 equal to the uninterrupted one."""

import math

import emcee
import numpy as np
import pytest
from scipy import stats

from calib.likelihood import Likelihood
from calib.posterior import LogPosterior
from calib.sampling import IndependenceT, sample
from calib.space import ParameterSpace
from sim.effects.base import Prior
from sim.errors import ParameterError


class _Density(Likelihood):
    """log L(theta) = logpdf(theta) of a given density (flat wide prior: posterior)."""

    def __init__(self, names, logpdf):
        self.param_names = tuple(names)
        self._logpdf = logpdf

    def log_likelihood_pointwise(self, theta_full):
        return np.asarray(self._logpdf(np.asarray(theta_full)))[:, None]

    def predict(self, theta_full, rng=None):
        return {"m": np.asarray(theta_full)[:, :1]}

    def observed(self):
        return {"m": np.zeros(1)}

    def obs_shapes(self):
        return {"m": (1,)}


def _space(d, half=50.0, names=None):
    names = names or [f"x{i}" for i in range(d)]
    return ParameterSpace([(n, Prior("uniform", (-half, half))) for n in names])


def _corr_gauss(d=4, rho=0.95, seed=0):
    rng = np.random.default_rng(seed)
    sd = np.exp(rng.uniform(-1, 1, d))
    C = rho ** np.abs(np.subtract.outer(np.arange(d), np.arange(d)))
    S = C * np.outer(sd, sd)
    m = rng.normal(0, 1, d)
    P = np.linalg.inv(S)

    def logpdf(x):
        r = x - m
        return -0.5 * np.einsum("ni,ij,nj->n", r, P, r)
    return m, S, LogPosterior(_space(d), _Density([f"x{i}" for i in range(d)], logpdf))


def _start(m, S, n_e, n_w, seed, shrink=0.5):
    rng = np.random.default_rng(seed)
    return m + shrink * rng.standard_normal((n_e, n_w, m.size)) @ np.linalg.cholesky(S).T


def test_target_equal_to_the_proposal_accepts_every_independence_step():
    # q(x') p(x) / (q(x) p(x')) = 1 exactly when p = q: any error in the sign or the
    # constant of the Hastings factor shows up as rejections
    d, df = 3, 5.0
    m = np.array([0.5, -1.0, 2.0])
    S = np.array([[1.0, 0.6, 0.0], [0.6, 2.0, -0.3], [0.0, -0.3, 0.5]])
    P = np.linalg.inv(S)

    def logpdf(x):
        r = x - m
        return -0.5 * (df + d) * np.log1p(np.einsum("ni,ij,nj->n", r, P, r) / df)
    lp = LogPosterior(_space(d, 1e3), _Density(["x0", "x1", "x2"], logpdf))
    mv = IndependenceT(m, S, df=df, scale=1.0)
    res = sample(lp, n_walkers=6, n_ensembles=2, n_steps=60, init=_start(m, S, 2, 6, 1),
                 seed=2, moves=[(mv, 1.0)])
    assert np.all(res.acceptance_fraction == 1.0)
    # and the draws are the t: its covariance df / (df - 2) S
    x = res.get_chain(discard=20).reshape(-1, d)
    assert np.allclose(np.cov(x.T), df / (df - 2) * S, atol=0.35 * np.sqrt(np.outer(
        np.diag(S), np.diag(S))).max())


def test_correlated_gaussian_moments_within_mc_error_and_tau_far_below_stretch():
    m, S, lp = _corr_gauss()
    init = _start(m, S, 4, 8, 3)
    res = sample(lp, n_walkers=8, n_ensembles=4, init=init, seed=5, moves="t-mixture",
                 check_every=25, max_steps=4000)
    assert res.converged
    tau = float(np.nanmax(res.tau))
    x = res.flat_samples()
    n_eff = x.shape[0] / tau
    sd = np.sqrt(np.diag(S))
    # mean within 4.5 Monte-Carlo standard errors per coordinate
    assert np.all(np.abs(x.mean(0) - m) < 4.5 * sd / math.sqrt(n_eff))
    # covariance: sd within 6 standard errors (se of an sd ~ sd / sqrt(2 n_eff))
    assert np.all(np.abs(x.std(0) - sd) < 6 * sd / math.sqrt(2 * n_eff))
    c = np.corrcoef(x.T)
    assert np.allclose(c, S / np.outer(sd, sd), atol=0.03)
    # the same ensembles with the stretch move: tau on a 4-D rho=0.95 Gaussian ~40
    ref = sample(lp, n_walkers=8, n_ensembles=4, init=init, seed=5, n_steps=1500)
    tau_stretch = float(np.nanmax(ref.tau))
    assert tau < 5.0 < tau_stretch / 4


def test_heavy_tailed_target_quantiles():
    # Student t, 3 degrees of freedom in 2-D (heavier than the proposal's df = 5 tails:
    # the stretch part of the mixture keeps the tails explored)
    d, df = 2, 3.0
    S = np.array([[1.0, 0.5], [0.5, 1.0]])
    P = np.linalg.inv(S)

    def logpdf(x):
        return -0.5 * (df + d) * np.log1p(np.einsum("ni,ij,nj->n", x, P, x) / df)
    lp = LogPosterior(_space(d, 200.0), _Density(["x0", "x1"], logpdf))
    res = sample(lp, n_walkers=8, n_ensembles=4, init=_start(np.zeros(2), S, 4, 8, 7),
                 seed=8, moves="t-mixture", check_every=50, max_steps=8000)
    assert res.converged
    x = res.flat_samples()[:, 0]
    # marginal of x0: t_3 with scale 1 (prior truncation at +-200 is negligible)
    for q in (0.05, 0.25, 0.5, 0.75, 0.95):
        assert abs(np.quantile(x, q) - stats.t.ppf(q, df)) < 0.12 * (1 + abs(
            stats.t.ppf(q, df)))
    assert abs(np.mean(np.abs(x) > stats.t.ppf(0.99, df)) - 0.02) < 0.01


def test_bimodal_target_mixes_between_modes():
    # two modes at b = +-3 (sd 0.5), walkers started in both: the fitted t spans both,
    # so single walkers jump between modes and every ensemble holds ~half in each
    def logpdf(x):
        b, a = x[:, 0], x[:, 1]
        return np.logaddexp(stats.norm.logpdf(b, -3, 0.5),
                            stats.norm.logpdf(b, 3, 0.5)) + stats.norm.logpdf(a)
    lp = LogPosterior(_space(2, 20.0, ["b", "a"]), _Density(["b", "a"], logpdf))
    rng = np.random.default_rng(0)
    init = np.stack([np.c_[np.repeat([-3.0, 3.0], 4) + 0.3 * rng.standard_normal(8),
                           rng.standard_normal(8)] for _ in range(4)])
    res = sample(lp, n_walkers=8, n_ensembles=4, init=init, seed=4, moves="t-mixture",
                 n_steps=1500, check_every=50)
    ch = res.get_chain(discard=400)[..., 0]  # (ens, draws, walkers)
    frac = np.mean(ch > 0, axis=(1, 2))
    assert np.all(np.abs(frac - 0.5) < 0.1)
    # a single walker crosses many times (the stretch move alone almost never does)
    crossings = np.sum(np.diff(np.sign(ch), axis=1) != 0, axis=1)
    assert np.median(crossings) > 50


def test_kept_window_starts_after_the_last_refit():
    m, S, lp = _corr_gauss(d=3, seed=1)
    # a tight start ball: the proposal must follow the expanding walkers for a few
    # checks before it settles
    init = m + 1e-3 * np.random.default_rng(2).standard_normal((2, 8, 3))
    mv = IndependenceT()
    res = sample(lp, n_walkers=8, n_ensembles=2, init=init, seed=3,
                 moves=[(mv, 0.8), (emcee.moves.StretchMove(), 0.2)], check_every=25,
                 max_steps=4000)
    assert res.converged
    assert res.burn >= 50  # the tight start's fit is replaced at least at 25 and 50
    x = res.flat_samples()
    assert np.allclose(x.std(0), np.sqrt(np.diag(S)), rtol=0.15)


def test_killed_run_resumes_bit_for_bit(tmp_path):
    m, S, lp = _corr_gauss(d=3, seed=2)
    init = _start(m, S, 2, 6, 9)
    kw = dict(n_walkers=6, n_ensembles=2, init=init, seed=21, moves="t-mixture",
              check_every=20, max_steps=3000)
    ref = sample(lp, **kw)
    assert ref.converged

    class Crash(Exception):
        pass

    class Crashing(_Density):
        calls = 0

        def log_likelihood_pointwise(self, theta_full):
            Crashing.calls += 1
            if Crashing.calls > 2 * 20 * 3 + 7:  # inside the 4th block (after 2 refits)
                raise Crash
            return super().log_likelihood_pointwise(theta_full)
    crash = LogPosterior(lp.space, Crashing(lp.likelihood.param_names,
                                            lp.likelihood._logpdf))
    path = tmp_path / "run.h5"
    with pytest.raises(Crash):
        sample(crash, backend_path=path, **kw)
    res = sample(lp, backend_path=path, **{**kw, "seed": None})
    assert res.converged and res.n_steps == ref.n_steps and res.burn == ref.burn
    assert np.array_equal(ref.get_chain(discard=0), res.get_chain(discard=0))
    assert np.array_equal(ref.get_log_prob(discard=0), res.get_log_prob(discard=0))
    assert np.array_equal(ref.acceptance_fraction, res.acceptance_fraction)


def test_bad_settings_are_rejected_by_name():
    with pytest.raises(ParameterError, match="df"):
        IndependenceT(df=2.0)
    with pytest.raises(ParameterError, match="cov"):
        IndependenceT(mean=np.zeros(2))
    m, S, lp = _corr_gauss(d=2)
    with pytest.raises(ParameterError, match="moves"):
        sample(lp, n_steps=10, moves="t-mix")
    with pytest.raises(ParameterError, match="n_walkers"):
        sample(lp, n_steps=10, n_walkers=2, moves="t-mixture")


def test_laplace_t_on_a_thin_ridge_samples_the_moments_with_a_short_tau():
    # the time-domain posterior's shape: a pair correlated to 1 - 1e-4 and a log density
    # of ~ -1e5; the fixed Laplace-t proposal must sit on the mode (Newton-polished) and
    # give the closed-form moments with tau of a few steps (the walker-fitted one needs
    # hundreds of steps of history to fit such a ridge)
    from calib.sampling import laplace_t

    d = 4
    sd = np.array([2.0, 0.5, 1.0, 3.0])
    C = np.eye(d)
    C[1, 2] = C[2, 1] = 1 - 1e-4
    S = C * np.outer(sd, sd)
    m = np.array([1.0, -2.0, 0.5, 3.0])
    P = np.linalg.inv(S)

    def logpdf(x):
        r = x - m
        return -1e5 - 0.5 * np.einsum("ni,ij,nj->n", r, P, r)
    lp = LogPosterior(_space(d), _Density([f"x{i}" for i in range(d)], logpdf))
    out = laplace_t(lp, m + 0.3 * sd, sd, n_ensembles=2, n_walkers=4, rng=3)
    assert out is not None
    moves, starts, lap = out
    L = np.linalg.cholesky(S)
    assert np.linalg.norm(np.linalg.solve(L, lap.x - m)) < 0.05
    assert starts.shape == (2, 4, d)
    res = sample(lp, n_walkers=4, n_ensembles=2, init=starts, seed=4, moves=moves,
                 check_every=25, max_steps=3000)
    assert res.converged and np.nanmax(res.tau) < 8
    x = res.flat_samples()
    n_eff = x.shape[0] / np.nanmax(res.tau)
    se = sd / np.sqrt(n_eff)
    assert np.all(np.abs(x.mean(0) - m) < 4 * se)
    assert np.all(np.abs(x.std(0) / sd - 1) < 4 / np.sqrt(2 * n_eff))
    # the thin direction's width (the conditional sd, 1.4e-2 of the marginal one)
    r = x[:, 1] / sd[1] - x[:, 2] / sd[2]
    assert abs(np.std(r) / np.sqrt(2e-4) - 1) < 4 / np.sqrt(2 * n_eff)


def test_laplace_t_is_none_without_a_local_maximum():
    from calib.sampling import laplace_t

    # log density increasing along x1 up to the prior bound: the Hessian is not negative
    # definite (flat direction), so there is no Laplace Gaussian to propose from
    lp = LogPosterior(_space(2), _Density(["x0", "x1"],
                                          lambda x: -0.5 * x[:, 0] ** 2 + 0.0 * x[:, 1]))
    assert laplace_t(lp, np.zeros(2), np.ones(2), n_ensembles=2, n_walkers=4, rng=0) is None
