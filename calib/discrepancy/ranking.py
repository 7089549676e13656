"""Ranking of candidate models: PSIS-LOO ELPD (arviz), held-out error, confounding.

Evidence per candidate (Vehtari, Gelman & Gabry 2017, "Practical Bayesian model
evaluation using leave-one-out cross-validation and WAIC"):

* **ELPD-LOO** from the pointwise log-likelihood draws (S, n_obs) of each model by Pareto-
  smoothed importance sampling (``arviz.loo``); the difference to the baseline and its
  standard error are the *paired* ones, se = sqrt(n var_i(elpd_i^cand - elpd_i^base)),
  exactly what ``arviz.compare`` reports as ``elpd_diff`` / ``dse``
  (:func:`compare_models` calls it; :func:`delta_elpd` computes the pair directly).
* **Normalised error**: r.m.s. of (y - mu) / sd_measurement over observations, per
  observable and overall; 1.0 means the model fits to the measurement noise
  (:func:`normalised_error`).
* **Confounding**: the shift of each baseline parameter's posterior mean when the effect
  is added, in units of the baseline posterior sd (:func:`confounding_shifts`); |shift|
  >= 1 is reported.

Significance rule (:func:`significant`): a candidate is selected when
delta_ELPD > k se AND delta_ELPD > min_elpd AND its error is lower than the baseline's
(sine-only data: delta_ELPD > k se or a gain > min_elpd in every run, see there).
Default k = 3, min_elpd = 4 (a log-evidence gain of 4 is a likelihood ratio e^4 ~ 55 out
of sample). Why this keeps the null test at <= 1/10 false selections: for a nested model
that adds p parameters to a correct baseline, the LOO gain is asymptotically
chi^2_p / 2 - p (in-sample gain minus the LOO penalty; < 0 in expectation) and exceeds 4
only when chi^2_p > 8 + 2p, with probability 0.0016 (p = 1), 0.0025 (p = 2), 0.0030
(p = 3) per candidate; with 6-7 evaluable candidates the family-wise rate is < 2 %
before the k se condition, which only lowers it. Misspecification (estimator bias,
linearisation error) is what can raise it; checked by the null tests
(tests/unit/test_ranking.py, tests/integration/test_diagnose_loop.py) and the study
studies/hidden_effect_matrix.py.
"""

from __future__ import annotations

import math

import numpy as np

from sim.errors import ParameterError

from ..diagnostics import import_arviz

__all__ = ["K_SE", "MIN_ELPD", "NOISE_LEVEL_ERROR", "LooResult", "loo", "delta_elpd",
           "compare_models", "normalised_error", "confounding_shifts", "significant", "run_gains",
           "inference_data"]

#: default significance: delta ELPD > K_SE se and > MIN_ELPD
K_SE = 3.0
MIN_ELPD = 4.0
#: normalised error at the noise level (1.0 = the declared measurement noise); the
#: issue's acceptance of an added effect, and the report's reading of a final model
NOISE_LEVEL_ERROR = 1.2


class LooResult:
    """PSIS-LOO of one model.

    Attributes:
        elpd: ELPD-LOO (sum over observations); se: its standard error.
        pointwise: (n_obs,) elpd_i; pareto_k: (n_obs,) Pareto k-hat (> 0.7: unreliable).
        p_loo: effective number of parameters.
    """

    def __init__(self, elpd, se, pointwise, pareto_k, p_loo):
        self.elpd, self.se, self.p_loo = float(elpd), float(se), float(p_loo)
        self.pointwise = np.asarray(pointwise, float)
        self.pareto_k = np.asarray(pareto_k, float)

    @property
    def n_bad_k(self) -> int:
        """Observations with Pareto k > 0.7 (importance sampling unreliable there)."""
        return int(np.sum(self.pareto_k > 0.7))


def _check_ll(ll, name="loglik") -> np.ndarray:
    ll = np.asarray(ll, float)
    if ll.ndim == 2:
        ll = ll[None]
    if ll.ndim != 3 or ll.shape[1] < 2:
        raise ParameterError(name, "pointwise log-likelihood draws (n_draws, n_obs) or "
                             "(n_chains, n_draws, n_obs) with n_draws >= 2",
                             f"shape {ll.shape}")
    if not np.all(np.isfinite(ll)):
        raise ParameterError(name, "finite log-likelihood draws (the draws must lie in "
                             "the valid region of the model)")
    return ll


def inference_data(loglik, name: str = "obs"):
    """A minimal ``arviz.InferenceData`` holding pointwise log-likelihood draws.

    Args:
        loglik: (S, n_obs) or (chains, S, n_obs) log p(y_i | theta_s).
    """
    az = import_arviz()
    ll = _check_ll(loglik)
    return az.from_dict(log_likelihood={name: ll}, posterior={"_dummy": np.zeros(ll.shape[:2])})


def loo(loglik) -> LooResult:
    """PSIS-LOO of pointwise log-likelihood draws (S, n_obs) (``arviz.loo``)."""
    az = import_arviz()
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # arviz warns on high k: reported as n_bad_k
        r = az.loo(inference_data(loglik), pointwise=True)
    return LooResult(r["elpd_loo"], r["se"], np.asarray(r["loo_i"]),
                     np.asarray(r["pareto_k"]), r["p_loo"])


