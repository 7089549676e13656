"""Synthetic ground truth: data simulated from the models themselves at known parameters
(5 levels, seeded noise at the table sd); the posterior must recover them: 90 % intervals
contain the truth and medians lie within 2 posterior sd (s.d.o.f. Eq. 8; m.d.o.f. linear;
m.d.o.f. Eq. 8 through sim.linearize, slow)."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from calib.diagnostics import IsocalSamplingWarning
from calib.identifiability import IsocalIdentifiabilityWarning
from calib.models import builtin_spec, parse_model_spec
from calib.paper import load_bundled
from calib.problem import CalibrationProblem, calibrate
from sim.dataset import ModalTable

LEVELS = [0.05, 0.2, 0.5, 1.0, 2.0]  # N r.m.s.


def _dataset(name, levels, modes):
    ds = load_bundled(name)
    lv = np.repeat(levels, len(modes))
    md = np.tile(modes, len(levels))
    t = ModalTable(level_rms_n=lv, mode=md, frequency_hz=np.full(lv.size, 40.0),
                   damping_ratio=np.full(lv.size, 0.05))
    return dataclasses.replace(ds, modal=t)


def _recover(pb, truth, tmp_path, seed, **kw):
    syn = pb.with_observed(pb.simulate(truth, rng=seed))
    with warnings.catch_warnings():
        # short chains in tests: the N/tau and identifiability findings are expected
        warnings.simplefilter("ignore", IsocalSamplingWarning)
        warnings.simplefilter("ignore", IsocalIdentifiabilityWarning)
        res = calibrate(syn, tmp_path, seed=seed, report=False, **kw)
    post = res.idata.posterior
    for j, name in enumerate(pb.space.names):
        x = post[name].values.ravel()
        lo, hi = np.quantile(x, [0.05, 0.95])
        assert lo <= truth[j] <= hi, (name, truth[j], lo, hi)
        assert abs(np.median(x) - truth[j]) < 2 * x.std(), name
    # short test chains: R-hat across ensembles < 1.1 (the full runs use 1.01)
    assert max(res.summary["diagnostics"]["r_hat"].values()) < 1.1
    return res


def test_sdof_eq8_recovers_k_c_alpha_gamma(tmp_path):
    pb = CalibrationProblem(_dataset("sdof-isolator-1", LEVELS, [1]),
                            builtin_spec("paper", model_error=False))
    k, c, alpha, gamma = 8.1e4, 44.7, 2.0, 3.0e8
    eps = gamma * pb.spec.gamma_ref_m ** (alpha - 1) / k
    # the truth shifts f_n by ~2 Hz over the levels, far more than the 0.03 Hz noise
    mu = pb.simulate(np.array([k, c, alpha, eps]))
    assert mu["f"][0] - mu["f"][-1] > 1.0
    res = _recover(pb, np.array([k, c, alpha, eps]), tmp_path, seed=5, n_steps=1200,
                   n_ensembles=3, n_walkers=20, n_starts=4)
    g = res.idata.posterior["gamma"].values.ravel()  # derived N/m^alpha
    assert np.quantile(g, 0.05) <= gamma <= np.quantile(g, 0.95)


def test_mdof_linear_recovers_k_c(tmp_path):
    spec = parse_model_spec({"model": {"builtin": "linear"},
                             "fixed": {"I2": 0.0, "k_r": 1.77e4, "zeta_beam": 0.005},
                             "model_error": {"enabled": False},
                             "likelihood": {"modes": [1, 2]}})
    pb = CalibrationProblem(_dataset("mdof-isolator-1", LEVELS, [1, 2]), spec)
    _recover(pb, np.array([8.1e4, 44.7]), tmp_path, seed=11, n_steps=500, n_ensembles=3,
             n_walkers=8, n_starts=3)


@pytest.mark.slow
def test_mdof_eq8_recovers_through_sim_linearize(tmp_path):
    spec = parse_model_spec({"model": {"builtin": "paper"},
                             "fixed": {"I2": 0.0, "k_r": 1.77e4, "zeta_beam": 0.005},
                             "model_error": {"enabled": False},
                             "likelihood": {"modes": [1, 2]}})
    pb = CalibrationProblem(_dataset("mdof-isolator-1", LEVELS, [1, 2]), spec)
    assert pb.predictor.method.endswith("(sim.linearize)")
    k, alpha = 8.1e4, 2.0
    eps = 3.0e8 * pb.spec.gamma_ref_m ** (alpha - 1) / k
    _recover(pb, np.array([k, 44.7, alpha, eps]), tmp_path, seed=3, n_steps=1200,
             n_ensembles=2, n_walkers=16, n_starts=3)


def test_start_positions_follow_half_the_local_gaussian_posterior():
    """calibrate's walkers start as draws of N(MAP, (0.5)^2 Sigma), Sigma the local
    Fisher + prior covariance: sd and correlations of many draws match it."""
    from calib.identifiability import fisher_identifiability
    from calib.problem import _local_gaussian_init

    pb = CalibrationProblem(_dataset("sdof-isolator-1", LEVELS, [1]),
                            builtin_spec("paper", model_error=False))
    truth = np.array([8.1e4, 44.7, 2.0, 3.0e8 * 1e-5 / 8.1e4])
    syn = pb.with_observed(pb.simulate(truth, rng=3))
    ident = fisher_identifiability(syn.likelihood, syn.space, truth, warn=False)
    psd = np.array([p.std for p in syn.space.priors])
    x = _local_gaussian_init(truth, ident, psd, 1e-3 * psd, 1000, 2,
                             np.random.default_rng(1), syn.space, syn.log_post)
    x = x.reshape(-1, 4)
    sd = ident.relative_sd * psd
    assert np.allclose(x.std(axis=0), 0.5 * sd, rtol=0.1)
    assert np.allclose(np.corrcoef(x.T), ident.correlation, atol=0.1)
    assert np.allclose(x.mean(axis=0), truth, atol=0.1 * sd)
