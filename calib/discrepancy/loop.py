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
   delta > k se -- sine-only data: or a gain > min_elpd in every run --, delta >
   min_elpd, error falls) and passes :mod:`calib.discrepancy.selection` (a material
   error fall, sound Pareto k, a model-error allowance for a flat misfit); repeat until
   nothing is significant or ``max_iterations``.
5. **Two-stage evaluation** (``screen=True``, default; successive halving,
   :mod:`calib.discrepancy.screen`). Stage 1 fits the current model and every candidate
   (MAP + Laplace + LOO, 200 draws, no held-out refit) on the random runs cut in memory
   to their first ``screen_duration_s`` (8 s; every level kept, so amplitude trends stay
   visible; :meth:`LikelihoodBuilder.shortened`). Stage 2 fits on the full records, from
   the screened MAP (Newton: a few steps, no prior-draw screen), the top ``screen_keep``
   (3) by screened delta ELPD and every other candidate within ``screen_margin`` (2)
   paired se of the best whose optimistic projection ``r (d + margin se)`` (r = full /
   cut length) could still pass the significance rule (``> k_se sqrt(r) se`` and
   ``> min_elpd``). Only stage-2 candidates can rank first or be adopted; the others
   are reported with their screened evidence (``screened``, ``reason = "screened out:
   ..."``; ranked after every fully fitted one). A failed screen fit goes to stage 2.
   *Why it is safe.* The pointwise terms are (nearly) independent spectral blocks whose
   information grows with the record length T: a real effect's delta ELPD grows ~ T (its
   misfit per second is fixed), its se ~ sqrt(T), so on the cut (fraction f = 1/r) an
   effect with full-data z-score z_F has a screened z ~ N(sqrt(f) z_F, 1): smaller, same
   sign, and its lead over a rival keeps its sign in expectation. The screen drops the
   true best only when BOTH (a) ``screen_keep`` rivals score above it on the cut records
   and (b) it trails the best by more than ``margin`` paired se, or its screened z is
   below ``k_se sqrt(f) - margin`` (-0.5 at f = 1/4). With a non-negative expected lead,
   (b) needs a noise excursion beyond ``margin`` sd: P <= Phi(-2) = 2.3 % at an effect
   right at the detection edge (z_F = k_se), far less above it (z_F = 6: Phi(-3.5)),
   and (a) must happen at the same time; the significance rule alone misses an effect
   at its edge half the time (z_F = k_se), so the screen adds errors well below the
   rule's own. It can fail systematically when the evidence is not spread evenly over
   the record: effects slower than the cut (a relaxation or drift with time constants
   beyond ~T_s / 4, whose lowest bins a short record does not resolve), non-stationary
   ones (warming, softening that appears later in the run), or a cut so short that the
   edges and the automatic band of the restoring-force runs change (then a run may be
   left out of the screen). Set ``screen_duration_s`` above such time scales, or
   ``screen=False`` (the single-stage loop, exactly). No screen either with modal-table
   data, records no longer than the cut, or at most ``screen_keep`` evaluable
   candidates (nothing to drop).
   *Measured* (``benchmarks/bench_loop_fit_counts.py --compare``, seed 1, 3 levels x
   16-s runs, 4-s screen, 8 restoring-force candidates, one round): the same
   first-ranked candidate and selection with and without the screen (hidden polynomial
   stiffness: selected; no hidden effect: nothing), about as many parameter sets in all
   (0.95-1.03x) but 1.8-1.95x fewer full-record equivalents; wall time only 1.17x on a
   loaded machine: a cut record's set costs 1/1.5-1/5 of a full one, not 1/4, and the
   three full fits still grow their proposals (Pareto k > 0.7) and rescue Newton
   steps as before.

