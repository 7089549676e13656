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
   in ``ModelFit.is_pareto_k``, > 0.7: unreliable) says when it does not. It costs one
   batched likelihood evaluation of ~2000 sets instead of an emcee run.
2. **Candidates** (:mod:`calib.discrepancy.candidates`): every evaluable effect of the
   library not in the model (plus the user's and SINDy's), each added to the model and
   re-calibrated warm-started from the current MAP (new parameters from their prior's
   quantiles 0.05 and 0.5: two starts).
3. **Ranking** (:mod:`calib.discrepancy.ranking`): delta ELPD-LOO +- se against the
   current model (paired, as ``arviz.compare``), the normalised error before/after per
   observable, the error on held-out runs (fit on every other level, ascending; predict
   the others), confounding shifts of the current parameters in sd units, and one line
   of physical reading from the fitted trend.
4. **Iterate**: the best candidate is adopted when significant (``ranking.significant``:
   delta > k se, delta > min_elpd, error falls); repeat until nothing is significant or
   ``max_iterations``.

Likelihoods: ``"spectral"`` (default when the data set has random runs: H1 FRFs per run,
:class:`calib.likelihood.spectral.SpectralLikelihood`, equivalent linearisation per
level) or ``"modal-table"`` (the data set's ``modal.csv``, e.g. the paper's Tables 2-3:
:class:`calib.likelihood.modal_table.ModalTableLikelihood`). Model-error scales are
removed from the specs by default: the loop looks for the physics a misfit reveals,
which a free model-error sd would absorb; errors are relative to the measurement noise
(``model_error=True`` keeps them, for table data that no candidate fits to the printed
rounding).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize
from scipy.special import expit

from sim.errors import ParameterError

from ..diagnostics import import_arviz
from ..executors import as_executor
from ..likelihood.modal_table import RIG_ALIASES, ModalPredictor
from ..models import ModelSpec, resolve_model
from ..posterior import LogPosterior
from ..problem import CalibrationProblem, load_dataset
from ..sampling import find_map
from . import ranking
from .candidates import Candidate, add_effect, as_candidate, library_candidates, physical_reading

__all__ = ["as_spec", "ModelFit", "CandidateResult", "Diagnosis", "LikelihoodBuilder", "fit_model",
           "evaluate_candidate", "diagnose", "strip_model_error"]

_BIG = 1e300


def as_spec(model) -> ModelSpec:
    """A ModelSpec from a spec, built-in name, TOML path, or a ``sim.effects`` Isolator /
    Element (``linear_model() + CubicDamping()``: every parameter free with its default
    prior; Eq. 8's gamma with the ``paper`` spec's prior)."""
    from sim.effects import Element, Isolator

    from ..models import FreeParam
    from .candidates import _calibration_prior, as_candidate

    if isinstance(model, Element):
        model = Isolator(model)
    if isinstance(model, Isolator):
        free = []
        for e, ps in zip(model.elements, model.param_slices, strict=True):
            c = as_candidate(e)
            free += [FreeParam(_calibration_prior(c, p), "isolator") for p in e.params]
            del ps
        name = " + ".join(as_candidate(e).name for e in model.elements)
        return ModelSpec(name=name, isolator=model, free=tuple(free), model_error=False,
                         source="python")
    if isinstance(model, str) and model == "paper":
        from ..models import builtin_spec
        return builtin_spec("paper", gamma_ref_m=None)  # raw gamma: every likelihood
    return resolve_model(model)


def strip_model_error(spec) -> ModelSpec:
    """The spec without its model-error scales (module docstring)."""
    spec = as_spec(spec)
    free = tuple(f for f in spec.free if f.role != "error")
    return dataclasses.replace(spec, free=free, model_error=False)


