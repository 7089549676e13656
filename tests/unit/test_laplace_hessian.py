"""The finite-difference Hessian of the discrepancy loop's Laplace step."""

import numpy as np

from calib.discrepancy.loop import _hessian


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