Likelihoods (:func:`calib.discrepancy.builder.default_likelihood` picks one per data
set): ``"restoring-force"`` (s.d.o.f./component random runs -- a component test without
any: its sine and sweep runs -- with force and motion sensors of declared noise: the
equation error of the reconstructed isolator force,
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

from sim.errors import ParameterError
from sim.measure.data_noise import noise_report

from ..likelihood.factory import likelihood_choice
from ..problem import load_dataset
from . import ranking, selection
from ._notes import coverage_notes, sindy_probabilities
from ._stages import Warm, check_numbers, describe, evaluate_all, fingerprint, two_stage
from .builder import (
    LikelihoodBuilder,
    as_spec,
    default_likelihood,
    normalised_errors,
    strip_model_error,
)
from .candidates import (
    Candidate,
    add_effect,
    as_candidate,
    library_candidates,
    physical_reading,
    sindy_order,
)
from .checkpoint import Runner
from .fitting import ModelFit, fit_model, heldout_error, level_trend
from .screen import ScreenSettings

__all__ = ["as_spec", "ModelFit", "CandidateResult", "Diagnosis", "LikelihoodBuilder", "fit_model",
           "evaluate_candidate", "diagnose", "strip_model_error", "heldout_error",
           "level_trend", "normalised_errors", "sindy_probabilities"]

# --------------------------------------------------------------------------------------
@dataclass
class CandidateResult:
    """Evidence for one candidate against the current model (JSON via ``to_dict``).

    ``screened``: True when the evidence is the screen's only (cut records, no full fit:
    ``reason`` says why; never significant, ranked after every fully fitted candidate);
    ``screen_delta_elpd`` +- ``screen_delta_elpd_se``: the screened evidence of every
    candidate that went through a screen (NaN otherwise). ``run_gains``: sine-only data,
    the ELPD gain per run (the significance rule's alternative to k se:
    :func:`calib.discrepancy.ranking.significant`). ``status``: "ok", "unreliable" (LOO
    not usable: :mod:`calib.discrepancy.selection`), "failed" (its fit raised: ``reason``),
    "not evaluable", "screened out"; ``selection``: the numbers of the selection rules.
    """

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
    screened: bool = False
    screen_delta_elpd: float = float("nan")
    screen_delta_elpd_se: float = float("nan")
    run_gains: list | None = None
    status: str = "ok"
    selection: dict = field(default_factory=dict)
    fit: ModelFit | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name != "fit"}
        if self.fit is not None:  # posterior against a bound: said, widened (fit_model)
            d["bounds"] = self.fit.info.get("bounds")
            d["priors"] = self.fit.info.get("priors")
        return _jsonable(d)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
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
                 heldout_before, n_proposal, starts=None):
        self.builder, self.current = builder, current
        self.k_se, self.min_elpd, self.seed, self.n_draws = k_se, min_elpd, seed, n_draws
        self.heldout_before, self.n_proposal = heldout_before, n_proposal
        self.starts = starts or {}

    def __call__(self, cand: Candidate) -> CandidateResult:
        kw = {}
        start = self.starts.get(as_candidate(cand).name)
        if start is not None:  # only then: without a screen the call is as it was
            kw["start"] = start
        try:
            return evaluate_candidate(self.builder, self.current, cand, k_se=self.k_se,
                                      min_elpd=self.min_elpd, seed=self.seed,
                                      n_draws=self.n_draws,
                                      heldout_before=self.heldout_before,
                                      n_proposal=self.n_proposal, **kw)
        except Exception as e:  # noqa: BLE001 - a failing candidate never stops the loop
            c = as_candidate(cand)
            return CandidateResult(c.name, c.family, False, status="failed",
                                   reason=f"{type(e).__name__}: {e}")


