"""MAP + Laplace approximation with batched finite differences (one module, every user).

The log densities here are *batched*: ``f(x)`` takes ``(M, P)`` points and returns ``(M,)``
values, ``-inf`` outside the support (never NaN). Every derivative is a central finite
difference evaluated in ONE batched call (gradient: 2P + 1 points; Hessian: the 4-point
cross stencil, 4 P (P + 1) / 2 + 1 points), so a vectorised likelihood pays one call per
optimiser step instead of 2P + 1.

* :func:`optimise` -- minimise ``-log f`` from ``z0``: L-BFGS-B with the batched
  gradient, a Nelder-Mead rescue when L-BFGS-B fails (a wall or a non-smooth region);
  the support's -inf is a wall at ``+BIG``.
* :func:`hessian` -- the cross-stencil Hessian with a guard: when a stencil point leaves
  the support (a hard bound within ``h`` of the mode) the off-diagonal term is 0 and the
  diagonal one ``-1/h^2`` (tight towards the bound), never a NaN curvature.
* :func:`laplace` -- MAP in ``x = x0 + scale * z`` coordinates and the Laplace covariance
  ``-H^-1`` with the step refined to 0.2 posterior sd (the scale of the curvature that
  matters), for a plain log density in physical coordinates.
* :class:`TargetZ` / :func:`log_jacobian` -- a :class:`calib.posterior.LogPosterior` in
  *scaled unconstrained* coordinates (``ParameterSpace.to_unconstrained`` divided by a
  per-axis scale), the coordinates the discrepancy loop fits in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize
from scipy.special import expit

__all__ = ["BIG", "log_jacobian", "TargetZ", "BatchTarget", "optimise", "hessian",
           "grad_hess", "newton", "NewtonResult", "laplace", "LaplaceResult"]

#: the value of ``-log f`` outside the support (a wall for the optimisers)
BIG = 1e300


def log_jacobian(space, z):
    """log |d theta / d z| of ``space.from_unconstrained``, z (N, n) -> (N,)."""
    out = np.zeros(z.shape[0])
    for j, (lo, hi) in enumerate(space.bounds):
        s = z[:, j]
        if np.isfinite(lo) and np.isfinite(hi):
            e = expit(s)
            out += np.log(hi - lo) + np.log(np.maximum(e * (1 - e), 1e-300))
        elif np.isfinite(lo) or np.isfinite(hi):
            out += s
    return out


class BatchTarget:
    """A batched log density ``f`` ((M, P) -> (M,)) as the optimisers' target: ``batch``
    is ``f`` with non-finite values mapped to -inf; calling it on one point gives
    ``-log f`` (``BIG`` outside the support)."""

    def __init__(self, f):
        self.f = f

    def batch(self, u):
        v = np.asarray(self.f(np.atleast_2d(np.asarray(u, float))), float)
        return np.where(np.isfinite(v), v, -np.inf)

    def __call__(self, u):
        v = self.batch(u)[0]
        return float(-v) if np.isfinite(v) else BIG


class TargetZ(BatchTarget):
    """log posterior + log Jacobian in scaled unconstrained coordinates u = z / scale:
    z = ``space.to_unconstrained(theta)``; scale = 1 on log/logit axes and the prior's
    spread (84 % - 50 % quantile) on unbounded axes (e.g. Eq. 8 gamma ~ 1e9 N/m^2), so
    that finite differences and the optimiser see O(1) coordinates.

    Args:
        lp: :class:`calib.posterior.LogPosterior` (its ``space`` and ``evaluate``).
    """

    def __init__(self, lp):
        self.lp = lp
        sp = lp.space
        sc = np.ones(sp.n_free)
        for j, (lo, hi) in enumerate(sp.bounds):
            if not (np.isfinite(lo) or np.isfinite(hi)):
                q = sp.priors[j].ppf(np.array([0.5, 0.8413]))
                d = float(q[1] - q[0])
                sc[j] = d if np.isfinite(d) and d > 0 else 1.0
        self.scale = sc
        super().__init__(self._log_target)

    def to_u(self, theta):
        return self.lp.space.to_unconstrained(np.atleast_2d(theta)) / self.scale

    def to_theta(self, u):
        return self.lp.space.from_unconstrained(np.atleast_2d(u) * self.scale)

    def _log_target(self, u):
        return self.batch_pointwise(u)[0]

    def batch_pointwise(self, u):
        """(log target (M,), pointwise log-likelihood (M, n_obs)) at u (M, n): one call."""
        z = np.atleast_2d(np.asarray(u, float)) * self.scale
        th = self.lp.space.from_unconstrained(z)
        v, ll = self.lp.evaluate(th)[:2]
        return np.where(np.isfinite(v), v + log_jacobian(self.lp.space, z), -np.inf), ll


def optimise(target, z0, h=1e-5, *, maxiter: int = 1000, gtol: float = 1.0):
    """Minimise ``-log target`` from ``z0``.

    L-BFGS-B with a batched central-difference gradient (step ``h``, one vectorised call of
    2n + 1 points per step; one-sided on an axis whose other stencil point is outside the
    support). When it stops on "no reduction" with a gradient still above ``gtol`` (its
    first line-search step, of length ~1 in z, went into the -inf region), it restarts
    with 10x and 100x shorter first steps; Nelder-Mead from the best point when an
    L-BFGS-B search fails.

    Args:
        target: a :class:`BatchTarget` (``batch`` and ``__call__``).
        z0: (n,) start. h: finite-difference step (target coordinates).
        maxiter: L-BFGS-B iterations (Nelder-Mead gets twice as many).
        gtol: largest |d log target / dz| accepted at an L-BFGS-B optimum (at a mode of
            curvature -H the point is ~ gtol / H from it: 1e-3 sd for H = 1e6).

    Returns:
        (z, f): the best point and its ``-log target`` (``BIG``: no finite point found).
    """
    z0 = np.asarray(z0, float)
    n = z0.size
    E = np.eye(n) * h

    def fg(z):
        v = target.batch(np.vstack([z, z + E, z - E]))
        if not np.isfinite(v[0]):
            return BIG, np.zeros(n)
        vp, vm = v[1:n + 1], v[n + 1:]
        fp, fm = np.isfinite(vp), np.isfinite(vm)
        # one-sided differences where a stencil point left the support (a bound within h):
        # a zero gradient there would stop L-BFGS-B at a point that is not a mode
        g = np.where(fp & fm, (vp - vm) / (2 * h),
                     np.where(fp, (vp - v[0]) / h, np.where(fm, (v[0] - vm) / h, 0.0)))
        return -v[0], -g

    def lbfgs(zb, c):
        # in w with z = zb + c w: L-BFGS-B's first step has length ~1 in w, i.e. c in z
        r = optimize.minimize(lambda w: _scaled(fg(zb + c * w), c), np.zeros(n), jac=True,
                              method="L-BFGS-B", options={"maxiter": int(maxiter)})
        return r, zb + c * np.asarray(r.x, float)

    best = (z0, target(z0))
    for c in (1.0, 0.1, 0.01):
        try:
            r, z = lbfgs(best[0], c)
        except (ValueError, FloatingPointError):
            r = None
        if r is not None and np.isfinite(r.fun) and r.fun <= best[1]:
            best = (z, float(r.fun))
        if r is None or not r.success:
            break  # a failed search: Nelder-Mead below
        # "converged" with a large gradient: the line search's first step (length ~c)
        # hit the -inf wall and L-BFGS-B saw no reduction; retry with a 10x shorter one
        if best[1] < BIG and np.max(np.abs(fg(best[0])[1])) <= gtol:
            return best
    if r is not None and r.success and best[1] < BIG:
        return best
    try:
        r = optimize.minimize(target, best[0], method="Nelder-Mead",
                              options={"maxiter": 2 * int(maxiter), "xatol": 1e-6,
                                       "fatol": 1e-6})
        if np.isfinite(r.fun) and r.fun <= best[1]:
            best = (np.asarray(r.x, float), float(r.fun))
    except (ValueError, FloatingPointError):
        pass
    return best


def _scaled(fgz, c):
    f, g = fgz
    return f, c * g


def hessian(target, z, h=1e-3):
    """Hessian of ``log target`` at ``z`` by the 4-point cross stencil in ONE batched call.

    Args:
        target: anything with ``batch`` ((M, n) -> (M,) log density, -inf outside).
        z: (n,) point. h: step, scalar or (n,) per axis.

    Returns:
        (n, n) symmetric matrix, always finite (module docstring: the support guard).
    """
    z = np.asarray(z, float)
    n = z.size
    hv = np.broadcast_to(np.asarray(h, float), (n,))
    E = np.diag(hv)
    pts = [z]
    for i in range(n):
        for j in range(i, n):
            for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                pts.append(z + si * E[i] + sj * E[j])
    v = target.batch(np.array(pts))
    H = np.zeros((n, n))
    k = 1
    for i in range(n):
        for j in range(i, n):
            a, b, c, d = v[k:k + 4]
            k += 4
            if np.isfinite(a) and np.isfinite(b) and np.isfinite(c) and np.isfinite(d):
                H[i, j] = H[j, i] = (a - b - c + d) / (4 * hv[i] * hv[j])
            elif i == j:
                # a stencil point left the support (a hard bound within h of the mode):
                # a proposal built on it stays within ~h of the mode in that direction
                # (importance weights correct the rest); never a NaN curvature
                H[i, i] = -1.0 / (hv[i] * hv[i])
    return H


def grad_hess(target, z, h):
    """Gradient and Hessian of ``log target`` at ``z`` from ONE batched call of
    1 + 2n + n(n-1) points (n = 6: 43 instead of the cross stencil's 85): z, z +- h_i e_i
    and z +- (h_i e_i + h_j e_j) for i < j;
    H_ij = (f(++) + f(--) - f(+i) - f(-i) - f(+j) - f(-j) + 2 f0) / (2 h_i h_j), second
    order like the cross stencil. The support guard of :func:`hessian`: a stencil point
    outside gives a one-sided gradient, a zero off-diagonal term and a diagonal
    ``-1/h^2``.

    Returns:
        (f0, g (n,), H (n, n), ok): f0 = log target at z (-inf outside), ok: every
        stencil point was finite.
    """
    z = np.asarray(z, float)
    n = z.size
    hv = np.broadcast_to(np.asarray(h, float), (n,)).copy()
    E = np.diag(hv)
    iu, ju = np.triu_indices(n, 1)
    D = E[iu] + E[ju]
    v = target.batch(np.vstack([z, z + E, z - E, z + D, z - D]))
    f0, vp, vm = v[0], v[1:n + 1], v[n + 1:2 * n + 1]
    dp, dm = v[2 * n + 1:2 * n + 1 + iu.size], v[2 * n + 1 + iu.size:]
    if not np.isfinite(f0):
        return -np.inf, np.zeros(n), -np.eye(n), False
    fp, fm = np.isfinite(vp), np.isfinite(vm)
    H = np.zeros((n, n))
    both = fp & fm
    okd = np.isfinite(dp) & np.isfinite(dm) & both[iu] & both[ju]
    with np.errstate(invalid="ignore"):  # -inf - -inf where a point left: masked below
        g = np.where(both, (vp - vm) / (2 * hv),
                     np.where(fp, (vp - f0) / hv, np.where(fm, (f0 - vm) / hv, 0.0)))
        H[np.diag_indices(n)] = np.where(both, (vp - 2 * f0 + vm) / (hv * hv),
                                         -1.0 / (hv * hv))
        hij = (dp + dm - vp[iu] - vm[iu] - vp[ju] - vm[ju] + 2 * f0) / (2 * hv[iu] * hv[ju])
    H[iu, ju] = H[ju, iu] = np.where(okd, hij, 0.0)
    return float(f0), g, H, bool(np.all(np.isfinite(v)))


@dataclass
class NewtonResult:
    """:func:`newton`'s answer: ``z`` the mode, ``f`` = -log target there (``BIG``: no
    finite point), ``H`` the Hessian of log target at ``z`` (stencil step ``h``; None when
    the L-BFGS-B fallback produced ``z``), ``converged``: Newton decrement below ``tol``,
    ``n_iter``: Newton iterations."""

    z: np.ndarray
    f: float
    H: np.ndarray | None
    h: np.ndarray
    converged: bool
    n_iter: int


def newton(target, z0, *, h=1e-3, tol: float = 1e-4, maxiter: int = 8,
           fallback: bool = True) -> NewtonResult:
    """Maximise ``log target`` from ``z0`` by damped Newton steps on batched FD derivatives.

    Why: the loop's posteriors are close to Gaussian in the scaled unconstrained
    coordinates (many observations, few parameters), where Newton converges in a few
    steps; L-BFGS-B needs tens to hundreds of (2n + 1)-point gradients on the strongly
    correlated axes (a stiffness and the new element's), and its gtol in log-density
    units is no distance to the mode. Each step costs one :func:`grad_hess` call
    (1 + 2n + n(n-1) sets) and one batched line search of 4 sets (step 1, 1/4, 1/16,
    1/64 of the Newton step). A saddle or a non-concave region is handled by the
    absolute values of the curvature eigenvalues (floored at 1e-8 of the largest), so
    every step goes uphill. The stencil step follows the curvature: 0.2 posterior sd per
    axis from the previous Hessian (within [1e-7, 0.1]), so that the final Hessian is
    the Laplace one at the scale that matters (as :func:`laplace`).

    Stops when the Newton decrement lambda^2 = g' (-H)^-1 g (twice the expected gain to
    the mode of the local quadratic; lambda is the distance to it in sd units) is below
    ``tol`` -- 1e-4: 0.01 sd -- or when a step gained less than ``tol`` in log density
    (a flat, prior-dominated direction: a new element with no effect). ``fallback``:
    when no step improves while lambda^2 is still large (a wall, a non-smooth region),
    or after ``maxiter`` steps (8: a quadratic region is reached in <= 4 from a warm
    start; more means the Hessian does not describe the target, e.g. Bouc-Wen far from
    its mode), :func:`optimise` continues from the best point.
    """
    z = np.asarray(z0, float).copy()
    n = z.size
    hv = np.broadcast_to(np.asarray(h, float), (n,)).copy()
    alphas = np.array([1.0, 0.25, 1.0 / 16, 1.0 / 64])
    f0, g, H, _ = grad_hess(target, z, hv)
    if not np.isfinite(f0):
        if not fallback:
            return NewtonResult(z, BIG, None, hv, False, 0)
        zz, ff = optimise(target, z)
        return NewtonResult(zz, ff, None, hv, False, 0)
    it, lam2 = -1, np.inf
    for it in range(int(maxiter)):
        w, V, wa = _abs_eigh(H)
        p = V @ ((V.T @ g) / wa)
        lam2 = float(g @ p)
        hv_new = _axis_steps(V, wa)
        if lam2 < tol and np.all(w > 0):
            return NewtonResult(z, -f0, H, hv, True, it)
        trial = z + alphas[:, None] * p
        vt = target.batch(trial)
        k = int(np.argmax(np.where(np.isfinite(vt), vt, -np.inf)))
        if not (np.isfinite(vt[k]) and vt[k] > f0):
            break  # no step uphill: the FD noise floor or a wall
        z, gain = trial[k], float(vt[k] - f0)
        hv = hv_new
        f0, g, H, _ = grad_hess(target, z, hv)
        if not np.isfinite(f0):
            break
        if gain < tol:
            # a step that gains < tol in log density: a flat (prior-dominated) or
            # non-quadratic direction where lambda^2 stays large; the mode in log-density
            # terms is reached, and the t proposal + importance weights take it from here
            lam2 = min(lam2, gain)
            break
    w = np.linalg.eigvalsh(-0.5 * (H + H.T))
    conv = bool(np.all(w > 0) and lam2 < 100 * tol)
    it += 1
    if not conv and np.isfinite(f0):
        # the per-axis stencil failed (module doc of _whitened_newton): the same steps
        # with the stencil along the principal axes of the last Hessian
        z, f0, H, lam2, ok, k = _whitened_newton(target, z, f0, H, tol=tol,
                                                 maxiter=maxiter)
        it += k
        conv = bool(ok and lam2 < 100 * tol)
        if k:
            hv = _axis_steps(*_abs_eigh(H)[1:])
    if conv or not fallback:
        return NewtonResult(z, -f0 if np.isfinite(f0) else BIG, H, hv, conv, it)
    zz, ff = optimise(target, z)
    if not ff <= -f0:
        return NewtonResult(z, -f0, H, hv, False, it)
    # polish the rescue's point: L-BFGS-B stops on its relative reduction of -log f, far
    # (in sd) from the mode on a thin ridge (a component test at 1 mN noise: 2.3e3 short)
    f1, _, H1, _ = grad_hess(target, zz, hv)
    if not np.isfinite(f1):
        return NewtonResult(zz, ff, None, hv, False, it)
    z1, f1, H1, lam2, ok, k = _whitened_newton(target, zz, f1, H1, tol=tol,
                                               maxiter=maxiter)
    if not f1 >= -ff:
        return NewtonResult(zz, ff, None, hv, False, it)
    return NewtonResult(z1, -f1, H1, _axis_steps(*_abs_eigh(H1)[1:]),
                        bool(ok and lam2 < 100 * tol), it + k)


def _abs_eigh(H):
    """(w, V, |w| floored at 1e-8 of the largest) of -H = V diag(w) V' (symmetrised):
    the curvatures Newton steps use, so a saddle's steps still go uphill."""
    w, V = np.linalg.eigh(-0.5 * (H + H.T))
    return w, V, np.maximum(np.abs(w), 1e-8 * max(1e-300, float(np.max(np.abs(w)))))