# --------------------------------------------------------------------------------------
class LikelihoodBuilder:
    """Picklable: data set + likelihood kind -> (likelihood, space) for any spec.

    Args:
        dataset: :class:`sim.dataset.Dataset`, path or bundled name.
        likelihood: "spectral", "modal-table" or None (spectral when the set has random
            runs, else modal-table).
        options: likelihood options (spectral: band_hz, nperseg, bin_stride, ...;
            modal-table: modes, band_hz, ...).
    """

    def __init__(self, dataset, likelihood: str | None = None, **options):
        self.dataset = load_dataset(dataset)
        has_random = any(r.excitation == "random" for r in self.dataset.runs)
        kind = likelihood or ("spectral" if has_random else "modal-table")
        if kind not in ("spectral", "modal-table"):
            raise ParameterError("likelihood", '"spectral" or "modal-table"', kind)
        if kind == "spectral" and not has_random:
            raise ParameterError("likelihood", "a data set with random runs for the spectral "
                                 "likelihood (use modal-table for table data)", kind)
        self.kind = kind
        self.options = options
        if kind == "spectral":
            lv = [r.level_rms_n for r in self.dataset.runs if r.excitation == "random"]
            self.levels = np.array(sorted(set(float(v) for v in lv)))
        else:
            lv = np.asarray(self.dataset.modal.level_rms_n, float)
            self.levels = np.unique(lv[np.isfinite(lv)])

    def __getstate__(self):
        """Pickle by data-set path (``sim.dataset.Dataset`` holds read-only mappings that do
        not pickle): process pools re-read the data set in each worker."""
        st = dict(self.__dict__)
        path = getattr(self.dataset, "path", None)
        if path is None:
            raise ParameterError("dataset", "a data set read from disk (with a path) to "
                                 "ship the loop to worker processes")
        st["dataset"] = str(path)
        return st

    def __setstate__(self, st):
        st = dict(st)
        st["dataset"] = load_dataset(st["dataset"])
        self.__dict__.update(st)

    def level_split(self):
        """(train, test) level index sets: every other level ascending (lowest and highest
        in train when the count is odd)."""
        n = self.levels.size
        return np.arange(0, n, 2), np.arange(1, n, 2)

    def _overrides(self, spec):
        over = {}
        for n, v in spec.rig_overrides.items():
            for t in RIG_ALIASES.get(n, (n,)):
                over[t] = v
        return over

    def __call__(self, spec: ModelSpec, levels=None):
        """(likelihood, space) of ``spec`` on all levels or the level indices given."""
        ds = self.dataset
        if self.kind == "spectral":
            from ..likelihood.spectral import SpectralLikelihood
            if getattr(spec, "gamma_ref_m", None) is not None:
                raise ParameterError("gamma_ref_m", "no eps_gamma reparametrisation with "
                                     "the spectral likelihood (set gamma_ref_m = \"none\" "
                                     "in the model spec; built-in 'paper' does it here)",
                                     spec.gamma_ref_m)
            runs = None
            if levels is not None:
                keep = set(self.levels[np.asarray(levels)].tolist())
                runs = [i for i, r in enumerate(ds.runs) if r.excitation == "random"
                        and float(r.level_rms_n) in keep]
            lik = SpectralLikelihood.from_dataset(ds, spec.isolator,
                                                  rig_overrides=self._overrides(spec),
                                                  rig_params=spec.rig_free, runs=runs,
                                                  **self.options)
            return lik, spec.space(())
        if levels is not None:
            keep = self.levels[np.asarray(levels)]
            t = ds.modal
            sel = np.isin(np.asarray(t.level_rms_n, float), keep)
            from sim.dataset.records import ModalTable
            sub = ModalTable(**{k: (None if getattr(t, k) is None else np.asarray(
                getattr(t, k))[sel]) for k in ("level_rms_n", "mode", "frequency_hz",
                                               "damping_ratio", "frequency_sd_hz",
                                               "damping_ratio_sd")})
            ds = dataclasses.replace(ds, modal=sub)
        prob = CalibrationProblem(ds, spec, **self.options)
        return prob.likelihood, prob.space

    def rig(self, spec):
        from ..likelihood.spectral import rig_of_dataset
        return rig_of_dataset(self.dataset, self._overrides(spec))


