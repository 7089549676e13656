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
  Bouc-Wen elements enter by Wen's linearisation as the complex stiffness
  k_bw C_e i w / (i w - K_e) (``EquivalentLinear.hysteretic_stiffness``). Against the
  virtual rig of studies/plans/hidden_bouc_wen.toml (k_bw = 4 kN/m of 85 kN/m, z_max =
  33 um) the modal-fit f_n of the model FRF and of the simulated H1 agree within 0.05 Hz
  and zeta within 3 % at every level (0.1-2 N), and the MAP recovers k_bw within 1 sd
  from the three levels with sigma_dx <= z_max / 2 (0.1-0.6 N); with the saturated
  levels (1-2 N, sigma_dx up to 1.5 z_max) k_bw is biased 16 % low (10 posterior sd;
  tests/unit/test_spectral_bouc_wen.py). Isolators that ``sim.linearize.supports``
  refuses (Berg friction) raise a ParameterError at construction: use ``"simulated"``.

Invalid parameter sets (out of the isolator's bounds, a non-converged, non-physical or
multi-valued linearisation, an unstable simulation) give a row of -inf, never NaN.
Observables: ``H_<sensor>_<run>`` of shape (n_bins, 2) (real, imaginary part; unit of the
FRF, e.g. m/(s^2 N) for an accelerometer), coordinates ``freq_<run>`` (Hz) and ``part``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sim.errors import DatasetFormatError, ParameterError
from sim.measure import frf_estimate

from ._spectral_data import (
    QUANTITY_ORDER,
    ResponseChannel,
    RigStructure,
    RunData,
    _apply_chain,
    _as_iso,  # noqa: F401 -- re-exported (calib.likelihood.timedomain imports it here)
    _Columns,  # noqa: F401 -- re-exported, likewise
    channels_from_dataset,
    checked_runs,
    rig_of_dataset,
    runs_from_dataset,
)
from ._spectral_frf import FRFModel
from .base import Likelihood

__all__ = ["RunData", "ResponseChannel", "RigStructure", "FRFModel", "SpectralLikelihood",
           "runs_from_dataset", "channels_from_dataset", "rig_of_dataset", "checked_runs",
           "QUANTITY_ORDER"]

_LOG_PI = math.log(math.pi)


@dataclass(frozen=True)
class _RunSpectra:
    f_hz: np.ndarray          # (n_bins,)
    h1: np.ndarray            # (n_ch, n_bins) complex
    var: np.ndarray           # (n_ch, n_bins) complex variance s^2
    coherence: np.ndarray     # (n_ch, n_bins)
    n_effective: float
    extra: dict = field(default_factory=dict)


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

    @property
    def observable_names(self) -> list:
        """``[run][channel]`` observable names (``H_<channel>_<run>``)."""
        return self._names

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
