"""A calibration problem (data set + model spec + likelihood) and ``calibrate``.

``CalibrationProblem(dataset, model_spec, likelihood="modal-table")`` builds the rig of the
data set with the spec's fixed rig values, the likelihood, the :class:`ParameterSpace` and
the :class:`LogPosterior`. Likelihoods (:data:`LIKELIHOODS`): ``"modal-table"`` (f_n, zeta
per level from the data set's modal table), ``"spectral"`` (measured H1 FRFs of the random
runs, :class:`calib.likelihood.spectral.SpectralLikelihood`) and ``"time-domain"``
(measured response records, :class:`calib.likelihood.timedomain.TimeDomainLikelihood`,
whose noise sds ``sigma_<channel>`` become free parameters); these two need time-series
(random) runs; ``"restoring-force"`` (the isolator force reconstructed from the data
against the model's along the measured motion, :class:`calib.likelihood.restoring_force.
RestoringForceLikelihood`: s.d.o.f. random runs, every run of a component test)
(default: :func:`calib.likelihood.factory.default_kind`, the discrepancy loop's rule;
options: :func:`likelihood_options`; calib/_series.py builds them).
:func:`calibrate` runs, in order:

1. MAP by multi-start optimisation (``calib.sampling.find_map``);
2. identifiability at the MAP (``calib.identifiability``: warning + summary.json);
3. ensemble MCMC from a ball around the MAP of 0.1 x the local (Fisher + prior) posterior
   sd (at most 1e-3 prior sd) -- or, when the problem has a ``sampling_transform``
   (:mod:`calib.reparam`: near-Gaussian coordinates, same posterior), sampled in those
   coordinates from draws of the local Gaussian posterior with half its sd,
   correlations included (why: :func:`_local_gaussian_init`) --, ``n_ensembles``
   independent ensembles, adaptive length (``calib.sampling.sample``);
4. diagnostics (``calib.diagnostics.check``: R-hat across ensembles, ESS, tau,
   acceptance; a warning when any fails);
5. ``posterior.nc`` (arviz InferenceData), ``summary.json`` and ``report.html`` in out_dir.

summary.json per-parameter numbers are computed from the *saved* posterior (thinned,
post-burn-in draws): median, mean, sd, 5 % and 95 % quantiles by arviz (``az.summary``
with ``stat_focus="median"`` for median/quantiles and ``"mean"`` for mean/sd), R-hat across
ensembles (:func:`calib.results.ensemble_rhat`) and bulk ESS (arviz, walkers as chains);
the ``diagnostics`` block holds the sampler-level check on the full kept chain.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass

import numpy as np

from sim.dataset import rig_from_dataset
from sim.errors import IsocalError, ParameterError
from sim.measure.data_noise import noise_report
from sim.rigs import MdofRig

from .diagnostics import IsocalBoundWarning, bound_warnings, check, import_arviz
from .identifiability import IsocalIdentifiabilityWarning, fisher_identifiability
from .likelihood.data_priors import scale_to_data
from .likelihood.factory import KINDS, default_kind, prepared
from .likelihood.modal_table import (
    RIG_ALIASES,
    ModalObservations,
    ModalPredictor,
    ModalTableLikelihood,
    mdof_needs_beam_damping,
)
from .models import ModelSpec, resolve_model
from .outputs import MANIFEST, OutputSet
from .paper import load_dataset
from .posterior import LogPosterior
from .results import save, to_inference_data
from .sampling import find_map, indep_template, initial_ball, sample

__all__ = ["CalibrationProblem", "CalibrationResult", "calibrate", "LIKELIHOODS",
           "load_dataset", "parameter_summary", "stable_moments", "add_derived",
           "default_likelihood", "likelihood_options"]

#: the likelihood kinds (:data:`calib.likelihood.factory.KINDS`)
LIKELIHOODS = KINDS
#: the default kind of a data set: the one rule calibrate and the loop share
default_likelihood = default_kind


class CalibrationProblem:
    """Data set + model + likelihood: everything a sampler needs.

    Args:
        dataset: :class:`sim.dataset.Dataset`, path or bundled name.
        model_spec: :class:`calib.models.ModelSpec`, built-in name or TOML path.
        likelihood: ``"modal-table"`` (default), ``"spectral"`` or ``"time-domain"``.
        **options: likelihood options overriding the spec's ``[likelihood]`` table.
            modal-table: ``modes`` (mode numbers used), ``n_elements`` (FE elements of
            the m.d.o.f. beam, default 4), ``band_hz`` (white-force band, default the
            paper's (0, 1024) Hz), ``use_damping`` (default True), ``resolution_hz``,
            ``resolution_zeta``. spectral / time-domain: see :func:`likelihood_options`.

    Attributes:
        dataset, spec, rig (base rig), likelihood, space, log_post.
    """

    def __init__(self, dataset, model_spec, likelihood: str = "modal-table", **options):
        if likelihood not in LIKELIHOODS:
            raise ParameterError("likelihood", "one of " + ", ".join(LIKELIHOODS), likelihood)
        # undeclared sensor noise estimated from the data (summary.json "noise")
        self.dataset = prepared(dataset)
        # default priors centred on this data set's scales (stated in summary.json)
        self.spec: ModelSpec = scale_to_data(resolve_model(model_spec), self.dataset,
                                             free_m1=likelihood != "restoring-force")
        self.likelihood_name = likelihood
        if likelihood != "modal-table":
            from ._series import build_series
            build_series(self, likelihood, options)
            return
        opts = {**dict(self.spec.likelihood), **options}
        self.options = opts
        over = {}
        for n, v in self.spec.rig_overrides.items():
            for t in RIG_ALIASES.get(n, (n,)):
                over[t] = v
        from ._series import free_rig_placeholders
        over = {**free_rig_placeholders(self.spec, self.dataset), **over}
        kind = self.dataset.rig.kind
        if kind == "sdof":
            for k in over:
                if k != "m1":
                    _reject(k, kind)
        iso_kd = self.spec.fixed_isolator.get("k_d")
        if iso_kd is None and "k_d" in self.spec.free_names:
            # a free k_d: the rig's own value is only a placeholder (the isolator's k_d
            # is sampled), so a data set that does not declare it needs none
            iso_kd = (self.dataset.rig.isolator.stiffness_n_per_m
                      if getattr(self.dataset.rig.isolator, "stiffness_n_per_m", None)
                      else (self.spec.data_scales or {}).get("k_d"))
        try:
            self.rig = rig_from_dataset(self.dataset, **({"k_d": iso_kd} if iso_kd else {}),
                                        **over)
        except ParameterError as e:
            if e.got is None and "does not give it" in e.expected:
                raise ParameterError(e.name, f"a value for {e.name}: the data set does not "
                                     f"give it; add it to the model spec's [fixed] table "
                                     f"(or [free.{e.name}] with a prior)") from None
            raise
        for n in self.spec.rig_free:
            for t in RIG_ALIASES.get(n, (n,)):
                if t not in type(self.rig).parameter_names():
                    raise ParameterError(n, f"a parameter of the {kind} rig", n)
        modes = opts.get("modes")
        self.observations = ModalObservations.from_table(
            self.dataset.modal, kind_sdof=kind == "sdof", modes=modes,
            resolution_hz=opts.get("resolution_hz"),
            resolution_zeta=opts.get("resolution_zeta"),
            use_damping=bool(opts.get("use_damping", True)))
        iso = self.spec.isolator
        linear = iso.linear
        if isinstance(self.rig, MdofRig) and not linear and mdof_needs_beam_damping(self.rig):
            raise ParameterError("zeta_beam", "a beam damping ratio > 0 (model spec [fixed] "
                                 "or [free]) for a non-linear isolator on the m.d.o.f. rig: "
                                 "the white-noise variance of an undamped beam mode is "
                                 "infinite")
        band = tuple(opts.get("band_hz", (0.0, 1024.0)))
        pnames = self.spec.isolator_names + self.spec.rig_free
        self.predictor = ModalPredictor(
            self.rig, iso, pnames, self.spec.rig_free, levels=self.observations.levels,
            band_hz=band, n_modes=self.observations.n_modes,
            n_elements=int(opts.get("n_elements", 4)), gamma_ref_m=self.spec.gamma_ref_m)
        self.likelihood = ModalTableLikelihood(self.observations, self.predictor,
                                               model_error=self.spec.model_error)
        self.space = self.spec.space(self.likelihood.error_names)
        self.log_post = LogPosterior(self.space, self.likelihood)
        self.sampling_transform = _pivot_transform(self)

    def simulate(self, theta, rng=None) -> dict[str, np.ndarray]:
        """Replicated observations at free parameters ``theta`` (n_free,), SI: the model's
        prediction plus Gaussian noise of the likelihood's sd (synthetic data, SBC).
        ``rng=None`` gives the noise-free prediction."""
        full = self.space.full_theta(np.asarray(theta, float)[None])[:, self.log_post._perm]
        out = self.likelihood.predict(full, rng=rng)
        return {k: v[0] for k, v in out.items()}

    def with_observed(self, values: dict) -> CalibrationProblem:
        """A copy whose likelihood sees ``values`` ``{"f": ..., "zeta": ...}`` instead of
        the data set's table (same model, levels, sds); modal-table problems only."""
        if self.likelihood_name != "modal-table":
            raise ParameterError("likelihood", "a modal-table problem for with_observed",
                                 self.likelihood_name)
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.likelihood = self.likelihood.with_observed(values)
        new.observations = new.likelihood.obs
        new.log_post = LogPosterior(self.space, new.likelihood)
        new.sampling_transform = _pivot_transform(new)  # pivots from the new values
        return new

    def describe(self) -> dict:
        if self.likelihood_name != "modal-table":
            from ._series import describe_series
            return describe_series(self)
        return {"dataset": self.dataset.name, "rig_kind": self.dataset.rig.kind,
                "likelihood": self.likelihood_name, "prediction": self.predictor.method,
                "levels_rms_n": self.observations.levels.tolist(),
                "band_hz": list(self.predictor.band),
                "observations": list(self.observations.names),
                "measurement_sd": dict(zip(self.observations.names,
                                           self.observations.sd.tolist(), strict=True)),
                "sd_source": dict(zip(self.observations.names, self.observations.sd_source,
                                      strict=True)),
                "model": self.spec.describe(),
                "rig": {k: (float(v) if np.ndim(v) == 0 else np.asarray(v).tolist())
                        for k, v in self.rig.parameters().items()}}


def _pivot_transform(pb):
    """The sampling coordinates of :mod:`calib.reparam` for an s.d.o.f. rig with Eq. 8
    (closed-form path) whose k_d, alpha and gamma / eps_gamma are free, else None. The
    pivots are the r.m.s. deflections of the *linear* model (k = m1 (2 pi f)^2,
    c = 2 zeta m1 2 pi f from the lowest level's tabulated f_n, zeta) at the lowest and
    highest level: where the data pin the equivalent stiffness down."""
    pr, obs = pb.predictor, pb.observations
    if not (pr.fast_power and obs.levels.size >= 2):
        return None
    ks, _ = pr.iso.linear_indices()
    if len(ks) != 1:
        return None
    names = [pr.param_names[j] for j in (ks[0], pr._ia, pr._ia + 1)]
    if not all(n in pb.space.names for n in names):
        return None
    low = (obs.level_index == 0) & (obs.mode == 1)
    kind = np.array(obs.kind)
    f0, z0 = obs.value[low & (kind == "f")], obs.value[low & (kind == "zeta")]
    if f0.size == 0 or z0.size == 0:
        return None
    from .likelihood.modal_predict import sdof_variance
    from .reparam import PowerLawPivots
    m = float(np.asarray(pb.rig.m1, float))
    w = 2.0 * math.pi * float(f0[0])
    k, c = m * w * w, 2.0 * float(z0[0]) * m * w
    lo, hi = pr.band
    sig = [math.sqrt(max(sdof_variance(k, c, m, float(F) ** 2 / (hi - lo), 2 * math.pi * lo,
                                       2 * math.pi * hi), 0.0))
           for F in (obs.levels[0], obs.levels[-1])]
    if not (np.all(np.isfinite(sig)) and 0.0 < sig[0] < sig[1]):
        return None
    return PowerLawPivots(*(pb.space.index(n) for n in names), sig[0], sig[1],
                          pr.gamma_ref_m)


def likelihood_options(spec, likelihood: str, options=None) -> dict:
    """The options of a spectral / time-domain likelihood (``calib._series.OPTION_KEYS``)
    from the spec's ``[likelihood]`` table, its ``[likelihood.<name>]`` sub-table and
    ``options`` (later ones win); see ``calib._series``."""
    from ._series import series_options
    return series_options(resolve_model(spec), likelihood, options or {})


def _reject(name, kind):
    raise ParameterError(name, f"a parameter of the {kind} rig (m1 only; the isolator owns "
                         "k_d and c)")


@dataclass
class CalibrationResult:
    """What :func:`calibrate` produced: the InferenceData, summary dict and file paths."""

    idata: object
    summary: dict
    paths: dict
    sampling: object
    diagnostics: object
    identifiability: object


def parameter_summary(idata) -> dict:
    """Per free parameter of ``idata.posterior``: median, q05, q95 (quantiles: robust to
    heavy tails, e.g. the derived gamma), mean and sd (arviz) when :func:`stable_moments`
    holds, else None with ``moments`` saying why; R-hat across ensembles and bulk ESS
    (arviz, walkers as chains)."""
    az = import_arviz()
    names = list(idata.posterior.data_vars)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sm = az.summary(idata, var_names=names, kind="stats", stat_focus="mean",
                        round_to="none")
        med = az.summary(idata, var_names=names, kind="stats", stat_focus="median",
                         hdi_prob=0.9, round_to="none")
        ess = az.ess(idata, var_names=names, method="bulk")
    rh = _rhat_all(idata, names)
    out = {}
    for n in names:
        x = idata.posterior[n].values.ravel()
        ok, why = stable_moments(x)
        out[n] = {"unit": idata.posterior[n].attrs.get("units", ""),
                  "median": float(med.loc[n, "median"]),
                  "mean": float(sm.loc[n, "mean"]) if ok else None,
                  "sd": float(sm.loc[n, "sd"]) if ok else None,
                  "q05": float(np.quantile(x, 0.05)), "q95": float(np.quantile(x, 0.95)),
                  "r_hat": float(rh[n]), "ess_bulk": float(ess[n].values)}
        if not ok:
            out[n]["moments"] = why
    return out


def stable_moments(x, max_ratio: float = 3.0) -> tuple[bool, str]:
    """Whether the mean and sd of the draws ``x`` are finite and stable: every draw
    finite and the sd at most ``max_ratio`` times the normal-equivalent spread of the
    5-95 % quantiles ((q95 - q05) / 3.29). Gaussian, Student-t with >= 3 degrees of
    freedom and log-normal (sigma <= 1) draws pass (ratio 1, ~1.2, ~1.4); a Cauchy-like
    tail, whose mean and sd wander with every draw added, fails. Returns (ok, reason)."""
    x = np.asarray(x, float).ravel()
    if x.size < 2 or not np.all(np.isfinite(x)):
        return False, "omitted: non-finite draws"
    q05, q95 = np.quantile(x, [0.05, 0.95])
    robust = (q95 - q05) / 3.29
    sd = float(np.std(x))
    if sd == 0.0 or (robust > 0 and sd <= max_ratio * robust):
        return True, ""
    return False, (f"omitted: heavy tail (sd {sd:.3g} > {max_ratio:g} x the 5-95 % "
                   f"spread / 3.29 = {robust:.3g}); use the median and quantiles")


def _rhat_all(idata, names) -> dict:
    """R-hat across ensembles (as :func:`calib.results.ensemble_rhat`) of every variable,
    derived ones included."""
    from .diagnostics import rhat_ensembles
    post = idata.posterior
    E, W = int(post.attrs["n_ensembles"]), int(post.attrs["n_walkers"])
    out = {}
    for n in names:
        x = np.asarray(post[n].values).reshape(E, W, -1).transpose(0, 2, 1)[..., None]
        out[n] = float(rhat_ensembles(x)[0])
    return out


def calibrate(problem: CalibrationProblem, out_dir, seed=0, *, n_walkers=None,
              n_ensembles: int = 4, max_steps: int = 20000, n_steps=None,
              min_tau_multiple: float = 50.0, check_every: int = 100, n_starts: int = 8,
              executor=None, progress: bool = False, report: bool = True,
              checkpoint: bool = False, max_predictive: int = 400,
              moves="auto", reparametrise: bool = True, resume: bool = False,
              keep_all: bool = False, command: str | None = None) -> CalibrationResult:
    """Calibrate: MAP, identifiability, MCMC, diagnostics, posterior.nc + summary.json +
    report.html in ``out_dir`` (module docstring).

    Args:
        problem: the :class:`CalibrationProblem`; out_dir: output directory (created).
        seed: seed of everything random (same seed, same files).
        n_walkers, n_ensembles, max_steps, n_steps, min_tau_multiple, check_every:
            sampler settings (``calib.sampling.sample``); ``n_walkers`` defaults to
            max(32, 4 n_free) for the stretch move and max(8, 2 n_free) with an
            independence move (every walker is its own chain there: walkers only buy
            draws per step, while the stopping rule counts steps).
        n_starts: MAP starts; executor: ``calib.executors`` executor for walker batches.
        progress: one status line per check on stderr.
        report: write report.html; checkpoint: write the chain as it goes to
            ``out_dir/chain.h5`` (kept beside the output set; a new run replaces it);
            resume: continue the run stored there (implies checkpoint; same settings and
            seed: the chain equals an uninterrupted run's bit for bit).
        keep_all: posterior.nc with everything (``calib.results.to_inference_data``);
            default lean (<= 20 MB). command: recorded in the set's manifest.
        moves: ``"auto"`` (default): ``"laplace-t"`` with the time-domain likelihood
            (its posteriors are near-Gaussian -- thousands of samples per parameter --,
            and a stretch-move run would cost hours: tau ~50 steps x 128 walkers of a
            simulation each), the stretch move otherwise; None or ``"stretch"``: emcee's
            stretch move; emcee moves; ``"t-mixture"`` (independence-t
            fitted to the walkers + stretch) or ``"laplace-t"`` (independence-t at the
            Laplace fit of the posterior in the sampling coordinates, fixed, + stretch:
            :func:`calib.sampling.laplace_t`; the fastest on near-Gaussian posteriors).
        reparametrise: sample in the problem's ``sampling_transform`` coordinates when it
            has one (:mod:`calib.reparam`: same posterior, shorter autocorrelation).

    The files are one output set (:class:`calib.outputs.OutputSet`): ``out_dir`` is
    locked for the run, the set is committed atomically with its manifest at the end.
    """
    with OutputSet(out_dir, seed=seed, command=command) as oset:
        return _calibrate(problem, oset, seed, n_walkers=n_walkers,
                          n_ensembles=n_ensembles, max_steps=max_steps, n_steps=n_steps,
                          min_tau_multiple=min_tau_multiple, check_every=check_every,
                          n_starts=n_starts, executor=executor, progress=progress,
                          report=report, checkpoint=checkpoint or resume, resume=resume,
                          keep_all=keep_all, max_predictive=max_predictive, moves=moves,
                          reparametrise=reparametrise)


def _calibrate(problem, oset, seed, *, n_walkers, n_ensembles, max_steps, n_steps,
               min_tau_multiple, check_every, n_starts, executor, progress, report,
               checkpoint, resume, keep_all, max_predictive, moves, reparametrise):
    """:func:`calibrate` inside its locked output set ``oset``."""
    out = oset.out
    ck = oset.work_path("chain.h5")
    if resume and not ck.is_file():
        raise ParameterError("--resume", f"the checkpoint {ck} of an interrupted run",
                             "no such file")
    if checkpoint and not resume and ck.exists():
        ck.unlink()  # a new run: the previous run's chain must not be resumed
    t0 = time.perf_counter()
    root = np.random.SeedSequence(int(seed) if seed is not None else None)
    s_map, s_ball, s_run = (np.random.default_rng(s) for s in root.spawn(3))
    lp, space = problem.log_post, problem.space
    def say(msg):  # the MAP of a long time-domain record takes minutes: show progress
        if progress:
            print(f"[isocal] {msg} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)

    warm = None
    if problem.likelihood_name == "time-domain":
        say("MAP: warm start from the spectral likelihood's MAP on the same data")
        warm = _spectral_warm_start(problem, s_map, executor)
    src = "the warm start" if warm is not None else f"{n_starts} prior draws"
    say(f"MAP: optimising from {src}")
    m = find_map(lp, space, s_map, n_starts=n_starts, executor=executor, starts=warm)
    say(f"MAP found: log posterior {m.log_prob:.6g}")
    # numerics set up at reference parameters (time-domain rate) are checked at the MAP
    prep = problem.likelihood.prepare_at(lp.full_theta(m.theta)[0])
    if prep and prep.get("oversample") != prep.get("oversample_before"):
        m = dataclasses.replace(m, log_prob=float(lp.evaluate(m.theta[None])[0][0]))
    ident = fisher_identifiability(problem.likelihood, space, m.theta, warn=False,
                                   names=getattr(problem, "fisher_names", None))
    if ident.warnings:
        warnings.warn("identifiability at the MAP:\n  - " + "\n  - ".join(ident.warnings),
                      IsocalIdentifiabilityWarning, stacklevel=2)
    psd = np.array([p.std for p in space.priors])
    scale = 1e-3 * psd
    for n, r in zip(ident.names, ident.relative_sd, strict=True):
        j = space.index(n)
        scale[j] = min(scale[j], 0.1 * r * psd[j])
    scale = np.where(scale > 0, scale, 1e-6 * np.maximum(np.abs(m.theta), 1.0))
    if moves == "auto":
        moves = "laplace-t" if problem.likelihood_name == "time-domain" else None
    if moves == "stretch":
        moves = None
    indep = moves in ("laplace-t", "t-mixture") or (
        not isinstance(moves, str) and indep_template(moves) is not None)
    nw = n_walkers or (max(8, 2 * space.n_free) if indep else max(32, 4 * space.n_free))
    nw += nw % 2
    transform = getattr(problem, "sampling_transform", None) if reparametrise else None
    init = None
    if transform is not None:  # near-Gaussian sampling coordinates: local Gaussian starts
        init = _local_gaussian_init(m.theta, ident, psd, scale, nw, int(n_ensembles),
                                    s_ball, space, lp)
    if init is None:  # elsewhere (or no usable local covariance): the tight ball
        init = np.stack([initial_ball(m.theta, scale, nw, s_ball, space, lp)
                         for _ in range(int(n_ensembles))])
    label = "stretch" if moves is None else moves if isinstance(moves, str) else "custom"
    if moves == "laplace-t":
        say("Laplace-t proposal: fitting the posterior's Gaussian at the mode")
        moves, init, label = _laplace_t_moves(lp, transform, m.theta, init, nw,
                                              int(n_ensembles), s_ball, executor)
        say(f"proposal ready ({label}); sampling")
    res = sample(lp, space, n_walkers=nw, n_ensembles=n_ensembles, n_steps=n_steps,
                 max_steps=max_steps, min_tau_multiple=min_tau_multiple,
                 check_every=check_every, init=init, seed=s_run, executor=executor,
                 progress=progress, moves=moves,
                 transform=transform,
                 backend_path=str(ck) if checkpoint else None)
    res.map = m
    diag = check(res, min_tau_multiple=min_tau_multiple)
    cap = getattr(problem, "max_predictive", None)  # time-domain: bounded record copies
    if cap:
        max_predictive = min(int(max_predictive), int(cap))
    idata = to_inference_data(res, problem.likelihood, space, max_predictive=max_predictive,
                              seed=int(root.generate_state(1)[0]), keep_all=keep_all)
    add_derived(idata, problem)
    save(idata, oset.path("posterior.nc"))  # the summary reads the arrays the file holds
    summary = {
        "format": "isocal-summary/1",
        "problem": problem.describe(),
        "parameters": parameter_summary(idata),
        "map": {n: float(v) for n, v in zip(space.names, m.theta, strict=True)},
        "map_log_posterior": float(m.log_prob),
        "map_start": "spectral MAP" if warm is not None else f"{len(m.starts)} prior draws",
        "fixed": dict(space.fixed),
        "identifiability": ident.to_dict(),
        "noise": noise_report(problem.dataset),
        "diagnostics": {**_diag_dict(diag, res), "moves": label},
        "seed": None if seed is None else int(seed),
        "wall_time_s": time.perf_counter() - t0,
        "files": {"posterior": "posterior.nc", "summary": "summary.json",
                  "manifest": MANIFEST, **({"checkpoint": ck.name} if checkpoint else {})},
    }
    draws = np.stack([np.asarray(idata.posterior[n].values).ravel() for n in space.names],
                     axis=-1)
    bounds = bound_warnings(space, draws, m.theta)
    for w in bounds:  # said out loud: the CLI prints every warning as a WARNING line
        warnings.warn(w, IsocalBoundWarning, stacklevel=2)
    summary["warnings"] = bounds
    paths = {"posterior": str(out / "posterior.nc"), "summary": str(out / "summary.json")}
    if report:
        from .report import write_report
        write_report(idata, summary, problem, oset.path("report.html"))
        paths["report"] = str(out / "report.html")
        summary["files"]["report"] = "report.html"
    oset.path("summary.json").write_text(json.dumps(_jsonable(summary), indent=2))
    return CalibrationResult(idata=idata, summary=summary, paths=paths, sampling=res,
                             diagnostics=diag, identifiability=ident)


def _spectral_warm_start(problem, rng, executor):
    """The time-domain MAP's start: the spectral likelihood's MAP on the same data and
    model (multi-start from prior draws, at ~1/20 of the cost per set), the noise sds at
    their priors' medians; None (prior-draw starts) when the spectral problem cannot be
    built or its MAP is not a valid time-domain point (a warning says so).

    Why: an output-error likelihood started from prior draws has to match the phase of
    every resonance across the whole record; on the 32-s benchmark data set two L-BFGS-B
    starts from prior draws ran > 5 min (8 would take > 20), while the spectral posterior
    is fitted in about a second and lies within a few of its sd of the time-domain mode.
    A frequency-domain estimate as the start of a time-domain fit is the usual practice
    of output-error identification."""
    try:
        sp = CalibrationProblem(problem.dataset, problem.spec, likelihood="spectral")
        ms = find_map(sp.log_post, sp.space, rng, executor=executor)
    except (IsocalError, ValueError, np.linalg.LinAlgError) as e:
        warnings.warn(f"time-domain MAP: no spectral warm start ({e}); starting from "
                      "prior draws (slow for long records)", stacklevel=3)
        return None
    space = problem.space
    x = np.array([ms.theta[sp.space.index(n)] if n in sp.space.names
                  else float(space.priors[j].ppf(np.array([0.5]))[0])
                  for j, n in enumerate(space.names)])
    if not np.isfinite(problem.log_post.evaluate(x[None])[0][0]):
        warnings.warn("time-domain MAP: the spectral MAP is not a valid time-domain point; "
                      "starting from prior draws (slow for long records)", stacklevel=3)
        return None
    return x[None]


def _laplace_t_moves(lp, transform, theta_map, init, n_walkers, n_ensembles, rng,
                     executor):
    """``moves="laplace-t"``: the fixed Laplace-t mixture of
    :func:`calib.sampling.laplace_t` in the walkers' coordinates (the sampling transform's
    when there is one) and its start positions (theta), started at the MAP with the
    spread of the usual starts as coordinate scales. Falls back to ``"t-mixture"``
    (walker-fitted proposal, the usual starts) with a warning when the Hessian at the mode
    is not negative definite. Returns (moves, init, label)."""
    from .reparam import TransformedPosterior
    from .sampling import laplace_t

    lp_z = lp if transform is None else TransformedPosterior(lp, transform)
    z_init = init if transform is None else transform.to_sampling(init)
    z0 = theta_map if transform is None else transform.to_sampling(theta_map)
    # the usual starts' spread as coordinate scales (~ the posterior sd: the local
    # Gaussian starts are 0.5 sd, the tight ball <= 0.1 sd); laplace refines its steps
    scale = np.std(z_init.reshape(-1, z0.size), axis=0) * (2.0 if transform else 10.0)
    scale = np.where(scale > 0, scale, 1e-6 * np.maximum(np.abs(z0), 1.0))
    out = laplace_t(lp_z, z0, scale, n_ensembles=n_ensembles,
                    n_walkers=n_walkers, rng=rng, executor=executor)
    if out is None:
        warnings.warn("moves='laplace-t': the log posterior's Hessian at the mode is not "
                      "negative definite (no Laplace Gaussian); sampling with 't-mixture' "
                      "(proposal fitted to the walkers) instead", stacklevel=3)
        return "t-mixture", init, "t-mixture (laplace-t fallback)"
    moves, starts, _ = out
    if transform is not None:
        starts = transform.to_model(starts)[0]
    return moves, starts, "laplace-t"


def _local_gaussian_init(center, ident, psd, scale, n_walkers, n_ensembles, rng, space,
                         log_post, shrink=0.5, max_rounds=100):
    """Start positions (n_ensembles, n_walkers, n_free) drawn from the local Gaussian
    posterior at the MAP (Fisher + prior: sd = relative_sd x prior sd, the report's
    correlation) with ``shrink`` x its sd; parameters the report does not cover (e.g.
    model-error scales) get the tight-ball ``scale``. Draws with a non-finite log
    posterior are redrawn. None when the covariance is not usable.

    Why: walkers started ~0.5 sd from the MAP along the posterior's correlations are
    near stationarity, so the burn-in the stopping rule discards (3 tau) holds the whole
    transient. From a ball of <= 0.1 sd (and <= 1e-3 prior sd) the ensembles expand for
    a few hundred steps; a burn-in of 3 tau then alternately includes and excludes that
    transient, tau jumps between checks and the tau-stability test fails for thousands
    of steps (bench_calibrate problem, calibrate seeds 1-3: 2700 / 6600 / 4100 steps with
    the ball, 2600 / 2800 / 2700 with these draws; tau ~45-55 at the end). Used only with a sampling
    transform (:mod:`calib.reparam`), where the posterior is close to Gaussian: sampling
    the curved (k_d, c, alpha, eps_gamma) directly from these draws ran 20000 steps
    without converging (tau ~400; walkers started off the curved ridge), so every
    other problem keeps the tight ball."""
    try:
        idx = np.array([space.index(n) for n in ident.names], dtype=int)
        sd = np.asarray(ident.relative_sd, float) * psd[idx]
        cov = np.asarray(ident.correlation, float) * np.outer(sd, sd)
        L = np.linalg.cholesky(cov) if idx.size else np.zeros((0, 0))
    except (ParameterError, np.linalg.LinAlgError, ValueError):
        return None
    if not (np.all(np.isfinite(L)) and np.all(sd > 0)):
        return None
    nd = center.size
    rest = np.setdiff1d(np.arange(nd), idx)
    out = np.empty((n_ensembles, n_walkers, nd))
    for e in range(n_ensembles):
        todo = np.arange(n_walkers)
        for _ in range(max_rounds):
            n = rng.standard_normal((todo.size, nd))
            x = np.repeat(center[None], todo.size, axis=0)
            x[:, idx] += shrink * n[:, idx] @ L.T
            x[:, rest] += scale[rest] * n[:, rest]
            ok = np.isfinite(space.log_prior(x))
            if np.any(ok):
                ok[ok] = np.isfinite(log_post.evaluate(x[ok])[0])
            out[e, todo[ok]] = x[ok]
            todo = todo[~ok]
            if todo.size == 0:
                break
        else:
            return None
    return out


def add_derived(idata, problem) -> list[str]:
    """Add derived posterior variables in place: ``gamma`` (N/m^alpha) for every sampled
    ``eps_gamma`` (attrs ``derived``). Returns the names added."""
    post = idata.posterior
    space = problem.space
    pred = problem.predictor
    added = []
    if not pred._eps_cols:
        return added
    names = list(space.names)
    X = np.stack([post[n].values for n in names], axis=-1)
    full = space.full_theta(X.reshape(-1, len(names)))[:, problem.log_post._perm]
    phys = pred.physical(full[:, :len(pred.param_names)])
    for _, jg in pred._eps_cols:
        eps_name = pred.param_names[jg]
        gname = eps_name[len("eps_"):]
        if eps_name not in names:
            continue
        post[gname] = (("chain", "draw"), phys[:, jg].reshape(X.shape[:-1]),
                       {"units": "N/m^alpha", "derived": f"{eps_name} k_d / "
                        f"x_ref^(alpha-1), x_ref = {pred.gamma_ref_m:g} m"})
        added.append(gname)
    return added


def _diag_dict(d, res) -> dict:
    return {"ok": d.ok, "warnings": list(d.warnings), "converged": bool(res.converged),
            "n_steps": int(res.n_steps), "burn": int(res.burn), "n_kept": int(d.n_kept),
            "n_ensembles": int(res.n_ensembles), "n_walkers": int(res.n_walkers),
            "r_hat": dict(zip(d.names, map(float, d.rhat), strict=True)),
            "ess": dict(zip(d.names, map(float, d.ess), strict=True)),
            "tau_max": float(np.nanmax(d.tau)), "n_over_tau": float(d.n_over_tau),
            "acceptance_mean": float(np.mean(d.acceptance)),
            "n_evals": int(d.n_evals), "n_nan": int(d.n_nan)}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, float | np.floating):
        v = float(x)
        return v if math.isfinite(v) else str(v)
    if isinstance(x, np.integer):
        return int(x)
    return x
