"""Gaussian expectations of memoryless isolator forces (statistical linearisation).

For a zero-mean stationary Gaussian response, the relative displacement dx and velocity dv
across the isolator are *independent* (E[dx dv] = d/dt E[dx^2] / 2 = 0) with standard
deviations sigma_x (m) and sigma_v (m/s). The Atalik-Utku / Stein identities give the
mean-square-optimal linear replacement of a memoryless force G(dx, dv):

    k_eq = E[dx G] / sigma_x^2 (= E[dG/d(dx)] for differentiable G),
    c_eq = E[dv G] / sigma_v^2 (= E[dG/d(dv)]).

The expectations are computed with a *split* (half-range) Gauss-Hermite rule in the
standard variable u ~ N(0, 1): the Gauss rule of the weight phi(u) on [0, inf)
(the half-range Hermite rule of Steen, Byrne & Gelbard, 1969), mirrored to (-inf, 0].
With n nodes per half line it integrates exactly every function that is a polynomial of
degree <= 2n - 1 on each side of u = 0, so kinked and discontinuous laws at dx = 0 or
dv = 0 -- |dx|^alpha power laws, Coulomb friction F sign(dv) -- are integrated as
accurately as smooth ones (a full-range Gauss-Hermite rule converges only algebraically
on them). A law smoothed over a width eps (``CoulombFriction``'s tanh(dv / v_eps)) is
integrated with an extra error of order (eps / sigma)^2 of the friction term. For
non-integer powers (Eq. 8 with non-integer alpha) the relative error of E|u|^(alpha+1)
with 8, 12, 16 nodes per half line is 4.6e-6, 6.9e-7, 1.8e-7 at alpha = 1.2 and
4.5e-7, 3.0e-8, 4.5e-9 at alpha = 2.5 (8 is the default of ``equivalent_linearization``).

The rule's recurrence coefficients are obtained by the discretised Stieltjes procedure
(Gautschi, "Orthogonal Polynomials: Computation and Approximation", 2004, §2.2) on a
1200-point composite Gauss-Legendre discretisation of phi on [0, 12] (mass beyond 12
standard deviations: 2e-33), then nodes and weights by Golub-Welsch.
"""

from __future__ import annotations

import functools

import numpy as np

from ..errors import ParameterError

__all__ = ["split_gauss_hermite", "gaussian_moments", "structure_of", "wen_coefficients"]


@functools.cache
def _half_rule(n: int) -> tuple[np.ndarray, np.ndarray]:
    xg, wg = np.polynomial.legendre.leggauss(20)
    edges = np.linspace(0.0, 12.0, 61)
    a, b = edges[:-1, None], edges[1:, None]
    x = (0.5 * (b - a) * xg + 0.5 * (a + b)).ravel()
    w = (0.5 * (b - a) * wg).ravel() * np.exp(-0.5 * x**2) / np.sqrt(2.0 * np.pi)
    alpha = np.zeros(n)
    beta = np.zeros(n)
    p_prev = np.zeros_like(x)
    p = np.ones_like(x)
    nrm_prev = 1.0
    for k in range(n):
        nrm = np.sum(w * p * p)
        alpha[k] = np.sum(w * x * p * p) / nrm
        beta[k] = nrm if k == 0 else nrm / nrm_prev
        p_next = (x - alpha[k]) * p - (beta[k] if k > 0 else 0.0) * p_prev
        p_prev, p, nrm_prev = p, p_next, nrm
    J = np.diag(alpha) + np.diag(np.sqrt(beta[1:]), 1) + np.diag(np.sqrt(beta[1:]), -1)
    nodes, vec = np.linalg.eigh(J)
    weights = beta[0] * vec[0] ** 2
    return nodes, weights


