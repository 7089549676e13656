"""Sampling coordinates of the Eq. 8 posterior (private to the sampler; nothing reported).

Why: with the modal-table likelihood the data fix the *equivalent* stiffness
k_eq(sigma) = k_d - gamma c(alpha) sigma^(alpha-1) (c(alpha) = 2^((alpha+1)/2)
Gamma(alpha/2 + 1) / sqrt(pi), the Gaussian linearisation of Eq. 8) at the r.m.s.
deflections sigma of the levels to ~0.1 %, while k_d (the sigma -> 0 extrapolation),
alpha and gamma (or eps_gamma) are each uncertain by far more. For fixed alpha the map
(k_d, gamma) -> (k_eq(sigma_lo), k_eq(sigma_hi)) is linear, but its matrix changes with
alpha: in (k_d, alpha, eps_gamma) the posterior is a curved ridge, which costs the
affine-invariant stretch move a longer autocorrelation time than an ellipse of the same
dimension. :class:`PowerLawPivots` samples (k_lo, c, alpha, k_hi) instead, the equivalent
stiffnesses at two data-derived deflections sigma_lo < sigma_hi (the linear model's
r.m.s. isolator deflections at the lowest and highest level, see
:func:`calib.problem.CalibrationProblem`), in which the posterior is close to an
ellipse. The density in the sampling coordinates carries the log-Jacobian, so the
posterior of (k_d, c, alpha, eps_gamma / gamma) is exactly the same; chains are converted
back before anything is reported (``calib.sampling.SamplingResult.get_chain``).

Measured (benchmarks/bench_calibrate.py problem, 4 ensembles x 32 walkers, 6000 steps,
tau on the last 4000): max tau over ensembles (k_d, c, alpha, eps_gamma) = (57, 48, 62, 63)
steps sampling (k_d, c, alpha, eps_gamma); (46, 48, 45, 43) sampling (k_lo, c, alpha,
k_hi); a 4-D standard Gaussian through the same engine gives (45, 47, 45, 48): the
ridge's excess is gone. A single pivot (eps at the geometric-mean deflection, times
c(alpha)) made it worse: (89, 53, 102, 104). Full adaptive run of the benchmark (stopping
rule 50 tau, R-hat < 1.01), calibrate seeds 0-3: 3300 / 3600 / 5200 / 4900 steps,
tau_max 61 / 62 / 97 / 71 sampling eps_gamma directly; 3000 / 2600 / 2800 / 2700 steps,
tau_max 48 / 48 / 51 / 46 in these coordinates (with the local-Gaussian starts of
``calib.problem._local_gaussian_init``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import gammaln

__all__ = ["PowerLawPivots", "log_gauss_coef"]


def log_gauss_coef(alpha):
    """log c(alpha), c = E[x |x|^(alpha-1) x] / sigma^(alpha+1) for Gaussian x:
    2^((alpha+1)/2) Gamma(alpha/2 + 1) / sqrt(pi) (as in the modal-table kernel)."""
    a = np.asarray(alpha, float)
    return 0.5 * (a + 1.0) * math.log(2.0) + gammaln(0.5 * a + 1.0) - 0.5 * math.log(math.pi)


class PowerLawPivots:
    """Bijection between model coordinates theta (the free parameters, ``space.names``
    order: k_d N/m, alpha, and eps_gamma (1) or gamma (N/m^alpha)) and sampling
    coordinates z in which k_d -> k_lo = k_eq(sigma_lo) and the power-law column ->
    k_hi = k_eq(sigma_hi) (both N/m); the other columns are copied.

    Args:
        i_k, i_alpha, i_g: columns of k_d, alpha and eps_gamma / gamma in theta.
        sigma_lo_m, sigma_hi_m: the two pivot deflections (m), 0 < lo < hi.
        gamma_ref_m: x_ref (m) when column ``i_g`` is eps_gamma = gamma x_ref^(alpha-1)
            / k_d; None when it is gamma itself.

    With G = eps k_d (eps mode) or gamma (raw), A = c(alpha) (sigma_lo / s)^(alpha-1),
    B = c(alpha) (sigma_hi / s)^(alpha-1) (s = x_ref, or 1 m raw): k_lo = k_d - G A,
    k_hi = k_d - G B; |d(k_lo, k_hi) / d(k_d, eps)| = k_d |B - A| (raw: |B - A|).
    """

    def __init__(self, i_k: int, i_alpha: int, i_g: int, sigma_lo_m: float,
                 sigma_hi_m: float, gamma_ref_m: float | None):
        self.i_k, self.i_alpha, self.i_g = int(i_k), int(i_alpha), int(i_g)
        self.sigma_lo_m, self.sigma_hi_m = float(sigma_lo_m), float(sigma_hi_m)
        if not 0.0 < self.sigma_lo_m < self.sigma_hi_m:
            raise ValueError("pivot deflections need 0 < sigma_lo < sigma_hi")
        self.gamma_ref_m = None if gamma_ref_m is None else float(gamma_ref_m)
        s = 1.0 if self.gamma_ref_m is None else self.gamma_ref_m
        self._l_lo = math.log(self.sigma_lo_m / s)
        self._l_hi = math.log(self.sigma_hi_m / s)

    def _ab(self, alpha):
        lc = log_gauss_coef(alpha)
        with np.errstate(over="ignore"):
            return (np.exp(lc + (alpha - 1.0) * self._l_lo),
                    np.exp(lc + (alpha - 1.0) * self._l_hi))

    def to_model(self, z):
        """z (..., n_free) -> (theta (..., n_free), log |d theta / d z| (...,))."""
        z = np.asarray(z, float)
        t = z.copy()
        A, B = self._ab(z[..., self.i_alpha])
        k_lo, k_hi = z[..., self.i_k], z[..., self.i_g]
        with np.errstate(all="ignore"):
            G = (k_lo - k_hi) / (B - A)
            kd = k_lo + G * A
            t[..., self.i_k] = kd
            if self.gamma_ref_m is None:
                t[..., self.i_g] = G
                lj = -np.log(np.abs(B - A))
            else:
                t[..., self.i_g] = G / kd
                lj = -np.log(np.abs(kd * (B - A)))
        return t, np.where(np.isfinite(lj), lj, -np.inf)

    def to_sampling(self, theta):
        """theta (..., n_free) -> z (..., n_free)."""
        t = np.asarray(theta, float)
        z = t.copy()
        A, B = self._ab(t[..., self.i_alpha])
        kd = t[..., self.i_k]
        G = t[..., self.i_g] if self.gamma_ref_m is None else t[..., self.i_g] * kd
        z[..., self.i_k] = kd - G * A
        z[..., self.i_g] = kd - G * B
        return z

    def describe(self) -> dict:
        """JSON-able description (HDF5 checkpoint config: a resume must use the same)."""
        return {"kind": "power-law pivots", "columns": [self.i_k, self.i_alpha, self.i_g],
                "sigma_lo_m": self.sigma_lo_m, "sigma_hi_m": self.sigma_hi_m,
                "gamma_ref_m": self.gamma_ref_m}


class TransformedPosterior:
    """A log posterior in sampling coordinates z: ``evaluate(z)`` = the model's
    ``log_post.evaluate(theta(z))`` + log |d theta / d z| (picklable; counts go to the
    wrapped posterior)."""

    def __init__(self, log_post, transform: PowerLawPivots):
        self.log_post, self.transform = log_post, transform
        self.n_obs = log_post.n_obs

    @property
    def counts(self):
        return self.log_post.counts

    @counts.setter
    def counts(self, value):
        self.log_post.counts = value

    @property
    def blobs_dtype(self):
        return self.log_post.blobs_dtype

    def evaluate(self, z):
        theta, lj = self.transform.to_model(z)
        lp, ll, c = self.log_post.evaluate(theta)
        return np.where(np.isfinite(lp), lp + lj, -np.inf), ll, c
