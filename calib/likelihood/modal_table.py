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

import numba
import numpy as np

from sim.effects import Isolator, LinearSpring, PowerLawStiffness, ViscousDamper
from sim.errors import DatasetFormatError, ParameterError
from sim.linearize.core import LinStatus, equivalent_linearization
from sim.linearize.spectral import modes
from sim.rigs import MdofRig, SdofRig
from sim.structure import sdof_structure

from .base import Likelihood

__all__ = ["ModalObservations", "ModalPredictor", "ModalTableLikelihood", "ERROR_PARAMS",
           "rounding_resolution", "power_law_names"]

_LOG_2PI = math.log(2.0 * math.pi)
#: model-error scale parameters: observable -> (name, unit)
ERROR_PARAMS = {"f": ("sigma_f_model", "Hz"), "zeta": ("sigma_zeta_model", "1")}
#: rig parameter aliases: k_r sets both clamp rotational springs (paper §6)
RIG_ALIASES = {"k_r": ("k_r0", "k_rL")}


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


# ---------------------------------------------------------------------------------------
class ModalPredictor:
    """Effective modes of a rig + isolator at the table's levels, batched over theta.

    Args:
        rig: base :class:`SdofRig` / :class:`MdofRig` (fixed rig parameters applied).
        isolator: the isolator composition (``sim.effects``).
        param_names: columns of ``theta_full``: the isolator's parameters first (in
            ``isolator.param_names`` order), then free rig parameters, then any others
            (ignored here, e.g. model-error scales).
        rig_params: the free rig parameter names among ``param_names`` (``k_r`` sets
            k_r0 = k_rL).
        levels: (L,) r.m.s. force levels (N); band_hz: white-force band (Hz).
        n_modes: modes to return; n_elements: FE elements of the m.d.o.f. beam.
        tol: relative tolerance of the linearisation fixed point.
        gamma_ref_m: if given (m), every PowerLawStiffness coefficient is parametrised by
            the dimensionless eps = gamma x_ref^(alpha-1) / k_lin (name ``eps_gamma``,
            :func:`power_law_names`): the relative stiffness change of Eq. 8 at the
            deflection x_ref. gamma's unit N/m^alpha changes with alpha, so (alpha, gamma)
            form a curved ridge (gamma ~ x^-(alpha-1) at micrometres) that optimisers and
            ensemble samplers cross badly; (alpha, eps) is nearly orthogonal.

    ``__call__(theta_full (N, P)) -> (f (N, L, n_modes) Hz, zeta (N, L, n_modes), ok (N, L))``
    with finite values everywhere (0 where not ok).
    """

    def __init__(self, rig, isolator: Isolator, param_names, rig_params=(), *, levels,
                 band_hz=(0.0, 1024.0), n_modes=1, n_elements=4, tol=1e-10, max_iter=200,
                 gamma_ref_m=None):
        self.rig = rig
        self.iso = isolator if isinstance(isolator, Isolator) else Isolator(isolator)
        self.param_names = tuple(param_names)
        self.n_iso = self.iso.n_params
        self.gamma_ref_m = None if gamma_ref_m is None else float(gamma_ref_m)
        names, self._eps_cols = power_law_names(self.iso, self.gamma_ref_m)
        if self.param_names[:self.n_iso] != names:
            raise ParameterError("param_names", f"the isolator's parameters {names} first",
                                 self.param_names)
        self.rig_params = tuple(rig_params)
        self.rig_cols = [self.param_names.index(n) for n in self.rig_params]
        self.levels = np.asarray(levels, float)
        self.band = (float(band_hz[0]), float(band_hz[1]))
        self.n_modes = int(n_modes)
        self.n_elements = int(n_elements)
        self.tol, self.max_iter = float(tol), int(max_iter)
        self.kind = "sdof" if isinstance(rig, SdofRig) else "mdof"
        types = [type(e) for e in self.iso.elements]
        self.linear = all(t in (LinearSpring, ViscousDamper) for t in types)
        self.fast_power = (self.kind == "sdof" and not self.linear
                           and all(t in (LinearSpring, ViscousDamper, PowerLawStiffness)
                                   for t in types) and types.count(PowerLawStiffness) == 1)
        if self.fast_power:
            k = types.index(PowerLawStiffness)
            self._ia = self.iso.param_slices[k].start  # alpha; gamma is next
        self._structure = None if self.rig_params else self._build_structure(rig)
        self._lin_cache = None
        if self.kind == "sdof" and self.n_modes != 1:
            raise ParameterError("modes", "mode 1 only for an s.d.o.f. rig", self.n_modes)

    @property
    def method(self) -> str:
        if self.linear:
            return "linear modes (level-independent)"
        if self.fast_power:
            return "equivalent linearisation, closed-form s.d.o.f. Eq. 8 path"
        return "equivalent linearisation (sim.linearize)"

    # structure -----------------------------------------------------------------------
    def _rig_batch(self, theta):
        over = {}
        for n, j in zip(self.rig_params, self.rig_cols, strict=True):
            for target in RIG_ALIASES.get(n, (n,)):
                over[target] = theta[:, j]
        return self.rig.replace(**over)

    def _build_structure(self, rig):
        if isinstance(rig, SdofRig):
            return sdof_structure(rig)
        from sim.beam.fe import mdof_structure
        return mdof_structure(rig, self.n_elements)

    def structure(self, theta):
        if self._structure is not None:
            return self._structure
        return self._build_structure(self._rig_batch(theta))

    # prediction ----------------------------------------------------------------------
    def physical(self, theta_full) -> np.ndarray:
        """theta_full with every eps_gamma column converted to gamma (N/m^alpha)."""
        t = np.array(theta_full, dtype=float)
        if self._eps_cols:
            k_lin = np.asarray(self.iso.linear_coefficients(t[:, :self.n_iso])[0], float)
            k_lin = np.broadcast_to(k_lin.reshape(-1), (t.shape[0],))
            for ja, jg in self._eps_cols:
                with np.errstate(all="ignore"):
                    t[:, jg] = t[:, jg] * k_lin / self.gamma_ref_m ** (t[:, ja] - 1.0)
        return t

    def __call__(self, theta_full):
        t = self.physical(theta_full)
        N, L, M = t.shape[0], self.levels.size, self.n_modes
        f = np.zeros((N, L, M))
        z = np.zeros((N, L, M))
        ok = np.zeros((N, L), bool)
        if N == 0:
            return f, z, ok
        th = t[:, :self.n_iso]
        with np.errstate(all="ignore"):
            valid = (self.iso.validate_theta(th) == 0) & np.all(np.isfinite(t), axis=1)
        if self.rig_params:
            valid &= np.all(t[:, self.rig_cols] > 0, axis=1)
        idx = np.flatnonzero(valid)
        if idx.size == 0:
            return f, z, ok
        sub = t[idx]
        with np.errstate(all="ignore"):
            if self.linear:
                fs, zs, oks = self._linear(sub)
                fs = np.repeat(fs[:, None], L, 1)
                zs = np.repeat(zs[:, None], L, 1)
                oks = np.repeat(oks[:, None], L, 1)
            elif self.fast_power:
                fs, zs, oks = self._sdof_power(sub)
            else:
                fs, zs, oks = self._generic(sub)
        oks &= np.all(np.isfinite(fs) & np.isfinite(zs) & (fs > 0) & (zs < 1), axis=-1)
        f[idx] = np.where(oks[..., None], fs, 0.0)
        z[idx] = np.where(oks[..., None], zs, 0.0)
        ok[idx] = oks
        return f, z, ok

    def _linear(self, t):
        k, c = (np.asarray(a, float).reshape(-1) for a in
                self.iso.linear_coefficients(t[:, :self.n_iso]))
        st = self.structure(t)
        n = st.n_dof
        M = np.broadcast_to(st.M, (t.shape[0], n, n))
        if n == 1:
            m = M[:, 0, 0]
            wn = np.sqrt(np.where(k > 0, k, np.nan) / m)
            zeta = c / (2.0 * m * wn)
            ok = (k > 0) & (zeta < 1.0) & (zeta >= 0)
            return (np.nan_to_num(wn / (2 * np.pi))[:, None], np.nan_to_num(zeta)[:, None],
                    ok)
        if self._structure is not None and self._lin_cache is not None:
            MK, MC, Maa = self._lin_cache
        else:
            a = st.isolator_vector()
            Minv = np.linalg.inv(M)
            MK, MC, Maa = Minv @ st.K, Minv @ st.C, Minv @ np.outer(a, a)
            if self._structure is not None:
                self._lin_cache = (MK[:1], MC[:1], Maa[:1])
        A = np.zeros((t.shape[0], 2 * n, 2 * n))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n] = -(MK + k[:, None, None] * Maa)
        A[:, n:, n:] = -(MC + c[:, None, None] * Maa)
        fin = np.all(np.isfinite(A), axis=(1, 2))
        A[~fin] = 0.0
        lam = np.linalg.eigvals(A)
        scale = np.max(np.abs(lam), axis=-1) + 1e-300
        stable = fin & np.all(lam.real <= 1e-9 * scale[:, None], axis=-1) & (k > 0)
        fm, zm = modes(lam, self.n_modes)
        return fm, zm, stable

    def _sdof_power(self, t):
        """Closed-form Gaussian linearisation of m1 x'' + c x' + k_d x - gamma x|x|^(a-1) = f
        (paper Eq. 8 on the s.d.o.f. rig), compiled (:func:`_sdof_power_kernel`)."""
        N, L = t.shape[0], self.levels.size
        k_lin, c_lin = (np.ascontiguousarray(np.asarray(a, float).reshape(-1)) for a in
                        self.iso.linear_coefficients(t[:, :self.n_iso]))
        alpha = np.ascontiguousarray(t[:, self._ia])
        gamma = np.ascontiguousarray(t[:, self._ia + 1])
        m = float(np.asarray(self.rig.m1, float))
        lo, hi = self.band
        G0 = self.levels ** 2 / (hi - lo)
        f = np.zeros((N, L))
        z = np.zeros((N, L))
        ok = np.zeros((N, L), np.bool_)
        _sdof_power_kernel(k_lin, c_lin, m, alpha, gamma, G0, 2 * np.pi * lo, 2 * np.pi * hi,
                           self.tol, self.max_iter, f, z, ok)
        return f[..., None], z[..., None], ok

    def _generic(self, t):
        st = self.structure(t)
        r = equivalent_linearization(st, self.iso, t[:, :self.n_iso], level_rms_n=self.levels,
                                     band_hz=self.band, tol=self.tol,
                                     max_iter=self.max_iter, n_modes=self.n_modes)
        f = r.f_n.reshape(t.shape[0], self.levels.size, self.n_modes)
        z = r.zeta.reshape(t.shape[0], self.levels.size, self.n_modes)
        ok = (r.status == LinStatus.OK).reshape(t.shape[0], self.levels.size)
        return f, z, ok & (r.k_static.reshape(ok.shape) > 0)


