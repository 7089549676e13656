"""Spectral and time-domain calibration problems (the ``CalibrationProblem`` back end).

:func:`build_series` fills a :class:`calib.problem.CalibrationProblem` for
``likelihood="spectral"`` (measured H1 FRFs of the data set's random runs,
:class:`calib.likelihood.spectral.SpectralLikelihood`) or ``"time-domain"`` (the measured
response records, :class:`calib.likelihood.timedomain.TimeDomainLikelihood`, paper §7).

Parameters. The spec's isolator parameters and free rig parameters are sampled; the
modal-table model-error scales (``sigma_f_model``, ``sigma_zeta_model``) are not used (the
FRF / record noise models carry the measurement uncertainty). With ``gamma_ref_m`` set
(the built-in ``paper`` model) the power-law coefficient is sampled as ``eps_gamma`` and
converted to gamma (N/m^alpha) before the likelihood (:class:`SeriesLikelihood`), so the
priors are those of the modal-table path. The time-domain likelihood adds one noise sd
``sigma_<channel>`` per response channel (unit of the channel, at the compared rate
fs / decimate) with a half-normal prior of scale ``3 noise_rms / sqrt(decimate)`` when the
data set declares the sensor's ``noise_rms`` > 0 (weakly informative around the declared
value: real residuals also carry model error), else the r.m.s. of the measured signal
(:meth:`TimeDomainLikelihood.noise_params`). Its posterior predictive (replicated records)
is limited to ~5e6 values in posterior.nc (``max_predictive``, at least 50 draws).

Options (:data:`OPTION_KEYS`), from the spec's ``[likelihood]`` table, then its
``[likelihood.spectral]`` / ``[likelihood.time-domain]`` sub-table, then keyword options
(CLI flags), later ones winning. The top-level ``band_hz`` is the modal-table white-force
band and is *not* used here: the spectral analysis band is ``band_hz`` of the
``[likelihood.spectral]`` sub-table or a keyword (default 5-100 Hz). Modal-table-only keys
of the top-level table are ignored; unknown keys of a sub-table or keyword are errors.
"""

from __future__ import annotations

import math

import numpy as np

from sim.errors import ParameterError

from .likelihood.base import Likelihood
from .likelihood.modal_predict import RIG_ALIASES, power_law_names
from .posterior import LogPosterior
from .space import ParameterSpace

__all__ = ["OPTION_KEYS", "series_options", "build_series", "describe_series",
           "SeriesLikelihood", "SeriesPredictor"]

#: time-domain: replicated records kept in posterior.nc hold at most ~this many values
#: (40 MB; at least 50 draws)
_PREDICTIVE_VALUES = 5_000_000
_COMMON = ("n_elements", "reduction", "channels", "skip_s", "oversample")
#: options accepted per likelihood (keyword / sub-table); see the module doc
OPTION_KEYS = {
    "spectral": _COMMON + ("frf_method", "band_hz", "bin_stride", "nperseg", "noise",
                           "min_rel_sd"),
    "time-domain": _COMMON + ("decimate", "block_s", "preroll_s"),
    "restoring-force": ("band_hz", "block_hz", "taper", "substeps", "quasi_static",
                        "auto_snr", "denoise_displacement"),
}


def series_options(spec, name: str, options) -> dict:
    """Merged options of likelihood ``name`` (module doc: sources and precedence)."""
    keys = OPTION_KEYS[name]
    top = dict(spec.likelihood)
    subs = {k: top.pop(k, {}) for k in OPTION_KEYS}
    out = {k: v for k, v in top.items() if k in keys and k != "band_hz"}
    for src, d in ((f"model spec [likelihood.{name}]", subs[name]),
                   ("likelihood options", dict(options))):
        for k, v in dict(d).items():
            if k not in keys:
                raise ParameterError(f"{src}: {k}", f"an option of the {name} likelihood ("
                                     + ", ".join(keys) + ")", v)
            if v is not None:
                out[k] = v
    if "band_hz" in out:
        b = out["band_hz"]
        if len(b) != 2:
            raise ParameterError("band_hz", "[f_lo, f_hi] in Hz", b)
        out["band_hz"] = (float(b[0]), float(b[1]))
    return out


