"""Data + likelihood kind -> (likelihood, space) for any model spec, and the loop's specs.

:class:`LikelihoodBuilder` is what the discrepancy loop (:mod:`calib.discrepancy.loop`)
calibrates every model with: it holds the data set and the likelihood kind and builds the
likelihood of any :class:`calib.models.ModelSpec` on all levels or a subset (held-out
error). :func:`as_spec` / :func:`strip_model_error` turn what a user passes as a model into
the spec the loop fits; :func:`normalised_errors` is the loop's error measure (1: noise).

``LikelihoodBuilder(..., max_duration_s=T)`` / :meth:`LikelihoodBuilder.shortened` build
every likelihood from the random runs cut to their first T seconds (an in-memory view of
the data set, :func:`shortened_dataset`; every level kept): the loop's screen
(:mod:`calib.discrepancy.loop`, two-stage evaluation).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sim.errors import ParameterError

from ..likelihood.factory import (
    BROADBAND,
    default_kind,
    prepared,
    reconstructable,
    rf_runs,
    rf_selection,
)
from ..likelihood.factory import LOOP_KINDS as KINDS
from ..likelihood.modal_table import RIG_ALIASES
from ..models import ModelSpec, resolve_model
from ..problem import CalibrationProblem, load_dataset
from . import ranking

__all__ = ["as_spec", "strip_model_error", "LikelihoodBuilder", "normalised_errors",
           "default_likelihood", "reconstructable", "rf_runs", "KINDS", "shortened_dataset"]

#: the one default rule (:func:`calib.likelihood.factory.default_kind`), under its old name
default_likelihood = default_kind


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


def shortened_dataset(dataset, duration_s: float):
    """The data set with every random run cut to its first ``duration_s`` seconds, every
    multisine run to the whole periods covering them (its transient periods and at least
    two steady ones) (a view in memory: the arrays are slices, nothing is written).

    Each cut run keeps its level as declared ``level_rms_n`` (the full record's value):
    the r.m.s. of a shorter record differs slightly, and the levels identify runs in the
    level split and the reports. Other runs (sweeps, sines) are kept whole: the run-data
    likelihoods use random runs only, and a cut sweep would contradict its metadata.
    """
    ds = load_dataset(dataset)
    T = float(duration_s)
    if not (math.isfinite(T) and T > 0):
        raise ParameterError("max_duration_s", "a record length > 0 (s)", duration_s)
    runs = []
    for r in ds.runs:
        n = int(round(T * r.sample_rate_hz))
        if r.excitation == "multisine" and r.samples_per_period:
            # whole periods: the transient ones and at least two steady ones
            N = int(r.samples_per_period)
            keep = max(int(r.transient_periods or 0) + 2, math.ceil(n / N))
            n = keep * N
            if n < r.n_samples:
                runs.append(dataclasses.replace(
                    r, data={k: v[:n] for k, v in r.data.items()},
                    extra={k: v[:n] for k, v in r.extra.items()},
                    t_column=None if r.t_column is None else r.t_column[:n], periods=keep,
                    level_rms_n_declared=r.level_rms_n, meta=dict(r.meta)))
                continue
        if r.excitation != "random" or n >= r.n_samples:
            runs.append(r)
            continue
        runs.append(dataclasses.replace(
            r, data={k: v[:n] for k, v in r.data.items()},
            extra={k: v[:n] for k, v in r.extra.items()},
            t_column=None if r.t_column is None else r.t_column[:n],
            level_rms_n_declared=r.level_rms_n, meta=dict(r.meta)))
    return dataclasses.replace(ds, runs=tuple(runs), path=ds.path)


class LikelihoodBuilder:
    """Picklable: data set + likelihood kind -> (likelihood, space) for any spec.

    Args:
        dataset: :class:`sim.dataset.Dataset`, path or bundled name.
        likelihood: "restoring-force", "spectral", "modal-table" or None
            (:func:`calib.likelihood.factory.default_kind`).
        options: likelihood options, passed through (restoring-force: band_hz, block_hz,
            ...; spectral: band_hz, nperseg, bin_stride, ...; modal-table: modes,
            band_hz, ...).
        max_duration_s: cut every random run to its first ``max_duration_s`` seconds
            before the likelihoods see it (:func:`shortened_dataset`; None: whole
            records). Not with modal-table data (no records).
    """

    def __init__(self, dataset, likelihood: str | None = None, *,
                 max_duration_s: float | None = None, **options):
        # undeclared sensor noise estimated from the whole records (factory.prepared)
        self.dataset = prepared(load_dataset(dataset))
        self.max_duration_s = None if max_duration_s is None else float(max_duration_s)
        if self.max_duration_s is not None:
            self.dataset = shortened_dataset(self.dataset, self.max_duration_s)
        has_random = any(r.excitation in BROADBAND for r in self.dataset.runs)
        kind = likelihood or default_kind(self.dataset, options.get("m1"))
        if kind not in KINDS:
            raise ParameterError("likelihood", " or ".join(f'"{k}"' for k in KINDS), kind)
        if kind == "spectral" and not has_random:
            raise ParameterError("likelihood", "a data set with random runs for the spectral "
                                 "likelihood (use modal-table for table data)", kind)
        if kind == "modal-table" and self.dataset.modal is None:
            raise ParameterError("likelihood", "a data set with a modal table (modal.csv) "
                                 "for the modal-table likelihood", kind)
        if kind == "restoring-force":
            ok, why = reconstructable(self.dataset, options.get("m1"))
            if not ok:
                raise ParameterError("likelihood", "a data set whose isolator force can be "
                                     f"reconstructed for restoring-force ({why}); use "
                                     "spectral", kind)
        if kind == "modal-table" and self.max_duration_s is not None:
            raise ParameterError("max_duration_s", "None with the modal-table likelihood "
                                 "(a table has no records to shorten)", max_duration_s)
        self.kind = kind
        self.options = options
        self.skipped: dict = {}
        if kind != "modal-table":
            if kind == "restoring-force":
                use, self.skipped = rf_selection(self.dataset, **self.options)
                self._rf_files = {r.file for r in use}
            else:
                use = [r for r in self.dataset.runs if r.excitation in BROADBAND]
            lv = [r.level_rms_n for r in use]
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
        st["noise_record"] = self.dataset.meta.get("noise")  # estimated once, re-applied
        return st

    def __setstate__(self, st):
        st = dict(st)
        st["dataset"] = load_dataset(st["dataset"])
        rec = st.pop("noise_record", None)
        if rec is not None:
            from sim.measure.data_noise import apply_noise
            st["dataset"] = apply_noise(st["dataset"], rec)
        if st.get("max_duration_s") is not None:  # re-cut in the worker (same view)
            st["dataset"] = shortened_dataset(st["dataset"], st["max_duration_s"])
        self.__dict__.update(st)

    def shortened(self, duration_s: float) -> LikelihoodBuilder | None:
        """The same builder (kind, options) on the random runs cut to their first
        ``duration_s`` seconds; None when that cuts nothing (every used record already
        that short) or for modal-table data. The cut records' likelihoods are built as
        the full ones (restoring-force: their own automatic band and edges)."""
        if self.kind == "modal-table":
            return None
        full = self.record_seconds()
        if not any(t > float(duration_s) * (1 + 1e-9) for t in full):
            return None
        if self.max_duration_s is not None:  # a cut of the cut view: the shorter one
            duration_s = min(float(duration_s), self.max_duration_s)
        # the in-memory data set (a view, no re-reading); pickled by path + the cut
        short = LikelihoodBuilder(self.dataset, self.kind, max_duration_s=duration_s,
                                  **self.options)
        short._scales = self.scales  # the same priors on the cut records as on the full
        return short

    def record_seconds(self) -> list:
        """Record length (s) of every random run the likelihoods use."""
        return [self.dataset.runs[i].duration_s for i in self.run_indices(None)]

    def level_split(self):
        """(train, test) level index sets: every other level ascending (lowest and highest
        in train when the count is odd)."""
        n = self.levels.size
        return np.arange(0, n, 2), np.arange(1, n, 2)

    def _overrides(self, spec):
        from .._series import free_rig_placeholders
        over = free_rig_placeholders(spec, self.dataset)  # an undeclared, free m1
        for n, v in spec.rig_overrides.items():
            for t in RIG_ALIASES.get(n, (n,)):
                over[t] = v
        return over

    @property
    def scales(self):
        """The data set's linear scales (``sim.measure.linear_scales.DataScales`` or
        None), computed once; every spec's default priors are centred on them."""
        if "_scales" not in self.__dict__:
            from ..likelihood.data_priors import data_scales
            self._scales = data_scales(self.dataset)
        return self._scales

    def scaled(self, spec: ModelSpec) -> ModelSpec:
        """``spec`` with its default priors centred on the data
        (:func:`calib.likelihood.data_priors.scale_to_data`; as ``calibrate``)."""
        from ..likelihood.data_priors import scale_to_data
        return scale_to_data(spec, self.dataset, self.scales,
                             free_m1=getattr(self, "kind", None) != "restoring-force")

    def __call__(self, spec: ModelSpec, levels=None):
        """(likelihood, space) of ``spec`` on all levels or the level indices given
        (default priors centred on the data: :meth:`scaled`)."""
        ds = self.dataset
        spec = self.scaled(spec)
        if self.kind == "restoring-force":
            return self._restoring_force(spec, levels)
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
                runs = [i for i, r in enumerate(ds.runs) if r.excitation in BROADBAND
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

    def run_indices(self, levels):
        """Indices of the runs the likelihood uses on the level indices given (None: every
        level): spectral, the random runs; restoring-force, the runs it can use
        (:func:`calib.likelihood.factory.rf_selection`: random runs, or every run of a
        data set without any)."""
        keep = set(self.levels.tolist() if levels is None
                   else self.levels[np.asarray(levels)].tolist())
        if self.kind == "restoring-force":
            return [i for i, r in enumerate(self.dataset.runs) if r.file in self._rf_files
                    and float(r.level_rms_n) in keep]
        return [i for i, r in enumerate(self.dataset.runs) if r.excitation in BROADBAND
                and float(r.level_rms_n) in keep]

    def sine_only(self) -> bool:
        """True when every run the likelihood uses is a sine run (restoring-force,
        component tests without random runs): the evidence sits in drive lines, one group
        per run (:func:`calib.discrepancy.ranking.significant`)."""
        if self.kind == "modal-table":
            return False
        idx = self.run_indices(None)
        return bool(idx) and all(self.dataset.runs[i].excitation == "sine" for i in idx)

    def drive_range_hz(self):
        """(lowest, highest) drive frequency (Hz) declared by the runs the likelihood uses
        (:func:`sim.measure.rf_dataset.drive_range_hz`); None for table data or when one of them
        declares none."""
        if self.kind == "modal-table":
            return None
        from sim.measure.rf_dataset import drive_range_hz
        spans = [drive_range_hz(self.dataset.runs[i]) for i in self.run_indices(None)]
        if not spans or any(s is None for s in spans):
            return None
        return (min(s[0] for s in spans), max(s[1] for s in spans))

    def _restoring_force(self, spec, levels):
        from ..likelihood.restoring_force import RestoringForceLikelihood
        if spec.rig_free:
            raise ParameterError("model", "no free rig parameters with the restoring-force "
                                 "likelihood (the isolator force does not depend on the "
                                 "rig; use spectral)", ", ".join(spec.rig_free))
        if getattr(spec, "gamma_ref_m", None) is not None:
            raise ParameterError("gamma_ref_m", "no eps_gamma reparametrisation with the "
                                 "restoring-force likelihood (set gamma_ref_m = \"none\")",
                                 spec.gamma_ref_m)
        lik = RestoringForceLikelihood.from_dataset(self.dataset, spec.isolator,
                                                    runs=self.run_indices(levels),
                                                    **self.options)
        return lik, spec.space(())

    def rig(self, spec):
        from ..likelihood.spectral import rig_of_dataset
        return rig_of_dataset(self.dataset, self._overrides(spec))


def normalised_errors(lik, theta_full) -> dict:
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

