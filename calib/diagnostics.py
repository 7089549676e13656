"""Convergence diagnostics of ensemble MCMC, honest about what walkers are.

Choices (documented for users):

* **R-hat across independent ensembles.** Walkers of one emcee ensemble interact (the
  stretch move uses the other walkers), so treating walkers as independent chains makes
  R-hat meaningless (arviz #2156). We compute the rank-normalised split R-hat (Vehtari et
  al. 2021, via ``arviz.rhat(method="rank")``) with one *chain per ensemble*, whose draws
  are the ensemble's states in time order (draw-major over walkers). Between-ensemble
  variance then detects ensembles stuck in different modes, the split halves detect
  drift. With one ensemble only the within-ensemble split check remains (a warning says
  so).
* **ESS.** Bulk / tail ESS from arviz with walkers as chains (an approximation: it ignores
  walker cross-correlation), and ``ess_tau = n_kept * n_walkers * n_ensembles / tau``,
  emcee's estimate. Use the smaller (``ess``) for Monte-Carlo standard errors.
* **tau** from ``emcee.autocorr.integrated_time`` on each ensemble's kept chain; an
  ``AutocorrError`` (chain shorter than ``min_tau_multiple`` tau) is a *finding*: tau is
  still reported, with N/tau and a warning.
* **Acceptance** fraction per walker; the mean of each ensemble is warned outside
  [0.1, 0.7].
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import emcee
import numpy as np
from scipy.special import ndtri

__all__ = ["IsocalSamplingWarning", "IsocalBoundWarning", "Diagnostics", "check",
           "rhat_ensembles", "ess", "bound_warnings", "bound_hits", "BOUND_TOLERANCE",
           "import_arviz"]


class IsocalSamplingWarning(UserWarning):
    """A sampling run failed a convergence diagnostic (R-hat, N/tau, ESS, acceptance)."""


class IsocalBoundWarning(UserWarning):
    """A posterior piles against a bound of its prior (:func:`bound_warnings`)."""


def import_arviz():
    """Import arviz 0.2x, silencing only its import-time refactor FutureWarning."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz as az
    return az


def rhat_ensembles(chain: np.ndarray) -> np.ndarray:
    """Rank-normalised split R-hat with one chain per independent ensemble.

    Args:
        chain: (n_ensembles, n_draws, n_walkers, n_free) kept states.

    Returns:
        (n_free,) R-hat (NaN where undefined, e.g. a constant parameter).
    """
    chain = np.asarray(chain, dtype=float)
    e, d, w, p = chain.shape
    x = chain.reshape(e, d * w, p)  # draw-major: the ensemble's states in time order
    out = np.empty(p)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(p):
            xj = x[..., j]
            if e >= 2 and d * w >= 4 and not np.isnan(xj).any():
                out[j] = _rank_rhat(xj)
            else:  # the edge cases exactly as arviz handles them
                out[j] = float(import_arviz().rhat(xj, method="rank"))
    return out


def _rank_rhat(x: np.ndarray) -> float:
    """``arviz.rhat(x, method="rank")`` of x (n_chains >= 2, n_draws >= 4, no NaN) in
    one sort per half instead of scipy's ``rankdata`` + ``norm.ppf`` (same formulas:
    split chains, average ranks of ties, Blom's 3/8 offset, max of bulk and folded tail;
    Vehtari et al. 2021). The stopping rule evaluates it at every check."""
    half = x.shape[1] // 2
    split = np.concatenate([x[:, :half], x[:, -half:]])
    bulk = _rhat_plain(_z_scale(split))
    tail = _rhat_plain(_z_scale(np.abs(split - np.median(split))))
    return float(max(bulk, tail))


def _z_scale(a: np.ndarray) -> np.ndarray:
    """Normal scores of the average ranks of all of ``a`` (ties share their mean rank)."""
    flat = a.ravel()
    n = flat.size
    order = np.argsort(flat)  # ties get their mean rank below: stability is irrelevant
    xs = flat[order]
    start = np.flatnonzero(np.r_[True, xs[1:] != xs[:-1]])
    cnt = np.diff(np.r_[start, n])
    rank = np.empty(n)
    rank[order] = np.repeat(start + (cnt + 1) / 2.0, cnt)
    return ndtri((rank - 0.375) / (n - 0.75 + 1.0)).reshape(a.shape)


