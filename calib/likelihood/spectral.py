"""Spectral likelihood: measured H1 FRFs at each force level against the model's FRF.

Data (per run = one force level, paper §4-5). From the force f1 on m1 and each response
channel, Welch-averaged spectra on ``nperseg``-sample Hann segments (50 % overlap) give
the H1 estimate, the coherence gamma^2 and Welch's effective number of averages n_d
(:func:`sim.measure.frf_estimate`). Bins in ``band_hz`` (default 5-100 Hz: inside the
paper's 100 Hz anti-alias cut-off) are kept with a stride (see *Independence*).

Noise model (Bendat & Piersol, *Random Data*, ch. 9). Conditional on the input spectra,
H1 - H = sum_i conj(X_i) N_i / sum_i |X_i|^2 is circular complex Gaussian with variance
S_nn / (n_d S_xx), S_nn the spectrum of the output not coherent with the input (sensor
noise *and* non-linear distortion). It is estimated from the data as

    s^2 = (1 - gamma^2) S_yy / (S_xx (n_d - 1)) = 2 std(|H1|)^2 n_d / (n_d - 1),

std(|H1|) = |H1| sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d)) (:func:`sim.measure.h1_std`);
(n_d - 1) instead of n_d makes the residual-spectrum estimate unbiased (one complex degree
of freedom per bin goes into H1). s^2 is itself an estimate with m = n_d - 1 complex
degrees of freedom (a scaled Gamma(m) variable, independent of the H1 error), so with few
averages a Gaussian with s^2 plugged in is overconfident: E|H1 - H|^2 / s^2 = m / (m - 1)
(1.2 for 32 s records of 4 s segments). ``noise="student-t"`` (default) marginalises the
true variance (precision ~ Gamma(m, rate m s^2)):

    log p = -log(pi s^2) - (m + 1) log(1 + |H1 - H_model|^2 / (m s^2)),

the complex Student-t; ``noise="gaussian"`` uses log p = -log(pi s^2) - |H1 - H|^2 / s^2
(the limit m -> inf). Each bin's log density is split equally over its two pointwise terms
(real and imaginary part; exact per part for the Gaussian): sum over ``part`` for per-bin
values (LOO per bin). A relative floor ``min_rel_sd`` keeps s > 0 for noise-free
synthetic data.

Independence between bins. Hann-windowed DFT values of a locally white signal at bins k
and k + j are correlated by -2/3 (j = 1), 1/6 (j = 2) and 0 (j >= 3); the H1 errors, being
products of input and noise DFTs, are correlated by the square: 4/9, 1/36, 0. The default
``bin_stride = 2`` (every other bin) leaves a correlation of 1/36 (negligible); ``3``
makes the bins exactly independent for white spectra. Runs are independent records.

Model FRF at a run's level (``frf_method``):

* linear isolator (LinearSpring, ViscousDamper, Maxwell, Prony, fractional KV): the exact
  linear FRF with the isolator's complex stiffness k*(w) (Eq. 7 with a_j = 0),
  level-independent; cost ~ n_sets x n_bins small complex solves (~1 ms per call of 16
  sets and 5 levels on the s.d.o.f. rig, ~25 ms on the 4-element m.d.o.f. rig);
* non-linear isolator, ``"simulated"`` (recommended for accuracy): the paper's §7
  procedure -- the rig simulated with the measured force (compiled integrator,
  :class:`calib.likelihood.timedomain.RigSimulator`) and H1 of the simulated response on
  the same Welch segments: the best linear approximation *for this force record*, exact
  for any non-linearity (the distortion the model predicts is in both H1s). The measured
  coherence still counts the distortion as noise, so the variance is conservative. Cost:
  a time simulation per set and level (~0.4 s per call of 12 sets x 5 levels x 32 s at
  1024 Hz on the s.d.o.f. rig, 2 cores);
* ``"linearized"`` (default, fast; used by the discrepancy loop): Gaussian equivalent
  linearisation at the run's r.m.s. force over its excitation band
  (:func:`sim.linearize.equivalent_linearization`): k*(w) = k*_lin(w) +
  (k_eq - k_lin) + i w (c_eq - c_lin); ~1 ms per set and level. An *approximation*: the
  response of a softening Eq. 8 isolator is not Gaussian and the H1 a random test measures
  is not the Gaussian-linearised FRF. With a 3 % f_n shift at the top level and 32-s
  records (benchmarks/bench_likelihoods.py) it biases alpha by ~6 and gamma by ~9
  posterior sd (c by ~2); use it for screening, priors or low-SNR data only.

Invalid parameter sets (out of the isolator's bounds, a non-converged, non-physical or
multi-valued linearisation, an unstable simulation) give a row of -inf, never NaN.
Observables: ``H_<sensor>_<run>`` of shape (n_bins, 2) (real, imaginary part; unit of the
FRF, e.g. m/(s^2 N) for an accelerometer), coordinates ``freq_<run>`` (Hz) and ``part``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import PurePath

import numpy as np

from sim.effects import Isolator
from sim.errors import DatasetFormatError, ParameterError
from sim.measure import frf_estimate, process_paper_chain
from sim.rigs import MdofRig, SdofRig
from sim.structure import LinearStructure, sdof_structure

from .base import Likelihood

__all__ = ["RunData", "ResponseChannel", "RigStructure", "FRFModel", "SpectralLikelihood",
           "runs_from_dataset", "channels_from_dataset", "rig_of_dataset", "QUANTITY_ORDER"]

#: time-derivative order of each motion quantity (x, v, a)
QUANTITY_ORDER = {"displacement": 0, "velocity": 1, "acceleration": 2}
_LOG_PI = math.log(math.pi)


# ---------------------------------------------------------------------------------------
# inputs shared with the time-domain likelihood

@dataclass(frozen=True)
class RunData:
    """One measured run (one force level) in the +x sign convention, SI units.

    Attributes:
        label: short name used in observable names (e.g. the run file's stem).
        fs_hz: sample rate (Hz).
        force: f1 on m1, shape (n,), N.
        responses: ``{channel name: (n,)}`` in the channel's unit (m/s^2, m/s, m).
        level_rms_n: r.m.s. force (N); default: computed from ``force``.
        band_hz: (lo, hi) excitation band (Hz); default (0, fs/2).
        periodic: the record is one period of a periodic excitation (the virtual rig's
            random runs, ``sim.excitation.random_force``): the time-domain simulation can
            then pre-roll with the record's own end (exact steady state).
    """

    label: str
    fs_hz: float
    force: np.ndarray
    responses: Mapping[str, np.ndarray]
    level_rms_n: float | None = None
    band_hz: tuple[float, float] | None = None
    periodic: bool = False

    def __post_init__(self):
        s = object.__setattr__
        fs = float(self.fs_hz)
        if not (math.isfinite(fs) and fs > 0):
            raise ParameterError(f"runs[{self.label}].fs_hz", "a sample rate > 0 in Hz",
                                 self.fs_hz)
        s(self, "fs_hz", fs)
        f = np.asarray(self.force, dtype=float)
        if f.ndim != 1 or f.size < 16 or not np.all(np.isfinite(f)):
            raise ParameterError(f"runs[{self.label}].force", "a finite 1-D force record "
                                 "(N) of >= 16 samples", f.shape)
        s(self, "force", f)
        resp = {}
        for k, v in dict(self.responses).items():
            a = np.asarray(v, dtype=float)
            if a.shape != f.shape or not np.all(np.isfinite(a)):
                raise ParameterError(f"runs[{self.label}].responses[{k}]",
                                     f"finite samples of shape {f.shape} like the force",
                                     a.shape)
            resp[k] = a
        if not resp:
            raise ParameterError(f"runs[{self.label}].responses", "at least one response")
        s(self, "responses", resp)
        lv = float(np.sqrt(np.mean(f**2))) if self.level_rms_n is None else \
            float(self.level_rms_n)
        if not lv > 0:
            raise ParameterError(f"runs[{self.label}].level_rms_n", "a force level > 0 N", lv)
        s(self, "level_rms_n", lv)
        b = (0.0, fs / 2.0) if self.band_hz is None else tuple(float(x) for x in self.band_hz)
        if not (len(b) == 2 and 0.0 <= b[0] < b[1] <= fs / 2.0 * (1 + 1e-12)):
            raise ParameterError(f"runs[{self.label}].band_hz", f"0 <= lo < hi <= fs/2 = "
                                 f"{fs / 2} Hz", self.band_hz)
        s(self, "band_hz", b)

    @property
    def n_samples(self) -> int:
        return int(self.force.size)


@dataclass(frozen=True)
class ResponseChannel:
    """A response sensor of the model: where it is and what it measures.

    Attributes:
        name: the key of the channel in :attr:`RunData.responses`.
        quantity: "acceleration" (m/s^2), "velocity" (m/s) or "displacement" (m).
        dof: a DOF name of the structure (``"m1"``, ``"w2"``) -- or
        location_m: a position y (m) on the beam of an FE structure (interpolated with
            the Hermite shape functions, ``sim.beam.fe.deflection``).
    """

    name: str
    quantity: str = "acceleration"
    dof: str | None = "m1"
    location_m: float | None = None

    def __post_init__(self):
        if self.quantity not in QUANTITY_ORDER:
            raise ParameterError(f"channel '{self.name}'.quantity",
                                 "one of " + ", ".join(QUANTITY_ORDER), self.quantity)
        if (self.dof is None) == (self.location_m is None):
            raise ParameterError(f"channel '{self.name}'", "exactly one of dof (a DOF "
                                 "name) and location_m (a beam position in m)")

    @property
    def order(self) -> int:
        return QUANTITY_ORDER[self.quantity]

    def weights(self, structure: LinearStructure) -> np.ndarray:
        """Weights w (B + (n_dof,)) with the sensor's motion = w . (x, v or a)."""
        n = structure.n_dof
        if self.dof is not None:
            if self.dof not in structure.dofs:
                raise ParameterError(f"channel '{self.name}'.dof", "a DOF of the structure "
                                     "(" + ", ".join(structure.dofs[:6]) + ")", self.dof)
            w = np.zeros(n)
            w[structure.dofs.index(self.dof)] = 1.0
            return w
        from sim.beam.fe import deflection
        y = np.array([float(self.location_m)])
        if structure.batch_shape in ((), (1,)):
            return np.asarray(deflection(structure, np.eye(n), y))[..., 0].reshape(n)
        res = deflection(structure, np.eye(n)[:, None, :], y)  # (n, N, 1)
        return np.moveaxis(np.asarray(res)[..., 0], 0, -1)


class RigStructure:
    """Picklable builder of the rig's :class:`LinearStructure` from free rig parameters.

    Args:
        rig: base :class:`SdofRig` or :class:`MdofRig` (fixed values applied).
        rig_params: names of free rig parameters (flat names; ``k_r`` sets k_r0 = k_rL).
        n_elements, reduction, mass: FE options of :func:`sim.beam.fe.mdof_structure`
            (default 4 elements with the paper's rotation reduction, §7).

    ``__call__(values {name: (n_sets,)})`` -> structure of batch shape (n_sets,);
    :meth:`fixed` -> the unbatched structure (no free rig parameters).
    """

    def __init__(self, rig, rig_params=(), *, n_elements: int = 4,
                 reduction: str | None = "rotations", mass: str | None = None):
        if not isinstance(rig, SdofRig | MdofRig):
            raise ParameterError("rig", "an SdofRig or MdofRig", type(rig).__name__)
        self.rig = rig
        self.rig_params = tuple(rig_params)
        self.n_elements, self.reduction, self.mass = int(n_elements), reduction, mass
        self._fixed = None

    def _build(self, rig):
        if isinstance(rig, SdofRig):
            return sdof_structure(rig)
        from sim.beam.fe import mdof_structure
        return mdof_structure(rig, self.n_elements, reduction=self.reduction, mass=self.mass)

    def fixed(self) -> LinearStructure:
        if self._fixed is None:
            self._fixed = self._build(self.rig)
        return self._fixed

    def __call__(self, values: Mapping[str, np.ndarray]) -> LinearStructure:
        if not values:
            return self.fixed()
        over = {}
        for n, v in values.items():
            for t in (("k_r0", "k_rL") if n == "k_r" else (n,)):
                over[t] = np.asarray(v, dtype=float)
        return self._build(self.rig.replace(**over))


def _label(run, i: int) -> str:
    stem = PurePath(run.file).stem if hasattr(run, "file") else f"run{i}"
    return re.sub(r"[^0-9A-Za-z_]", "_", stem) or f"run{i}"


def runs_from_dataset(ds, runs=None, channels=None, periodic=None) -> list[RunData]:
    """:class:`RunData` of the random runs of a data set (+x convention).

    Args:
        ds: :class:`sim.dataset.Dataset`.
        runs: indices or file names of the runs to use (default every random run).
        channels: response sensor names (default every motion sensor).
        periodic: whether each record is one period of a periodic force; default: True
            for the virtual rig's random runs (``meta`` has ``amplitudes``), else False.

    The level of each run is the r.m.s. of its measured force record (what the isolator
    saw), not the nominal ``level_rms_n`` of dataset.toml.
    """
    fsen = ds.force_sensor
    if fsen is None:
        raise DatasetFormatError("dataset.toml", "sensors", 'a force sensor at "m1"')
    names = [s.name for s in ds.sensors if s.quantity in QUANTITY_ORDER and s.at != "base"] \
        if channels is None else list(channels)
    sel = []
    for i, r in enumerate(ds.runs):
        if runs is None:
            if r.excitation == "random":
                sel.append(i)
        elif i in runs or r.file in runs:
            sel.append(i)
    if not sel:
        raise DatasetFormatError("dataset.toml", "runs", "at least one random run (or the "
                                 "runs selected)" if runs is None else f"the runs {runs}")
    out = []
    for i in sel:
        r = ds.runs[i]
        out.append(RunData(label=_label(r, i), fs_hz=r.sample_rate_hz,
                           force=r.plus_x(fsen.name),
                           responses={n: r.plus_x(n) for n in names},
                           level_rms_n=None, band_hz=r.band_hz,
                           periodic=(r.excitation == "random" and "amplitudes" in r.meta)
                           if periodic is None else bool(periodic)))
    return out


def rig_of_dataset(ds, overrides=None, *, reduction="rotations"):
    """``sim.dataset.rig_from_dataset(ds, **overrides)``, completed where the value is
    irrelevant: the rig's k_d (owned by the isolator, unused by the structure) defaults to
    1 N/m, and with ``reduction="rotations"`` (no rotational DOF, paper §7) a missing I2
    to 0."""
    from sim.dataset import rig_from_dataset
    over = dict(overrides or {})
    for _ in range(3):
        try:
            return rig_from_dataset(ds, **over)
        except ParameterError as e:
            if e.name == "k_d" and "k_d" not in over:
                over["k_d"] = 1.0
            elif e.name == "I2" and "I2" not in over and reduction == "rotations":
                over["I2"] = 0.0
            else:
                raise
    return rig_from_dataset(ds, **over)


def channels_from_dataset(ds, names=None) -> list[ResponseChannel]:
    """:class:`ResponseChannel` of the motion sensors of a data set (m1 or beam)."""
    out = []
    for s in ds.sensors:
        if s.quantity not in QUANTITY_ORDER or s.at == "base":
            continue
        if names is not None and s.name not in names:
            continue
        if s.at == "m1":
            out.append(ResponseChannel(s.name, s.quantity, dof="m1"))
        else:
            out.append(ResponseChannel(s.name, s.quantity, dof=None, location_m=s.location_m))
    if not out:
        raise DatasetFormatError("dataset.toml", "sensors", "at least one motion sensor at "
                                 '"m1" or "beam"')
    return out


def _as_iso(isolator) -> Isolator:
    return isolator if isinstance(isolator, Isolator) else Isolator(isolator)


class _Columns:
    """Column bookkeeping: isolator params, free rig params, extra (noise) params."""

    def __init__(self, iso: Isolator, rig_params, extra=()):
        self.iso = iso
        self.rig_params = tuple(rig_params)
        self.names = tuple(iso.param_names) + self.rig_params + tuple(extra)
        if len(set(self.names)) != len(self.names):
            raise ParameterError("param_names", "distinct parameter names", self.names)
        self.n_iso = iso.n_params

    def rig_values(self, t):
        return {n: t[:, self.n_iso + j] for j, n in enumerate(self.rig_params)}

    def valid(self, t):
        with np.errstate(all="ignore"):
            ok = np.all(np.isfinite(t), axis=1) & (self.iso.validate_theta(t[:, :self.n_iso])
                                                   == 0)
            if self.rig_params:
                ok &= np.all(t[:, self.n_iso:self.n_iso + len(self.rig_params)] > 0, axis=1)
        return ok


# ---------------------------------------------------------------------------------------
# FRF model

class FRFModel:
    """Model FRFs of rig + isolator at the runs' levels, batched over parameter sets.

    ``__call__(theta (N, P), f_hz (n_f,)) -> (H (N, n_runs, n_ch, n_f) complex, ok (N,))``
    with the responses of ``channels`` to f1 (see module doc for the methods).
    """

    def __init__(self, structure, isolator, channels, runs, *, rig_params=(),
                 frf_method="linearized", n_quad=12, tol=1e-9, simulator_options=None):
        self.iso = _as_iso(isolator)
        self.cols = _Columns(self.iso, rig_params)
        if isinstance(structure, LinearStructure):
            if rig_params:
                raise ParameterError("structure", "a builder (RigStructure) when rig "
                                     "parameters are free", type(structure).__name__)
            self._st = structure
            self.builder = None
        elif callable(structure):
            self.builder = structure
            self._st = None if rig_params else structure({})
        else:
            raise ParameterError("structure", "a LinearStructure or a RigStructure builder",
                                 type(structure).__name__)
        self.channels = tuple(channels)
        self.runs = tuple(runs)
        if frf_method not in ("linearized", "simulated"):
            raise ParameterError("frf_method", "'linearized' or 'simulated'", frf_method)
        self.linear = bool(self.iso.linear)
        self.method = "linear" if self.linear else frf_method
        self.n_quad, self.tol = int(n_quad), float(tol)
        self._lin_elems = [(e, ps) for e, ps in zip(self.iso.elements, self.iso.param_slices,
                                                    strict=True) if e.linear]
        self._sim = None
        self._sim_opts = dict(simulator_options or {})
        if self._st is not None:
            self._w = [ch.weights(self._st) for ch in self.channels]

    def structure(self, t):
        if self._st is not None:
            return self._st
        return self.builder(self.cols.rig_values(t))

    def weights(self, st):
        if st is self._st:
            return self._w
        return [ch.weights(st) for ch in self.channels]

    def _kstar_linear_part(self, th, f):
        """Complex stiffness of the isolator's linear elements, (N, n_f)."""
        total = np.zeros((th.shape[0], f.size), complex)
        for e, ps in self._lin_elems:
            if getattr(e, "_has_exact_option", False):
                total = total + e.complex_stiffness(th[:, ps], f, exact=False)
            else:
                total = total + e.complex_stiffness(th[:, ps], f)
        return total

    def kstar(self, t, f):
        """Isolator complex stiffness per set and run, (N, n_runs, n_f); ok (N,)."""
        th = t[:, :self.cols.n_iso]
        N, R = t.shape[0], len(self.runs)
        base = self._kstar_linear_part(th, f)
        if self.linear:
            return np.broadcast_to(base[:, None, :], (N, R, f.size)), np.ones(N, bool)
        from sim.linearize import LinStatus, equivalent_linearization
        st = self.structure(t)
        k_lin, c_lin = (np.asarray(a, float).reshape(N) for a in
                        self.iso.linear_coefficients(th))
        out = np.empty((N, R, f.size), complex)
        ok = np.ones(N, bool)
        w = 2.0 * np.pi * f
        for r, run in enumerate(self.runs):
            e = equivalent_linearization(st, self.iso, th, level_rms_n=run.level_rms_n,
                                         band_hz=run.band_hz, tol=self.tol, n_quad=self.n_quad)
            st_ok = (np.asarray(e.status).reshape(N) == LinStatus.OK)
            ok &= st_ok & (np.asarray(e.k_static).reshape(N) > 0)
            dk = np.asarray(e.k_eq, float).reshape(N) - k_lin
            dc = np.asarray(e.c_eq, float).reshape(N) - c_lin
            out[:, r] = base + dk[:, None] + 1j * w[None, :] * dc[:, None]
        return out, ok

    def __call__(self, t, f):
        t = np.asarray(t, float)
        N, R, C = t.shape[0], len(self.runs), len(self.channels)
        H = np.zeros((N, R, C, f.size), complex)
        ok = self.cols.valid(t)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return H, ok
        sub = t[idx]
        with np.errstate(all="ignore"):
            if self.method == "simulated":
                Hs, oks = self._simulated(sub, f)
            else:
                Hs, oks = self._linearised(sub, f)
        oks &= np.all(np.isfinite(Hs), axis=(1, 2, 3))
        H[idx] = np.where(oks[:, None, None, None], Hs, 0.0)
        ok[idx] = oks
        return H, ok

    def _linearised(self, t, f):
        ks, ok = self.kstar(t, f)  # (N, R, F)
        st = self.structure(t)
        N, n = t.shape[0], st.n_dof
        w = 2.0 * np.pi * f
        M = np.broadcast_to(st.M, (N, n, n))
        Cm = np.broadcast_to(st.C, (N, n, n))
        K = np.broadcast_to(st.K, (N, n, n))
        a = st.isolator_vector()
        aa = np.outer(a, a)
        D = (K[:, None, None] - (w**2)[None, None, :, None, None] * M[:, None, None]
             + 1j * w[None, None, :, None, None] * Cm[:, None, None]
             + ks[..., None, None] * aa)  # (N, R, F, n, n)
        rhs = np.zeros(n, complex)
        rhs[st.drive] = 1.0
        if n == 1:
            X = (1.0 / D[..., 0, 0])[..., None]
        else:
            X = np.linalg.solve(D, np.broadcast_to(rhs, D.shape[:-1])[..., None])[..., 0]
        Ws = self.weights(st)
        out = np.empty((N, ks.shape[1], len(self.channels), f.size), complex)
        for c, (ch, wv) in enumerate(zip(self.channels, Ws, strict=True)):
            wv = np.broadcast_to(wv, (N, n))
            y = np.einsum("nrfk,nk->nrf", X, wv)
            out[:, :, c] = (1j * w) ** ch.order * y
        return out, ok

    def simulator(self):
        """The :class:`calib.likelihood.timedomain.RigSimulator` of ``"simulated"``."""
        if self._sim is None:
            from .timedomain import RigSimulator
            self._sim = RigSimulator(self.builder if self._st is None else self._st,
                                     self.iso, self.channels, self.runs,
                                     rig_params=self.cols.rig_params, **self._sim_opts)
        return self._sim

    def _simulated(self, t, f):
        sim = self.simulator()
        N = t.shape[0]
        out = np.zeros((N, len(self.runs), len(self.channels), f.size), complex)
        ok = np.ones(N, bool)
        for r, run in enumerate(self.runs):
            ys, okr = sim.simulate_run(t, r)  # (N, C, n)
            ok &= okr
            k0 = self._skips[r]
            est = frf_estimate(run.force[k0:], ys[..., k0:], run.fs_hz, **self._welch)
            sel = np.searchsorted(est.f_hz, f)
            out[:, r] = est.h1[..., sel]
        return out, ok


# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _RunSpectra:
    f_hz: np.ndarray          # (n_bins,)
    h1: np.ndarray            # (n_ch, n_bins) complex
    var: np.ndarray           # (n_ch, n_bins) complex variance s^2
    coherence: np.ndarray     # (n_ch, n_bins)
    n_effective: float
    extra: dict = field(default_factory=dict)


def checked_runs(runs, channels) -> tuple[list, list]:
    """``runs`` and ``channels`` as lists, every run holding a record of every channel."""
    runs = list(runs)
    if not runs or not all(isinstance(r, RunData) for r in runs):
        raise ParameterError("runs", "a non-empty sequence of RunData", runs)
    channels = list(channels)
    for ch in channels:
        for r in runs:
            if ch.name not in r.responses:
                raise ParameterError(f"runs[{r.label}].responses", f"a record of channel "
                                     f"'{ch.name}'", sorted(r.responses))
    return runs, channels


class SpectralLikelihood(Likelihood):
    """Complex Gaussian likelihood of measured H1 FRFs with the Bendat-Piersol variance.

    Args:
        runs: sequence of :class:`RunData` (one per force level).
        structure: the rig without its isolator: a :class:`LinearStructure` or a
            :class:`RigStructure` builder (needed when ``rig_params`` are free).
        isolator: ``sim.effects`` Element / Isolator (``paper_model()``, ``linear_model()``).
        channels: :class:`ResponseChannel` per response used (keys of ``RunData.responses``).
        rig_params: free rig parameter names (columns after the isolator's).
        band_hz: (lo, hi) analysis band (Hz), default (5, 100).
        nperseg: Welch segment length in samples (default 4 s of samples: 0.25 Hz
            resolution, as the paper's 48 x 4 s averages); overlap: segment overlap.
        bin_stride: keep every ``bin_stride``-th bin (module doc: independence).
        chain: None, or keyword arguments of :func:`sim.measure.process_paper_chain`
            (e.g. ``{"factor": 8}``) applied to raw records before the spectra.
        frf_method: for non-linear isolators "linearized" (default, fast, approximate)
            or "simulated" (exact, a time simulation per set and level; module doc);
            ignored for linear isolators (exact linear FRF).
        min_rel_sd: floor of s / |H1| (default 1e-4).
        noise: "student-t" (default) or "gaussian" (module doc).
        skip_s: seconds dropped at the start of every record before the spectra; default
            None: 0 for periodic records, else (``frf_method="simulated"``, whose
            simulations start from rest) the simulator's settling time.
        simulator_options: options of :class:`calib.likelihood.timedomain.RigSimulator`
            for ``frf_method="simulated"``.

    ``param_names``: the isolator's parameters, then ``rig_params``.
    """

    def __init__(self, runs: Sequence[RunData], structure, isolator, channels, *,
                 rig_params=(), band_hz=(5.0, 100.0), nperseg: int | None = None,
                 overlap: float = 0.5, window="hann", bin_stride: int = 2, chain=None,
                 frf_method: str = "linearized", min_rel_sd: float = 1e-4, n_quad: int = 12,
                 tol: float = 1e-9, simulator_options=None, noise: str = "student-t",
                 skip_s: float | None = None):
        runs, channels = checked_runs(runs, channels)
        if noise not in ("student-t", "gaussian"):
            raise ParameterError("noise", "'student-t' or 'gaussian'", noise)
        self.noise = noise
        if int(bin_stride) != bin_stride or bin_stride < 1:
            raise ParameterError("bin_stride", "an integer >= 1", bin_stride)
        lo, hi = (float(b) for b in band_hz)
        if not 0 <= lo < hi:
            raise ParameterError("band_hz", "0 <= lo < hi (Hz)", band_hz)
        if chain is not None:
            runs = [_apply_chain(r, chain) for r in runs]
        self.runs = tuple(runs)
        self.channels = tuple(channels)
        self.band_hz = (lo, hi)
        self.min_rel_sd = float(min_rel_sd)
        self.model = FRFModel(structure, isolator, self.channels, self.runs,
                              rig_params=rig_params, frf_method=frf_method, n_quad=n_quad,
                              tol=tol, simulator_options=simulator_options)
        spectra, welch, skips = [], [], []
        for r in self.runs:
            sk = skip_s if skip_s is not None else (
                0.0 if r.periodic or self.model.method != "simulated"
                else self.model.simulator().preroll_s)
            k0 = int(round(float(sk) * r.fs_hz))
            skips.append(k0)
            nps = int(round(4.0 * r.fs_hz)) if nperseg is None else int(nperseg)
            nps = min(nps, r.n_samples - k0)
            kw = dict(nperseg=nps, window=window, overlap=overlap)
            welch.append(kw)
            Y = np.stack([r.responses[ch.name][k0:] for ch in self.channels])
            est = frf_estimate(r.force[k0:], Y, r.fs_hz, **kw)
            sel = np.flatnonzero((est.f_hz >= lo) & (est.f_hz <= hi))[::int(bin_stride)]
            if sel.size == 0:
                raise ParameterError("band_hz", f"a band containing FRF bins of run "
                                     f"'{r.label}' (resolution {r.fs_hz / nps:g} Hz, up to "
                                     f"{r.fs_hz / 2:g} Hz)", band_hz)
            nd = float(est.n_effective)
            if not nd > 1.0:
                raise ParameterError("nperseg", f"segments giving > 1 effective average for "
                                     f"run '{r.label}' (n_eff = {nd:.2f})", nps)
            h = est.h1[:, sel]
            coh = est.coherence[:, sel]
            std = est.h1_std[:, sel]
            var = 2.0 * std**2 * nd / (nd - 1.0)
            var = np.maximum(np.where(np.isfinite(var), var, np.inf),
                             (self.min_rel_sd * np.abs(h)) ** 2)
            if not np.all(np.isfinite(var) & (var > 0)):
                raise DatasetFormatError(r.label, "coherence", "coherence > 0 at every "
                                         "analysed bin (a response with no signal?)")
            spectra.append(_RunSpectra(est.f_hz[sel], h, var, coh, nd))
        self.spectra = tuple(spectra)
        self._welch = tuple(welch)
        self.model._welch = welch[0]
        self.model._skips = skips
        if self.model.method == "simulated" and \
                len({tuple(sorted(w.items())) for w in welch}) > 1:
            raise ParameterError("nperseg", "the same Welch segments for every run with "
                                 "frf_method='simulated'")
        self.param_names = self.model.cols.names
        self._names = [[f"H_{ch.name}_{r.label}" for ch in self.channels] for r in self.runs]
        self._grids = self._common_grids()

    @classmethod
    def from_dataset(cls, dataset, isolator, *, rig=None, rig_overrides=None, rig_params=(),
                     runs=None, channels=None, n_elements: int = 4, reduction="rotations",
                     **options):
        """Build from a :class:`sim.dataset.Dataset` (its random runs and motion sensors).

        ``rig`` defaults to :func:`rig_of_dataset` (``rig_overrides``, e.g.
        ``{"zeta_beam": 0.02}``, complete it); the m.d.o.f. beam is the FE model with
        ``n_elements`` elements and ``reduction``.
        """
        rig = rig_of_dataset(dataset, rig_overrides, reduction=reduction) if rig is None \
            else rig
        chans = channels_from_dataset(dataset, channels)
        rd = runs_from_dataset(dataset, runs, [c.name for c in chans])
        st = RigStructure(rig, rig_params, n_elements=n_elements, reduction=reduction)
        return cls(rd, st if rig_params else st.fixed(), isolator, chans,
                   rig_params=rig_params, **options)

    def _common_grids(self):
        """Frequency bins per run (the model is evaluated on their union once)."""
        allf = np.unique(np.concatenate([s.f_hz for s in self.spectra]))
        return allf, [np.searchsorted(allf, s.f_hz) for s in self.spectra]

    # model -------------------------------------------------------------------------------
    def predict_frf(self, theta_full):
        """Model FRFs ``{name: (N, n_bins) complex}`` and ok (N,)."""
        t = self._check_theta(theta_full)
        allf, pos = self._grids
        H, ok = self.model(t, allf)
        out = {}
        for r in range(len(self.runs)):
            for c in range(len(self.channels)):
                out[self._names[r][c]] = H[:, r, c][:, pos[r]]
        return out, ok

    def log_likelihood_pointwise(self, theta_full):
        """(N, P) -> (N, n_obs): per bin two terms (real, imaginary part; each half of the
        bin's log density), -inf rows where invalid."""
        t = self._check_theta(theta_full)
        Hm, ok = self.predict_frf(t)
        blocks = []
        for r, sp in enumerate(self.spectra):
            m = sp.n_effective - 1.0
            for c in range(len(self.channels)):
                d = sp.h1[c][None, :] - Hm[self._names[r][c]]
                v = sp.var[c][None, :]
                if self.noise == "gaussian":
                    base = -0.5 * (_LOG_PI + np.log(v))  # -0.5 log(pi s^2) per part
                    ll = np.stack([base - d.real**2 / v, base - d.imag**2 / v], axis=-1)
                else:
                    lb = -_LOG_PI - np.log(v) - (m + 1.0) * np.log1p(
                        (d.real**2 + d.imag**2) / (m * v))
                    ll = np.repeat(0.5 * lb[..., None], 2, axis=-1)
                blocks.append(ll.reshape(t.shape[0], -1))
        out = np.concatenate(blocks, axis=1)
        out[~ok] = -np.inf
        return out

    def predict(self, theta_full, rng=None):
        """``{H_<ch>_<run>: (N, n_bins, 2)}``: model FRF (rng None) or a replicated H1 drawn
        from the noise model (posterior predictive); NaN rows where invalid."""
        Hm, ok = self.predict_frf(theta_full)
        g = None if rng is None else np.random.default_rng(rng)
        out = {}
        for r, sp in enumerate(self.spectra):
            m = sp.n_effective - 1.0
            for c in range(len(self.channels)):
                n = self._names[r][c]
                h = Hm[n]
                if g is not None:
                    v = np.broadcast_to(sp.var[c], h.shape)
                    if self.noise == "student-t":
                        v = v * m / g.gamma(m, 1.0, size=h.shape)
                    s = np.sqrt(v / 2.0)
                    h = h + s * (g.standard_normal(h.shape) + 1j * g.standard_normal(h.shape))
                v = np.stack([h.real, h.imag], axis=-1)
                v[~ok] = np.nan
                out[n] = v
        return out

    # data --------------------------------------------------------------------------------
    def observed(self):
        out = {}
        for r, sp in enumerate(self.spectra):
            for c in range(len(self.channels)):
                out[self._names[r][c]] = np.stack([sp.h1[c].real, sp.h1[c].imag], axis=-1)
        return out

    def obs_dims(self):
        return {self._names[r][c]: [f"freq_{self.runs[r].label}", "part"]
                for r in range(len(self.runs)) for c in range(len(self.channels))}

    def coords(self):
        out = {f"freq_{run.label}": sp.f_hz for run, sp in zip(self.runs, self.spectra,
                                                               strict=True)}
        out["part"] = np.array(["re", "im"])
        return out

    def constant_data(self):
        out = {}
        for run, sp in zip(self.runs, self.spectra, strict=True):
            out[f"level_rms_n_{run.label}"] = np.array(run.level_rms_n)
            for c, ch in enumerate(self.channels):
                out[f"sd_{ch.name}_{run.label}"] = np.sqrt(sp.var[c])
                out[f"coherence_{ch.name}_{run.label}"] = sp.coherence[c]
            out[f"n_effective_{run.label}"] = np.array(sp.n_effective)
        return out

    def constant_dims(self):
        d = {}
        for run in self.runs:
            d[f"level_rms_n_{run.label}"] = []
            d[f"n_effective_{run.label}"] = []
            for ch in self.channels:
                d[f"sd_{ch.name}_{run.label}"] = [f"freq_{run.label}"]
                d[f"coherence_{ch.name}_{run.label}"] = [f"freq_{run.label}"]
        return d

    def residuals(self, theta_full):
        """Standardised complex residuals (H1 - H) / s per observable, (N, n_bins)."""
        Hm, _ = self.predict_frf(theta_full)
        return {self._names[r][c]: (sp.h1[c] - Hm[self._names[r][c]]) / np.sqrt(sp.var[c])
                for r, sp in enumerate(self.spectra) for c in range(len(self.channels))}


def _apply_chain(run: RunData, chain) -> RunData:
    sig = {"__force__": run.force, **run.responses}
    out, fs = process_paper_chain(sig, run.fs_hz, **dict(chain))
    f = out.pop("__force__")
    hi = min(run.band_hz[1], fs / 2.0)
    return RunData(run.label, fs, f, out, run.level_rms_n, (min(run.band_hz[0], hi * 0.999),
                                                            hi), False)
