"""calib.laplace.newton / grad_hess and the adaptive importance proposal of the loop's
fits (calib.discrepancy.fitting._proposal): exactness on Gaussians, convergence in a
few batched steps where L-BFGS-B needs many, walls, and the proposal growing only when
the importance weights are poor."""

import numpy as np
import pytest

from calib.discrepancy.fitting import _proposal
from calib.laplace import BIG, BatchTarget, grad_hess, newton, optimise


class _Counted:
    """A batched log density that counts the parameter sets it is asked for."""

    def __init__(self, f):
        self.f, self.n = f, 0

    def batch(self, u):
        u = np.atleast_2d(np.asarray(u, float))
        self.n += u.shape[0]
        v = np.asarray(self.f(u), float)
        return np.where(np.isfinite(v), v, -np.inf)

    def __call__(self, u):
        v = self.batch(u)[0]
        return float(-v) if np.isfinite(v) else BIG


def _correlated(n=6, seed=0, cond=1e4):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    sd = np.geomspace(1e-3, 1e-3 * np.sqrt(cond), n)   # posterior sd ~ 1e-3 .. 1e-1
    C = (Q * sd**2) @ Q.T
    return rng.standard_normal(n) * 0.05, C


def test_grad_hess_of_a_correlated_gaussian_is_exact():
    m, C = _correlated()
    P = np.linalg.inv(C)
    t = _Counted(lambda u: -0.5 * np.einsum("ni,ij,nj->n", u - m, P, u - m))
    z = m + 0.01
    f0, g, H, ok = grad_hess(t, z, np.full(m.size, 1e-3))
    assert ok and t.n == 1 + 2 * 6 + 6 * 5        # 43 sets, half the cross stencil's 85
    np.testing.assert_allclose(H, -P, rtol=1e-6, atol=1e-6 * np.abs(P).max())
    np.testing.assert_allclose(g, -P @ (z - m), rtol=1e-6, atol=1e-6 * np.abs(g).max())


def test_grad_hess_guard_at_a_hard_bound_is_finite():
    h = 1e-3
    t = _Counted(lambda u: np.where(u[:, 0] < -0.5 * h, -np.inf,
                                    -0.5 * (u[:, 0] ** 2 + u[:, 1] ** 2 / 4)))
    f0, g, H, ok = grad_hess(t, np.zeros(2), h)
    assert not ok and np.all(np.isfinite(H)) and np.all(np.isfinite(g))
    assert H[0, 0] == pytest.approx(-1 / h**2)
    assert H[1, 1] == pytest.approx(-0.25, rel=1e-6)


def test_newton_reaches_the_mode_of_an_ill_conditioned_gaussian_in_few_sets():
    m, C = _correlated(cond=1e4)
    P = np.linalg.inv(C)
    f = lambda u: -0.5 * np.einsum("ni,ij,nj->n", u - m, P, u - m)  # noqa: E731
    t = _Counted(f)
    r = newton(t, np.zeros(m.size))
    sd = np.sqrt(np.diag(C))
    assert r.converged
    assert np.max(np.abs(r.z - m) / sd) < 0.01
    np.testing.assert_allclose(-np.linalg.inv(r.H), C, rtol=1e-4, atol=1e-6 * C.max())
    # L-BFGS-B on the same target, same start: Newton must need far fewer sets
    t2 = _Counted(f)
    optimise(t2, np.zeros(m.size))
    assert t.n * 3 <= t2.n, (t.n, t2.n)


def test_newton_on_a_skewed_density_finds_the_analytic_mode():
    # Gamma(a, b) in log coordinates u = log x: log p = a u - b e^u, mode u = log(a / b)
    a, b = 400.0, 2.0
    t = _Counted(lambda u: a * u[:, 0] - b * np.exp(u[:, 0]))
    r = newton(t, np.array([np.log(a / b) + 1.0]))     # 20 sd from the mode
    assert r.converged
    assert r.z[0] == pytest.approx(np.log(a / b), abs=0.01 / np.sqrt(a))
    assert r.H[0, 0] == pytest.approx(-a, rel=1e-3)    # curvature at the mode: -b e^u = -a


def test_newton_steps_shorten_at_a_wall_and_never_return_nan():
    # support x >= 0 with the mode at 1.5 (sd 0.5), NaN beyond 5; a start at 4.8
    def f(u):
        x = u[:, 0]
        v = -0.5 * ((x - 1.5) / 0.5) ** 2
        return np.where(x < 0, -np.inf, np.where(x > 5, np.nan, v))
    r = newton(_Counted(f), np.array([4.8]))
    assert r.z[0] == pytest.approx(1.5, abs=1e-3) and r.f == pytest.approx(0.0, abs=1e-6)
    r = newton(_Counted(f), np.array([-1.0]))        # start outside: the L-BFGS-B rescue
    assert r.f == BIG or r.z[0] == pytest.approx(1.5, abs=1e-3)


