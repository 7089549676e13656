"""Recovery of known isolator parameters with the time-domain (output-error) likelihood.

Ground truth: virtual-rig data sets (``sim.virtual_rig``) at the five levels of Table 2,
random records at 256 Hz (force white to 100 Hz), accelerometer noise 2 mm/s^2; responses
are compared after decimation by 2 (128 Hz).

Default discretisation (``test_long_record_default_oversample_is_unbiased_in_c``): data
from the rig's default "auto" integration (converged, like a real rig's continuous time)
and the likelihood's default ``oversample="auto"`` (Richardson model, rate chosen against
the noise over the whole data): on 5 x 16 s the MAP of c is within 2 sd of the truth and its
discretisation bias -- the MAP on the noise-free twin of the data -- is < 0.5 sd, where the
old default (plain first-order hold at oversample 4) is biased by > 10 sd. The other tests
keep the matched discretisation of before (rig and likelihood both plain at oversample 4:
the same first-order-hold model as the data, cheap enough for emcee runs).

Acceptance: 90 % intervals contain the truth, medians within 2 posterior sd (a real emcee
run for the linear s.d.o.f. rig, the Laplace approximation elsewhere), and interval widths
shrink like 1/sqrt(N): records of T and 4 T give a width ratio of 2.
"""

import numpy as np
import pytest
from test_recovery_spectral import (
    EQ8,
    LIN,
    ZETA_BEAM,
    check_recovery,
    emcee_draws,
    eq8_check,
    laplace,
    laplace_draws,
    make_dataset,
    plan,
)

from calib.likelihood.timedomain import TimeDomainLikelihood
from sim.effects import Prior, linear_model, paper_model

SIGMA = 2e-3 / np.sqrt(2.0)  # sensor noise sd at the compared rate (decimation by 2)


def _lik(ds, iso, **kw):
    return TimeDomainLikelihood.from_dataset(ds, iso, decimate=2, oversample=4, **kw)


def _linear_laplace(lik, n_sigma=1):
    truth = np.r_[LIN["k_d"], LIN["c"], [SIGMA] * n_sigma]
    return laplace(lik.log_likelihood, truth * np.r_[1.0002, 1.002, [1.05] * n_sigma],
                   truth * np.r_[1e-4, 1e-3, [1e-2] * n_sigma]), truth


@pytest.fixture(scope="module")
def sdof_short(tmp_path_factory):
    return make_dataset(tmp_path_factory, "td-sdof-4s",
                        plan("sdof", LIN, duration=4.0, oversample=4))


def test_sdof_linear_emcee_recovers_k_d_c_and_noise(sdof_short):
    lik = _lik(sdof_short, linear_model())
    assert lik.param_names == ("k_d", "c", "sigma_a1")
    (x, cov), truth = _linear_laplace(lik)
    priors = {"k_d": Prior("uniform", (5e4, 1.2e5)), "c": Prior("uniform", (10.0, 100.0)),
              "sigma_a1": Prior("halfnormal", (0.01,))}
    draws, res = emcee_draws(lik, priors, x, cov, n_walkers=8, n_steps=200, burn=80)
    assert np.all(res.acceptance_fraction > 0.2)
    check_recovery(draws, truth, lik.param_names)
    np.testing.assert_allclose(np.std(draws, axis=0), np.sqrt(np.diag(cov)), rtol=0.3)


def test_interval_width_shrinks_like_one_over_sqrt_n(tmp_path_factory, sdof_short):
    long = make_dataset(tmp_path_factory, "td-sdof-16s",
                        plan("sdof", LIN, duration=16.0, oversample=4))
    (x1, c1), truth = _linear_laplace(_lik(sdof_short, linear_model()))
    (x4, c4), _ = _linear_laplace(_lik(long, linear_model()))
    check_recovery(laplace_draws(x4, c4), truth, ["k_d", "c", "sigma"])
    ratio = np.sqrt(np.diag(c1) / np.diag(c4))
    np.testing.assert_allclose(ratio, 2.0, rtol=0.15)


@pytest.fixture(scope="module")
def sdof_long_pair(tmp_path_factory):
    """5 x 16 s at the rig's default (converged) integration, with and without the sensor
    noise: identical forces (the excitation seeds do not depend on the noise)."""
    return tuple(make_dataset(tmp_path_factory, f"td-sdof-16s-auto-{n}",
                              plan("sdof", LIN, duration=16.0, oversample="auto", noise=n))
                 for n in (2e-3, 0.0))


def test_long_record_default_oversample_is_unbiased_in_c(sdof_long_pair):
    noisy, clean = sdof_long_pair
    lik = TimeDomainLikelihood.from_dataset(noisy, linear_model(), decimate=2)  # defaults
    chk = lik.sim.oversample_check
    assert chk["converged"] and chk["noise_sd"] == [2e-3]  # the sensors' declared noise
    (x, cov), truth = _linear_laplace(lik)
    sd = np.sqrt(np.diag(cov))
    assert abs(x[1] - truth[1]) < 2 * sd[1], (x[1], truth[1], sd[1])

    def bias_in_sd(**kw):
        # the noise-free twin: the MAP moves only by the model's discretisation error
        lc = TimeDomainLikelihood.from_dataset(clean, linear_model(), decimate=2,
                                               noise_sd=2e-3, **kw)
        def f(z):
            return lc.log_likelihood(np.column_stack([z, np.full(len(z), SIGMA)]))
        xc, _ = laplace(f, truth[:2] * [1.0002, 1.002], truth[:2] * [1e-4, 1e-3])
        return (xc[1] - truth[1]) / sd[1]

    assert abs(bias_in_sd()) < 0.5
    # the check can fail: the old default, plain first-order hold at oversample 4
    assert abs(bias_in_sd(oversample=4)) > 10.0


@pytest.mark.slow
def test_sdof_eq8_recovers_k_d_c_alpha_gamma(tmp_path_factory):
    ds = make_dataset(tmp_path_factory, "td-sdof-eq8",
                      plan("sdof", EQ8, duration=8.0, oversample=4))
    eq8_check(_lik(ds, paper_model()), EQ8, extra=(SIGMA,), extra_scale=(SIGMA * 1e-2,))


@pytest.mark.slow
def test_mdof_linear_recovers_k_d_c(tmp_path_factory):
    ds = make_dataset(tmp_path_factory, "td-mdof-lin",
                      plan("mdof", LIN, duration=8.0, oversample=4))
    lik = _lik(ds, linear_model(), rig_overrides={"zeta_beam": ZETA_BEAM})
    assert lik.param_names == ("k_d", "c", "sigma_a1", "sigma_a2")
    (x, cov), truth = _linear_laplace(lik, n_sigma=2)
    check_recovery(laplace_draws(x, cov), truth, lik.param_names)


@pytest.mark.slow
def test_mdof_eq8_recovers_k_d_c_alpha_gamma(tmp_path_factory):
    ds = make_dataset(tmp_path_factory, "td-mdof-eq8",
                      plan("mdof", EQ8, duration=8.0, oversample=4))
    lik = _lik(ds, paper_model(), rig_overrides={"zeta_beam": ZETA_BEAM})
    eq8_check(lik, EQ8, extra=(SIGMA, SIGMA), extra_scale=(SIGMA * 1e-2,) * 2)