class SeriesPredictor:
    """What ``add_derived`` and the CLI need of a predictor: parameter names (isolator +
    free rig, as sampled), the eps_gamma columns, ``physical`` and ``method``."""

    def __init__(self, iso, spec, method: str, band):
        self.iso = iso
        self.n_iso = iso.n_params
        self.gamma_ref_m = spec.gamma_ref_m
        names, self._eps_cols = power_law_names(iso, spec.gamma_ref_m)
        self.param_names = tuple(names) + tuple(spec.rig_free)
        self.method = method
        self.band = tuple(band)

    def physical(self, theta) -> np.ndarray:
        """theta (N, >= n_iso) with every eps_gamma column converted to gamma (N/m^alpha):
        gamma = eps k_d / x_ref^(alpha - 1) (as ``ModalPredictor.physical``)."""
        t = np.array(theta, dtype=float)
        if self._eps_cols:
            k = np.asarray(self.iso.linear_coefficients(t[:, :self.n_iso])[0], float)
            k = np.broadcast_to(k.reshape(-1), (t.shape[0],))
            for ja, jg in self._eps_cols:
                with np.errstate(all="ignore"):
                    t[:, jg] = t[:, jg] * k / self.gamma_ref_m ** (t[:, ja] - 1.0)
        return t


class SeriesLikelihood(Likelihood):
    """The spectral / time-domain likelihood as the problem samples it: eps_gamma columns
    converted to gamma (:meth:`SeriesPredictor.physical`, a no-op without them), every hook
    delegated to ``inner``, plus the Gaussian ``predict_mean`` / ``_sds`` pair that
    :func:`calib.identifiability.fisher_identifiability` needs.

    Fisher information: spectral -- per bin the real and imaginary parts with sd
    s sqrt((m + 2) / (2 (m + 1))), m = n_d - 1: the complex Student-t of the module doc is a
    bivariate t with 2m degrees of freedom and scale s^2 / 2, whose location information is
    (2m + 2) / (2m + 4) x 2 / s^2 (s / sqrt(2) for ``noise="gaussian"``); time-domain -- the
    simulated samples with sd sigma_<channel> at the point analysed (noise sds excluded
    from the analysis, :attr:`fisher_names`).
    """

    def __init__(self, inner: Likelihood, predictor: SeriesPredictor):
        self.inner, self.pred = inner, predictor
        n = len(predictor.param_names)
        self.param_names = predictor.param_names + tuple(inner.param_names[n:])
        self.noise_names = tuple(inner.param_names[n:])

    def predict_mean(self, theta_full):
        """Noise-free model observables, flattened per observable: ({name: (N, n)}, ok)."""
        t = self._phys(theta_full)
        if hasattr(self.inner, "model_force"):
            G, ok = self.inner.model_force(t)
            return {k: np.concatenate([g.real, g.imag], axis=1) for k, g in G.items()}, ok
        if hasattr(self.inner, "predict_frf"):
            H, ok = self.inner.predict_frf(t)
            return {k: np.concatenate([h.real, h.imag], axis=1) for k, h in H.items()}, ok
        sims, ok = self.inner.simulate(t)
        out = {}
        for r, ys in enumerate(sims):
            for c in range(len(self.inner.channels)):
                out[self.inner._names[r][c]] = ys[:, c].reshape(t.shape[0], -1)
        return out, ok

    def _sds(self, theta_full):
        """Sds of the ``predict_mean`` entries (class doc), {name: (N, n)}."""
        t = self._phys(theta_full)
        lk, out = self.inner, {}
        if hasattr(lk, "model_force"):  # restoring force: CN(0, S_k) per bin
            for k, S in lk.noise_variance(t).items():
                s = np.sqrt(np.abs(S) / 2.0)
                out[k] = np.concatenate([s, s], axis=1)
            return out
        if hasattr(lk, "predict_frf"):
            for r, sp in enumerate(lk.spectra):
                m = sp.n_effective - 1.0
                f = 0.5 if lk.noise == "gaussian" else 0.5 * (m + 2.0) / (m + 1.0)
                for c in range(len(lk.channels)):
                    s = np.sqrt(f * sp.var[c])
                    out[lk._names[r][c]] = np.broadcast_to(np.concatenate([s, s]),
                                                           (t.shape[0], 2 * s.size))
            return out
        for r, (_, L, nb, _) in enumerate(lk._layout):
            for c in range(len(lk.channels)):
                sig = np.abs(t[:, lk._sig_col[c]])[:, None]
                out[lk._names[r][c]] = np.broadcast_to(sig, (t.shape[0], nb * L))
        return out

    def _phys(self, theta_full):
        t = self._check_theta(theta_full)
        return self.pred.physical(t)

    def log_likelihood_pointwise(self, theta_full):
        return self.inner.log_likelihood_pointwise(self._phys(theta_full))

    def predict(self, theta_full, rng=None):
        return self.inner.predict(self._phys(theta_full), rng=rng)

    def residuals(self, theta_full):
        return self.inner.residuals(self._phys(theta_full))

    def observed(self):
        return self.inner.observed()

    def constant_data(self):
        return self.inner.constant_data()

    def constant_dims(self):
        return self.inner.constant_dims()

    def coords(self):
        return self.inner.coords()

    def obs_dims(self):
        return self.inner.obs_dims()

    def obs_shapes(self):
        return self.inner.obs_shapes()