def _errors(lik, theta_full) -> dict:
    """Normalised r.m.s. residual per observable and overall (1: measurement noise)."""
    t = np.atleast_2d(theta_full)
    if hasattr(lik, "residuals"):  # spectral: standardised complex residuals
        res = lik.residuals(t)
        out, tot, n = {}, 0.0, 0
        for k, r in res.items():
            a = np.abs(r[0]) ** 2
            out[k] = float(math.sqrt(np.mean(a)))
            tot += float(np.sum(a))
            n += a.size
        return {"all": math.sqrt(tot / n), **out}
    mu, ok = lik.predict_mean(t)
    obs = lik.obs
    y = np.concatenate([lik.observed()[k] for k in mu])
    m = np.concatenate([mu[k][0] for k in mu])
    kinds = np.array(obs.kind)
    sd = np.concatenate([obs.sd[kinds == k] for k in mu])
    g = np.concatenate([[k] * int(np.sum(kinds == k)) for k in mu])
    if not ok[0]:
        return {"all": math.inf}
    return ranking.normalised_error(y, m, sd, g)


# --------------------------------------------------------------------------------------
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


def _log_jacobian(space, z):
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


class _TargetZ:
    """log posterior + log Jacobian in scaled unconstrained coordinates u = z / scale:
    z = ``space.to_unconstrained(theta)``; scale = 1 on log/logit axes and the prior's
    spread (84 % - 50 % quantile) on unbounded axes (e.g. Eq. 8 gamma ~ 1e9 N/m^2), so
    that finite differences and the optimiser see O(1) coordinates."""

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

    def to_u(self, theta):
        return self.lp.space.to_unconstrained(np.atleast_2d(theta)) / self.scale

    def to_theta(self, u):
        return self.lp.space.from_unconstrained(np.atleast_2d(u) * self.scale)

    def batch(self, u):
        u = np.atleast_2d(u)
        z = u * self.scale
        th = self.lp.space.from_unconstrained(z)
        v = self.lp.evaluate(th)[0]
        return np.where(np.isfinite(v), v + _log_jacobian(self.lp.space, z), -np.inf)

    def __call__(self, u):
        v = self.batch(u)[0]
        return float(-v) if np.isfinite(v) else _BIG


def _optimise(tz, z0, h=1e-5):
    """Minimise -log target(z): L-BFGS-B with a batched central-difference gradient (one
    vectorised likelihood call of 2n + 1 sets per step), Nelder-Mead rescue on failure."""
    n = len(z0)
    E = np.eye(n) * h

    def fg(z):
        v = tz.batch(np.vstack([z, z + E, z - E]))
        if not np.all(np.isfinite(v)):
            f = -v[0] if np.isfinite(v[0]) else _BIG
            return f, np.zeros(n)
        return -v[0], -(v[1:n + 1] - v[n + 1:]) / (2 * h)

    best = (np.asarray(z0, float), tz(z0))
    for method in ("L-BFGS-B", "Nelder-Mead"):
        try:
            if method == "L-BFGS-B":
                r = optimize.minimize(fg, best[0], jac=True, method=method,
                                      options={"maxiter": 1000})
            else:
                r = optimize.minimize(tz, best[0], method=method,
                                      options={"maxiter": 2000, "xatol": 1e-6,
                                               "fatol": 1e-6})
        except (ValueError, FloatingPointError):
            continue
        if np.isfinite(r.fun) and r.fun <= best[1]:
            best = (np.asarray(r.x, float), float(r.fun))
        if r.success and best[1] < _BIG:
            break
    return best


def _hessian(tz, z, h=1e-3):
    n = z.size
    E = np.eye(n) * h
    pts = [z]
    for i in range(n):
        for j in range(i, n):
            for si, sj in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                pts.append(z + si * E[i] + sj * E[j])
    v = tz.batch(np.array(pts))
    H = np.zeros((n, n))
    k = 1
    for i in range(n):
        for j in range(i, n):
            a, b, c, d = v[k:k + 4]
            k += 4
            if np.isfinite(a) and np.isfinite(b) and np.isfinite(c) and np.isfinite(d):
                H[i, j] = H[j, i] = (a - b - c + d) / (4 * h * h)
            elif i == j:
                # a stencil point left the support (a hard bound within h of the mode):
                # the Laplace proposal stays within ~h of the mode in that direction and
                # the importance weights correct the rest; never a NaN curvature
                H[i, i] = -1.0 / (h * h)
    return H