def split_gauss_hermite(n_half: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Nodes u and weights w (each shape (2 n_half,)) with sum w g(u) ~ E[g(u)], u ~ N(0,1).

    Exact for piecewise polynomials of degree <= 2 n_half - 1 on u < 0 and u > 0
    (module docstring). Weights sum to 1; the rule is symmetric (nodes -u_i and u_i).
    """
    if isinstance(n_half, bool) or not isinstance(n_half, int | np.integer) or \
            not 2 <= n_half <= 40:
        raise ParameterError("n_quad", "an integer in [2, 40] (nodes per half line)", n_half)
    u, w = _half_rule(int(n_half))
    return np.concatenate([-u[::-1], u]), np.concatenate([w[::-1], w])


def _force(parts, theta, dx, dv):
    """Sum of the memoryless elements' numpy forces; theta (..., n_params) of the isolator."""
    total = 0.0
    for e, sl in parts:
        total = total + e.force(theta[..., sl], dx, dv)
    return total


def structure_of(parts, theta, sigma_x, sigma_v) -> tuple[bool, bool, bool]:
    """(additive, depends on dx, depends on dv) of G_nl at 12 seeded probe points.

    theta (N, n_params), sigma_x, sigma_v (N,) (probe scales). ``additive``: G(dx, dv) =
    g1(dx) + g2(dv) for every set (every built-in memoryless element), so two 1-D
    quadratures replace a 2-D tensor grid; a part that does not vary at any probe point
    (e.g. dv for the Eq. 8 power law) is skipped. At most 64 sets (evenly spaced through
    the batch) are probed: the structure of a law does not depend on its parameters.
    """
    if theta.shape[0] > 64:
        sel = np.linspace(0, theta.shape[0] - 1, 64).astype(int)
        theta, sigma_x, sigma_v = theta[sel], sigma_x[sel], sigma_v[sel]
    r = np.random.default_rng(20240613).standard_normal((2, 12)) * 2.0
    x = sigma_x[:, None] * r[0]
    v = sigma_v[:, None] * r[1]
    t = theta[:, None, :]
    with np.errstate(all="ignore"):
        g = _force(parts, t, x, v)
        g1 = _force(parts, t, x, 0.0 * v)
        g2 = _force(parts, t, 0.0 * x, v)
        g0 = _force(parts, t, 0.0 * x, 0.0 * v)
        d = np.abs(g - g1 - g2 + g0)
        scale = np.abs(g) + np.abs(g1) + np.abs(g2) + np.abs(g0) + 1e-300
        fin = np.isfinite(scale)
        additive = bool(np.all((np.isfinite(d) & (d <= 1e-9 * scale)) | ~fin))
        dep_x = bool(np.any(~fin | ~(np.abs(g1 - g0) <= 1e-12 * scale)))
        dep_v = bool(np.any(~fin | ~(np.abs(g2 - g0) <= 1e-12 * scale)))
    return additive, dep_x or not additive, dep_v or not additive


def gaussian_moments(parts, theta, sigma_x, sigma_v, rule, additive: bool = False,
                     dep_x: bool = True, dep_v: bool = True):
    """Statistical-linearisation moments of the memoryless force G_nl of ``parts``.

    Args:
        parts: sequence of (element, theta slice) of the memoryless non-linear elements.
        theta: (N, n_params) isolator parameter sets.
        sigma_x, sigma_v: (N,) standard deviations of dx (m) and dv (m/s), > 0.
        rule: (u, w) from :func:`split_gauss_hermite`.
        additive: use two 1-D quadratures (G = g1(dx) + g2(dv)); else a 2-D tensor grid.
        dep_x, dep_v: with ``additive``, whether g1 / g2 are non-constant (else skipped).

    Returns:
        (k_nl N/m, c_nl N s/m, e_rr N^2): k_nl = E[dx G]/sigma_x^2, c_nl = E[dv G]/sigma_v^2
        and e_rr = E[(G - k_nl dx - c_nl dv)^2], the mean-square linearisation residual
        under the Gaussian measure; each shape (N,). Non-finite values are returned as is
        (the caller flags them).
    """
    u, w = rule
    t = theta[:, None, :]
    sx, sv = sigma_x[:, None], sigma_v[:, None]
    if additive:
        Nn = theta.shape[0]
        zero = np.zeros(Nn)
        g0 = np.asarray(_force(parts, theta, zero, zero), float) + zero
        k, c = zero.copy(), zero.copy()
        m1 = m2 = e1 = e2 = zero
        if dep_x:
            x = sx * u
            r1 = _force(parts, t, x, 0.0 * x) - g0[:, None]
            k = np.sum(w * u * r1, axis=-1) / sigma_x
            r1 = r1 - k[:, None] * x
            m1, e1 = np.sum(w * r1, axis=-1), np.sum(w * r1**2, axis=-1)
        if dep_v:
            v = sv * u
            r2 = _force(parts, t, 0.0 * v, v) - g0[:, None]
            c = np.sum(w * u * r2, axis=-1) / sigma_v
            r2 = r2 - c[:, None] * v
            m2, e2 = np.sum(w * r2, axis=-1), np.sum(w * r2**2, axis=-1)
        # residual r = g0 + r1(dx) + r2(dv): E[r^2] with independent dx, dv
        err = g0**2 + e1 + e2 + 2.0 * (g0 * m1 + g0 * m2 + m1 * m2)
        return k, c, err
    x = sx[:, :, None] * u[:, None]
    v = sv[:, :, None] * u[None, :]
    W = w[:, None] * w[None, :]
    g = _force(parts, theta[:, None, None, :], x, v)
    k = np.sum(W * u[:, None] * g, axis=(-2, -1)) / sigma_x
    c = np.sum(W * u[None, :] * g, axis=(-2, -1)) / sigma_v
    r = g - k[:, None, None] * x - c[:, None, None] * v
    return k, c, np.sum(W * r**2, axis=(-2, -1))


def wen_coefficients(beta, gamma_bw, n, sigma_v, sigma_z, r_vz, rule):
    """Wen's (1980) statistical linearisation of the Bouc-Wen state equation (A = 1).

    dz/dt = dv - beta |dv| |z|^(n-1) z - gamma_bw dv |z|^n  ~  C_e dv + K_e z with
    C_e = E[d(dz/dt)/d(dv)], K_e = E[d(dz/dt)/dz] for jointly Gaussian zero-mean (dv, z)
    (Atalik-Utku). The inner expectation over dv given z is closed-form
    (dv | z ~ N(mu, s^2), mu = rho sigma_v z / sigma_z, s = sigma_v sqrt(1 - rho^2):
    E[sign dv | z] = erf(mu / (s sqrt 2)), E[|dv| | z] = s sqrt(2/pi) exp(-mu^2/2s^2) +
    mu erf(mu / (s sqrt 2))); the outer one over z uses the split rule (kink of |z|^n at
    z = 0). For n = 1 this reproduces Wen's closed form
    C_e = 1 - sqrt(2/pi) (beta E[dv z]/sigma_v + gamma_bw sigma_z),
    K_e = -sqrt(2/pi) (beta sigma_v + gamma_bw E[dv z]/sigma_z).

    Args: arrays of shape (N,): beta, gamma_bw (m^-n), n (1), sigma_v (m/s), sigma_z (m),
    r_vz = E[dv z] (m^2/s); rule from :func:`split_gauss_hermite`.
    Returns: (C_e (1), K_e (1/s)), shape (N,).
    """
    from scipy.special import erf

    u, w = rule
    rho = np.clip(r_vz / (sigma_v * sigma_z), -1.0 + 1e-12, 1.0 - 1e-12)
    z = sigma_z[:, None] * u
    mu = (rho * sigma_v / sigma_z)[:, None] * z
    s = (sigma_v * np.sqrt(1.0 - rho**2))[:, None]
    ef = erf(mu / (s * np.sqrt(2.0)))
    e_abs = s * np.sqrt(2.0 / np.pi) * np.exp(-0.5 * (mu / s) ** 2) + mu * ef
    nn = n[:, None]
    az = np.abs(z)
    azn1 = az ** (nn - 1.0)
    C_e = 1.0 - beta * np.sum(w * ef * azn1 * z, -1) - gamma_bw * np.sum(w * az**nn, -1)
    K_e = -nn[:, 0] * (beta * np.sum(w * e_abs * azn1, -1)
                       + gamma_bw * np.sum(w * mu * azn1 * np.sign(z), -1))
    return C_e, K_e