def evaluate_candidate(builder, current: ModelFit, cand, *, k_se=ranking.K_SE,
                       min_elpd=ranking.MIN_ELPD, seed=0, n_draws=400,
                       heldout_before=None, n_proposal=2000,
                       start: dict | None = None) -> CandidateResult:
    """Add ``cand`` to the current model, re-calibrate (warm start), rank against it.

    ``start``: the fit's warm start (default the current MAP with the new parameters
    screened over prior draws; the two-stage loop passes the screened MAP)."""
    cand = as_candidate(cand)
    res = CandidateResult(cand.name, cand.family, cand.evaluable, reason=cand.reason,
                          error_before=current.error, errors_before=current.errors,
                          heldout_before=heldout_before)
    if not cand.evaluable:
        return res
    try:
        spec = add_effect(current.spec, cand)
        fit = fit_model(builder, spec, start=current.theta_map if start is None else start,
                        rng=seed, n_draws=n_draws, n_proposal=n_proposal)
    except Exception as e:  # noqa: BLE001 - a candidate that cannot be fitted is a finding
        res.evaluable, res.reason = False, f"{type(e).__name__}: {e}"
        res.status = "failed"
        return res
    try:
        return _rank_against(builder, current, cand, spec, fit, res, k_se, min_elpd)
    except Exception as e:  # noqa: BLE001 - an exception after its fit: reported, too
        res.evaluable, res.status = False, "failed"
        res.reason = f"{type(e).__name__}: {e}"
        return res


