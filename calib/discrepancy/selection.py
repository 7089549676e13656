"""Selection rules that stay honest at high SNR (issue 18; docs/loop.md, "Selection rules
(session 11)"), on top of :func:`calib.discrepancy.ranking.significant`:

* **Material improvement** (:func:`material`): the normalised error falls by more than
  max(1 %, what a nested null candidate of p parameters exceeds with probability 0.1 %),
  on all data and on the held-out levels when there are.
* **Model-error allowance** (:func:`error_allowance`, :func:`scaled_evidence`): when every
  observable misfits above the noise (smallest error > 1.2) the evidence is judged on
  the noise scaled by that error (min_elpd bites): a flat misfit buys no element.
* **Sound importance weights** (:func:`loo_reliable`): > 1 % of the candidate's points
  with Pareto k > 0.7: no LOO evidence; the held-out error (K-fold by levels) decides, else
  "unreliable". **Ties** (:func:`find_ties`): top two within 2 paired se.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from . import ranking

__all__ = ["MATERIAL_FALL", "NULL_QUANTILE", "BAD_K", "BAD_K_FRACTION", "TIE_SE",
           "ALLOWANCE_ERROR", "null_error_fall", "material_threshold", "relative_fall",
           "material", "error_allowance", "scaled_evidence", "loo_reliable", "decide",
           "find_ties", "SEPARATES"]

#: smallest relative fall of the normalised error that counts as material
MATERIAL_FALL = 0.01
#: a nested null candidate exceeds the noise-calibrated threshold with 1 - this probability
NULL_QUANTILE = 0.999
#: Pareto k above which a point's importance sampling is unreliable (Vehtari et al. 2017)
BAD_K = 0.7
#: fraction of such points above which the LOO comparison is not used
BAD_K_FRACTION = 0.01
#: top two within this many paired se: tied
TIE_SE = 2.0
#: the allowance applies when every observable's error is above this (the noise level)
ALLOWANCE_ERROR = ranking.NOISE_LEVEL_ERROR


def null_error_fall(p: int, n_eff: int, q: float = NULL_QUANTILE) -> float:
    """Relative fall of the normalised error e = sqrt(chi^2 / N) that a nested candidate
    with ``p`` extra parameters and no true effect exceeds with probability 1 - q.

    Least squares on N = ``n_eff`` residuals (any noise scale: e^2 is relative to it):
    the extra parameters lower chi^2 by chi^2_p (Cochran), so e_after / e_before =
    sqrt(1 - chi^2_p / chi^2_N) ~ sqrt(1 - chi^2_p / N); the q quantile of the fall
    is 1 - sqrt(1 - chi2.ppf(q, p) / N) ~ chi2.ppf(q, p) / (2 N)."""
    p, n = max(int(p), 1), max(int(n_eff), 1)
    x = float(stats.chi2.ppf(q, p)) / n
    return 1.0 if x >= 1 else 1.0 - math.sqrt(1.0 - x)


def material_threshold(p: int, n_eff: int) -> float:
    """max(:data:`MATERIAL_FALL`, :func:`null_error_fall`)."""
    return max(MATERIAL_FALL, null_error_fall(p, n_eff))


def relative_fall(before, after) -> float:
    """(before - after) / before; NaN when either is missing or not finite."""
    if before is None or after is None:
        return float("nan")
    b, a = float(before), float(after)
    if not (math.isfinite(a) and math.isfinite(b) and b > 0):
        return float("nan")
    return (b - a) / b


def material(error_before, error_after, heldout_before, heldout_after, p: int,
             n_eff: int) -> tuple[bool, str]:
    """Both errors (all data; held-out when both held-out values exist) fall by more than
    :func:`material_threshold`. Returns (ok, why)."""
    thr = material_threshold(p, n_eff)
    f = relative_fall(error_before, error_after)
    if not f > thr:
        return False, (f"error {error_before:.4g} -> {error_after:.4g}: a fall of "
                       f"{100 * f:.2f} %, not more than {100 * thr:.2g} %")
    if heldout_before is not None and heldout_after is not None:
        fh = relative_fall(heldout_before, heldout_after)
        if not fh > thr:
            return False, (f"held-out error {heldout_before:.4g} -> {heldout_after:.4g}: "
                           f"a fall of {100 * fh:.2f} %, not more than {100 * thr:.2g} %")
    return True, ""


def error_allowance(errors: dict) -> float:
    """Noise variance factor s^2 of the model-error allowance from the current model's
    normalised errors ``{"all": e, observable: e_k, ...}``: min_k e_k^2 when that is above
    :data:`ALLOWANCE_ERROR` squared (every observable -- run, level, channel -- misfits
    well above the noise: a floor that is flat over them), else 1.

    Why the minimum: a structured misfit (a hidden effect) is large where the effect
    acts and small elsewhere, so the floor it leaves is the noise; a white misfit from an
    underestimated noise raises every observable alike. The evidence on the scaled noise:
    :func:`scaled_evidence`."""
    vals = [float(v) for k, v in errors.items() if k != "all" and v is not None]
    if not vals and "all" in errors:
        vals = [float(errors["all"])]
    vals = [v for v in vals if math.isfinite(v)]
    if not vals:
        return 1.0
    e = min(vals)
    return e * e if e > ALLOWANCE_ERROR else 1.0


def scaled_evidence(d: float, se: float, s2: float, p: float) -> tuple[float, float]:
    """Delta ELPD-LOO and its se re-expressed with the noise variance scaled by ``s2``
    for a candidate of ``p`` extra parameters: (d / s2 - (p / 2)(1 - 1 / s2), se / s2).

    Gaussian errors, LOO predictive N(mu_-i, s2 sd^2 / (1 - h_i)) (h_i: leverage): elpd_i
    = -log(2 pi s2 sd^2 / (1 - h_i)) / 2 - r_i^2 / (2 (1 - h_i) s2 sd^2); its quadratic
    part scales by 1 / s2, the log-variance part (sum over i of log(1 - h_i) / 2 ~ -p / 2
    per model) does not. Exact for linear-Gaussian models up to O(h^2)."""
    return d / s2 - 0.5 * p * (1.0 - 1.0 / s2), se / s2


def loo_reliable(*pareto_k, max_fraction: float = BAD_K_FRACTION) -> tuple[bool, float]:
    """(ok, fraction): the fraction of points where any of the given pointwise PSIS Pareto
    k arrays is above :data:`BAD_K`; ok when it is at most ``max_fraction``."""
    ks = [np.asarray(k, float) for k in pareto_k if k is not None]
    if not ks:
        return True, 0.0
    bad = np.zeros(ks[0].shape, bool)
    for k in ks:
        bad |= ~(k <= BAD_K)
    frac = float(np.mean(bad)) if bad.size else 0.0
    return frac <= max_fraction, frac


def decide(d: float, se: float, *, error_before, error_after, errors_before: dict,
           heldout_before, heldout_after, p: int, n_eff: int, pareto_k=None,
           k: float = ranking.K_SE, min_elpd: float = ranking.MIN_ELPD,
           gains=None) -> dict:
    """The full selection rule (module docstring) for one candidate; ``pareto_k``: the
    candidate's pointwise PSIS Pareto k (the current model's may be poor where it misfits
    -- that is what a candidate is for -- and a large gain is then still a gain).

    Returns ``{"significant", "status" ("ok" / "unreliable"), "reason", "allowance",
    "delta_elpd_scaled", "delta_elpd_se_scaled", "error_fall", "heldout_fall",
    "threshold", "bad_k_fraction", "loo_reliable", "material"}``."""
    s2 = error_allowance(errors_before)
    ds, ses = scaled_evidence(d, se, s2, p)
    g = None if gains is None else [scaled_evidence(x, 0.0, s2, p / len(gains))[0]
                                    for x in gains]
    ok_k, frac = loo_reliable(pareto_k)
    mat, why = material(error_before, error_after, heldout_before, heldout_after, p, n_eff)
    out = {"allowance": s2, "delta_elpd_scaled": ds, "delta_elpd_se_scaled": ses,
           "error_fall": relative_fall(error_before, error_after),
           "heldout_fall": relative_fall(heldout_before, heldout_after),
           "threshold": material_threshold(p, n_eff), "bad_k_fraction": frac,
           "loo_reliable": ok_k, "material": mat, "status": "ok", "reason": ""}
    notes = []
    if s2 > 1:
        notes.append(f"model-error allowance: noise scaled by {math.sqrt(s2):.3g} "
                     f"(dELPD {ds:.1f} +- {ses:.1f})")
    if ok_k:
        ev = ranking.significant(ds, ses, error_before, error_after, k=k,
                                 min_elpd=min_elpd, gains=g)
        if not ev:
            notes.append("not significant")
    else:
        out["status"] = "unreliable"
        # K-fold by levels instead of PSIS-LOO: the held-out error must exist (and fall
        # materially, checked by `material`)
        ev = heldout_after is not None and heldout_before is not None
        notes.append(f"LOO unreliable ({100 * frac:.1f} % of points Pareto k > {BAD_K}): "
                     + ("judged on the held-out error" if ev
                        else "no held-out levels to judge it on"))
    if not mat:
        notes.append("immaterial: " + why)
    out["significant"] = bool(ev and mat)
    out["reason"] = "; ".join(notes)
    return out


#: what separates candidates of one signature (family groups), for tied candidates
SEPARATES = (
    ({"power_law_stiffness", "polynomial_stiffness", "bouc_wen", "berg_friction"},
     "amplitude-dependent stiffness: the loop area at the lowest level (hysteresis -- "
     "Bouc-Wen, Berg -- dissipates at every level, an elastic power law or polynomial "
     "none), even harmonics (only an asymmetric, quadratic term), the softening's "
     "dependence on frequency (none for either)"),
    ({"maxwell", "prony_series", "fractional_kelvin_voigt"},
     "frequency-dependent stiffness: runs over a wider frequency band (one Maxwell "
     "branch: one loss-factor peak; a Prony series: several; fractional: a constant "
     "slope of log stiffness over log frequency)"),
    ({"cubic_damping", "quadratic_damping", "power_damping", "coulomb_friction",
      "berg_friction"},
     "amplitude-dependent damping: the equivalent damping over several levels (cubic ~ "
     "v^2, quadratic ~ |v|, friction ~ 1 / amplitude), the third harmonic, the loop's "
     "shape at low level (friction: rectangular)"),
)


def _separates(a: str, b: str) -> str:
    for group, text in SEPARATES:
        if a in group and b in group:
            return text
    return ("different signatures: compare their predictions where the data are "
            "thinnest (lowest level, band edges) or test there")


def _by_observable(best_fit, other_fit) -> list:
    """Paired gap best - other per observable (run / channel) with its se: where the data
    already lean one way (labels: the observables of the fit's errors when they match)."""
    sizes = list((getattr(best_fit, "info", None) or {}).get("obs_sizes") or [])
    d = best_fit.loo.pointwise - other_fit.loo.pointwise
    if not sizes or sum(sizes) != d.size:
        return []  # advisory: no split rather than a failed round
    labels = [n for n in (getattr(best_fit, "errors", None) or {}) if n != "all"]
    if len(labels) != len(sizes):
        labels = [f"observable {i + 1}" for i in range(len(sizes))]
    edges = np.cumsum([0] + [int(n) for n in sizes])
    return [{"observable": str(lab), "gap": float(np.sum(d[a:b])),
             "se": float(math.sqrt((b - a) * np.var(d[a:b])))}
            for lab, a, b in zip(labels, edges[:-1], edges[1:], strict=True)]


def find_ties(results, k: float = TIE_SE) -> list:
    """Tied top candidates of one ranked round: the best fully fitted candidate and each
    other fully fitted one within ``k`` paired se of it (``ranking.delta_elpd`` between
    their two fits), reported only when the best is significant.

    Returns ``[{"models": [best, other], "gap": d, "se": se, "separate_by": text,
    "by_observable": [{"observable", "gap", "se"}]}]`` (the paired gap per run/channel:
    where the data already lean one way, i.e. where more data would separate them)."""
    fitted = [r for r in results if r.evaluable and not r.screened
              and getattr(r, "fit", None) is not None and math.isfinite(r.delta_elpd)]
    if len(fitted) < 2 or not fitted[0].significant:
        return []
    best = fitted[0]
    out = []
    for r in fitted[1:]:
        gap, gse = ranking.delta_elpd(r.fit.loo, best.fit.loo)
        if gap <= k * gse:
            out.append({"models": [best.effect, r.effect], "gap": gap, "se": gse,
                        "separate_by": _separates(best.family, r.family),
                        "by_observable": _by_observable(best.fit, r.fit)})
    return out
