"""calib.problem.stable_moments: mean and sd are reported for light-tailed posteriors
and replaced by quantiles for heavy tails (the derived gamma's mean -2.3e11, sd 3.2e13
beside a median of 5.8e5 in issue 19)."""

import numpy as np
import pytest

from calib.problem import stable_moments


@pytest.mark.parametrize("draw", [
    lambda r, n: r.normal(3.0, 0.1, n),
    lambda r, n: r.standard_t(4, n),
    lambda r, n: r.lognormal(0.0, 1.0, n),
    lambda r, n: r.uniform(-1.0, 1.0, n),
])
def test_light_tails_keep_mean_and_sd(draw):
    for seed in range(5):
        assert stable_moments(draw(np.random.default_rng(seed), 4000))[0]


def test_cauchy_tail_and_non_finite_draws_give_quantiles_only():
    fails = [not stable_moments(np.random.default_rng(s).standard_cauchy(4000))[0]
             for s in range(20)]
    assert all(fails)
    ok, why = stable_moments(np.r_[np.ones(99), np.inf])
    assert not ok and "non-finite" in why
    ok, why = stable_moments(np.random.default_rng(1).standard_cauchy(4000) * 1e6 + 5.8e5)
    assert not ok and "heavy tail" in why and "median" in why


def test_a_constant_keeps_mean_and_sd():
    assert stable_moments(np.full(50, 2.5))[0]
