"""Calibrating one model for the discrepancy loop: MAP, Laplace + importance sampling, LOO.

:func:`fit_model` (the loop's step 1, see :mod:`calib.discrepancy.loop`): MAP in the scaled
unconstrained coordinates of :class:`calib.laplace.TargetZ` by damped Newton steps on
batched finite-difference derivatives (:func:`calib.laplace.newton`: one call of
1 + 2n + n(n-1) sets per step, stopped at 0.01 posterior sd; L-BFGS-B / Nelder-Mead only
as its rescue), from the screened warm starts or the multi-start MAP; the final Newton
Hessian (stencil 0.2 sd) is the Laplace one. A multivariate-t Laplace proposal (df = 5)
at the mode, PSIS-smoothed importance weights (``arviz.psislw``), adaptive in size
(:func:`_proposal`: 400 draws, doubled up to ``n_proposal`` only while Pareto k > 0.7 or
the ESS < n_draws / 2), ``n_draws`` draws by systematic resampling, their pointwise
log-likelihood -> PSIS-LOO. :func:`heldout_error` refits on the training levels by
Newton from the full-data MAP (a few steps) and predicts the others;
:func:`level_trend` is the fitted model's f_1 / zeta_1 change over the levels (for the
physical reading of a candidate). ``benchmarks/bench_loop_fit_counts.py`` counts the
parameter sets per phase.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from sim.errors import ParameterError

from ..diagnostics import bound_hits, import_arviz
from ..laplace import BIG, TargetZ, hessian, newton
from ..likelihood.data_priors import widen_priors
from ..likelihood.modal_table import ModalPredictor
from ..models import ModelSpec, resolve_model
from ..posterior import LogPosterior
from ..sampling import find_map
from . import ranking
from .builder import LikelihoodBuilder, normalised_errors

__all__ = ["ModelFit", "fit_model", "heldout_error", "level_trend"]


@dataclass
class ModelFit:
    """A calibrated model: MAP, posterior draws, pointwise log-likelihood, LOO, errors.

    Attributes:
        spec: the model; names: free parameter names (columns of ``draws``).
        theta_map: {name: value} MAP (SI); draws: (S, n_free) posterior draws.
        loo: :class:`calib.discrepancy.ranking.LooResult`; errors: normalised errors
            ({"all", per observable}) at the MAP; is_pareto_k: Pareto k of the
            importance weights of the Laplace proposal (> 0.7: approximation poor).
        elpd: loo.elpd.
    """

    spec: ModelSpec
    names: tuple
    theta_map: dict
    draws: np.ndarray
    loo: ranking.LooResult
    errors: dict
    is_pareto_k: float
    info: dict = field(default_factory=dict)

    @property
    def elpd(self) -> float:
        return self.loo.elpd

    @property
    def error(self) -> float:
        return float(self.errors["all"])



def _count_sets(lp) -> list:
    """Count the parameter sets ``lp.evaluate`` receives (this instance only; the fit
    runs in one process): a one-element list, updated in place."""
    n, ev = [0], lp.evaluate

    def evaluate(theta):
        n[0] += int(np.atleast_2d(np.asarray(theta)).shape[0])
        return ev(theta)
    lp.evaluate = evaluate
    return n


def _warm_starts(lp, start: dict, rng, n_screen: int, n_keep: int,
                 n_profile: int = 16, max_rounds: int = 16) -> list:
    """Starts of a warm-started fit: the parameters in ``start`` at their values, the new
    ones at their prior's 0.05 and 0.5 quantiles and at ``n_screen`` prior draws; the
    ``n_keep`` points of highest log posterior (batched evaluations) are kept.

    Why a screen: a new element's parameters can enter the data only jointly (Bouc-Wen:
    k_bw with the yield displacement ~ (beta + gamma_bw)^(-1/n)); fixed quantiles may sit
    on a plateau where the effect is off and the optimiser stays there. Points with a
    non-finite log posterior (outside a joint constraint of the element, an unstable
    set) are replaced by admissible prior draws (rounds of draws sized by the admissible
    fraction seen so far, at most ``max_rounds`` and 16 x the screen's size in all), so
    the screen has its ``n_screen`` admissible points: Bouc-Wen's independent priors on
    beta and gamma_bw satisfy -beta < gamma_bw <= beta in ~11 % of the draws only
    (E[beta] / 1e6), and those lean to large beta (yield displacements of a few um), so
    the hidden_bouc_wen seed-3 cell screened an expected 28 admissible points of 258,
    none near the truth's basin, and its fit stayed with the element off (error 4.27 on
    the 8-s screen records; with admissible draws only 1.012, +78,041
    ELPD). The first ``n_profile`` admissible points also enter with the known
    parameters re-fitted to them (:func:`_profiled`): held at the current MAP, which
    absorbed the effect's linear part, the known parameters make every element of the
    right size look worse than none.
    """
    space = lp.space
    q = np.array([np.full(space.n_free, 0.05), np.full(space.n_free, 0.5)])
    th = space.ppf(q)
    known = [j for j, n in enumerate(space.names) if n in start and np.isfinite(start[n])]
    screen = len(known) < space.n_free and n_screen > 0
    if screen:
        th = np.vstack([th, space.sample_prior(int(n_screen), rng)])
    for j in known:
        th[:, j] = start[space.names[j]]
    if len(known) == space.n_free:
        return [th[0]]
    v = _finite(lp.evaluate(th)[0])
    n_drawn, n_ok = v.size, int(np.sum(np.isfinite(v)))
    max_draws = 16 * v.size
    for _ in range(int(max_rounds) if screen else 0):
        bad = np.flatnonzero(~np.isfinite(v))
        if not bad.size:
            break
        # enough draws for the missing points at the admissible fraction seen so far
        frac = max(n_ok / n_drawn, 1.0 / 64)
        # bounded: a region that is mostly -inf because it is unstable (not merely
        # outside a cheap constraint check) costs a full evaluation per draw
        n_new = min(int(np.ceil(bad.size / frac)), max_draws - n_drawn)
        if n_new <= 0:
            break
        new = space.sample_prior(n_new, rng)
        for j in known:
            new[:, j] = start[space.names[j]]
        vn = _finite(lp.evaluate(new)[0])
        good = np.flatnonzero(np.isfinite(vn))[:bad.size]
        n_drawn, n_ok = n_drawn + vn.size, n_ok + int(np.sum(np.isfinite(vn)))
        th[bad[:good.size]], v[bad[:good.size]] = new[good], vn[good]
    if n_profile > 0:
        # admissible draws with the known parameters re-fitted (module doc of _profiled)
        ok = np.flatnonzero(np.isfinite(v))[:int(n_profile)]
        pr = _profiled(lp, th[ok], known)
        th, v = np.vstack([th, pr]), np.concatenate([v, _finite(lp.evaluate(pr)[0])])
    order = np.argsort(-v, kind="stable")[:max(1, int(n_keep))]
    return [th[i] for i in order]


def _finite(v):
    v = np.asarray(v, float)
    return np.where(np.isfinite(v), v, -np.inf)


def _profiled(lp, th, known, steps: int = 2, h: float = 1e-3):
    """``th`` (R, n) with the ``known`` columns moved by up to ``steps`` Newton steps on
    the log posterior over those columns only (the new element's columns held), in
    TargetZ's coordinates; a row keeps its values where a step does not go uphill.

    Why: the current model's MAP has absorbed the linear part of a missing effect (the
    Maxwell matrix cell: k_d 82.8 kN/m and c 25.9 N s/m against the true 81 and 20 with
    k_m = 3 kN/m, c_m = 15 N s/m hidden). With k_d and c held there, an element of the
    true size fits worse than a null one, so every screened start lies on the plateau
    where the element is off, and the optimiser stays there (seeds 9 and 10: error 1.10
    after the fit, +4000 ELPD when started from the truth). Re-fitting the known
    parameters per draw lets the screen see the element's own basin. The restoring
    force is linear in stiffness and damping, so one or two Newton steps reach the
    conditional mode."""
    from ..laplace import grad_hess

    if not len(known):
        return th
    tz = TargetZ(lp)
    out = np.array(th, float)
    k = np.asarray(known, int)
    for r in range(out.shape[0]):
        u = tz.to_u(out[r])[0]
        if not np.all(np.isfinite(u)):
            continue
        sub = _SubTarget(tz, u, k)
        v = u[k].copy()
        for _ in range(int(steps)):
            f0, g, H, ok = grad_hess(sub, v, h)
            if not (ok and np.isfinite(f0)):
                break
            w, V = np.linalg.eigh(-0.5 * (H + H.T))
            if not np.all(w > 0):
                break
            v1 = v + V @ ((V.T @ g) / w)
            f1 = sub.batch(v1[None])[0]
            if not (np.isfinite(f1) and f1 > f0):
                break
            v = v1
        u[k] = v
        out[r] = tz.to_theta(u[None])[0]
    return out


class _SubTarget:
    """``tz`` over the columns ``k`` of ``u`` (the others held): a batched target."""

    def __init__(self, tz, u, k):
        self.tz, self.u, self.k = tz, np.asarray(u, float), k

    def batch(self, v):
        x = np.repeat(self.u[None], np.shape(v)[0], axis=0)
        x[:, self.k] = v
        return self.tz.batch(x)


def _proposal(tz, zmap, H, rng, n_draws, n_max, n_min, df=5.0, lp_map=None):
    """Multivariate-t (df) Laplace proposal at ``zmap`` with covariance -H^-1, PSIS
    weights; adaptive size: ``n_min`` draws first, doubled (up to ``n_max``) while the
    Pareto k > 0.7 or the importance ESS < n_draws / 2; not past a batch with a draw
    above ``lp_map`` (the log target at the "mode"): the caller restarts from that draw.

    Why adaptive: with k <= 0.7 the PSIS estimate has converged at these sizes (Vehtari
    et al. 2024, "Pareto smoothed importance sampling"), and an ESS of n_draws / 2 keeps
    the resampled draws' Monte Carlo error of ELPD-LOO small against its se; a fixed
    2000 draws pays 5x that on every good Laplace fit.

    Returns:
        z (N, n), log target (N,) (-inf outside), pointwise ll (N, n_obs), Cholesky
        factor, log weights, khat, normalised smoothed weights p (N,), ESS.
    """
    w, V = np.linalg.eigh(-0.5 * (H + H.T))
    w = np.maximum(w, 1e-8 * max(1.0, float(np.max(np.abs(w)))))
    cov = (V / w) @ V.T
    L = np.linalg.cholesky(cov + 1e-300 * np.eye(zmap.size))
    az = import_arviz()
    zs, ts, lls = [], [], []
    n_max = max(int(n_max), 2)
    m = min(max(int(n_min), 2), n_max)
    while True:
        g = rng.standard_normal((m, zmap.size))
        chi = rng.chisquare(df, m)
        zb = zmap + (g @ L.T) / np.sqrt(chi / df)[:, None]
        tb, llb = tz.batch_pointwise(zb)
        zs.append(zb)
        ts.append(np.where(np.isfinite(tb), tb, -np.inf))
        lls.append(llb)
        z, tgt, ll = np.vstack(zs), np.concatenate(ts), np.vstack(lls)
        d = np.linalg.solve(L, (z - zmap).T).T
        logq = -0.5 * (df + zmap.size) * np.log1p(np.sum(d * d, axis=1) / df)
        lw = np.where(np.isfinite(tgt), tgt - logq, -np.inf)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            lws, khat = az.psislw(lw - np.max(lw[np.isfinite(lw)]))
        p = np.exp(lws - np.max(lws))
        p /= p.sum()
        ess = 1.0 / float(np.sum(p * p))
        n = z.shape[0]
        above = lp_map is not None and float(np.max(tgt)) > lp_map + 1e-6
        if above or (float(khat) <= 0.7 and ess >= 0.5 * n_draws) or n >= n_max:
            # above: a draw beats the "mode": the caller restarts the optimiser from it,
            # so more draws around the wrong centre would be wasted
            return z, tgt, ll, L, lw, float(khat), p, ess
        m = min(n, n_max - n)  # double the draws


def fit_model(builder: LikelihoodBuilder, spec, *, start: dict | None = None, rng=0,
              n_draws: int = 400, n_proposal: int = 2000, n_starts: int = 6,
              n_screen: int = 256, n_keep: int = 2,
              n_proposal_min: int = 400, widen: bool = True) -> ModelFit:
    """Calibrate ``spec``: MAP, Laplace + importance sampling, LOO, errors (module doc).

    Args:
        builder: the data (:class:`LikelihoodBuilder`).
        spec: the model (as given; :func:`diagnose` strips model-error scales).
        start: warm start ``{name: value}``; parameters not in it start at the best
            ``n_keep`` (log posterior) of their prior's 0.05 and 0.5 quantiles and
            ``n_screen`` prior draws (:func:`_warm_starts`). None: multi-start MAP from
            prior draws (``n_starts``).
        rng: seed. n_draws: posterior draws kept; n_proposal: most importance-sampling
            draws; n_proposal_min: the first batch (more only when the weights are poor,
            :func:`_proposal`).
        widen: a posterior against a prior bound (:func:`calib.diagnostics.bound_hits`)
            is refitted once with that bound moved x100
            (:func:`calib.likelihood.data_priors.widen_priors`) from the MAP; an end that
            cannot move (the parameter's admissible bound) is said.
            ``info["bounds"]``: {"hits": first fit's messages, "widened", "cannot_widen",
            "remaining": messages after the refit} (empty lists when nothing hit).
    """
    spec = resolve_model(spec)
    scaled = builder.scaled(spec) if hasattr(builder, "scaled") else spec
    rng = np.random.default_rng(rng)
    lik, space = builder(spec)
    lp = LogPosterior(space, lik)
    n_sets = _count_sets(lp)
    tz = TargetZ(lp)
    if start is None:
        m = find_map(lp, rng=rng, n_starts=n_starts)
        starts = [m.theta]
    else:
        starts = _warm_starts(lp, start, rng, n_screen, n_keep)
    best = None
    for th in starts:
        z0 = tz.to_u(np.asarray(th, float))[0]
        if not np.all(np.isfinite(z0)):
            continue
        r = newton(tz, z0)
        if best is None or r.f < best.f:
            best = r
    if best is None or not best.f < BIG:
        raise ParameterError("start", f"a start with a finite posterior for model "
                             f"'{spec.name}'")
    for attempt in range(3):
        zmap = best.z
        # the Newton iterate's Hessian (stencil 0.2 sd) is the Laplace one; a fallback
        # point (L-BFGS-B) has none: the cross stencil at the default step
        H = best.H if best.H is not None else hessian(tz, zmap)
        z, tgt, ll_z, L, lw, khat, p, ess = _proposal(tz, zmap, H, rng, n_draws,
                                                      n_proposal, n_proposal_min,
                                                      lp_map=-best.f if attempt < 2
                                                      else None)
        k = int(np.argmax(tgt))
        # guard: a proposal above the "MAP" means the optimiser stopped early; restart
        # from it (at most twice) so that the Laplace centre is the mode
        if attempt == 2 or not tgt[k] > -best.f + 1e-6:
            break
        best = newton(tz, z[k])  # uphill steps only: at least as high as z[k]
    n_prop = z.shape[0]
    # systematic resampling (low variance) of n_draws draws
    u = (rng.random() + np.arange(n_draws)) / n_draws
    idx = np.minimum(np.searchsorted(np.cumsum(p), u), n_prop - 1)
    theta = tz.to_theta(z[idx])
    ll = ll_z[idx]  # the pointwise terms of the resampled proposals (same points)
    ok = np.all(np.isfinite(ll), axis=1)
    theta, ll = theta[ok], ll[ok]
    tmap = tz.to_theta(zmap)[0]
    full = space.full_theta(tmap[None])
    perm = [space.order.index(n) for n in lik.param_names]
    errs = normalised_errors(lik, full[:, perm])
    hits = bound_hits(space, theta, tmap)
    bounds = {"hits": [h["message"] for h in hits], "widened": {}, "cannot_widen": {},
              "remaining": [h["message"] for h in hits]}
    if hits and widen:
        wide, widened, cannot = widen_priors(scaled, hits)
        bounds.update(widened=widened, cannot_widen=cannot)
        if widened:  # refit once from this MAP with the bounds moved
            refit = fit_model(builder, wide, start=dict(zip(space.names, tmap.tolist(),
                                                            strict=True)),
                              rng=rng, n_draws=n_draws, n_proposal=n_proposal,
                              n_starts=n_starts, n_screen=n_screen, n_keep=n_keep,
                              n_proposal_min=n_proposal_min, widen=False)
            bounds["remaining"] = refit.info["bounds"]["hits"]
            refit.info["bounds"] = bounds
            return refit
    return ModelFit(scaled, space.names,
                    dict(zip(space.names, tmap.tolist(), strict=True)),
                    theta, ranking.loo(ll), errs, float(khat),
                    {"is_ess": ess, "n_obs": int(lik.n_obs), "log_post_map": -best.f,
                     "obs_sizes": [math.prod(v) for v in lik.obs_shapes().values()],
                     "n_proposal": int(n_prop), "bounds": bounds,
                     "priors": {n: str(pr.to_prior()) for n, pr in
                                zip(space.names, space.priors, strict=True)},
                     # parameter sets evaluated by this fit (benchmarks/bench_diagnose.py)
                     "n_sets": int(n_sets[0])})


def heldout_error(builder, spec, theta_map) -> float | None:
    train, test = builder.level_split()
    if test.size == 0 or train.size == 0:
        return None
    spec = resolve_model(spec)
    lik, space = builder(spec, levels=train)
    lp = LogPosterior(space, lik)
    tz = TargetZ(lp)
    th = np.array([theta_map[n] for n in space.names])
    # from the full-data MAP: the training-level mode is a few Newton steps away
    r = newton(tz, tz.to_u(th)[0])
    z, f = r.z, r.f
    if not f < BIG:
        return None
    lik_t, space_t = builder(spec, levels=test)
    full = space_t.full_theta(tz.to_theta(z))
    perm = [space_t.order.index(n) for n in lik_t.param_names]
    return float(normalised_errors(lik_t, full[:, perm])["all"])


def level_trend(builder, spec, theta_map):
    """Relative change of predicted f_1 and zeta_1 from the lowest to the highest level."""
    try:
        rig = builder.rig(spec)
        names = tuple(spec.isolator.param_names) + spec.rig_free
        vals = {**dict(spec.fixed_isolator), **theta_map}
        t = np.array([[vals[n] for n in names]])
        band = tuple(builder.options.get("band_hz_excitation", (0.0, 1024.0)))
        if builder.kind != "modal-table":
            r = next((r for r in builder.dataset.runs
                      if r.excitation in ("random", "multisine")), None)
            band = tuple(r.band_hz) if r is not None and r.band_hz is not None else band
        lv = builder.levels[[0, -1]]
        pr = ModalPredictor(rig, spec.isolator, names, spec.rig_free, levels=lv,
                            band_hz=band, n_modes=1)
        f, z, ok = pr(t)
        if not np.all(ok):
            return None, None
        return float(f[0, 1, 0] / f[0, 0, 0] - 1), float(z[0, 1, 0] / z[0, 0, 0] - 1)
    except Exception:  # noqa: BLE001 - the reading is a courtesy, never a failure
        return None, None

