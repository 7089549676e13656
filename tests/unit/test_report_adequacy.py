"""calib.report.adequacy: the calibrate report's posterior-predictive check. Measurements
drawn from the replicates' own law pass it at about the nominal rate (Monte Carlo); a
systematic misfit of 1.5 noise sd over a quarter of the bins fails it, naming the
observable."""

import numpy as np
import pytest

from calib.report.adequacy import adequacy

az = pytest.importorskip("arviz")


def _idata(rng, shift=0.0, n=200, draws=400):
    mu = {"G_a": np.linspace(1.0, 3.0, n), "G_b": np.linspace(-1.0, 1.0, n)}
    pp = {k: (m + rng.standard_normal((1, draws, n)))[..., None] for k, m in mu.items()}
    y = {k: m + rng.standard_normal(n) for k, m in mu.items()}
    y["G_b"][: n // 4] += shift
    return az.from_dict(posterior={"k": rng.standard_normal((1, draws))},
                        posterior_predictive={k: v[..., 0] for k, v in pp.items()},
                        observed_data=y)


def test_adequate_model_passes_at_the_nominal_rate():
    rng = np.random.default_rng(7)
    fails = 0
    for _ in range(100):
        a = adequacy(_idata(rng))
        assert a["adequate"] is not None
        fails += not a["adequate"]
    # family-wise level 0.01: binomial(100, <= 0.01), mean <= 1; 5 is 4 sd above
    assert fails <= 5


def test_misfit_beyond_the_noise_fails_and_names_the_observable():
    a = adequacy(_idata(np.random.default_rng(8), shift=1.5, n=2000))
    assert a["adequate"] is False
    assert a["observables"]["G_b"]["p"] < 0.005
    # mean squared standardised residual: 1 + shift^2 / 4 expected, sd
    # sqrt(3/4 x 2 + 1/4 x (2 + 4 shift^2)) / sqrt(n) = 0.046
    assert a["observables"]["G_b"]["t"] == pytest.approx(1 + 1.5**2 / 4, abs=0.19)
    assert a["observables"]["G_a"]["t"] == pytest.approx(1.0, abs=0.13)
    assert "G_b" in a["text"] and "G_a" not in a["text"]


def test_without_posterior_predictive_no_verdict():
    idata = az.from_dict(posterior={"k": np.zeros((1, 10))},
                         observed_data={"G_a": np.zeros(3)})
    a = adequacy(idata)
    assert a["adequate"] is None and "not checked" in a["text"]
