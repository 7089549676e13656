"""calib.laplace: the finite-difference Hessian of the loop's Laplace step and the MAP +
Laplace covariance of a batched log density (exact for Gaussians)."""

import numpy as np
import pytest

from calib.laplace import BatchTarget, laplace, optimise
from calib.laplace import hessian as _hessian


class _Quadratic:
    """log target of N(0, diag(sd^2)) in the scaled coordinates, -inf below a hard bound."""

    def __init__(self, sd, lower=-np.inf):
        self.sd = np.asarray(sd, float)
        self.lower = lower

    def batch(self, u):
        u = np.atleast_2d(u)
        v = -0.5 * np.sum((u / self.sd) ** 2, axis=1)
        return np.where(u[:, 0] < self.lower, -np.inf, v)


def test_curvature_of_a_gaussian_is_minus_the_precision():
    sd = np.array([1.0, 2.0, 0.5])
    H = _hessian(_Quadratic(sd), np.array([0.3, -0.1, 0.2]))
    np.testing.assert_allclose(np.diag(H), -1.0 / sd**2, rtol=1e-6)
    np.testing.assert_allclose(H - np.diag(np.diag(H)), 0.0, atol=1e-6)


def test_a_hard_bound_within_the_stencil_gives_a_finite_tight_curvature():
    h = 1e-3
    target = _Quadratic([1.0, 2.0], lower=-0.5 * h)   # the bound is 0.5 h below the mode
    H = _hessian(target, np.array([0.0, 0.0]), h=h)
    assert np.all(np.isfinite(H))
    assert H[0, 0] <= -1.0 / h**2 * (1 - 1e-12)       # tight towards the bound
    np.testing.assert_allclose(H[1, 1], -0.25, rtol=1e-6)  # the free direction is exact


def _gaussian(mean, cov, lower=None):
    P = np.linalg.inv(cov)

    def f(x):
        d = np.atleast_2d(x) - mean
        v = -0.5 * np.einsum("ni,ij,nj->n", d, P, d)
        return v if lower is None else np.where(d[:, 0] + mean[0] < lower, -np.inf, v)
    return f


def test_laplace_of_a_correlated_gaussian_is_exact():
    # physical-scale axes (a stiffness and a damping) with correlation -0.8: the mode and
    # covariance of a Gaussian are what the Laplace approximation must return exactly
    mean = np.array([81e3, 20.0])
    sd = np.array([150.0, 0.4])
    cov = np.array([[1.0, -0.8], [-0.8, 1.0]]) * np.outer(sd, sd)
    r = laplace(_gaussian(mean, cov), mean * [1.01, 0.9], mean * [1e-2, 1e-1])
    assert r.converged
    np.testing.assert_allclose(r.x, mean, rtol=0, atol=1e-3 * sd.max())
    np.testing.assert_allclose(r.cov, cov, rtol=1e-4, atol=1e-8 * sd.max() ** 2)
    np.testing.assert_allclose(r.sd, sd, rtol=1e-4)


def test_optimise_treats_the_outside_of_the_support_as_a_wall():
    # support x >= 0 containing the mode 1.5; a NaN answer (a broken model region) is -inf
    # too, so the optimiser is never steered by NaN
    g = _gaussian(np.array([1.5]), np.eye(1) * 0.25, lower=0.0)

    def f(x):
        v = g(x)
        return np.where(np.atleast_2d(x)[:, 0] > 5.0, np.nan, v)

    t = BatchTarget(f)
    assert t(np.array([-0.5])) == 1e300 and t(np.array([6.0])) == 1e300
    assert np.all(t.batch(np.array([[6.0], [-1.0]])) == -np.inf)
    z, fz = optimise(t, np.array([4.0]))
    assert z[0] == pytest.approx(1.5, abs=1e-4)
    assert fz == pytest.approx(0.0, abs=1e-7)


@pytest.mark.parametrize("polish", [True, False])
def test_laplace_reaches_the_mode_of_a_thin_ridge_with_a_large_log_density(polish):
    # a time-domain posterior's shape: a pair correlated to 1 - 1e-4 (alpha, gamma) and a
    # log density of ~ -1e5 (long records); L-BFGS-B's relative stopping test leaves it
    # short of the mode along the ridge, the Newton polish must reach it (0.05 sd)
    sd = np.array([1.7, 1e-3, 5e-4, 5.7e5, 7e-6])
    mean = np.array([81e3, 44.6, 2.0, 1.2e8, 1.4e-3])
    C = np.eye(5)
    C[2, 3] = C[3, 2] = 1 - 1e-4
    cov = C * np.outer(sd, sd)
    g = _gaussian(mean, cov)
    r = laplace(lambda x: g(x) - 1e5, mean * (1 + 1e-3), mean * 1e-2, refine=2,
                polish=polish)
    off = np.linalg.norm(np.linalg.solve(np.linalg.cholesky(cov), r.x - mean))
    if polish:
        assert off < 0.05
        np.testing.assert_allclose(r.sd, sd, rtol=1e-3)
    else:  # the failure the polish exists for (if L-BFGS-B ever gets this right, the
        # polish is no longer needed and this documents it)
        assert off > 0.1