def free_rig_placeholders(spec, ds) -> dict:
    """{rig name: the prior median} of the free rig parameters the data set does not
    give (an undeclared m1 made free): the base rig needs a value, the sampler replaces
    it, so ``[free.m1]`` works as the error advice says."""
    from .priors import make_prior
    out = {}
    for f in spec.free:
        if f.role == "rig" and f.param.name == "m1" and ds.rig.m1_kg is None:
            d = make_prior("m1", f.param.prior, f.param.bounds)
            out["m1"] = float(d.ppf(0.5))
    return out


def _rig(pb, reduction):
    from .likelihood.spectral import rig_of_dataset
    ds, spec = pb.dataset, pb.spec
    over = {}
    for n, v in spec.rig_overrides.items():
        for t in RIG_ALIASES.get(n, (n,)):
            over[t] = v
    if ds.rig.kind == "sdof":
        for k in over:
            if k != "m1":
                raise ParameterError(k, "a parameter of the sdof rig (m1 only; the isolator "
                                     "owns k_d and c)")
    over = {**free_rig_placeholders(pb.spec, ds), **over}
    try:
        rig = rig_of_dataset(ds, over, reduction=reduction)
    except ParameterError as e:
        if e.got is None and "does not give it" in e.expected:
            raise ParameterError(e.name, f"a value for {e.name}: the data set does not give "
                                 f"it; add it to the model spec's [fixed] table (or "
                                 f"[free.{e.name}] with a prior)") from None
        raise
    for n in spec.rig_free:
        for t in RIG_ALIASES.get(n, (n,)):
            if t not in type(rig).parameter_names():
                raise ParameterError(n, f"a parameter of the {ds.rig.kind} rig", n)
    return rig