def fit_model(builder: LikelihoodBuilder, spec, *, start: dict | None = None, rng=0,
              n_draws: int = 400, n_proposal: int = 2000, n_starts: int = 6) -> ModelFit:
    """Calibrate ``spec``: MAP, Laplace + importance sampling, LOO, errors (module doc).

    Args:
        builder: the data (:class:`LikelihoodBuilder`).
        spec: the model (as given; :func:`diagnose` strips model-error scales).
        start: warm start ``{name: value}``; parameters not in it start at their prior's
            0.05 and 0.5 quantiles (two starts). None: multi-start MAP from prior draws.
        rng: seed. n_draws: posterior draws kept; n_proposal: importance-sampling draws.
    """
    spec = resolve_model(spec)
    rng = np.random.default_rng(rng)
    lik, space = builder(spec)
    lp = LogPosterior(space, lik)
    tz = _TargetZ(lp)
    if start is None:
        m = find_map(lp, rng=rng, n_starts=n_starts)
        starts = [m.theta]
    else:
        starts = []
        for q in (0.05, 0.5):
            u = np.full(space.n_free, q)
            th = space.ppf(u[None])[0]
            for j, n in enumerate(space.names):
                if n in start and np.isfinite(start[n]):
                    th[j] = start[n]
            starts.append(th)
    best = None
    for th in starts:
        z0 = tz.to_u(np.asarray(th, float))[0]
        if not np.all(np.isfinite(z0)):
            continue
        r = _optimise(tz, z0)
        if best is None or r[1] < best[1]:
            best = r
    if best is None or not best[1] < _BIG:
        raise ParameterError("start", f"a start with a finite posterior for model "
                             f"'{spec.name}'")
    df = 5.0
    for attempt in range(3):
        zmap = best[0]
        H = _hessian(tz, zmap)
        w, V = np.linalg.eigh(-0.5 * (H + H.T))
        w = np.maximum(w, 1e-8 * max(1.0, float(np.max(np.abs(w)))))
        cov = (V / w) @ V.T
        L = np.linalg.cholesky(cov + 1e-300 * np.eye(zmap.size))
        g = rng.standard_normal((n_proposal, zmap.size))
        chi = rng.chisquare(df, n_proposal)
        z = zmap + (g @ L.T) / np.sqrt(chi / df)[:, None]
        tgt = tz.batch(z)
        k = int(np.argmax(np.where(np.isfinite(tgt), tgt, -np.inf)))
        # guard: a proposal above the "MAP" means the optimiser stopped early; restart
        # from it (at most twice) so that the Laplace centre is the mode
        if attempt == 2 or not tgt[k] > -best[1] + 1e-6:
            break
        r = _optimise(tz, z[k])
        best = r if r[1] < -tgt[k] else (z[k], float(-tgt[k]))
    d = np.linalg.solve(L, (z - zmap).T).T
    logq = -0.5 * (df + zmap.size) * np.log1p(np.sum(d * d, axis=1) / df)
    lw = np.where(np.isfinite(tgt), tgt - logq, -np.inf)
    az = import_arviz()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lws, khat = az.psislw(lw - np.max(lw[np.isfinite(lw)]))
    p = np.exp(lws - np.max(lws))
    p /= p.sum()
    # systematic resampling (low variance) of n_draws draws
    u = (rng.random() + np.arange(n_draws)) / n_draws
    idx = np.minimum(np.searchsorted(np.cumsum(p), u), n_proposal - 1)
    theta = tz.to_theta(z[idx])
    ll = lp.evaluate(theta)[1]
    ok = np.all(np.isfinite(ll), axis=1)
    theta, ll = theta[ok], ll[ok]
    tmap = tz.to_theta(zmap)[0]
    full = space.full_theta(tmap[None])
    perm = [space.order.index(n) for n in lik.param_names]
    errs = _errors(lik, full[:, perm])
    ess = 1.0 / float(np.sum(p * p))
    return ModelFit(spec, space.names, dict(zip(space.names, tmap.tolist(), strict=True)),
                    theta, ranking.loo(ll), errs, float(khat),
                    {"is_ess": ess, "n_obs": int(lik.n_obs), "log_post_map": -best[1]})


