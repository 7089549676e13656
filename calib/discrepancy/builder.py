"""Data + likelihood kind -> (likelihood, space) for any model spec, and the loop's specs.

:class:`LikelihoodBuilder` is what the discrepancy loop (:mod:`calib.discrepancy.loop`)
calibrates every model with: it holds the data set and the likelihood kind and builds the
likelihood of any :class:`calib.models.ModelSpec` on all levels or a subset (held-out
error). :func:`as_spec` / :func:`strip_model_error` turn what a user passes as a model into
the spec the loop fits; :func:`normalised_errors` is the loop's error measure (1: noise).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sim.errors import ParameterError

from ..likelihood.modal_table import RIG_ALIASES
from ..models import ModelSpec, resolve_model
from ..problem import CalibrationProblem, load_dataset
from . import ranking

__all__ = ["as_spec", "strip_model_error", "LikelihoodBuilder", "normalised_errors"]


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

