"""Static stiffness fits of Eq. 3-4, branch splitting and hysteresis work (paper §3)."""

import numpy as np
import pytest

from sim.errors import ParameterError
from sim.static import (
    TABLE1_MODELS,
    fit_static,
    fit_table,
    hysteresis_area,
    r_squared,
    split_branches,
)

# A quadratic isolator like Isolator 1's Xi_{0,2} (Table 1): k0 = 2.7 N, k1 = 52 kN/m,
# k2 = -3.2 MN/m^2, over +-6 mm.
K_TRUE = np.array([2.7, 52.0e3, -3.2e6])
SIGMA = 0.8  # N, noise of the synthetic force readings


def _data(seed, n=60, sigma=SIGMA):
    rng = np.random.default_rng(seed)
    x = np.linspace(-6e-3, 6e-3, n)
    f = K_TRUE[0] + K_TRUE[1] * x + K_TRUE[2] * x**2 + sigma * rng.standard_normal(n)
    return x, f


def _independent_se(x, sigma, a, b):
    """Standard errors sigma^2 (X^T X)^-1 with the *known* noise, unscaled columns."""
    X = x[:, None] ** np.arange(a, b + 1)[None, :]
    return np.sqrt(np.diag(sigma**2 * np.linalg.inv(X.T @ X)))


def test_exact_polynomial_recovered_without_noise():
    x = np.linspace(-5e-3, 4e-3, 17)
    k = [0.0, 40e3, 2e6, -3e8]
    f = sum(kj * x**j for j, kj in enumerate(k))
    fit = fit_static(x, f, 1, 3)
    np.testing.assert_allclose(fit.coefficients, k[1:], rtol=1e-9)
    assert fit.residual_sum < 1e-20
    np.testing.assert_allclose(fit.predict(x), f, atol=1e-9)
    assert fit.k(0) == 0.0 and fit.k(2) == pytest.approx(2e6, rel=1e-9)
    assert fit.slope(0.0) == pytest.approx(40e3, rel=1e-9)


def test_coefficients_within_their_standard_errors():
    x, f = _data(seed=11)
    fit = fit_static(x, f, 0, 2)
    se = _independent_se(x, SIGMA, 0, 2)
    # reported SE (from s^2) agree with the known-noise SE within sampling error of s
    np.testing.assert_allclose(fit.standard_errors, se, rtol=0.3)
    assert np.all(np.abs(fit.coefficients - K_TRUE) < 3.0 * se)


def test_standard_errors_have_nominal_coverage():
    """Over seeded replications, ~68.3 % of estimates lie within 1 SE (binomial bounds)."""
    n_rep = 300
    inside = np.zeros(3)
    se = None
    for seed in range(n_rep):
        x, f = _data(seed=1000 + seed)
        fit = fit_static(x, f, 0, 2)
        se = _independent_se(x, SIGMA, 0, 2) if se is None else se
        inside += np.abs(fit.coefficients - K_TRUE) < se
    frac = inside / n_rep
    half_width = 3.5 * np.sqrt(0.683 * 0.317 / n_rep)
    assert np.all(np.abs(frac - 0.683) < half_width), frac


def test_r_squared_definition_and_nesting():
    x, f = _data(seed=5)
    table = fit_table(x, f, b_max=4)
    assert list(table)[:6] == list(TABLE1_MODELS)
    assert table[(1, 1)][1] == 0.0  # exactly, by Eq. 4a
    for a in (0, 1):
        r2 = [table[(a, b)][1] for b in range(1, 5)]
        assert np.all(np.diff(r2) >= -1e-12), (a, r2)  # nested in b
    for b in range(1, 5):
        assert table[(0, b)][1] >= table[(1, b)][1] - 1e-12  # Xi_1b nested in Xi_0b
    # quadratic truth: Xi_12 explains much of what the line misses; cubic adds ~nothing
    assert table[(1, 2)][1] > 0.5
    assert table[(1, 3)][1] - table[(1, 2)][1] < 0.05
    # Eq. 4a by hand, from the residual sums
    S11 = table[(1, 1)][0].residual_sum
    S02 = table[(0, 2)][0].residual_sum
    assert table[(0, 2)][1] == pytest.approx((S11 - S02) / S11, rel=1e-12)
    assert r_squared(table[(0, 2)][0], x, f) == pytest.approx(table[(0, 2)][1], rel=1e-12)


