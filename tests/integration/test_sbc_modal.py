"""Simulation-based calibration (Talts et al. 2018), reduced: 50 replicates of the
modal-table likelihood + ensemble sampler on the linear s.d.o.f. model (k_d, c); the 90 %
(and 50 %) central-interval coverage must lie in its binomial 99 % band and the ranks must
not be grossly non-uniform. The full >= 200-replicate study is studies/sbc_modal.py."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

STUDY = Path(__file__).resolve().parents[2] / "studies" / "sbc_modal.py"


@pytest.fixture(scope="module")
def sbc():
    spec = importlib.util.spec_from_file_location("sbc_modal", STUDY)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["sbc_modal"] = mod  # picklable replicate class
    spec.loader.exec_module(mod)
    return mod


def test_sbc_coverage_in_binomial_band(sbc):
    n = 50
    res = sbc.run_sbc(n_reps=n, n_draws=49, n_walkers=8, n_steps=200, burn=80, seed=1)
    assert res.ranks.shape == (n, 2) and res.ranks.min() >= 0 and res.ranks.max() <= 49
    lo90, hi90 = sbc.coverage_band(n, 0.9)
    lo50, hi50 = sbc.coverage_band(n, 0.5)
    cov90, cov50 = res.coverage(0.9), res.coverage(0.5)
    assert np.all((lo90 <= cov90) & (cov90 <= hi90)), cov90
    assert np.all((lo50 <= cov50) & (cov50 <= hi50)), cov50
    assert np.all(res.rank_pvalues(n_bins=5) > 1e-3)
    # the prior draws span the prior (not a degenerate design): k_d over > 1.5x
    assert res.theta[:, 0].max() / res.theta[:, 0].min() > 1.5


@pytest.mark.slow
def test_sbc_detects_an_overconfident_likelihood(sbc):
    """The check can fail: data simulated with 3x the noise the likelihood assumes give
    posteriors that are too narrow, and the 90 % coverage falls below its band."""
    pb = sbc.default_problem()

    class _Noisy(type(pb)):
        def simulate(self, theta, rng=None):
            mu = super().simulate(theta)
            rng = np.random.default_rng(rng)
            sd = self.likelihood._sds(np.zeros((1, 2)))
            return {k: v + 3.0 * sd[k][0] * rng.standard_normal(v.shape)
                    for k, v in mu.items()}

    bad = object.__new__(_Noisy)
    bad.__dict__.update(pb.__dict__)
    n = 30
    res = sbc.run_sbc(bad, n_reps=n, n_draws=49, n_walkers=8, n_steps=250, burn=100, seed=2)
    lo90, _ = sbc.coverage_band(n, 0.9)
    assert np.all(res.coverage(0.9) < lo90)