# ---------------------------------------------------------------------------------------
@numba.njit(cache=False)
def _sdof_variance(k, c, m, G0, w_lo, w_hi):
    """Exact band-limited displacement variance of m x'' + c x' + k x = f (flat one-sided
    force PSD G0 N^2/Hz on [w_lo, w_hi] rad/s); NaN if unstable or degenerate.

    With w_lo = 0 and w_hi >= 3 w_n: int_0^W |H|^2 dw = pi / (2 k c) minus the tail
    int_W^inf, |H|^2 = (m w^2)^-2 sum_j U_j(b) (w_n/w)^(2j), b = 1 - 2 zeta^2 (Chebyshev
    U: the generating function of 1 / (1 - 2 b u + u^2)), integrated term by term (real
    arithmetic, converges like (w_n/W)^2 <= 1/9 per term, to 1e-16 relative). Otherwise the
    partial-fraction formula of ``sim.linearize.spectral`` for the two poles."""
    if k > 0.0 and c > 0.0 and w_lo == 0.0:
        wn2 = k / m
        u = wn2 / (w_hi * w_hi)
        if u <= 1.0 / 9.0:
            b = 1.0 - c * c / (2.0 * m * k)
            u_prev, u_cur = 1.0, 2.0 * b
            tail = 1.0 / 3.0
            term = 1.0
            for j in range(1, 40):
                term *= u
                add = u_cur * term / (3.0 + 2.0 * j)
                tail += add
                u_prev, u_cur = u_cur, 2.0 * b * u_cur - u_prev
                if abs(add) < 1e-17 * tail:
                    break
            tail /= m * m * w_hi ** 3
            return G0 / (2.0 * np.pi) * (np.pi / (2.0 * k * c) - tail)
    disc = np.sqrt(complex(c * c - 4.0 * m * k))
    l1 = (-c + disc) / (2.0 * m)
    l2 = (-c - disc) / (2.0 * m)
    if not (l1.real < 0.0 and l2.real < 0.0) or abs(l1 - l2) < 1e-12 * abs(l1):
        return np.nan
    R = (1.0 / (m * (l1 - l2)), -1.0 / (m * (l1 - l2)))
    lam = (l1, l2)
    Iv = (-1j * (np.log(1j * w_hi - l1) - np.log(1j * w_lo - l1)),
          -1j * (np.log(1j * w_hi - l2) - np.log(1j * w_lo - l2)))
    s = 0.0
    for r in range(2):
        for q in range(2):
            D = -1.0 / (lam[r] + np.conj(lam[q]))
            s += (R[r] * np.conj(R[q]) * D * (Iv[r] + np.conj(Iv[q]))).real
    return G0 / (2.0 * np.pi) * s