def build_series(pb, name: str, options) -> None:
    """Set ``rig, options, likelihood, predictor, space, log_post`` (and ``inner``, the
    unwrapped likelihood) of problem ``pb`` for likelihood ``name``."""
    from .likelihood.spectral import SpectralLikelihood
    from .likelihood.timedomain import TimeDomainLikelihood
    ds, spec = pb.dataset, pb.spec
    if name == "restoring-force":
        _build_restoring_force(pb, options)
        return
    if not any(r.excitation in ("random", "multisine") for r in ds.runs):
        raise ParameterError("likelihood", f"time-series (random or multisine) runs in the "
                             f"data set for "
                             f"the {name} likelihood: data set '{ds.name}' has none (table-"
                             f"only data: only --likelihood modal-table applies)", name)
    opts = series_options(spec, name, options)
    pb.options = dict(opts)
    red = opts.pop("reduction", "rotations")
    ne = int(opts.pop("n_elements", 4))
    chans = opts.pop("channels", None)
    pb.rig = _rig(pb, red)
    iso = spec.isolator
    common = dict(rig=pb.rig, rig_params=spec.rig_free, channels=chans, n_elements=ne,
                  reduction=red)
    if name == "spectral":
        over = opts.pop("oversample", None)
        if over is not None:
            opts["simulator_options"] = {"oversample": int(over)}
        inner = SpectralLikelihood.from_dataset(ds, iso, **common, **opts)
        method = inner.model.method
        band = inner.band_hz
    else:
        inner = TimeDomainLikelihood.from_dataset(ds, iso, **common, **opts)
        n_values = sum(L * nb for _, L, nb, _ in inner._layout) * len(inner.channels)
        pb.max_predictive = max(50, int(_PREDICTIVE_VALUES // n_values))
        method = f"time simulation (oversample {inner.sim.r}, decimate {inner.q})"
        band = inner.runs[0].band_hz
    pb.inner = inner
    pb.predictor = SeriesPredictor(iso, spec, method, band)
    pb.likelihood = SeriesLikelihood(inner, pb.predictor)
    base = spec.space(())
    free = [f.param for f in spec.free if f.role != "error"]
    po = spec.param_order()
    free.sort(key=lambda p: po.index(p.name))
    order = list(base.order)
    if name == "time-domain":
        noise = _noise_params(ds, inner)
        free += noise
        order += [p.name for p in noise]
    pb.space = ParameterSpace(free, fixed=dict(spec.fixed_isolator), order=order)
    pb.fisher_names = [n for n in pb.space.names if n not in pb.likelihood.noise_names]
    pb.log_post = LogPosterior(pb.space, pb.likelihood)


def _build_restoring_force(pb, options) -> None:
    """``likelihood="restoring-force"`` (:class:`calib.likelihood.restoring_force.
    RestoringForceLikelihood`) on the runs the discrepancy loop uses
    (:func:`calib.likelihood.factory.rf_selection`: the random runs, or every run of a
    component test without any; runs without a usable band are skipped and listed). The
    model's rig parameters do not enter (the isolator force is compared directly): a
    free rig parameter is an error, a fixed m1 of an s.d.o.f. spec is the isolated mass."""
    from .likelihood.factory import rf_selection
    from .likelihood.restoring_force import RestoringForceLikelihood
    ds, spec = pb.dataset, pb.spec
    if ds.rig.kind == "mdof":
        raise ParameterError("likelihood", "an s.d.o.f. or component data set for the "
                             "restoring-force likelihood (m.d.o.f.: spectral or "
                             "time-domain)", ds.rig.kind)
    if spec.rig_free:
        raise ParameterError(spec.rig_free[0], "no free rig parameter with the "
                             "restoring-force likelihood (it compares the isolator force; "
                             "the rig does not enter)")
    over = {t: v for n, v in spec.rig_overrides.items() for t in RIG_ALIASES.get(n, (n,))}
    extra = sorted(set(over) - {"m1"})
    if extra or (over and ds.rig.kind == "component"):
        raise ParameterError((extra or list(over))[0], "no rig value with the "
                             "restoring-force likelihood (s.d.o.f.: m1 only)")
    opts = series_options(spec, "restoring-force", options)
    pb.options = dict(opts)
    m1 = {"m1": over["m1"]} if "m1" in over else {}
    # the loop's run selection (rf_runs; runs without a usable band are skipped, listed)
    use, skipped = rf_selection(ds, **m1, **opts)
    files = {r.file for r in use}
    inner = RestoringForceLikelihood.from_dataset(
        ds, spec.isolator, runs=[i for i, r in enumerate(ds.runs) if r.file in files],
        **m1, **opts)
    inner.skipped = dict(skipped)
    pb.rig = None
    pb.inner = inner
    band = inner.runs[0].rf.band_hz
    pb.predictor = SeriesPredictor(spec.isolator, spec, "isolator force along the "
                                   "measured motion", band)
    pb.likelihood = SeriesLikelihood(inner, pb.predictor)
    free = [f.param for f in spec.free if f.role != "error"]
    po = spec.param_order()
    free.sort(key=lambda p: po.index(p.name))
    pb.space = ParameterSpace(free, fixed=dict(spec.fixed_isolator),
                              order=list(spec.space(()).order))
    pb.fisher_names = list(pb.space.names)
    pb.log_post = LogPosterior(pb.space, pb.likelihood)


def _noise_params(ds, lik):
    """Half-normal noise-sd Params per channel (module doc: scale)."""
    sens = {s.name: s for s in ds.sensors}
    out = {}
    for ch, n in zip(lik.channels, lik.noise_names, strict=True):
        if n in out:
            continue
        nr = getattr(sens.get(ch.name), "noise_rms", None)
        scale = 3.0 * float(nr) / math.sqrt(lik.q) if nr else None
        ps = {p.name: p for p in lik.noise_params(scale)}
        out[n] = ps[n]
    return list(out.values())


def describe_series(pb) -> dict:
    """JSON-able problem description (summary.json ``problem``) of a series problem."""
    lik = pb.inner
    if pb.likelihood_name == "restoring-force":
        return {"dataset": pb.dataset.name, "rig_kind": pb.dataset.rig.kind,
                "likelihood": pb.likelihood_name, "prediction": pb.predictor.method,
                "levels_rms_n": [float(r.rf.level_rms_n) for r in lik.runs],
                "band_hz": {r.label: [float(b) for b in r.rf.band_hz] for r in lik.runs},
                "runs": [r.label for r in lik.runs], "skipped_runs": dict(lik.skipped),
                "observations": list(lik.obs_names), "n_observations": int(lik.n_obs),
                "options": {k: (list(v) if isinstance(v, tuple) else v)
                            for k, v in pb.options.items()},
                "model": pb.spec.describe(), "rig": {}}
    d = {"dataset": pb.dataset.name, "rig_kind": pb.dataset.rig.kind,
         "likelihood": pb.likelihood_name, "prediction": pb.predictor.method,
         "levels_rms_n": [float(r.level_rms_n) for r in lik.runs],
         "band_hz": [float(b) for b in lik.runs[0].band_hz],
         "runs": [r.label for r in lik.runs], "channels": [c.name for c in lik.channels],
         "observations": list(lik.obs_names), "n_observations": int(lik.n_obs),
         "options": {k: (list(v) if isinstance(v, tuple) else v)
                     for k, v in pb.options.items()},
         "model": pb.spec.describe(),
         "rig": {k: (float(v) if np.ndim(v) == 0 else np.asarray(v).tolist())
                 for k, v in pb.rig.parameters().items()}}
    if pb.likelihood_name == "spectral":
        d["analysis_band_hz"] = list(lik.band_hz)
        d["frf_method"] = lik.model.method
        d["noise"] = lik.noise
        d["n_effective"] = {r.label: float(s.n_effective)
                            for r, s in zip(lik.runs, lik.spectra, strict=True)}
    else:
        d["decimate"] = int(lik.q)
        d["oversample"] = int(lik.sim.r)
        d["block_s"] = float(lik.block_s)
        d["noise_params"] = list(dict.fromkeys(lik.noise_names))
        d["max_predictive_draws"] = int(pb.max_predictive)
    return d
