"""The lock-step engine of calib.sampling equals emcee's EnsembleSampler run ensemble by
ensemble (same seeds -> the same chains, log posteriors, blobs and acceptance), and its
posterior moments match the closed-form Gaussian posterior of a linear model."""

import emcee
import numpy as np
import pytest

from calib.likelihood import GaussianLinearLikelihood
from calib.posterior import LogPosterior
from calib.sampling import _seed_root, _streams, sample
from calib.space import ParameterSpace
from sim.effects.base import Prior

SIG = 0.3
PRIOR_SD = 10.0


def _log_post(seed=1, n=20):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    X = np.c_[np.ones_like(t), t]
    y = X @ np.array([1.0, 2.0]) + SIG * rng.standard_normal(n)
    sp = ParameterSpace([("b0", Prior("normal", (0.0, PRIOR_SD))),
                         ("b1", Prior("normal", (0.0, PRIOR_SD)))])
    return LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG)), X, y


class _PerWalker:
    """emcee vectorize=True callable: per-walker (log_prob, loglik) pairs."""

    def __init__(self, lp):
        self.lp = lp

    def __call__(self, p):
        lp, ll, _ = self.lp.evaluate(p)
        return list(zip(lp, ll, strict=True))


def _emcee_reference(lp, init, seed, n_steps, moves):
    """Each ensemble run by emcee itself from the engine's documented random streams."""
    _, states = _streams(_seed_root(seed), init.shape[0])
    out = []
    for e in range(init.shape[0]):
        lp0, ll0, _ = lp.evaluate(init[e])
        blobs = np.empty(init.shape[1], dtype=lp.blobs_dtype)
        blobs["loglik"] = ll0
        s = emcee.EnsembleSampler(init.shape[1], init.shape[2], _PerWalker(lp),
                                  vectorize=True,
                                  moves=moves, blobs_dtype=lp.blobs_dtype)
        s.run_mcmc(emcee.State(init[e], log_prob=lp0, blobs=blobs,
                               random_state=states[e]), n_steps)
        out.append(s)
    return out


@pytest.mark.parametrize("moves", [
    None,  # the default stretch move (vectorised path)
    [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)],  # generic path
    [(emcee.moves.StretchMove(a=1.7), 0.5), (emcee.moves.WalkMove(), 0.5)],
])
def test_engine_equals_emcee_bit_for_bit(moves):
    lp, _, _ = _log_post()
    init = np.random.default_rng(4).normal([1.0, 2.0], 0.05, size=(3, 8, 2))
    res = sample(lp, n_steps=60, n_walkers=8, n_ensembles=3, init=init, seed=11,
                 check_every=25, moves=moves)
    ref = _emcee_reference(lp, init, 11, 60, moves)
    assert res.n_steps == 60
    for e, s in enumerate(ref):
        assert np.array_equal(res.backends[e].get_chain(), s.get_chain())
        assert np.array_equal(res.backends[e].get_log_prob(), s.get_log_prob())
        assert np.array_equal(res.backends[e].get_blobs()["loglik"],
                              s.get_blobs()["loglik"])
        assert np.array_equal(res.backends[e].accepted, s.backend.accepted)
    # the walkers moved (a frozen chain would also be "equal")
    assert 0.1 < res.acceptance_fraction.mean() < 0.95


def test_adaptive_run_recovers_the_closed_form_posterior():
    lp, X, y = _log_post()
    prec = X.T @ X / SIG**2 + np.eye(2) / PRIOR_SD**2
    cov = np.linalg.inv(prec)
    mean = cov @ (X.T @ y / SIG**2)
    res = sample(lp, n_walkers=16, n_ensembles=4, seed=3, check_every=100,
                 min_tau_multiple=50, max_steps=5000)
    assert res.converged
    assert res.n_steps - res.burn >= 50 * np.nanmax(res.tau)
    x = res.flat_samples()
    sd = np.sqrt(np.diag(cov))
    n_eff = x.shape[0] / np.nanmax(res.tau) / 2
    # posterior mean within 5 Monte-Carlo standard errors, sd within 10 %
    assert np.all(np.abs(x.mean(0) - mean) < 5 * sd / np.sqrt(n_eff))
    assert np.allclose(x.std(0), sd, rtol=0.1)
    c = np.corrcoef(x.T)[0, 1]
    assert abs(c - cov[0, 1] / sd[0] / sd[1]) < 0.05