def _rhat_plain(a: np.ndarray) -> float:
    n = a.shape[1]
    b = n * np.var(np.mean(a, axis=1), ddof=1)
    w = np.mean(np.var(a, axis=1, ddof=1))
    return float(np.sqrt((b / w + n - 1) / n))


def ess(chain: np.ndarray, method: str = "bulk") -> np.ndarray:
    """arviz ESS (``"bulk"`` or ``"tail"``) with walkers as chains.

    Args:
        chain: (n_ensembles, n_draws, n_walkers, n_free).

    Returns:
        (n_free,) effective sample sizes.
    """
    chain = np.asarray(chain, dtype=float)
    e, d, w, p = chain.shape
    x = chain.transpose(0, 2, 1, 3).reshape(e * w, d, p)
    out = np.empty(p)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(p):
            xj = x[..., j]
            if method in ("bulk", "tail") and d >= 4 and np.all(np.isfinite(xj)):
                out[j] = _ess_bulk(xj) if method == "bulk" else _ess_tail(xj)
            else:
                out[j] = float(import_arviz().ess(xj, method=method))
    return out


# arviz 0.2x's bulk / tail ESS (Vehtari et al. 2021) in numpy: the same formulas as
# arviz.stats.diagnostics._ess_bulk / _ess_tail / _ess, without scipy's rankdata and
# norm.ppf and with the autocorrelations of all lags computed at once (check runs them
# on the full kept chain of every parameter)
def _split(x: np.ndarray) -> np.ndarray:
    half = x.shape[1] // 2
    return np.concatenate([x[:, :half], x[:, -half:]])


def _ess_bulk(x: np.ndarray) -> float:
    return _ess_geyer(_z_scale(_split(x)))


def _ess_tail(x: np.ndarray) -> float:
    lo, hi = np.quantile(x, [0.05, 0.95])  # type 7, as arviz's mquantiles(1, 1)
    return min(_ess_geyer(_split(x <= lo).astype(float)),
               _ess_geyer(_split(x <= hi).astype(float)))


def _ess_geyer(a: np.ndarray) -> float:
    """ESS of (n_chain, n_draw) by Geyer's initial positive + monotone sequences."""
    if np.max(a) - np.min(a) < np.finfo(float).resolution:
        return float(a.size)
    m, n = a.shape
    from scipy.fft import next_fast_len

    nf = next_fast_len(2 * n)
    y = a - a.mean(axis=1, keepdims=True)
    f = np.fft.rfft(y, n=nf, axis=1)
    f *= np.conjugate(f)
    acov = np.fft.irfft(f, n=nf, axis=1)[:, :n] / n
    mean_var = np.mean(acov[:, 0]) * n / (n - 1.0)
    var_plus = mean_var * (n - 1.0) / n
    if m > 1:
        var_plus += np.var(a.mean(axis=1), ddof=1)
    rho = 1.0 - (mean_var - acov.mean(axis=0)) / var_plus
    r = np.zeros(n)
    r[0] = even = 1.0
    r[1] = odd = rho[1]
    t = 1
    while t < n - 3 and even + odd > 0.0:
        even, odd = rho[t + 1], rho[t + 2]
        if even + odd >= 0:
            r[t + 1], r[t + 2] = even, odd
        t += 2
    max_t = t - 2
    if even > 0:
        r[max_t + 1] = even
    t = 1
    while t <= max_t - 2:
        if r[t + 1] + r[t + 2] > r[t - 1] + r[t]:
            r[t + 1] = r[t + 2] = (r[t - 1] + r[t]) / 2.0
        t += 2
    size = m * n
    tau = -1.0 + 2.0 * np.sum(r[:max_t + 1]) + np.sum(r[max_t + 1:max_t + 2])
    tau = max(tau, 1.0 / np.log10(size))
    return float("nan") if np.isnan(r).any() else float(size / tau)


