"""Fit adequacy of a calibration: a posterior-predictive check of the residuals.

The discrepancy T = mean over observations of ((y - m) / s)^2, with m and s the mean and
sd of the replicated data (``posterior_predictive``: model + the likelihood's noise), is
computed for the measurements and for every replicate; the posterior-predictive p-value
is the fraction of replicates with T at least the measured one (Gelman et al., BDA3
ch. 6). Under an adequate model p is uniform, T near 1 (residuals at the noise level);
p < ``alpha`` / (number of observables) (Bonferroni over the observables) says the misfit
is beyond the noise: the model misses something, see ``isocal diagnose``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["adequacy", "ALPHA"]

#: family-wise level of the check
ALPHA = 0.01


def _check(y, pp):
    y = np.asarray(y, float).ravel()
    pp = np.asarray(pp, float).reshape(-1, y.size)
    m = np.nanmean(pp, axis=0)
    s = np.nanstd(pp, axis=0)
    ok = np.isfinite(y) & np.isfinite(m) & (s > 0)
    if not ok.any():
        return None
    t_obs = float(np.mean(((y[ok] - m[ok]) / s[ok]) ** 2))
    rep = pp[:, ok]
    good = np.all(np.isfinite(rep), axis=1)
    t_rep = np.mean(((rep[good] - m[ok]) / s[ok]) ** 2, axis=1)
    p = float((np.sum(t_rep >= t_obs) + 1) / (t_rep.size + 1))
    return {"t": t_obs, "t_replicated_median": float(np.median(t_rep)), "p": p,
            "n": int(ok.sum())}


def adequacy(idata, alpha: float = ALPHA) -> dict:
    """Posterior-predictive check of every observable (module doc).

    Returns ``{"adequate": bool, "p_min": x, "alpha": x, "observables": {name: {"t",
    "t_replicated_median", "p", "n"}}, "text": one line}``; ``adequate`` None (and a
    text saying so) without a ``posterior_predictive`` group."""
    if "posterior_predictive" not in getattr(idata, "groups", lambda: [])():
        return {"adequate": None, "p_min": None, "alpha": alpha, "observables": {},
                "text": "no posterior predictive samples: fit adequacy not checked"}
    obs = {}
    for n in idata.observed_data.data_vars:
        if n not in idata.posterior_predictive:
            continue
        r = _check(idata.observed_data[n].values, idata.posterior_predictive[n].values)
        if r is not None:
            obs[n] = r
    if not obs:
        return {"adequate": None, "p_min": None, "alpha": alpha, "observables": {},
                "text": "no comparable observations: fit adequacy not checked"}
    p_min = min(r["p"] for r in obs.values())
    limit = alpha / len(obs)
    ok = p_min >= limit
    worst = sorted(obs, key=lambda k: obs[k]["p"])[:3]
    if ok:
        text = (f"adequate: the residuals are at the noise level (smallest posterior-"
                f"predictive p = {p_min:.3g} over {len(obs)} observable(s), limit "
                f"{limit:.2g})")
    else:
        text = ("not adequate: misfit beyond the noise in " + ", ".join(
            f"{k} (p = {obs[k]['p']:.2g}, mean squared standardised residual "
            f"{obs[k]['t']:.3g} vs {obs[k]['t_replicated_median']:.3g} replicated)"
            for k in worst if obs[k]["p"] < limit)
            + " -- the model misses an effect (isocal diagnose shows where)")
    return {"adequate": bool(ok), "p_min": p_min, "alpha": alpha, "observables": obs,
            "text": text}
