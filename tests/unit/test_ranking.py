"""calib.discrepancy.ranking and candidates: LOO against exact leave-one-out, paired
ELPD differences vs arviz.compare, nested-model detection and null rate, confounding,
normalised errors, and the candidate bookkeeping (add_effect, library, SINDy terms)."""

import math

import numpy as np
import pytest
from scipy import stats

from calib.discrepancy import ranking
from calib.discrepancy.candidates import (
    add_effect,
    as_candidate,
    candidates_from_terms,
    library_candidates,
    physical_reading,
)
from calib.models import builtin_spec
from sim.effects import CubicDamping, CustomElement
from sim.errors import ParameterError
from sim.linearize import supports


def _normal_mean_draws(y, sigma, S, rng):
    """Posterior draws of mu (flat prior) and pointwise log-lik (S, n)."""
    n = y.size
    mu = rng.normal(y.mean(), sigma / math.sqrt(n), S)
    return stats.norm.logpdf(y[None, :], mu[:, None], sigma)


def test_loo_matches_exact_leave_one_out():
    rng = np.random.default_rng(1)
    y = rng.normal(2.0, 0.5, 40)
    ll = _normal_mean_draws(y, 0.5, 2000, rng)
    r = ranking.loo(ll)
    n = y.size
    # exact LOO predictive of y_i: N(mean(y_-i), sigma^2 (1 + 1/(n-1)))
    exact = sum(stats.norm.logpdf(y[i], np.delete(y, i).mean(),
                                  0.5 * math.sqrt(1 + 1 / (n - 1))) for i in range(n))
    assert r.elpd == pytest.approx(exact, abs=0.3)
    assert r.p_loo == pytest.approx(1.0, abs=0.3)
    assert r.n_bad_k == 0


def _linear_draws(X, y, sigma, S, rng):
    """Exact posterior draws of b (prior N(0, 100^2 I)) and pointwise log-lik."""
    P = X.T @ X / sigma**2 + np.eye(X.shape[1]) / 1e4
    C = np.linalg.inv(P)
    m = C @ X.T @ y / sigma**2
    b = rng.multivariate_normal(m, C, S)
    return stats.norm.logpdf(y[None, :], b @ X.T, sigma), b


def test_delta_elpd_equals_arviz_compare_and_detects_true_term():
    rng = np.random.default_rng(2)
    x = np.linspace(-1, 1, 60)
    y = 1.0 + 0.4 * x**2 + rng.normal(0, 0.1, x.size)
    X0 = np.stack([np.ones_like(x)], 1)
    X1 = np.stack([np.ones_like(x), x**2], 1)
    ll0, _ = _linear_draws(X0, y, 0.1, 2000, rng)
    ll1, _ = _linear_draws(X1, y, 0.1, 2000, rng)
    a, b = ranking.loo(ll0), ranking.loo(ll1)
    d, se = ranking.delta_elpd(a, b)
    rows = ranking.compare_models({"base": ll0, "cand": ll1})
    assert rows[0]["model"] == "cand"
    assert rows[1]["elpd_diff"] == pytest.approx(d, rel=1e-6)
    assert rows[1]["dse"] == pytest.approx(se, rel=1e-6)
    assert ranking.significant(d, se, 3.0, 1.0)


def test_null_nested_term_rarely_selected():
    """A useless extra regressor on correct-baseline data: <= 1 false selection in 10."""
    x = np.linspace(-1, 1, 50)
    false = 0
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        y = 1.0 + rng.normal(0, 0.1, x.size)
        X0 = np.ones((x.size, 1))
        X1 = np.stack([np.ones_like(x), x**3], 1)
        ll0, _ = _linear_draws(X0, y, 0.1, 500, rng)
        ll1, _ = _linear_draws(X1, y, 0.1, 500, rng)
        d, se = ranking.delta_elpd(ranking.loo(ll0), ranking.loo(ll1))
        r0 = np.sqrt(np.mean(((y - y.mean()) / 0.1) ** 2))
        c = np.polyfit(x**3, y, 1)
        r1 = np.sqrt(np.mean(((y - np.polyval(c, x**3)) / 0.1) ** 2))
        false += ranking.significant(d, se, r0, r1)
        assert d < ranking.MIN_ELPD
    assert false <= 1


def test_confounding_shift_in_sd_units():
    rng = np.random.default_rng(3)
    base = np.stack([rng.normal(10, 2, 5000), rng.normal(0, 1, 5000)], 1)
    cand = np.stack([rng.normal(14, 1, 5000), rng.normal(0.1, 1, 5000),
                     rng.normal(5, 1, 5000)], 1)
    s = ranking.confounding_shifts(base, cand, ["k", "c"], ["k", "c", "c3"])
    assert s["k"]["shift_sd"] == pytest.approx(2.0, abs=0.1)
    assert s["k"]["confounded"] and not s["c"]["confounded"]
    assert "c3" not in s


def test_normalised_error_unit_at_noise_level():
    rng = np.random.default_rng(4)
    sd = rng.uniform(0.5, 2.0, 20000)
    y = rng.normal(0, sd)
    e = ranking.normalised_error(y, np.zeros_like(y), sd, np.repeat(["f", "zeta"], 10000))
    assert e["all"] == pytest.approx(1.0, abs=0.02)
    assert e["f"] == pytest.approx(1.0, abs=0.03) and e["zeta"] == pytest.approx(1.0, abs=0.03)
    with pytest.raises(ParameterError, match="sd"):
        ranking.normalised_error([1.0], [0.0], [0.0])


def test_significance_rule_needs_error_drop():
    assert not ranking.significant(100.0, 5.0, 1.0, 1.1)
    assert not ranking.significant(10.0, 5.0, 2.0, 1.0)  # 10 < 3 se
    assert not ranking.significant(3.0, 0.1, 2.0, 1.0)   # below MIN_ELPD