@dataclass
class Diagnostics:
    """Diagnostics of a :class:`calib.sampling.SamplingResult` (kept chain after burn).

    Attributes:
        names: free parameter names.
        rhat: (n_free,) R-hat across ensembles.
        ess_bulk, ess_tail: (n_free,) arviz ESS (walkers as chains).
        ess_tau: (n_free,) n_kept n_walkers n_ensembles / tau.
        ess: (n_free,) min(ess_bulk, ess_tau): use for MC standard errors.
        tau: (n_ensembles, n_free) integrated autocorrelation times (steps).
        n_over_tau: kept steps / max tau.
        tau_reliable: False when emcee raised AutocorrError (N/tau < min multiple).
        acceptance: (n_ensembles, n_walkers) acceptance fractions.
        n_kept: steps per walker after burn-in.
        n_evals, n_nan: parameter sets evaluated and NaN log-likelihoods neutralised.
        warnings: human-readable list of failed checks (empty: all passed).
    """

    names: tuple[str, ...]
    rhat: np.ndarray
    ess_bulk: np.ndarray
    ess_tail: np.ndarray
    ess_tau: np.ndarray
    tau: np.ndarray
    n_over_tau: float
    tau_reliable: bool
    acceptance: np.ndarray
    n_kept: int
    n_evals: int = 0
    n_nan: int = 0
    warnings: list[str] = field(default_factory=list)

    @property
    def ess(self) -> np.ndarray:
        return np.minimum(self.ess_bulk, self.ess_tau)

    @property
    def ok(self) -> bool:
        """True when every check passed."""
        return not self.warnings


def check(result, *, rhat_max: float = 1.01, min_tau_multiple: float = 50.0,
          acceptance_range: tuple[float, float] = (0.1, 0.7), min_ess: float = 100.0,
          warn: bool = True) -> Diagnostics:
    """Compute diagnostics of ``result`` and warn (``IsocalSamplingWarning``) on failures.

    Args:
        result: a :class:`calib.sampling.SamplingResult`.
        rhat_max: R-hat threshold (1.01, Vehtari et al. 2021).
        min_tau_multiple: required kept length in units of tau.
        acceptance_range: admissible mean acceptance fraction per walker.
        min_ess: minimum ESS per parameter.
        warn: emit one ``IsocalSamplingWarning`` listing all failures.
    """
    chain = result.get_chain()
    n_ens, n_kept, n_walk, n_free = chain.shape
    msgs: list[str] = []
    if n_kept < 4:
        raise ValueError(f"only {n_kept} kept steps after burn-in {result.burn}: too short "
                         "for diagnostics")
    tau = np.empty((n_ens, n_free))
    reliable = True
    t_run = getattr(result, "tau", None)
    if t_run is not None and np.shape(t_run) == tau.shape and np.all(np.isfinite(t_run)):
        # the stopping rule's last check measured tau on exactly this window (same
        # estimator as emcee's integrated_time, c = 5): reused, not recomputed
        tau[:] = t_run
        reliable = not np.any(min_tau_multiple * tau > n_kept)
    else:
        for e in range(n_ens):
            try:
                with np.errstate(invalid="ignore", divide="ignore"):
                    tau[e] = emcee.autocorr.integrated_time(chain[e], tol=min_tau_multiple)
            except emcee.autocorr.AutocorrError as err:
                tau[e] = err.tau
                reliable = False
    tmax = float(np.nanmax(tau)) if np.any(np.isfinite(tau)) else float("nan")
    n_over_tau = n_kept / tmax if tmax > 0 else float("nan")
    if not reliable or not n_over_tau >= min_tau_multiple:
        msgs.append(f"chain too short: N/tau = {n_over_tau:.1f} < {min_tau_multiple:g} "
                    f"(tau_max = {tmax:.1f} steps, N = {n_kept} kept steps); run longer")
    rhat = getattr(result, "rhat", None)  # the stopping rule's, same window, if it has one
    rhat = rhat_ensembles(chain) if rhat is None else np.asarray(rhat, float)
    if n_ens < 2:
        msgs.append("one ensemble only: R-hat checks within-ensemble drift, not mixing "
                    "between independent ensembles; use n_ensembles >= 2")
    bad = [f"{n}={r:.3f}" for n, r in zip(result.names, rhat, strict=True) if not r < rhat_max]
    if bad:
        msgs.append(f"R-hat across ensembles >= {rhat_max}: {', '.join(bad)} (ensembles "
                    "disagree: multimodality or non-convergence)")
    eb, et = ess(chain, "bulk"), ess(chain, "tail")
    tcol = np.where(np.isfinite(tau), tau, -np.inf).max(axis=0)
    ess_tau = np.where(tcol > 0, n_kept * n_walk * n_ens / np.where(tcol > 0, tcol, 1.0),
                       np.nan)
    low = [f"{n}={v:.0f}" for n, v in zip(result.names, np.minimum(eb, ess_tau), strict=True)
           if not v >= min_ess]
    if low:
        msgs.append(f"ESS < {min_ess:g}: {', '.join(low)}")
    acc = result.acceptance_fraction
    lo, hi = acceptance_range
    acc_e = acc.mean(axis=1)
    out = [f"ensemble {e}: {a:.2f}" for e, a in enumerate(acc_e) if not lo <= a <= hi]
    if out:
        msgs.append(f"mean acceptance outside [{lo}, {hi}]: {', '.join(out)} (low: poorly "
                    "scaled or multimodal target; high: a flat, unidentified posterior -- "
                    "though 1-2 free parameters give ~0.7-0.8 with the stretch move)")
    c = result.counts
    if c.n_nan:
        msgs.append(f"{c.n_nan} of {c.n_evals} parameter sets gave a NaN/+inf "
                    "log-likelihood (treated as -inf): check the model's valid region")
    d = Diagnostics(names=tuple(result.names), rhat=rhat, ess_bulk=eb, ess_tail=et,
                    ess_tau=ess_tau, tau=tau, n_over_tau=n_over_tau, tau_reliable=reliable,
                    acceptance=acc, n_kept=n_kept, n_evals=c.n_evals, n_nan=c.n_nan,
                    warnings=msgs)
    if warn and msgs:
        warnings.warn("sampling diagnostics failed:\n  - " + "\n  - ".join(msgs),
                      IsocalSamplingWarning, stacklevel=2)
    return d