@numba.njit(cache=False)
def _sdof_power_kernel(k_lin, c, m, alpha, gamma, G0, w_lo, w_hi, tol, max_iter,
                       f_out, z_out, ok_out):
    """Per set n and level l: fixed point sigma = sigma_x(k_eq(sigma)) with
    k_eq = k_lin - gamma sigma^(alpha-1) 2^((alpha+1)/2) Gamma(alpha/2 + 1) / sqrt(pi)
    (E[x G_nl] / sigma^2 of the Gaussian absolute moment), iterated as
    ``equivalent_linearization`` does (relative change of sigma < tol). Valid (ok) when
    converged, k_eq > 0, zeta < 1 and the tangent k_lin - alpha gamma |x|^(alpha-1) > 0
    for |x| <= 5 sigma (not MULTIVALUED). Writes f (Hz), zeta and ok."""
    for n in range(k_lin.shape[0]):
        a = alpha[n]
        g = gamma[n]
        coef = math.exp(0.5 * (a + 1.0) * math.log(2.0) + math.lgamma(0.5 * a + 1.0)
                        - 0.5 * math.log(math.pi))
        for lv in range(G0.shape[0]):
            ok_out[n, lv] = False
            if k_lin[n] <= 0.0:
                continue
            v = _sdof_variance(k_lin[n], c[n], m, G0[lv], w_lo, w_hi)
            if not v > 0.0:
                continue
            sig = math.sqrt(v)
            conv = False
            k = k_lin[n]
            for _ in range(max_iter):
                k = k_lin[n] - g * coef * sig ** (a - 1.0)
                if not k > 0.0:
                    break
                v = _sdof_variance(k, c[n], m, G0[lv], w_lo, w_hi)
                if not v > 0.0:
                    break
                s_new = math.sqrt(v)
                ch = abs(math.log(s_new / sig))
                sig = s_new
                if ch < tol:
                    conv = True
                    break
            if not conv:
                continue
            k = k_lin[n] - g * coef * sig ** (a - 1.0)
            if not k > 0.0:
                continue
            if g > 0.0 and k_lin[n] - a * g * (5.0 * sig) ** (a - 1.0) <= 0.0:
                continue
            wn = math.sqrt(k / m)
            zeta = c[n] / (2.0 * m * wn)
            if not zeta < 1.0:
                continue
            f_out[n, lv] = wn / (2.0 * math.pi)
            z_out[n, lv] = zeta
            ok_out[n, lv] = True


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
        mu, ok = self.predict_mean(t)
        sd = self._sds(t)
        out = np.full((t.shape[0], self.n_obs), -np.inf)
        i = 0
        if self._err_cols:
            ok = ok & np.all(np.stack([t[:, j] >= 0 for j in self._err_cols.values()]),
                             axis=0)
        for k, sel in self._blocks.items():
            r = (self.obs.value[sel][None, :] - mu[k]) / sd[k]
            ll = -0.5 * r * r - np.log(sd[k]) - 0.5 * _LOG_2PI
            out[ok, i:i + sel.size] = ll[ok]
            i += sel.size
        return out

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
        return new


def power_law_names(iso: Isolator, gamma_ref_m=None):
    """(isolator parameter names with each PowerLawStiffness gamma renamed ``eps_gamma``
    (suffix kept) when ``gamma_ref_m`` is given, [(alpha column, gamma column)])."""
    names = list(iso.param_names)
    cols = []
    if gamma_ref_m is not None:
        for e, ps in zip(iso.elements, iso.param_slices, strict=True):
            if isinstance(e, PowerLawStiffness):
                names[ps.start + 1] = "eps_" + names[ps.start + 1]
                cols.append((ps.start, ps.start + 1))
    return tuple(names), cols


def mdof_needs_beam_damping(rig) -> bool:
    """True for an m.d.o.f. rig without beam damping (undamped beam modes have infinite
    band-limited variance: the equivalent linearisation needs zeta_beam > 0)."""
    return isinstance(rig, MdofRig) and not np.all(np.asarray(rig.zeta_beam) > 0)