def _rank_against(builder, current, cand, spec, fit, res, k_se, min_elpd):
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
    if builder.sine_only():
        res.run_gains = ranking.run_gains(current.loo, fit.loo, fit.info["obs_sizes"])
    res.selection = selection.decide(
        d, se, error_before=current.error, error_after=fit.error,
        errors_before=current.errors, heldout_before=res.heldout_before,
        heldout_after=res.heldout_after, p=len(fit.names) - len(current.names),
        n_eff=fit.info.get("n_obs", fit.loo.pointwise.size), pareto_k=fit.loo.pareto_k,
        k=k_se, min_elpd=min_elpd, gains=res.run_gains)
    res.significant, res.status = res.selection["significant"], res.selection["status"]
    res.reason = "; ".join(x for x in (res.reason, res.selection["reason"]) if x)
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
        settings: k_se, min_elpd, likelihood kind, levels, seed, drive_range_hz.
        notes: what the data cannot tell apart (:func:`coverage_notes`).
        complete: False in the partial diagnoses written while the loop runs
            (``progress``: ``{"stage", "done"}``).
        timings: ``{fit key: (wall s, CPU s)}`` of the fits this call ran (not in the
            JSON document).
        likelihood_choice: ``{kind, reason, unavailable: {kind: reason}}``
            (:func:`calib.likelihood.factory.likelihood_choice`).
        noise: per sensor ``{rms, method, dof, band_hz, note}``: declared or estimated
            from the data (:func:`sim.measure.data_noise.noise_report`).
        ties: per round, the top candidates within 2 paired se of the best
            (:func:`calib.discrepancy.selection.find_ties`), with ``round`` (1-based).
    """

    baseline: str
    baseline_fit: ModelFit
    rounds: list
    selected: list
    iterations: list
    final_fit: ModelFit
    settings: dict
    notes: list = field(default_factory=list)
    complete: bool = True
    progress: dict | None = None
    timings: dict = field(default_factory=dict, repr=False)
    likelihood_choice: dict = field(default_factory=dict)
    noise: dict = field(default_factory=dict)
    ties: list = field(default_factory=list)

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
            # priors (data-scaled: docs/model-spec.md) and bound findings per fit
            "baseline_priors": self.baseline_fit.info.get("priors"),
            "baseline_bounds": self.baseline_fit.info.get("bounds"),
            "final_bounds": self.final_fit.info.get("bounds"),
            "data_scales": getattr(self.baseline_fit.spec, "data_scales", None),
            "settings": self.settings,
            "notes": list(self.notes),
            # false in the partial documents written while the loop runs (progress:
            # the stage it is in); resume with --resume
            "complete": bool(self.complete),
            "progress": self.progress,
            "likelihood_choice": self.likelihood_choice,
            "noise": self.noise,
            "ties": list(self.ties),
        })


def _fmt(x) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.3g}"


def _rank(results):
    """Fully fitted (best first), then screened-out (by screened delta), then the rest:
    only a fully fitted candidate can rank first and be selected."""
    for r in results:
        if r.screened:
            r.status = "screened out"
        elif not r.evaluable and r.status == "ok":
            r.status = "not evaluable"
    ev = [r for r in results if r.evaluable and not r.screened]
    ev.sort(key=lambda r: -r.delta_elpd)
    sc = [r for r in results if r.evaluable and r.screened]
    sc.sort(key=lambda r: -r.delta_elpd)
    return ev + sc + [r for r in results if not r.evaluable]


def diagnose(dataset, model="linear", *, candidates=None, extra_candidates=(),
             likelihood: str | None = None, k_se: float = ranking.K_SE,
             min_elpd: float = ranking.MIN_ELPD, max_iterations: int = 3, seed=0,
             n_draws: int = 400, n_proposal: int = 2000, n_starts: int = 6,
             model_error: bool = False, sindy: bool | None = None, executor=None,
             progress=None, screen: bool = True, screen_duration_s: float = 8.0,
             screen_keep: int = 3, screen_margin: float = 2.0,
             rig_overrides: dict | None = None, checkpoint=None, sindy_prune: bool = True,
             **options) -> Diagnosis:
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
        sindy_prune: in round 1, candidates are ordered by those probabilities and, when
            one has P >= 0.8, those with P <= 0.3 are not fitted (reported with the
            reason; :func:`calib.discrepancy.candidates.sindy_order`).
        model_error: keep the spec's model-error scales (modal-table likelihood only;
            for table data whose misfit no candidate brings to the printed rounding,
            e.g. the paper's Tables 2-3). Default False (module docstring).
        executor: maps the candidate fits (``calib.executors.as_executor``).
        progress: optional callable(str) for status lines.
        screen: two-stage evaluation (module docstring): candidates fitted first on the
            random runs cut to their first ``screen_duration_s`` (s), then only the top
            ``screen_keep`` and those within ``screen_margin`` se of the best screened
            one (and able to reach significance) on the full data. No screen (the
            single-stage loop, exactly) when False, with modal-table data, when the
            records are no longer than ``screen_duration_s`` or at most
            ``screen_keep`` candidates are evaluable.
        rig_overrides: ``{name: SI value}`` fixed rig parameters (``isocal diagnose --set
            m1=1.33``): the restoring-force likelihood uses m1 only; the others go to
            the spec's ``rig_overrides``.
        checkpoint: a :class:`calib.discrepancy.checkpoint.Checkpoint`: every fit stored
            as it finishes, diagnosis.json / report.html rewritten after each
            (``"complete": false`` until the end), stored fits reused when resuming.
        **options: likelihood options (e.g. band_hz, bin_stride, nperseg, modes).

    Every name and number is checked before the first fit (unknown names: the valid
    ones and the closest, :func:`calib._names.unknown_name`).
    """
    check_numbers(k_se=k_se, min_elpd=min_elpd, max_iterations=max_iterations,
                   n_draws=n_draws, n_proposal=n_proposal, n_starts=n_starts,
                   screen_duration_s=screen_duration_s, screen_keep=screen_keep,
                   screen_margin=screen_margin)
    ds = load_dataset(dataset)
    rig_set = dict(rig_overrides or {})
    asked = likelihood or default_likelihood(ds, m1=rig_set.get("m1"))
    if rig_set and asked == "restoring-force":
        other = sorted(set(rig_set) - {"m1"})
        if other:
            raise ParameterError("--set", "m1 only with the restoring-force likelihood "
                                 "(the reconstructed isolator force depends on no other "
                                 "rig parameter)", ", ".join(other))
        options = {**options, "m1": float(rig_set.pop("m1"))}
    builder = LikelihoodBuilder(ds, likelihood, **options)
    lk = builder.kind
    # every name before the first fit: a typo costs a second, not a baseline fit
    user = None if candidates is None else [as_candidate(c, likelihood=lk)
                                            for c in candidates]
    extra = [as_candidate(c, likelihood=lk) for c in extra_candidates]
    choice = likelihood_choice(builder.dataset, likelihood, options.get("m1"))
    noise = noise_report(builder.dataset)
    spec = as_spec(model) if model_error else strip_model_error(model)
    if rig_set:
        spec = dataclasses.replace(spec, rig_overrides={**spec.rig_overrides, **rig_set})
    st = ScreenSettings(duration_s=float(screen_duration_s), keep=int(screen_keep),
                        margin=float(screen_margin))
    ck = checkpoint
    if ck is not None:
        ck.start(fingerprint(builder, ds, model, spec, user, extra, st, options,
                             k_se=k_se, min_elpd=min_elpd, max_iterations=max_iterations,
                             seed=seed, n_draws=n_draws, n_proposal=n_proposal,
                             n_starts=n_starts, model_error=model_error, sindy=sindy,
                             screen=screen))
    say = progress or (lambda s: None)
    run = Runner(executor, ck, say)
    if hasattr(executor, "warm") and (user is None or len(user) + len(extra) > 1):
        # workers start (imports, numba compilation) while the baseline is fitted here
        executor.warm(Warm(builder, spec))
    for r, why in (getattr(builder, "skipped", {}) or {}).items():
        say(f"run {r} left out of the {builder.kind} likelihood: {why}")
    say(f"likelihood {choice['kind']}: {choice['reason']}")
    for k, why in choice["unavailable"].items():
        say(f"  {k} not available: {why}")
    for k, e in noise.items():
        if e["method"] != "declared":
            say(f"noise {k}: " + (f"{e['rms']:.3g} ({e['method']})" if e["rms"] is not None
                                  else f"not estimated ({e['note']})"))
    say(f"baseline {spec.name}: fitting ({builder.kind} likelihood, "
        f"{builder.levels.size} levels)")
    current = run.once("baseline", lambda: fit_model(
        builder, spec, rng=seed, n_draws=n_draws, n_proposal=n_proposal,
        n_starts=n_starts))
    base_fit = current
    iterations = [{"model": spec.name, "error": current.error, "elpd": current.elpd,
                   "heldout_error": None}]
    rounds, selected, ties = [], [], []
    kind = builder.dataset.rig.kind
    span = builder.drive_range_hz()
    notes = coverage_notes(spec, span, library_candidates(spec, kind, likelihood=lk))
    settings = {"k_se": k_se, "min_elpd": min_elpd, "likelihood": lk,
                "levels_rms_n": builder.levels.tolist(), "seed": seed,
                "n_draws": n_draws, "dataset": builder.dataset.name,
                # for the report's model curves (report.curves_for)
                "dataset_path": None if getattr(builder.dataset, "path", None) is None
                else str(builder.dataset.path),
                "likelihood_options": dict(options),
                # runs the likelihood could not use, with the reason: a user must see
                # what was left out, never lose it silently
                "skipped_runs": dict(getattr(builder, "skipped", {}) or {}),
                "sindy": {}, "rig_overrides": dict(spec.rig_overrides),
                "drive_range_hz": None if span is None else list(span), "screen": None}

    def snapshot(stage, partial=(), complete=False):
        rs = rounds + ([_rank(list(partial))] if partial else [])
        return Diagnosis(baseline=spec.name, baseline_fit=base_fit, rounds=rs,
                         selected=list(selected), iterations=list(iterations),
                         final_fit=current, notes=notes, settings=settings,
                         likelihood_choice=choice, noise=noise, ties=list(ties),
                         complete=complete,
                         progress=None if complete else {"stage": stage,
                                                         "done": len(partial)})

    def write(stage, partial=()):
        if ck is not None:
            ck.write(snapshot(stage, partial))

    write("baseline fitted")  # on disk before it is reported
    say(f"baseline {spec.name}: error {current.error:.3g}, elpd {current.elpd:.1f}")
    ho = run.once("baseline-heldout", lambda: heldout_error(builder, spec,
                                                             current.theta_map))
    iterations[0]["heldout_error"] = ho
    say(f"baseline held-out error {_fmt(ho)} (fit on every other level)")
    write("baseline held-out error")
    for n in notes:
        say(f"note: {n}")
    if sindy is None:
        sindy = lk in ("spectral", "restoring-force") and not spec.rig_free

    def _sindy():
        try:
            return sindy_probabilities(builder, current)
        except Exception as e:  # noqa: BLE001 - the term search is advisory
            return {"error": f"{type(e).__name__}: {e}"}

    sindy_p: dict = {}
    if sindy:
        say("SINDy term search on the baseline's restoring-force residual ...")
        sindy_p = run.once("sindy", _sindy)
        if "error" not in sindy_p:
            say("SINDy inclusion probabilities: " + ", ".join(
                f"{k} {v:.2f}" for k, v in sindy_p.items() if v > 0))
        else:
            say(f"SINDy term search failed (advisory, the loop goes on): "
                f"{sindy_p['error']}")
    settings["sindy"] = sindy_p
    proposed = [k for k, v in sindy_p.items() if isinstance(v, float) and v >= 0.5]
    short = None
    if screen and lk != "modal-table":
        try:
            short = builder.shortened(st.duration_s)
        except Exception as e:  # noqa: BLE001 - e.g. every cut run without a band
            say(f"no screen: the {st.duration_s:g}-s records give no likelihood "
                f"({type(e).__name__}: {e})")
    if short is not None:
        settings["screen"] = {"duration_s": st.duration_s, "keep": st.keep,
                              "margin": st.margin, "n_draws": st.n_draws}
    write("SINDy term search done" if sindy else "baseline done")
    for it in range(int(max_iterations)):
        key = f"round{it + 1}"
        if user is None:
            cands = library_candidates(current.spec, kind, likelihood=lk)
        else:
            cands = [c for c in user if c.name not in selected]
        cands += [c for c in extra if c.name not in selected]
        names = {c.name for c in cands}
        cands += [as_candidate(k, source="sindy", likelihood=lk) for k in proposed
                  if k not in names and k not in selected
                  and k not in {as_candidate(e).name for e in current.spec.isolator.elements}]
        cands = sindy_order(cands, sindy_p, prune=sindy_prune and it == 0)
        pruned = [c.name for c in cands if c.reason.startswith("pruned by the term")]
        if pruned:
            say(f"{key}: not fitted, term search P <= 0.3: {', '.join(pruned)}")
        if not cands:
            break

        def on_result(done, key=key):
            write(key, done)

        say(f"{key}: {sum(c.evaluable for c in cands)} candidates against {current.spec.name}")
        fn = _EvalCandidate(builder, current, k_se, min_elpd, seed, n_draws, ho, n_proposal)
        res = None
        if short is not None and sum(c.evaluable for c in cands) > st.keep:
            res = two_stage(builder, short, current, cands, fn, run, st, key=key,
                             seed=seed, n_proposal=n_proposal, k_se=k_se,
                             min_elpd=min_elpd, say=say, on_result=on_result)
        res = _rank(evaluate_all(run, key, fn, cands, on_result) if res is None else res)
        for r in res:
            p = sindy_p.get(r.effect)
            r.sindy_probability = p if isinstance(p, float) else None
        rounds.append(res)
        ties += [{"round": len(rounds), **t} for t in selection.find_ties(res)]
        for r in res:
            if r.evaluable:
                say(f"  {r.effect:24s} {describe(r)}")
            elif r.status == "failed":
                say(f"  {r.effect:24s} failed: {r.reason}")
        for t in ties:
            if t["round"] == len(rounds):
                say(f"tie: {' and '.join(t['models'])} within {t['gap']:.1f} +- "
                    f"{t['se']:.1f}; separate by {t['separate_by']}")
        best = res[0] if res and res[0].evaluable else None
        if best is None or not best.significant:
            break
        selected.append(best.effect)
        current = best.fit
        ho = best.heldout_after
        iterations.append({"model": current.spec.name, "error": current.error,
                           "elpd": current.elpd, "heldout_error": ho})
        say(f"selected {best.effect}: {best.reading}")
        write(f"{key} done")
    d = snapshot("", complete=True)
    d.timings = dict(run.timings)
    if ck is not None:
        ck.write(d)
    return d