class _PointwiseTarget:
    """TargetZ-like: N(0, C) over n_obs independent pieces (pointwise terms)."""

    def __init__(self, C, n_obs=50):
        self.P = np.linalg.inv(C)
        self.n_obs = n_obs

    def batch_pointwise(self, u):
        u = np.atleast_2d(u)
        v = -0.5 * np.einsum("ni,ij,nj->n", u, self.P, u)
        return v, np.repeat(v[:, None] / self.n_obs, self.n_obs, axis=1)


@pytest.mark.parametrize("seed", [0, 1])
def test_proposal_stays_small_when_the_laplace_fit_is_good(seed):
    C = np.array([[1.0, 0.6], [0.6, 2.0]])
    tz = _PointwiseTarget(C)
    z, tgt, ll, L, lw, khat, p, ess = _proposal(tz, np.zeros(2), -np.linalg.inv(C),
                                                np.random.default_rng(seed), 300, 2000, 400)
    assert z.shape[0] == 400 and khat <= 0.7 and ess >= 150
    assert ll.shape == (400, 50) and p.sum() == pytest.approx(1.0)


def test_proposal_grows_when_the_laplace_covariance_is_too_narrow():
    # the Hessian claims 10x the true precision: the t proposal's tails are too light,
    # the weights heavy-tailed (k > 0.7 or a small ESS): more draws, up to the cap
    C = np.eye(2)
    tz = _PointwiseTarget(C)
    z, *_, khat, p, ess = _proposal(tz, np.zeros(2), -10 * np.eye(2),
                                    np.random.default_rng(0), 300, 1600, 400)
    assert z.shape[0] > 400
    assert z.shape[0] == 1600 or (khat <= 0.7 and ess >= 150)


def test_batch_target_is_still_a_wall_outside():
    t = BatchTarget(lambda u: np.where(u[:, 0] > 0, -u[:, 0], np.nan))
    assert t(np.array([-1.0])) == BIG


def _power_law_ridge(sigma):
    """High-SNR least squares of y = a x^b (Eq. 8's gamma |x|^alpha over a component
    test's amplitudes) in O(1) coordinates u = (log10 a - 7.7, b - 2): a thin curved
    ridge (correlation 0.9997) whose across-ridge sd (~1e-8 at sigma = 1e-7) lies below
    the per-axis stencil's floor of 1e-7. Mode and covariance from scipy's
    least_squares with the exact Jacobian (independent of calib.laplace)."""
    from scipy.optimize import least_squares

    x = np.linspace(1e-4, 6e-4, 200)
    y = 5e7 * x**2 + sigma * np.random.default_rng(1).standard_normal(x.size)

    def model(u):
        u = np.atleast_2d(u)
        with np.errstate(over="ignore", invalid="ignore"):
            return 10.0 ** (7.7 + u[:, :1]) * x[None] ** (2.0 + u[:, 1:2])

    def f(u):
        v = -0.5 * np.sum((y - model(u)) ** 2, axis=1) / sigma**2
        return np.where(np.isfinite(v), v, -np.inf)

    def jac(u):
        m = model(u)[0]
        return -np.stack([np.log(10.0) * m, m * np.log(x)], axis=1) / sigma

    r = least_squares(lambda u: (y - model(u)[0]) / sigma, [0.0, 0.0], jac=jac,
                      xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return f, r.x, np.linalg.inv(r.jac.T @ r.jac)


@pytest.mark.parametrize("start", [[0.3, -0.5], [-0.5, 0.5], [1.0, -1.0]])
def test_newton_converges_on_a_thin_high_snr_ridge(start):
    # the per-axis stencil alone stopped ~125 sd from this mode after its 8 steps
    # (7.7e3 short in log density); whitened steps along the ridge reach it
    f, mode, C = _power_law_ridge(1e-7)
    r = newton(_Counted(f), np.array(start))
    assert r.converged and r.H is not None
    d = np.linalg.solve(np.linalg.cholesky(C), r.z - mode)   # whitened distance (sd)
    assert np.linalg.norm(d) < 0.01
    np.testing.assert_allclose(-np.linalg.inv(r.H), C, rtol=0.02)


@pytest.mark.parametrize("start", [[-1.2, 1.0], [2.0, -1.0]])
def test_newton_on_the_rosenbrock_valley_returns_the_mode_and_its_hessian(start):
    # log f = -s (100 (u1 - u0^2)^2 + (1 - u0)^2): mode (1, 1), Hessian there
    # -s [[802, -400], [-400, 200]] (analytic). From (-1.2, 1) the steps leave for the
    # L-BFGS-B rescue; its point is polished by Newton, so the answer carries the Hessian
    # (the Laplace one) instead of none
    s = 1e4
    t = _Counted(lambda u: -s * (100 * (u[:, 1] - u[:, 0] ** 2) ** 2 + (1 - u[:, 0]) ** 2))
    r = newton(t, np.array(start))
    H = -s * np.array([[802.0, -400.0], [-400.0, 200.0]])
    C = np.linalg.inv(-H)
    d = np.linalg.solve(np.linalg.cholesky(C), r.z - 1.0)
    assert r.converged and r.H is not None
    assert np.linalg.norm(d) < 0.01
    np.testing.assert_allclose(r.H, H, rtol=0.01)
