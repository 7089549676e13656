"""Likelihood of a table of effective modal parameters (f_n, zeta per force level).

The data are the rows of a data set's ``modal.csv`` (paper Tables 2-3): effective natural
frequencies f_k (Hz) and damping ratios zeta_k of mode k at r.m.s. force levels F_l (N),
measured under band-limited white force on m1. The model predicts, per parameter set and
level, the modes of the *linearised* rig:

* linear isolator (LinearSpring + ViscousDamper: the quasi-linear model of §4-6): the
  complex modes of M x'' + (C + c a a^T) x' + (K + k_d a a^T) x = f, level-independent;
* non-linear isolator (e.g. Eq. 8): Gaussian equivalent linearisation at each level
  (:func:`sim.linearize.core.equivalent_linearization`; a closed-form fast path for the
  s.d.o.f. rig with Eq. 8, see :class:`ModalPredictor`), the force white on the data
  set's band (the paper's tables: 0-1024 Hz) with the tabulated r.m.s. level.

f = |lambda| / 2 pi and zeta = -Re lambda / |lambda| of the eigenvalues lambda with
Im lambda > 0, sorted by |lambda| (the quantities a modal fit of a measured FRF returns).

Noise model, per observation i (independent Gaussian):

    y_i ~ N(mu_i(theta), s_i^2 + s_model^2),

* s_i: the table's ``frequency_sd_hz`` / ``damping_ratio_sd`` cell when given, else the
  rounding of the printed value: a value printed to resolution r (0.1 Hz; 0.1 % = 0.001 of
  damping ratio) is uniform within +-r/2, sd = r / sqrt(12) (0.029 Hz);
* s_model (optional, a free parameter with a half-normal prior, names
  ``sigma_f_model`` Hz and ``sigma_zeta_model``): model error. Rounding alone is far too
  optimistic for real data: a modal fit has bias and scatter well above the printed digit,
  and a model that lacks an effect (a level-independent model on level-dependent data)
  would otherwise be declared certain to 0.03 Hz about wrong parameters. With s_model the
  misfit the model cannot explain widens the posterior instead of being hidden.

Invalid regions (isolator parameters out of bounds, k_eq <= 0, unstable or overdamped
modes, a multi-valued Eq. 8 within 5 sigma of the deflection, a non-converged fixed point)
give a row of -inf, never NaN. Everything is vectorised over parameter sets (walkers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.errors import DatasetFormatError, ParameterError

from .base import Likelihood
from .modal_predict import (
    RIG_ALIASES,
    ModalPredictor,
    mdof_needs_beam_damping,
    power_law_names,
)

__all__ = ["ModalObservations", "ModalPredictor", "ModalTableLikelihood", "ERROR_PARAMS",
           "rounding_resolution", "power_law_names", "RIG_ALIASES",
           "mdof_needs_beam_damping"]

_LOG_2PI = math.log(2.0 * math.pi)
#: model-error scale parameters: observable -> (name, unit)
ERROR_PARAMS = {"f": ("sigma_f_model", "Hz"), "zeta": ("sigma_zeta_model", "1")}


def rounding_resolution(values, max_decimals: int = 6) -> float:
    """Printed resolution of a column: the coarsest 10^-d with every value a multiple of it.

    Args:
        values: 1-D array (NaN ignored). Returns 10^-max_decimals if none fits.
    """
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    for d in range(0, max_decimals + 1):
        s = v * 10.0**d
        if np.all(np.abs(s - np.round(s)) < 1e-6 * np.maximum(1.0, np.abs(s))):
            return 10.0**-d
    return 10.0**-max_decimals


def _level_text(level_n: float) -> str:
    return f"{level_n * 1e3:.4g}mN"


@dataclass(frozen=True)
class ModalObservations:
    """The selected, non-missing cells of a modal table, one entry per observation.

    Attributes:
        kind: "f" (Hz) or "zeta" (1) per observation; names: e.g. ``"f_1@13.4mN"``.
        mode: mode number (1-based); level_index: index into ``levels`` (-1 for a
            level-independent row, predicted at the lowest level).
        value: measured value (Hz or fraction); sd: measurement sd (same unit).
        levels: (n_levels,) distinct r.m.s. force levels (N), ascending.
        sd_source: "table" or "rounding r=<res>" per observation.
    """

    kind: tuple[str, ...]
    names: tuple[str, ...]
    mode: np.ndarray
    level_index: np.ndarray
    value: np.ndarray
    sd: np.ndarray
    levels: np.ndarray
    sd_source: tuple[str, ...]

    @classmethod
    def from_table(cls, table, *, kind_sdof: bool, modes=None, resolution_hz=None,
                   resolution_zeta=None, use_damping: bool = True, file="modal.csv"):
        """Build from a :class:`sim.dataset.records.ModalTable`.

        Args:
            table: the data set's modal table.
            kind_sdof: name s.d.o.f. observations ``f_n``/``zeta`` (else ``f_k``/``zeta_k``).
            modes: mode numbers to use (default all in the table).
            resolution_hz, resolution_zeta: printed resolutions (default: inferred from
                the column, :func:`rounding_resolution`).
            use_damping: include the damping ratios.
        """
        if table is None:
            raise DatasetFormatError(file, None, "a modal table (modal.csv) for the "
                                     "modal-table likelihood")
        lv = np.asarray(table.level_rms_n, float)
        md = np.asarray(table.mode, int)
        sel = np.ones(md.size, bool) if modes is None else np.isin(md, list(modes))
        if modes is not None:
            absent = sorted(set(modes) - set(md.tolist()))
            if absent:
                raise ParameterError("likelihood.modes", f"mode numbers present in {file} "
                                     f"({sorted(set(md.tolist()))})", absent)
        levels = np.unique(lv[np.isfinite(lv) & sel])
        if levels.size == 0:
            raise DatasetFormatError(file, "level_rms_n", "at least one row with a level")
        res = {"f": resolution_hz or rounding_resolution(table.frequency_hz[sel]),
               "zeta": resolution_zeta or rounding_resolution(table.damping_ratio[sel])}
        cols = {"f": (table.frequency_hz, table.frequency_sd_hz),
                "zeta": (table.damping_ratio, table.damping_ratio_sd)}
        kinds = ("f", "zeta") if use_damping else ("f",)
        out = {k: [] for k in ("kind", "names", "mode", "li", "value", "sd", "src")}
        for kind in kinds:
            vals, sds = cols[kind]
            for i in np.flatnonzero(sel):
                y = float(vals[i])
                if not np.isfinite(y):
                    continue  # missing cell: skipped explicitly
                s = float(sds[i]) if sds is not None and np.isfinite(sds[i]) else None
                src = "table" if s is not None else f"rounding r={res[kind]:g}"
                if s is None:
                    s = res[kind] / math.sqrt(12.0)
                if not s > 0:
                    raise DatasetFormatError(file, f"{kind} sd of row {i + 1}",
                                             "a positive standard deviation", s)
                base = ("f_n" if kind == "f" else "zeta") if kind_sdof else f"{kind}_{md[i]}"
                li = int(np.searchsorted(levels, lv[i])) if np.isfinite(lv[i]) else -1
                name = base + (f"@{_level_text(lv[i])}" if li >= 0 else "")
                out["kind"].append(kind)
                out["names"].append(name)
                out["mode"].append(int(md[i]))
                out["li"].append(li)
                out["value"].append(y)
                out["sd"].append(s)
                out["src"].append(src)
        if not out["value"]:
            raise DatasetFormatError(file, None, "at least one non-empty f_n or zeta cell "
                                     "among the selected modes")
        return cls(kind=tuple(out["kind"]), names=tuple(out["names"]),
                   mode=np.array(out["mode"]), level_index=np.array(out["li"]),
                   value=np.array(out["value"]), sd=np.array(out["sd"]), levels=levels,
                   sd_source=tuple(out["src"]))

    @property
    def n_modes(self) -> int:
        return int(self.mode.max())


class ModalTableLikelihood(Likelihood):
    """Gaussian likelihood of tabulated f_n, zeta against the linearised rig's modes.

    Args:
        observations: :class:`ModalObservations` (the selected table cells).
        predictor: :class:`ModalPredictor` (its ``param_names`` are this likelihood's,
            followed by the model-error scales when ``model_error``).
        model_error: add free scales ``sigma_f_model`` (Hz) and ``sigma_zeta_model`` (the
            latter only when damping ratios are observed) in quadrature to the sd.

    Observables: ``f`` (Hz, dim ``f_obs``) and ``zeta`` (1, dim ``zeta_obs``), coordinate
    values = observation names (``"f_1@13.4mN"``).
    """

    def __init__(self, observations: ModalObservations, predictor: ModalPredictor, *,
                 model_error: bool = True):
        self.obs = observations
        self.predictor = predictor
        kinds = np.array(observations.kind)
        self._blocks = {k: np.flatnonzero(kinds == k) for k in ("f", "zeta")
                        if np.any(kinds == k)}
        self.model_error = bool(model_error)
        names = tuple(predictor.param_names)
        self.error_names = tuple(ERROR_PARAMS[k][0] for k in self._blocks) if model_error \
            else ()
        extra = tuple(n for n in self.error_names if n not in names)
        self.param_names = names + extra
        self._err_cols = {k: self.param_names.index(ERROR_PARAMS[k][0]) for k in self._blocks
                          if model_error}
        if observations.n_modes > predictor.n_modes:
            raise ParameterError("predictor.n_modes", f">= {observations.n_modes} (the "
                                 "highest observed mode)", predictor.n_modes)
        self._li = np.where(observations.level_index < 0, 0, observations.level_index)
        self._prepare()

    def _prepare(self):
        """Flat gathers for :meth:`log_likelihood_pointwise` (output column order: the
        blocks f then zeta), fixed sds and log normalisers when there is no error scale."""
        order = np.concatenate(list(self._blocks.values()))
        self._order = order
        self._is_f = np.array([k == "f" for k, sel in self._blocks.items()
                               for _ in sel], bool)
        self._g_li, self._g_mi = self._li[order], self.obs.mode[order] - 1
        self._g_y, self._g_s2 = self.obs.value[order], self.obs.sd[order] ** 2
        self._g_err = None
        if self._err_cols:
            self._g_err = np.concatenate([np.full(sel.size, self._err_cols.get(k, -1))
                                          for k, sel in self._blocks.items()])
        self._g_const = -np.log(self.obs.sd[order]) - 0.5 * _LOG_2PI
        self._lev = np.unique(self._li)

    # model ---------------------------------------------------------------------------
    def predict_mean(self, theta_full):
        """Noise-free predictions ``{"f": (N, n_f), "zeta": (N, n_zeta)}`` and ok (N,)."""
        t = self._check_theta(theta_full)
        f, z, ok = self.predictor(t[:, :len(self.predictor.param_names)])
        mi = self.obs.mode - 1
        out = {}
        for k, sel in self._blocks.items():
            src = f if k == "f" else z
            out[k] = src[:, self._li[sel], mi[sel]]
        okr = np.all(ok[:, np.unique(self._li)], axis=1)
        return out, okr

    def _sds(self, t):
        sd = {}
        for k, sel in self._blocks.items():
            s2 = self.obs.sd[sel][None, :] ** 2
            if k in self._err_cols:
                s2 = s2 + t[:, self._err_cols[k]][:, None] ** 2
            sd[k] = np.sqrt(np.broadcast_to(s2, (t.shape[0], sel.size)))
        return sd

    def log_likelihood_pointwise(self, theta_full):
        """(N, P) -> (N, n_obs) Gaussian log densities; -inf rows where invalid."""
        t = self._check_theta(theta_full)
        f, z, okl = self.predictor(t[:, :len(self.predictor.param_names)])
        ok = np.all(okl[:, self._lev], axis=1)
        mu = np.where(self._is_f, f[:, self._g_li, self._g_mi], z[:, self._g_li, self._g_mi])
        r = self._g_y - mu
        if self._g_err is None:
            ll = self._g_const - 0.5 * (r * r) / self._g_s2
        else:
            e = np.where(self._g_err >= 0, t[:, np.maximum(self._g_err, 0)], 0.0)
            s2 = self._g_s2 + e * e
            ll = -0.5 * (r * r) / s2 - 0.5 * np.log(s2) - 0.5 * _LOG_2PI
            ok &= np.all(t[:, list(self._err_cols.values())] >= 0, axis=1)
        ll[~ok] = -np.inf
        return ll

    def predict(self, theta_full, rng=None):
        mu, ok = self.predict_mean(theta_full)
        if rng is None:
            return {k: np.where(ok[:, None], v, np.nan) for k, v in mu.items()}
        rng = np.random.default_rng(rng)
        sd = self._sds(self._check_theta(theta_full))
        return {k: np.where(ok[:, None], v + sd[k] * rng.standard_normal(v.shape), np.nan)
                for k, v in mu.items()}

    # data ----------------------------------------------------------------------------
    def observed(self):
        return {k: self.obs.value[sel] for k, sel in self._blocks.items()}

    def obs_dims(self):
        return {k: [f"{k}_obs"] for k in self._blocks}

    def coords(self):
        names = np.array(self.obs.names)
        return {f"{k}_obs": names[sel] for k, sel in self._blocks.items()}

    def constant_data(self):
        out = {}
        lv = np.where(self.obs.level_index >= 0,
                      self.obs.levels[self._li], np.nan)
        for k, sel in self._blocks.items():
            out[f"{k}_level_rms_n"] = lv[sel]
            out[f"{k}_mode"] = self.obs.mode[sel]
            out[f"{k}_sd_measurement"] = self.obs.sd[sel]
        out["band_hz"] = np.array(self.predictor.band)
        return out

    def constant_dims(self):
        d = {}
        for k in self._blocks:
            for n in ("level_rms_n", "mode", "sd_measurement"):
                d[f"{k}_{n}"] = [f"{k}_obs"]
        d["band_hz"] = ["band_edge"]
        return d

    def with_observed(self, values: dict) -> ModalTableLikelihood:
        """A copy with replaced measured values ``{"f": (n_f,), "zeta": (n_zeta,)}``
        (simulation-based calibration, synthetic studies)."""
        v = self.obs.value.copy()
        for k, sel in self._blocks.items():
            if k in values:
                v[sel] = np.asarray(values[k], float)
        obs = ModalObservations(kind=self.obs.kind, names=self.obs.names, mode=self.obs.mode,
                                level_index=self.obs.level_index, value=v, sd=self.obs.sd,
                                levels=self.obs.levels, sd_source=self.obs.sd_source)
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.obs = obs
        new._prepare()
        return new