def test_invalid_model_orders_name_the_argument():
    x, f = _data(seed=1)
    with pytest.raises(ParameterError, match="'a'"):
        fit_static(x, f, 2, 3)
    with pytest.raises(ParameterError, match="'b'"):
        fit_static(x, f, 1, 6)
    with pytest.raises(ParameterError, match="'b'"):
        fit_static(x, f, 0, 0)
    with pytest.raises(ParameterError, match="'f_n'"):
        fit_static(x, f[:-1], 1, 1)
    with pytest.raises(ParameterError, match="'x_m'"):
        fit_static(np.where(x > 0, np.nan, x), f, 1, 1)


def _static_loop(n_per_branch=20, k=50e3, d=1.5, xmax=4e-3):
    """A §3 load history: compression loading/unloading, then tension loading/unloading.

    Loading branches lie |d| newton further from zero force than unloading branches, so
    each half loop is a parallelogram-like region of known area.
    """
    up = np.linspace(0.0, 1.0, n_per_branch + 1)
    down = up[::-1]
    xs, fs = [], []
    for sgn in (-1.0, 1.0):  # compression first
        # loading: f = k x + sgn d s (offset grows linearly with the load fraction s)
        x_l = sgn * xmax * up
        f_l = k * x_l + sgn * d * up
        x_u = sgn * xmax * down
        f_u = k * x_u  # unloading on the line itself
        xs += [x_l, x_u]  # unloading starts with the drop at the turning point
        fs += [f_l, f_u]
    return np.concatenate(xs), np.concatenate(fs)


def test_split_branches_follow_load_order():
    x, f = _static_loop()
    br = split_branches(x, f)
    assert [b.kind for b in br] == ["compression-loading", "compression-unloading",
                                    "tension-loading", "tension-unloading"]
    for b0, b1 in zip(br[:-1], br[1:], strict=True):
        assert b0.stop == b1.start  # shared turning points
    assert br[0].start == 0 and br[-1].stop == x.size - 1
    assert np.all(np.diff(np.abs(br[0].f)) > 0) and np.all(np.diff(np.abs(br[1].f)) <= 0)
    assert br[1].f[-1] == 0.0 and br[2].f[-1] == pytest.approx(50e3 * 4e-3 + 1.5)


def test_hysteresis_area_of_known_loop():
    k, d, xmax = 50e3, 1.5, 4e-3
    x, f = _static_loop(k=k, d=d, xmax=xmax)
    # each half loop: triangle between f = k x + d x/xmax and f = k x -> area d xmax / 2
    assert hysteresis_area(x, f) == pytest.approx(2 * 0.5 * d * xmax, rel=1e-12)
    # traversed backwards the enclosed work changes sign
    assert hysteresis_area(x[::-1], f[::-1]) == pytest.approx(-d * xmax, rel=1e-12)


@pytest.mark.parametrize("n", [16, 64, 1024])
def test_hysteresis_area_of_elliptic_loop(n):
    """x = X sin t, f = k x + D cos t: closed integral f dx = pi D X (viscous-type loop).

    The inscribed N-gon has exactly the fraction sin(2 pi/N) / (2 pi/N) of the area.
    """
    X, D, k = 2e-3, 3.0, 80e3
    t = 2 * np.pi * np.arange(n) / n
    x = X * np.sin(t)
    f = k * x + D * np.cos(t)
    exact = np.pi * D * X
    h = 2 * np.pi / n
    assert hysteresis_area(x, f) == pytest.approx(exact * np.sin(h) / h, rel=1e-10)
    assert abs(hysteresis_area(x, f) / exact - 1) < 7 / n**2