def _axis_steps(V, wa):
    """0.2 marginal sd per axis of the Gaussian with precision V diag(wa) V', within
    [1e-7, 0.1]: the per-axis stencil steps."""
    return np.clip(0.2 * np.sqrt(np.einsum("ij,j,ij->i", V, 1.0 / wa, V)), 1e-7, 0.1)


def _whitened_newton(target, z, f0, H, *, tol: float, maxiter: int):
    """Newton steps in whitened coordinates y: z = z_k + M y, M = V |w|^(-1/2) from the
    eigen-decomposition of the current Hessian -H = V w V' (|w| floored at 1e-8 of the
    largest), re-whitened at every step; the stencil is 0.2 in y, i.e. 0.2 sd along each
    principal axis of the local posterior, and the Hessian returned is the z one,
    H_z = M^-T H_y M^-1.

    Why: :func:`newton`'s stencil steps along the coordinate axes, 0.2 *marginal* sd per
    axis (floored at 1e-7). On a thin ridge at high signal-to-noise the conditional sd
    across the ridge is orders of magnitude below the marginal ones, and below the floor:
    a component test with 1 mN force noise (Eq. 8 alpha-gamma ridge, curvatures from 7e8
    to 1.2e15 in TargetZ units) left the axis steps 860 short in log posterior after
    their 8 iterations (Newton decrement 1.7e3, an indefinite Hessian); whitened, the
    same point converges in 2 steps. In the loop that baseline had ended 3.0e3 short,
    a misfit of 200 x the noise at the drive frequency (error 1.15 against 0.99 at the
    truth) that the loop read as a missing effect.

    Returns:
        (z, f0, H, lam2, ok, steps): the point, its log target, the Hessian there (z
        coordinates), the last Newton decrement, whether -H is positive definite, and
        the number of steps taken (0: the first stencil already failed).
    """
    alphas = np.array([1.0, 0.25, 1.0 / 16, 1.0 / 64])
    n = z.size
    lam2, ok = np.inf, False
    for k in range(int(maxiter)):
        _, V, wa = _abs_eigh(H)
        M = V / np.sqrt(wa)
        aff = _Affine(target, z, M)
        fy, g, Hy, _ = grad_hess(aff, np.zeros(n), 0.2)
        if not np.isfinite(fy):
            return z, f0, H, lam2, ok, k
        Sq = V * np.sqrt(wa)                  # M^-T = V |w|^(1/2)
        H = Sq @ Hy @ Sq.T
        wy, Vy, wya = _abs_eigh(Hy)
        ok = bool(np.all(wy > 0))
        p = Vy @ ((Vy.T @ g) / wya)
        lam2 = float(g @ p)
        if lam2 < tol and ok:
            return z, fy, H, lam2, ok, k + 1
        trial = alphas[:, None] * p
        vt = aff.batch(trial)
        j = int(np.argmax(np.where(np.isfinite(vt), vt, -np.inf)))
        if not (np.isfinite(vt[j]) and vt[j] > fy):
            return z, fy, H, lam2, ok, k + 1
        z, f0 = z + M @ trial[j], float(vt[j])
        if f0 - fy < tol:
            # as newton: a step that gains < tol is at the mode in log-density terms
            return z, f0, H, min(lam2, f0 - fy), ok, k + 1
    # maxiter steps: the last step's point with the Hessian of its start (close at
    # convergence; the caller's Laplace proposal and importance weights correct it)
    return z, f0, H, lam2, ok, int(maxiter)


