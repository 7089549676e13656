"""calib.discrepancy.fitting's warm-start screen re-fits the current model's parameters
per screened draw of the new element's (``_profiled``): on a Gaussian posterior the known
columns reach their conditional mode given the held new ones, and the screen keeps such
a profiled draw over the unprofiled plateau."""

import numpy as np

from calib.discrepancy.fitting import _profiled, _warm_starts
from calib.likelihood import Likelihood
from calib.posterior import LogPosterior
from calib.space import ParameterSpace
from sim.effects.base import Prior

PRIOR_SD = 100.0


class _Gauss(Likelihood):
    param_names = ("a", "b", "e")

    def __init__(self, m, A):
        self.m, self.A = m, A

    def log_likelihood_pointwise(self, theta_full):
        r = np.asarray(theta_full) - self.m
        return (-0.5 * np.einsum("ni,ij,nj->n", r, self.A, r))[:, None]

    def predict(self, theta_full, rng=None):
        return {"y": np.asarray(theta_full)[:, :1]}

    def observed(self):
        return {"y": np.zeros(1)}

    def obs_shapes(self):
        return {"y": (1,)}


def _problem():
    # a, b (the current model's stiffness and damping) strongly coupled to e (the new
    # element), as a missing effect's linear part is absorbed by k_d and c
    m = np.array([1.0, -2.0, 3.0])
    sd = np.array([0.01, 0.02, 0.05])
    C = np.array([[1.0, -0.7, 0.9], [-0.7, 1.0, -0.8], [0.9, -0.8, 1.0]])  # eig >= 0.08
    A = np.linalg.inv(C * np.outer(sd, sd))
    space = ParameterSpace([(n, Prior("normal", (0.0, PRIOR_SD))) for n in "abe"])
    return m, A, LogPosterior(space, _Gauss(m, A))


def test_profiled_known_columns_reach_their_conditional_mode():
    m, A, lp = _problem()
    D = np.eye(2) / PRIOR_SD**2
    th = np.array([[0.9, -1.9, e] for e in (2.9, 3.0, 3.2)])
    out = _profiled(lp, th, [0, 1])
    for row, e in zip(out, th[:, 2], strict=True):
        want = np.linalg.solve(A[:2, :2] + D, A[:2, :2] @ m[:2] - A[:2, 2] * (e - m[2]))
        np.testing.assert_allclose(row[:2], want, rtol=0, atol=1e-6)
        assert row[2] == e  # the new element's column is held


def test_screen_keeps_a_profiled_draw_over_the_unprofiled_ones():
    # with a, b held at values that absorbed e (the current MAP), the best screened draw
    # is worse than the same draws after re-fitting a, b: the kept start is a profiled one
    m, A, lp = _problem()
    start = {"a": 0.95, "b": -1.9}
    kw = dict(n_screen=32, n_keep=1)
    kept = _warm_starts(lp, start, np.random.default_rng(0), **kw)[0]
    plain = _warm_starts(lp, start, np.random.default_rng(0), n_profile=0, **kw)[0]
    assert lp.evaluate(kept[None])[0][0] > lp.evaluate(plain[None])[0][0] + 10.0
    assert (kept[0], kept[1]) != (start["a"], start["b"])
    assert (plain[0], plain[1]) == (start["a"], start["b"])


class _Constrained(_Gauss):
    """A Gaussian over (a, e) that is -inf outside e > E_MIN: a joint constraint that
    ~10 % of the prior draws of e (standard normal) satisfy, as Bouc-Wen's
    -beta < gamma_bw <= beta does of its independent priors."""

    param_names = ("a", "e")
    E_MIN = 1.2816  # the standard normal's 0.9 quantile

    def log_likelihood_pointwise(self, theta_full):
        t = np.asarray(theta_full)
        out = super().log_likelihood_pointwise(t)
        out[t[:, 1] <= self.E_MIN] = -np.inf
        return out


def test_screen_redraws_inadmissible_points_until_it_has_its_draws():
    m, A = np.array([1.0, 1.5]), np.diag([1e4, 1e2])
    space = ParameterSpace([("a", Prior("normal", (0.0, 10.0))),
                            ("e", Prior("normal", (0.0, 1.0)))])
    lp = LogPosterior(space, _Constrained(m, A))
    n = 24
    # every kept point (n_keep = all of them) is admissible: the screen had n + 2
    # finite points; without the redraw ~90 % of them are -inf
    kept = _warm_starts(lp, {"a": 1.0}, np.random.default_rng(1), n_screen=n,
                        n_keep=n + 2, n_profile=0)
    assert len(kept) == n + 2
    assert all(k[1] > _Constrained.E_MIN and k[0] == 1.0 for k in kept)
    plain = _warm_starts(lp, {"a": 1.0}, np.random.default_rng(1), n_screen=n,
                         n_keep=n + 2, n_profile=0, max_rounds=0)
    n_plain = sum(np.isfinite(lp.evaluate(k[None])[0][0]) for k in plain)
    assert n_plain < n / 2
    # the screened points of e follow the prior restricted to the admissible region:
    # their mean is the truncated normal's, E[e | e > 1.2816] = phi(1.2816) / 0.1 = 1.755
    e = np.array([k[1] for k in _warm_starts(lp, {"a": 1.0}, np.random.default_rng(2),
                                             n_screen=2000, n_keep=2002, n_profile=0)])
    from scipy import stats
    want = stats.norm.pdf(_Constrained.E_MIN) / stats.norm.sf(_Constrained.E_MIN)
    # the two quantile rows (0.05, 0.5) are redrawn as well; se of the mean ~0.4/sqrt(2000)
    assert abs(e.mean() - want) < 4 * e.std() / np.sqrt(e.size)


class _Counting(_Constrained):
    E_MIN = 4.5  # P(e > 4.5) = 3e-6: no admissible draw in any feasible budget

    def __init__(self, m, A):
        super().__init__(m, A)
        self.n_sets = 0

    def log_likelihood_pointwise(self, theta_full):
        self.n_sets += np.shape(theta_full)[0]
        return super().log_likelihood_pointwise(theta_full)


def test_screen_redraw_is_bounded_where_nothing_is_admissible():
    lik = _Counting(np.array([1.0, 5.0]), np.diag([1e4, 1e2]))
    space = ParameterSpace([("a", Prior("normal", (0.0, 10.0))),
                            ("e", Prior("normal", (0.0, 1.0)))])
    lp = LogPosterior(space, lik)
    n = 30
    kept = _warm_starts(lp, {"a": 1.0}, np.random.default_rng(0), n_screen=n, n_keep=1,
                        n_profile=0)
    assert len(kept) == 1 and kept[0][0] == 1.0
    assert 2 * (n + 2) <= lik.n_sets <= 16 * (n + 2)  # it tried, within its budget