def _heldout_error(builder, spec, theta_map) -> float | None:
    train, test = builder.level_split()
    if test.size == 0 or train.size == 0:
        return None
    spec = resolve_model(spec)
    lik, space = builder(spec, levels=train)
    lp = LogPosterior(space, lik)
    tz = _TargetZ(lp)
    th = np.array([theta_map[n] for n in space.names])
    z, f = _optimise(tz, tz.to_u(th)[0])
    if not f < _BIG:
        return None
    lik_t, space_t = builder(spec, levels=test)
    full = space_t.full_theta(tz.to_theta(z))
    perm = [space_t.order.index(n) for n in lik_t.param_names]
    return float(_errors(lik_t, full[:, perm])["all"])


def _trend(builder, spec, theta_map):
    """Relative change of predicted f_1 and zeta_1 from the lowest to the highest level."""
    try:
        rig = builder.rig(spec)
        names = tuple(spec.isolator.param_names) + spec.rig_free
        vals = {**dict(spec.fixed_isolator), **theta_map}
        t = np.array([[vals[n] for n in names]])
        band = tuple(builder.options.get("band_hz_excitation", (0.0, 1024.0)))
        if builder.kind == "spectral":
            r = next(r for r in builder.dataset.runs if r.excitation == "random")
            band = tuple(r.band_hz) if r.band_hz is not None else band
        lv = builder.levels[[0, -1]]
        pr = ModalPredictor(rig, spec.isolator, names, spec.rig_free, levels=lv,
                            band_hz=band, n_modes=1)
        f, z, ok = pr(t)
        if not np.all(ok):
            return None, None
        return float(f[0, 1, 0] / f[0, 0, 0] - 1), float(z[0, 1, 0] / z[0, 0, 0] - 1)
    except Exception:  # noqa: BLE001 - the reading is a courtesy, never a failure
        return None, None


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
    res.heldout_after = _heldout_error(builder, spec, fit.theta_map)
    res.reading = physical_reading(cand, *_trend(builder, spec, fit.theta_map))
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
        likelihood: "spectral" / "modal-table" / None (auto, see LikelihoodBuilder).
        k_se, min_elpd: significance rule (:func:`calib.discrepancy.ranking.significant`).
        max_iterations: maximum effects adopted.
        seed: seed of every fit (same seed, same diagnosis).
        n_draws: posterior draws per model; n_proposal: importance-sampling draws;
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
    spec = as_spec(model) if model_error else strip_model_error(model)
    current = fit_model(builder, spec, rng=seed, n_draws=n_draws, n_proposal=n_proposal,
                        n_starts=n_starts)
    base_fit = current
    say(f"baseline {spec.name}: error {current.error:.3g}, elpd {current.elpd:.1f}")
    ho = _heldout_error(builder, spec, current.theta_map)
    iterations = [{"model": spec.name, "error": current.error, "elpd": current.elpd,
                   "heldout_error": ho}]
    rounds, selected = [], []
    kind = builder.dataset.rig.kind
    sindy_p: dict = {}
    if sindy is None:
        sindy = builder.kind == "spectral" and not spec.rig_free
    if sindy:
        try:
            sindy_p = sindy_probabilities(builder, current)
            say("SINDy inclusion probabilities: " + ", ".join(
                f"{k} {v:.2f}" for k, v in sindy_p.items() if v > 0))
        except Exception as e:  # noqa: BLE001 - the term search is advisory
            sindy_p = {"error": f"{type(e).__name__}: {e}"}
    proposed = [k for k, v in sindy_p.items() if isinstance(v, float) and v >= 0.5]
    for _ in range(int(max_iterations)):
        if candidates is None:
            cands = library_candidates(current.spec, kind)
        else:
            have = {c for c in selected}
            cands = [as_candidate(c) for c in candidates]
            cands = [c for c in cands if c.name not in have]
        cands += [as_candidate(c) for c in extra_candidates
                  if as_candidate(c).name not in selected]
        names = {c.name for c in cands}
        cands += [as_candidate(k, source="sindy") for k in proposed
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
                               "sindy": sindy_p})