def _line_data(amp, rng, R=9, n=40, sigma=0.1):
    """Sine-test-like evidence: R runs of n blocks; a regressor that is non-zero in one
    'drive line' block per run only, with run-dependent size (3, 10, 30 Hz x levels)."""
    scale = np.repeat([1.0, 1.5, 2.0], R // 3)[:R] * np.tile([1.0, 1.4, 2.0], R // 3)[:R]
    z = np.zeros(R * n)
    z[np.arange(R) * n] = scale
    y = 1.0 + amp * z + rng.normal(0, sigma, z.size)
    X0 = np.ones((z.size, 1))
    X1 = np.stack([np.ones_like(z), z], 1)
    ll0, _ = _linear_draws(X0, y, sigma, 800, rng)
    ll1, _ = _linear_draws(X1, y, sigma, 800, rng)
    b0, b1 = ranking.loo(ll0), ranking.loo(ll1)
    r0 = np.sqrt(np.mean(((y - y.mean()) / sigma) ** 2))
    c = np.linalg.lstsq(X1, y, rcond=None)[0]
    r1 = np.sqrt(np.mean(((y - X1 @ c) / sigma) ** 2))
    return b0, b1, r0, r1, [n] * R


def test_line_evidence_passes_by_its_runs_where_the_block_se_cannot():
    rng = np.random.default_rng(7)
    b0, b1, r0, r1, sizes = _line_data(1.0, rng)
    d, se = ranking.delta_elpd(b0, b1)
    g = ranking.run_gains(b0, b1, sizes)
    assert sum(g) == pytest.approx(d, rel=1e-9)
    # the gain dwarfs min_elpd in every run, yet it sits in 9 unequal terms: < 3 se
    assert min(g) > 10 * ranking.MIN_ELPD and d < ranking.K_SE * se
    assert not ranking.significant(d, se, r0, r1)
    assert ranking.significant(d, se, r0, r1, gains=g)
    assert not ranking.significant(d, se, r0, r1, gains=g[:1])  # one run: not enough
    assert not ranking.significant(d, se, r0, 1.01 * r0, gains=g)  # error must fall
    g[3] = -1.0
    assert not ranking.significant(d, se, r0, r1, gains=g)
    with pytest.raises(ParameterError, match="sizes"):
        ranking.run_gains(b0, b1, sizes[:-1])


def test_line_evidence_rule_null_rate():
    """No effect: the run rule never selects in 100 data sets (its null rate: ~0)."""
    false = 0
    for seed in range(100):
        rng = np.random.default_rng(1000 + seed)
        b0, b1, r0, r1, sizes = _line_data(0.0, rng)
        d, se = ranking.delta_elpd(b0, b1)
        false += ranking.significant(d, se, r0, r1, gains=ranking.run_gains(b0, b1, sizes))
    assert false == 0


def test_add_effect_and_library():
    base = builtin_spec("linear", model_error=False)
    spec = add_effect(base, CubicDamping())
    assert spec.isolator.param_names == ("k_d", "c", "c3")
    assert "c3" in spec.free_names and spec.name == "linear + cubic_damping"
    with pytest.raises(ParameterError, match="c3"):
        add_effect(spec, "cubic_damping")
    names = [c.name for c in library_candidates(base, "sdof")]
    assert "cubic_damping" in names and "clamp_compliance" not in names
    assert "clamp_compliance" in [c.name for c in library_candidates(base, "mdof")]
    paper = [c.name for c in library_candidates(builtin_spec("paper"), "sdof")]
    assert "power_law_stiffness" not in paper
    # evaluability follows the likelihood: the linearisation has no Berg friction (memory
    # beyond Wen's method), the restoring force has every force element but no rig effect
    berg = as_candidate("berg_friction")
    assert not berg.evaluable and "linearis" in berg.reason
    assert as_candidate("berg_friction", likelihood="restoring-force").evaluable
    rf = library_candidates(base, "mdof", likelihood="restoring-force")
    assert all(c.evaluable for c in rf if c.name != "clamp_compliance")
    cl = next(c for c in rf if c.name == "clamp_compliance")
    assert not cl.evaluable and "restoring force" in cl.reason
    assert "clamp_compliance" not in [c.name for c in library_candidates(
        base, "mdof", likelihood="restoring-force", include_unevaluable=False)]
    assert {"bouc_wen", "berg_friction"} <= {c.name for c in rf}
    # spectral: exactly what the linearisation supports (Bouc-Wen by Wen's method)
    for n in ("bouc_wen", "berg_friction", "maxwell", "cubic_damping"):
        assert as_candidate(n).evaluable == supports(as_candidate(n).effect), n
    with pytest.raises(ParameterError, match="likelihood"):
        as_candidate("maxwell", likelihood="time-domain")
    clamp = add_effect(base, "clamp_compliance")
    assert clamp.rig_free == ("k_r",)


def test_user_element_and_sindy_terms():
    def cubic_softening(dx, dv, k3):
        return -k3 * dx**3
    e = CustomElement(cubic_softening, params=[("k3", "N/m^3", 1e9, (0.0, 1e12))])
    c = as_candidate(e)
    assert c.name == "cubic_softening" and c.family == "custom"
    spec = add_effect("linear", c)
    assert spec.isolator.param_names[-1] == "k3"
    cs = candidates_from_terms([("v^3", 0.9), ("sign(v)", 0.2), ("x|x|", 0.7)])
    assert [x.name for x in cs] == ["cubic_damping", "power_law_stiffness"]
    assert "rises 5.0 %" in physical_reading(cs[0], 0.0, 0.05)