def delta_elpd(base: LooResult, cand: LooResult) -> tuple[float, float]:
    """Paired ELPD difference cand - base and its se sqrt(n var(d_i)) (as arviz.compare:
    var with ddof = 0).

    Both must be on the same observations (same n_obs, same order).
    """
    if base.pointwise.shape != cand.pointwise.shape:
        raise ParameterError("cand", f"LOO on the same {base.pointwise.size} observations "
                             "as the baseline", cand.pointwise.size)
    d = cand.pointwise - base.pointwise
    n = d.size
    return float(d.sum()), float(math.sqrt(n * np.var(d)))


def compare_models(logliks: dict) -> list[dict]:
    """``arviz.compare`` (method "stacking", scale "log") of models on the same data.

    Args:
        logliks: ``{model name: (S, n_obs) pointwise log-likelihood draws}``.

    Returns:
        rows best first: ``{"model", "rank", "elpd", "se", "elpd_diff", "dse", "p_loo",
        "weight"}`` (elpd_diff, dse: against the best model).
    """
    az = import_arviz()
    import warnings
    ids = {k: inference_data(v) for k, v in logliks.items()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        df = az.compare(ids, ic="loo", scale="log")
    return [{"model": str(m), "rank": int(r["rank"]), "elpd": float(r["elpd_loo"]),
             "se": float(r["se"]), "elpd_diff": float(r["elpd_diff"]),
             "dse": float(r["dse"]), "p_loo": float(r["p_loo"]),
             "weight": float(r["weight"])} for m, r in df.iterrows()]


def normalised_error(y, mu, sd, groups=None) -> dict:
    """R.m.s. of the normalised residual (y - mu) / sd, overall and per group.

    Args:
        y, mu, sd: (n_obs,) measured value, model prediction, measurement sd (> 0).
        groups: (n_obs,) group label (observable) per observation, or None.

    Returns:
        ``{"all": e, <group>: e_g, ...}`` (1.0: at the noise level).
    """
    y, mu, sd = (np.asarray(a, float).ravel() for a in (y, mu, sd))
    if not (y.shape == mu.shape == sd.shape):
        raise ParameterError("mu", f"{y.size} predictions and sds like y", mu.shape)
    if not np.all(sd > 0):
        raise ParameterError("sd", "positive measurement standard deviations")
    r = (y - mu) / sd
    out = {"all": float(np.sqrt(np.mean(r * r)))}
    if groups is not None:
        g = np.asarray(groups)
        for k in dict.fromkeys(g.tolist()):
            out[str(k)] = float(np.sqrt(np.mean(r[g == k] ** 2)))
    return out


def confounding_shifts(base_draws, cand_draws, names, cand_names=None,
                       threshold: float = 1.0) -> dict:
    """Shift of each baseline parameter's posterior mean, in baseline sd units.

    Args:
        base_draws: (S_b, n_b) baseline posterior draws, columns ``names``.
        cand_draws: (S_c, n_c) candidate draws, columns ``cand_names`` (default: ``names``
            followed by the candidate's own parameters).
        names: the baseline parameter names (shared with the candidate).
        threshold: |shift| at or above which a parameter is flagged confounded.

    Returns:
        ``{name: {"shift_sd": s, "base_mean": m_b, "base_sd": s_b, "cand_mean": m_c,
        "confounded": bool}}``.
    """
    b = np.asarray(base_draws, float)
    c = np.asarray(cand_draws, float)
    names = list(names)
    cand_names = list(cand_names) if cand_names is not None else names
    out = {}
    for j, n in enumerate(names):
        if n not in cand_names:
            continue
        jb = b[:, j]
        jc = c[:, cand_names.index(n)]
        sd = float(np.std(jb, ddof=1))
        shift = (float(np.mean(jc)) - float(np.mean(jb))) / sd if sd > 0 else 0.0
        out[n] = {"shift_sd": shift, "base_mean": float(np.mean(jb)), "base_sd": sd,
                  "cand_mean": float(np.mean(jc)), "confounded": bool(abs(shift) >= threshold)}
    return out


def run_gains(base: LooResult, cand: LooResult, sizes) -> list[float]:
    """Paired ELPD gains cand - base summed per run: ``sizes`` the number of pointwise
    terms of each run's observable, in the order of the pointwise arrays."""
    d = cand.pointwise - base.pointwise
    sizes = [int(n) for n in sizes]
    if sum(sizes) != d.size:
        raise ParameterError("sizes", f"run sizes summing to the {d.size} pointwise terms",
                             sizes)
    edges = np.cumsum([0] + sizes)
    return [float(np.sum(d[a:b])) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def significant(d_elpd: float, d_se: float, error_before: float, error_after: float, *,
                k: float = K_SE, min_elpd: float = MIN_ELPD, gains=None) -> bool:
    """The selection rule of the module docstring: d > k se, d > min_elpd, error falls.

    ``gains``: per-run gains (:func:`run_gains`) of sine-only data, whose evidence sits in
    a few drive-line blocks per run. There the block se is no standard error: with the
    gain in m equal dominant blocks among n, d / se -> sqrt(m) (so 9 sine runs can never
    reach 3 se unless their gains are equal). For them d > k se may be replaced by a gain
    > min_elpd in *every* run (at least two). Null rate: a nested candidate of p
    parameters on a correct baseline has LOO gains summing to ~ chi^2_p / 2 - p; all R
    runs above min_elpd needs chi^2_p > 2 R min_elpd + 2 p: for R = 2, p = 2, min_elpd = 4
    a probability 4.5e-5 (R = 1 would be the min_elpd condition alone: not used)."""
    if not (d_elpd > min_elpd and error_after < error_before):
        return False
    if d_elpd > k * d_se:
        return True
    g = [] if gains is None else list(gains)
    return bool(len(g) >= 2 and all(x > min_elpd for x in g))