class _Affine:
    """``target`` in coordinates y with z = z0 + M y (a batched target)."""

    def __init__(self, target, z0, M):
        self.target, self.z0, self.M = target, np.asarray(z0, float), M

    def batch(self, y):
        return self.target.batch(self.z0 + np.atleast_2d(np.asarray(y, float)) @ self.M.T)


@dataclass
class LaplaceResult:
    """:func:`laplace`'s answer.

    Attributes:
        x: (P,) mode; cov: (P, P) Laplace covariance -H^-1 (physical coordinates);
        hessian: (P, P) Hessian of log f at x (physical coordinates);
        log_density: log f(x); converged: the optimiser's best point is finite and the
        Hessian negative definite (a local maximum).
    """

    x: np.ndarray
    cov: np.ndarray
    hessian: np.ndarray
    log_density: float
    converged: bool

    @property
    def sd(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))


def laplace(f, x0, scale, *, refine: int = 3, h0: float = 1e-3,
            grad_step: float = 1e-4, polish: bool = True) -> LaplaceResult:
    """MAP and Laplace covariance of a batched log density in physical coordinates.

    The search runs in ``z`` with ``x = x0 + scale * z`` (``scale`` ~ the expected
    posterior sd or a fraction of each value, so that z is O(1)); the Hessian step starts
    at ``h0 * scale`` and is refined ``refine`` times to 0.2 posterior sd per axis.

    ``polish``: the L-BFGS-B optimum is refined by :func:`newton` (stopping on the Newton
    decrement, 0.01 sd from the mode of the local quadratic). Why: L-BFGS-B stops when an
    iteration reduces ``-log f`` by less than ~2e-9 of its value; a long record's log
    likelihood is ~1e5, so on a thin ridge (alpha-gamma correlated to 1 - 1e-4 in the
    32-s time-domain benchmark) it stopped 1.6 posterior sd (whitened) from the mode.
    A proposal centred there accepted 0.27 of the draws instead of ~0.6 (Newton moved
    it back in 2 steps, +1.4 in log density; benchmarks/bench_likelihoods.py).

    Args:
        f: batched log density, (M, P) -> (M,).
        x0: (P,) start; scale: (P,) coordinate scales (same units as x).
        refine: Hessian step refinements (>= 1 Hessian is always computed).
        h0: first Hessian step in units of ``scale``; grad_step: gradient step (z units).
    """
    x0, s = np.asarray(x0, float), np.asarray(scale, float)
    tgt = BatchTarget(lambda z: f(x0 + s * np.atleast_2d(z)))
    z, fz = optimise(tgt, np.zeros(x0.size), h=grad_step)
    h = np.full(x0.size, float(h0))
    if polish and fz < BIG:
        nr = newton(tgt, z, h=h, fallback=False)
        if nr.f <= fz:
            z, fz, h = nr.z, nr.f, nr.h
    cov_z = np.diag(np.ones(x0.size))
    Hz = -np.eye(x0.size)
    pos_def = False
    for _ in range(max(1, int(refine))):
        Hz = hessian(tgt, z, h)
        w, V = np.linalg.eigh(-0.5 * (Hz + Hz.T))
        pos_def = bool(np.all(w > 0))
        cov_z = (V / np.clip(w, 1e-300, None)) @ V.T
        h = 0.2 * np.sqrt(np.clip(np.diag(cov_z), 1e-300, None))
    cov = cov_z * np.outer(s, s)
    H = Hz / np.outer(s, s)
    return LaplaceResult(x0 + s * z, cov, H, -fz if fz < BIG else -np.inf,
                         bool(fz < BIG and pos_def))
