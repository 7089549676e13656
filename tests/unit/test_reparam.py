"""Sampling coordinates of Eq. 8 (calib.reparam): bijection, log-Jacobian against finite
differences, the pivots are equivalent stiffnesses (Gaussian absolute moment by
quadrature) at the linear model's r.m.s. deflections (white-noise variance closed form),
and sampling in them gives the same posterior as sampling (k_d, c, alpha, eps_gamma)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import integrate

from calib.models import builtin_spec
from calib.paper import load_bundled
from calib.problem import CalibrationProblem
from calib.reparam import PowerLawPivots, TransformedPosterior, log_gauss_coef
from calib.sampling import sample
from sim.dataset import ModalTable

LEVELS = [0.05, 0.2, 0.5, 1.0, 2.0]


def _problem(gamma_ref_m=1e-5):
    ds = load_bundled("sdof-isolator-1")
    t = ModalTable(level_rms_n=LEVELS, mode=[1] * 5, frequency_hz=[39.0] * 5,
                   damping_ratio=[0.068] * 5)
    return CalibrationProblem(dataclasses.replace(ds, modal=t),
                              builtin_spec("paper", model_error=False,
                                           gamma_ref_m=gamma_ref_m))


def _fd_logdet(T, z, h=1e-6):
    J = np.empty((z.size, z.size))
    for j in range(z.size):
        d = np.zeros(z.size)
        d[j] = h * max(abs(z[j]), 1.0)
        J[:, j] = (T.to_model(z + d)[0] - T.to_model(z - d)[0]) / (2 * d[j])
    return math.log(abs(np.linalg.det(J)))


@pytest.mark.parametrize("ref", [1e-5, None])
def test_bijection_and_log_jacobian(ref):
    T = PowerLawPivots(0, 2, 3, 4e-7, 1.6e-5, ref)
    theta = np.array([[8.1e4, 44.7, 2.0, 0.04], [5e4, 10.0, 1.3, -0.04], [2e5, 80.0, 3.2, 0.004]])
    if ref is None:  # the same stiffness changes as raw gamma (N/m^alpha)
        theta[:, 3] *= theta[:, 0] / 1e-5 ** (theta[:, 2] - 1)
    z = T.to_sampling(theta)
    back, lj = T.to_model(z)
    assert np.allclose(back, theta, rtol=1e-10, atol=0)
    assert np.array_equal(z[:, 1:3], theta[:, 1:3])  # c, alpha copied
    for i in range(3):
        assert lj[i] == pytest.approx(_fd_logdet(T, z[i]), abs=1e-5)


def test_gauss_coefficient_is_the_absolute_moment():
    """c(alpha) = E[|x|^(alpha+1)] / sigma^(alpha+1) for x ~ N(0, sigma^2): the factor
    of the Gaussian linearisation k_eq = k_d - gamma c(alpha) sigma^(alpha-1)."""
    for a in (1.3, 2.0, 2.7):
        m, _ = integrate.quad(lambda x, a=a: abs(x) ** (a + 1) * math.exp(-x * x / 2)
                              / math.sqrt(2 * math.pi), -np.inf, np.inf)
        assert math.exp(log_gauss_coef(a)) == pytest.approx(m, rel=1e-8)


def test_problem_pivots_are_linear_rms_deflections_and_k_eq():
    pb = _problem()
    T = pb.sampling_transform
    assert isinstance(T, PowerLawPivots)
    m = float(pb.rig.m1)
    w = 2 * math.pi * 39.0
    k, c = m * w * w, 2 * 0.068 * m * w
    # white force G0 = F^2 / 1024 N^2/Hz on 0-1024 Hz >> f_n: sigma^2 = G0 / (4 k c)
    for F, s in ((LEVELS[0], T.sigma_lo_m), (LEVELS[-1], T.sigma_hi_m)):
        assert s == pytest.approx(math.sqrt(F * F / 1024.0 / (4 * k * c)), rel=1e-3)
    kd, a, eps = 8.1e4, 2.0, 0.04
    # eps_gamma's reference deflection: the data's largest r.m.s. deflection (data priors)
    gamma = eps * kd / pb.spec.gamma_ref_m ** (a - 1)
    z = T.to_sampling(np.array([kd, 44.7, a, eps]))
    coef = math.sqrt(2) ** (a + 1) * math.gamma(a / 2 + 1) / math.sqrt(math.pi)
    assert z[0] == pytest.approx(kd - gamma * coef * T.sigma_lo_m ** (a - 1), rel=1e-12)
    assert z[3] == pytest.approx(kd - gamma * coef * T.sigma_hi_m ** (a - 1), rel=1e-12)
    assert _problem(None).sampling_transform.gamma_ref_m is None  # raw gamma too


def test_transformed_density_is_model_density_plus_log_jacobian():
    pb = _problem()
    T = pb.sampling_transform
    lz = TransformedPosterior(pb.log_post, T)
    th = np.array([[8.1e4, 44.7, 2.0, 0.04], [8.1e4, 44.7, 0.5, 0.04]])  # 2nd: alpha < 1
    z = T.to_sampling(th)
    a, _, _ = lz.evaluate(z)
    b, _, _ = pb.log_post.evaluate(th)
    assert a[0] == pytest.approx(b[0] + T.to_model(z)[1][0], rel=1e-12)
    assert a[1] == -np.inf and b[1] == -np.inf


def test_same_posterior_with_and_without_pivot_coordinates():
    """Both chains (fixed length, 4 ensembles) target the same posterior: the alpha and
    eps_gamma quantiles agree within Monte-Carlo error (5 sd of the difference)."""
    pb = _problem()
    truth = np.array([8.1e4, 44.7, 2.0, 3e8 * 1e-5 / 8.1e4])
    syn = pb.with_observed(pb.simulate(truth, rng=1))
    rng = np.random.default_rng(0)
    init = truth * (1 + 1e-3 * rng.standard_normal((4, 16, 4)))
    q = {}
    for name, T in (("plain", None), ("pivots", syn.sampling_transform)):
        r = sample(syn.log_post, n_steps=2500, n_ensembles=4, n_walkers=16, init=init,
                   seed=3, transform=T, burn=500)
        x = r.get_chain()  # model coordinates either way
        q[name] = x
    for j in (2, 3):
        qs = {n: np.quantile(v[..., j], [0.1, 0.5, 0.9]) for n, v in q.items()}
        # MC sd of a central quantile ~ 1.25 sd sqrt(tau / N), tau ~ 50 steps (measured),
        # N = 2000 kept steps x 64 walkers; 3.5 sd of the difference of two runs. (Without
        # the log-Jacobian alpha's quantiles move by ~0.04, 1.7x this bound.)
        sd = 1.25 * np.std(q["plain"][..., j]) * math.sqrt(50 / (2000 * 64))
        assert np.all(np.abs(qs["plain"] - qs["pivots"]) < 3.5 * math.sqrt(2) * sd), (j, qs)
