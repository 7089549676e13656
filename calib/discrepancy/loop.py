"""The discrepancy loop: compare -> candidates -> ranking -> re-calibration, repeated.

``diagnose(dataset, model) -> Diagnosis``:

1. **Baseline fit.** The model (``"linear"``, ``"paper"``, a TOML spec or a
   :class:`calib.models.ModelSpec`) is calibrated on the data: multi-start MAP
   (``calib.sampling.find_map``), then a Laplace approximation in the unconstrained space
   of :class:`calib.space.ParameterSpace` corrected by importance sampling (multivariate
   t proposal, df = 5, PSIS-smoothed weights, ``arviz.psislw``) and resampled to
   ``n_draws`` posterior draws. Justification: the posteriors of these physical models
   are close to Gaussian in the log/logit coordinates at the data sizes of a test
   campaign; the importance weights correct the residual skew and their Pareto k (kept
   in ``ModelFit.is_pareto_k``, > 0.7: unreliable) says when it does not. The MAP is
   refined by damped Newton steps on batched finite differences whose last Hessian is
   the Laplace one, and the proposal starts at 400 draws and grows (to ``n_proposal``)
   only while k > 0.7 or the ESS is low (:mod:`calib.discrepancy.fitting`): a candidate
   (fit + held-out refit) costs ~900 parameter sets when its Laplace fit is good and
   2500-6500 when it is not (Bouc-Wen, Maxwell: optimiser rescue, restarts), measured
   by ``benchmarks/bench_loop_fit_counts.py``; an emcee run costs 10^4-10^5.
2. **Candidates** (:mod:`calib.discrepancy.candidates`): every evaluable effect of the
   library not in the model (plus the user's and SINDy's), each added to the model and
   re-calibrated warm-started from the current MAP (new parameters from the best two of
   their prior's 0.05 / 0.5 quantiles and 256 prior draws by log posterior, each refined
   by Newton; the better mode is kept).
3. **Ranking** (:mod:`calib.discrepancy.ranking`): delta ELPD-LOO +- se against the
   current model (paired, as ``arviz.compare``), the normalised error before/after per
   observable, the error on held-out runs (fit on every other level, ascending; predict
   the others), confounding shifts of the current parameters in sd units, and one line
   of physical reading from the fitted trend.
4. **Iterate**: the best candidate is adopted when significant (``ranking.significant``:
   delta > k se, delta > min_elpd, error falls); repeat until nothing is significant or
   ``max_iterations``.

Likelihoods (:func:`calib.discrepancy.builder.default_likelihood` picks one per data
set): ``"restoring-force"`` (s.d.o.f./component random runs with force and motion sensors
of declared noise: the equation error of the reconstructed isolator force,
:class:`calib.likelihood.restoring_force.RestoringForceLikelihood`, which sees even and
hysteretic terms that H1 FRFs barely see), ``"spectral"`` (other random runs, e.g. the
m.d.o.f. rig whose boundary effects change the beam modes: H1 FRFs per run,
:class:`calib.likelihood.spectral.SpectralLikelihood`, equivalent linearisation per
level) or ``"modal-table"`` (the data set's ``modal.csv``, e.g. the paper's Tables 2-3:
:class:`calib.likelihood.modal_table.ModalTableLikelihood`). Which candidates a
likelihood can evaluate: :func:`calib.discrepancy.candidates.evaluability`. Model-error
scales are removed from the specs by default: the loop looks for the physics a misfit
reveals, which a free model-error sd would absorb; errors are relative to the measurement
noise (``model_error=True`` keeps them, for table data that no candidate fits to the
printed rounding).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..executors import as_executor
from . import ranking
from .builder import LikelihoodBuilder, as_spec, normalised_errors, strip_model_error
from .candidates import Candidate, add_effect, as_candidate, library_candidates, physical_reading
from .fitting import ModelFit, fit_model, heldout_error, level_trend

__all__ = ["as_spec", "ModelFit", "CandidateResult", "Diagnosis", "LikelihoodBuilder", "fit_model",
           "evaluate_candidate", "diagnose", "strip_model_error", "heldout_error",
           "level_trend", "normalised_errors", "sindy_probabilities"]

# --------------------------------------------------------------------------------------
@dataclass
class CandidateResult:
    """Evidence for one candidate against the current model (JSON via ``to_dict``)."""

    effect: str
    family: str
    evaluable: bool
    delta_elpd: float = float("nan")
    delta_elpd_se: float = float("nan")
    error_before: float = float("nan")
    error_after: float = float("nan")
    errors_before: dict = field(default_factory=dict)
    errors_after: dict = field(default_factory=dict)
    heldout_before: float | None = None
    heldout_after: float | None = None
    params: dict = field(default_factory=dict)
    param_sd: dict = field(default_factory=dict)
    confounding: dict = field(default_factory=dict)
    reading: str = ""
    significant: bool = False
    reason: str = ""
    pareto_k_bad: int = 0
    sindy_probability: float | None = None
    fit: ModelFit | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name != "fit"}
        return _jsonable(d)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


class _EvalCandidate:
    """Picklable: evaluate one candidate against the current fit (executor-mapped)."""

    def __init__(self, builder, current: ModelFit, k_se, min_elpd, seed, n_draws,
                 heldout_before, n_proposal):
        self.builder, self.current = builder, current
        self.k_se, self.min_elpd, self.seed, self.n_draws = k_se, min_elpd, seed, n_draws
        self.heldout_before, self.n_proposal = heldout_before, n_proposal

    def __call__(self, cand: Candidate) -> CandidateResult:
        return evaluate_candidate(self.builder, self.current, cand, k_se=self.k_se,
                                  min_elpd=self.min_elpd, seed=self.seed,
                                  n_draws=self.n_draws, heldout_before=self.heldout_before,
                                  n_proposal=self.n_proposal)


def evaluate_candidate(builder, current: ModelFit, cand, *, k_se=ranking.K_SE,
                       min_elpd=ranking.MIN_ELPD, seed=0, n_draws=400,
                       heldout_before=None, n_proposal=2000) -> CandidateResult:
    """Add ``cand`` to the current model, re-calibrate (warm start), rank against it."""
    cand = as_candidate(cand)
    res = CandidateResult(cand.name, cand.family, cand.evaluable, reason=cand.reason,
                          error_before=current.error, errors_before=current.errors,
                          heldout_before=heldout_before)
    if not cand.evaluable:
        return res
    try:
        spec = add_effect(current.spec, cand)
        fit = fit_model(builder, spec, start=current.theta_map, rng=seed, n_draws=n_draws,
                        n_proposal=n_proposal)
    except Exception as e:  # noqa: BLE001 - a candidate that cannot be fitted is a finding
        res.evaluable, res.reason = False, f"{type(e).__name__}: {e}"
        return res
    d, se = ranking.delta_elpd(current.loo, fit.loo)
    res.delta_elpd, res.delta_elpd_se = d, se
    res.error_after, res.errors_after = fit.error, fit.errors
    res.params = dict(fit.theta_map)
    res.param_sd = {n: float(np.std(fit.draws[:, j], ddof=1))
                    for j, n in enumerate(fit.names)}
    res.confounding = ranking.confounding_shifts(current.draws, fit.draws, current.names,
                                                 fit.names)
    res.heldout_after = heldout_error(builder, spec, fit.theta_map)
    res.reading = physical_reading(cand, *level_trend(builder, spec, fit.theta_map))
    res.pareto_k_bad = fit.loo.n_bad_k
    res.significant = ranking.significant(d, se, current.error, fit.error, k=k_se,
                                          min_elpd=min_elpd)
    res.fit = fit
    return res


@dataclass
class Diagnosis:
    """Result of :func:`diagnose`.

    Attributes:
        baseline: the baseline spec name; baseline_fit: its :class:`ModelFit`.
        rounds: per iteration, the ranked :class:`CandidateResult` list (best first,
            unevaluable last); candidates: ``rounds[0]``.
        selected: adopted effect names, in order; iterations: ``[{"model", "error",
            "elpd", "heldout_error"}]`` from the baseline on; final_fit: the last model.
        settings: k_se, min_elpd, likelihood kind, levels, seed.
    """

    baseline: str
    baseline_fit: ModelFit
    rounds: list
    selected: list
    iterations: list
    final_fit: ModelFit
    settings: dict

    @property
    def candidates(self) -> list:
        return self.rounds[0] if self.rounds else []

    def to_dict(self) -> dict:
        """The ``diagnosis.json`` document (see :mod:`calib.discrepancy.report`)."""
        return _jsonable({
            "baseline": self.baseline,
            "candidates": [c.to_dict() for c in self.candidates],
            "selected": list(self.selected),
            "iterations": self.iterations,
            "rounds": [[c.to_dict() for c in r] for r in self.rounds],
            "baseline_params": self.baseline_fit.theta_map,
            "final_params": self.final_fit.theta_map,
            "settings": self.settings,
        })


def sindy_probabilities(builder, fit: ModelFit) -> dict:
    """Inclusion probability per registry effect from the SINDy term search
    (:func:`calib.discrepancy.term_search.term_search`) on the restoring forces of the
    random runs, with the calibrated model ``fit`` as baseline: ``{effect: P}``.
    Requires run data and a model without free rig parameters."""
    from .restoring_force import restoring_force_from_run
    from .term_search import term_search

    ds = builder.dataset
    rf = [restoring_force_from_run(ds, r) for r in ds.runs if r.excitation == "random"]
    spec = fit.spec
    vals = {**dict(spec.fixed_isolator), **fit.theta_map}
    theta = np.array([vals[n] for n in spec.isolator.param_names])
    ts = term_search(rf, isolator=spec.isolator, theta=theta)
    out: dict = {}
    for t in ts.ranked:
        for e in t.effects:
            out[e] = max(out.get(e, 0.0), float(t.inclusion_probability))
    return out


def _rank(results):
    ev = [r for r in results if r.evaluable]
    ev.sort(key=lambda r: -r.delta_elpd)
    return ev + [r for r in results if not r.evaluable]


def diagnose(dataset, model="linear", *, candidates=None, extra_candidates=(),
             likelihood: str | None = None, k_se: float = ranking.K_SE,
             min_elpd: float = ranking.MIN_ELPD, max_iterations: int = 3, seed=0,
             n_draws: int = 400, n_proposal: int = 2000, n_starts: int = 6,
             model_error: bool = False, sindy: bool | None = None, executor=None,
             progress=None, **options) -> Diagnosis:
    """Run the discrepancy loop (module docstring) on a data set.

    Args:
        dataset: data set (path, bundled name or Dataset).
        model: baseline: built-in name, TOML path, ModelSpec, or a ``sim.effects``
            Isolator (``linear_model() + BergFriction()``), see :func:`as_spec`.
        candidates: effect names / instances / Candidates to try (default: the library,
            :func:`calib.discrepancy.candidates.library_candidates`).
        extra_candidates: added to the default list (user elements, SINDy candidates).
        likelihood: "restoring-force" / "spectral" / "modal-table" / None (auto:
            :func:`calib.discrepancy.builder.default_likelihood`).
        k_se, min_elpd: significance rule (:func:`calib.discrepancy.ranking.significant`).
        max_iterations: maximum effects adopted.
        seed: seed of every fit (same seed, same diagnosis).
        n_draws: posterior draws per model; n_proposal: most importance-sampling draws
            per fit (400 first, more only when the weights are poor);
            n_starts: MAP starts of the baseline fit.
        sindy: run the SINDy term search once on the baseline (run data only; default:
            when the data set has random runs and the model no free rig parameter); its
            inclusion probabilities are reported per candidate and effects it proposes
            (P >= 0.5) that are not in the candidate list are added.
        model_error: keep the spec's model-error scales (modal-table likelihood only;
            for table data whose misfit no candidate brings to the printed rounding,
            e.g. the paper's Tables 2-3). Default False (module docstring).
        executor: maps the candidate fits (``calib.executors.as_executor``).
        progress: optional callable(str) for status lines.
        **options: likelihood options (e.g. band_hz, bin_stride, nperseg, modes).
    """
    builder = LikelihoodBuilder(dataset, likelihood, **options)
    ex = as_executor(executor)
    say = progress or (lambda s: None)
    for run, why in (getattr(builder, "skipped", {}) or {}).items():
        say(f"run {run} left out of the {builder.kind} likelihood: {why}")
    spec = as_spec(model) if model_error else strip_model_error(model)
    current = fit_model(builder, spec, rng=seed, n_draws=n_draws, n_proposal=n_proposal,
                        n_starts=n_starts)
    base_fit = current
    say(f"baseline {spec.name}: error {current.error:.3g}, elpd {current.elpd:.1f}")
    ho = heldout_error(builder, spec, current.theta_map)
    iterations = [{"model": spec.name, "error": current.error, "elpd": current.elpd,
                   "heldout_error": ho}]
    rounds, selected = [], []
    kind = builder.dataset.rig.kind
    sindy_p: dict = {}
    if sindy is None:
        sindy = builder.kind in ("spectral", "restoring-force") and not spec.rig_free
    if sindy:
        try:
            sindy_p = sindy_probabilities(builder, current)
            say("SINDy inclusion probabilities: " + ", ".join(
                f"{k} {v:.2f}" for k, v in sindy_p.items() if v > 0))
        except Exception as e:  # noqa: BLE001 - the term search is advisory
            sindy_p = {"error": f"{type(e).__name__}: {e}"}
    proposed = [k for k, v in sindy_p.items() if isinstance(v, float) and v >= 0.5]
    for _ in range(int(max_iterations)):
        lk = builder.kind
        if candidates is None:
            cands = library_candidates(current.spec, kind, likelihood=lk)
        else:
            have = {c for c in selected}
            cands = [as_candidate(c, likelihood=lk) for c in candidates]
            cands = [c for c in cands if c.name not in have]
        cands += [as_candidate(c, likelihood=lk) for c in extra_candidates
                  if as_candidate(c).name not in selected]
        names = {c.name for c in cands}
        cands += [as_candidate(k, source="sindy", likelihood=lk) for k in proposed
                  if k not in names and k not in selected
                  and k not in {as_candidate(e).name for e in current.spec.isolator.elements}]
        if not cands:
            break
        fn = _EvalCandidate(builder, current, k_se, min_elpd, seed, n_draws, ho, n_proposal)
        res = _rank(ex.map(fn, cands))
        for r in res:
            p = sindy_p.get(r.effect)
            r.sindy_probability = p if isinstance(p, float) else None
        rounds.append(res)
        for r in res:
            if r.evaluable:
                say(f"  {r.effect:24s} dELPD {r.delta_elpd:9.1f} +- {r.delta_elpd_se:6.1f}"
                    f"  error {r.error_before:.3g} -> {r.error_after:.3g}"
                    f"{'  *' if r.significant else ''}")
        best = res[0] if res and res[0].evaluable else None
        if best is None or not best.significant:
            break
        selected.append(best.effect)
        current = best.fit
        ho = best.heldout_after
        iterations.append({"model": current.spec.name, "error": current.error,
                           "elpd": current.elpd, "heldout_error": ho})
        say(f"selected {best.effect}: {best.reading}")
    return Diagnosis(baseline=spec.name, baseline_fit=base_fit, rounds=rounds,
                     selected=selected, iterations=iterations, final_fit=current,
                     settings={"k_se": k_se, "min_elpd": min_elpd,
                               "likelihood": builder.kind,
                               "levels_rms_n": builder.levels.tolist(), "seed": seed,
                               "n_draws": n_draws, "dataset": builder.dataset.name,
                               # runs the likelihood could not use, with the reason: a
                               # user must see what was left out, never lose it silently
                               "skipped_runs": dict(getattr(builder, "skipped", {}) or {}),
                               "sindy": sindy_p})