#: an end counts as reached within this fraction of the prior's central 98 % width
BOUND_TOLERANCE = 0.01


def bound_hits(space, draws, map_theta=None, *, tol: float = BOUND_TOLERANCE) -> list:
    """The free parameters whose posterior piles against an end of its prior's support
    (the prior bound or the admissible bound): the MAP or the draws' 1 % (99 %) quantile
    within ``tol`` x the prior's central 98 % width (log scale for a positive support
    spanning > 10x, or a log-uniform / lognormal prior) of that end. The zero end of a
    half-normal scale (a model-error sd that the data do not need) is not a bound.

    Args:
        space: the :class:`calib.space.ParameterSpace`; draws: (n, n_free) posterior
            draws (or None); map_theta: (n_free,) the MAP (or None).

    Returns:
        [{"name", "end" ("lower" | "upper"), "bound", "value", "message"}], one per
        parameter at most (:func:`bound_warnings` gives the messages).
    """
    out = []
    x = None if draws is None else np.asarray(draws, float).reshape(-1, space.n_free)
    for j, (n, p) in enumerate(zip(space.names, space.priors, strict=True)):
        lo, hi = p.support
        logs = lo > 0 and np.isfinite(hi) and hi / lo > 10 or (
            lo > 0 and p.kind in ("lognormal", "log-uniform"))
        f = np.log if logs else (lambda v: np.asarray(v, float))
        q = f(p.ppf(np.array([0.01, 0.99])))
        width = float(q[1] - q[0])
        if not width > 0:
            continue
        pts = []
        if map_theta is not None:
            pts.append(("MAP", float(np.asarray(map_theta, float)[j])))
        if x is not None and x.shape[0]:
            pts += [("1 % quantile", float(np.quantile(x[:, j], 0.01))),
                    ("99 % quantile", float(np.quantile(x[:, j], 0.99)))]
        for end, b in (("lower", lo), ("upper", hi)):
            if not np.isfinite(b) or (end == "lower" and b == 0 and p.kind == "halfnormal"):
                continue
            hit = [(w, v) for w, v in pts if np.isfinite(v)
                   and abs(float(f(v)) - float(f(b))) <= tol * width]
            if hit:
                w, v = hit[0]
                args = tuple(float(f"{a:.4g}") for a in p.args)
                msg = (f"{n}: the posterior piles against its {end} bound {b:.4g} ({w} "
                       f"{v:.4g}; prior {p.kind}{args}, support [{lo:.4g}, {hi:.4g}]): "
                       f"the data want a value beyond it; widen the prior (model spec "
                       f"[free.{n}] or --prior {n}=KIND:ARGS) or check the units and the "
                       "data")
                out.append({"name": n, "end": end, "bound": float(b), "value": v,
                            "message": msg})
                break
    return out


def bound_warnings(space, draws, map_theta=None, *, tol: float = BOUND_TOLERANCE) -> list:
    """The messages of :func:`bound_hits` (one line per parameter against a bound)."""
    return [h["message"] for h in bound_hits(space, draws, map_theta, tol=tol)]
