"""Time-domain (output-error) likelihood: simulate the rig with the measured force.

Model (paper §7, the procedure after Eq. 8: "the excitation f1(t) on m1 of the non-linear
model is set equal to the measured f1(t)"). For every parameter set the rig (Eq. 7, the
isolator's composition of effects) is integrated by the compiled exponential integrator
(:func:`sim.integrate.simulate_batch`, all walkers of a call at once) driven by the
measured force of each run, and the simulated responses of the response channels are
compared with the measured ones:

    y_c[k] = yhat_c[k; theta] + e_c[k],   e_c[k] ~ N(0, sigma_c^2) i.i.d.,

with one free noise sd ``sigma_<channel>`` per channel (unit of the channel; give it a
half-normal prior, :meth:`TimeDomainLikelihood.noise_params`).

Discretisation (:class:`RigSimulator`). The measured force, sampled at fs, is interpolated
to the integration rate r fs (``oversample`` r): by zero-padding its DFT for periodic
records (exact band-limited interpolation of one period of a periodic excitation, e.g.
``sim.excitation.random_force``), otherwise by a polyphase FIR
(``scipy.signal.resample_poly``). The integrator treats the input as piecewise linear
between fine samples (relative FRF error ~ (pi f / (r fs))^2 / 3 at worst, 0.5 % at 50 Hz
for r fs = 1024 Hz). Default ``oversample="auto"``: for a stateless isolator one order-4
integration (``order=4``, quintic force input, exponential AM4 remainder); with internal
states (whose integration stays at order 3) the order-3 model Richardson-extrapolated,
yhat = (4 y_2r - y_r) / 3 (``extrapolate``; the h^2 term cancels). r is the smallest
power of two whose step-halving change of the model records at the reference parameters
is below ``oversample_tol`` (0.1) in the noise-sd norm of the *whole* data (a bound on the
bias of every parameter in posterior sd), chosen at construction, re-checked at the MAP
by ``calibrate`` (:meth:`TimeDomainLikelihood.prepare_at`) and reported in
``RigSimulator.oversample_check`` (+ a log line, + ``constant_data()["oversample"]``); see
:mod:`calib.likelihood._td_oversample`. On the 5 x 32-s benchmark set both schemes need
r = 16 at the true parameters, the order-4 one at ~1/3 of the cost per set
(``benchmarks/bench_td_order4.py``; Eq. 8's dx |dx| is only C^1 in time, which floors the
convergence at ~8 per halving whatever the scheme). An integer ``oversample`` is the plain
first-order-hold model at r (``extrapolate=True`` to extrapolate it). Long, high-SNR records
need it: 5 x 16 s at 256 Hz, 2 mm/s^2 noise -- plain r = 4 biases c by 160 sd, plain
"auto" needs r = 256, the extrapolated model r = 8 (+ 16): 10x fewer steps. Periodic records
pre-roll with the record's own end (``preroll_s``, default ln(1e6) / slowest decay rate of
the linear part at a reference parameter set, 0.5-20 s), so the simulated record is in the
same steady state as the measured one; non-periodic records start at rest and their first
``skip_s`` seconds are not compared (default: the pre-roll time, the settling time of the
linear part). The fine response is low-passed and decimated back to fs (ideal DFT brick
wall for periodic records, polyphase FIR otherwise).

Optional decimation (``decimate`` q): measured and simulated responses are low-passed at
fs / (2 q) by the same ideal DFT brick wall (periodic records) or FIR, then decimated.
White sensor noise stays white at fs / q (its DFT bins are independent), with variance
noise_rms^2 / q: the sigma parameters are the noise sd *at the compared rate*. Fewer samples,
the same information in the band below fs / (2 q) (the response of the rigs above ~100 Hz
carries almost none).

Per-observation log-likelihood per *block*: the record (after ``skip_s``) is cut into
blocks of ``block_s`` seconds (default 1 s; a trailing partial block is dropped) and each
block's Gaussian log density is one pointwise term. Per-sample terms would be ~10^4-10^5
columns per walker and step (gigabytes of emcee blobs, useless for LOO); per-block sums
keep LOO / WAIC meaningful for time-localised misfit (a transient, a drift, a clipped
block) at a few hundred columns.

Invalid sets (isolator parameters out of bounds, a free rig parameter <= 0, sigma <= 0,
any integration status other than OK -- DIVERGED, MULTIVALUED, UNSTABLE_STEP) give a row
of -inf, never NaN.

Cost: one integration step per fine sample, per set and run (~0.1-0.2 us per step on the
s.d.o.f. and 4-element m.d.o.f. rigs, 2 threads): 32 walkers x 5 levels x 32 s at 1024 Hz
are ~5 M steps, ~0.6 s per log-posterior call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sim.effects import Param, Prior
from sim.errors import ParameterError
from sim.integrate import Status, simulate_batch
from sim.structure import LinearStructure

from ._td_oversample import (
    _brickwall,
    _fir_down,
    _upsample,
    check_noise_sd,
    choose_oversample,
    recheck_oversample,
)
from .base import Likelihood
from .spectral import (
    RigStructure,
    RunData,
    _as_iso,
    _Columns,
    channels_from_dataset,
    checked_runs,
    rig_of_dataset,
    runs_from_dataset,
)

__all__ = ["RigSimulator", "TimeDomainLikelihood"]

_LOG_2PI = math.log(2.0 * math.pi)
_PREROLL_MIN_S, _PREROLL_MAX_S = 0.5, 20.0


class RigSimulator:
    """Responses of rig + isolator to the runs' measured forces, batched over theta.

    Args:
        structure: :class:`LinearStructure` or :class:`RigStructure` builder.
        isolator: ``sim.effects`` Element / Isolator.
        channels: :class:`calib.likelihood.spectral.ResponseChannel` sequence.
        runs: :class:`RunData` sequence.
        rig_params: free rig parameter names (columns after the isolator's).
        oversample: integration rate / sample rate r (integer >= 1) or "auto" (default;
            module doc): the chosen r is ``self.r``, the check ``self.oversample_check``.
        extrapolate: Richardson model (4 y_2r - y_r) / 3 (two integrations, at r and 2 r);
            default: True for "auto" at order 3, False otherwise (an error with order 4).
        order: integration scheme (``simulate_batch``); default None: 4 (one integration,
            quintic force input, ``force_degree`` 5 unless given) for "auto" with a
            stateless isolator, else 3 (Richardson-extrapolated under "auto").
        substeps, force_degree, max_abs_dx, max_abs_x: passed to ``simulate_batch``
            (module doc of :mod:`sim.integrate.compiled`).
        preroll_s: pre-roll of periodic records (s); default from ``reference_theta``.
        reference_theta: isolator parameters for the default pre-roll and the "auto"
            check (default ``isolator.default_theta()``; the rig at its nominal values).
        threads: integrator threads (default: all cores).
        noise_sd: "auto" check: noise sd per channel at the sample rate fs (channel
            units; a number or one per channel); default: the r.m.s. residual at the
            reference parameters (an upper bound, ``_td_oversample``).
        oversample_tol: "auto" threshold of the step-halving change in noise-sd norm.
        max_oversample: largest r tried by "auto" (a power of two; 512).

    ``simulate_run(theta_full (N, P), i) -> (y (N, n_channels, n) at fs, ok (N,))`` for
    run index i.
    """

    def __init__(self, structure, isolator, channels, runs, *, rig_params=(),
                 oversample: int | str = "auto", substeps=None, order=None,
                 max_abs_dx=None, max_abs_x: float = 1.0, preroll_s=None,
                 reference_theta=None, threads=None, noise_sd=None,
                 oversample_tol: float = 0.1, max_oversample: int = 512, extrapolate=None,
                 force_degree=None):
        self.iso = _as_iso(isolator)
        self.cols = _Columns(self.iso, rig_params)
        if isinstance(structure, LinearStructure):
            if rig_params:
                raise ParameterError("structure", "a builder (RigStructure) when rig "
                                     "parameters are free", type(structure).__name__)
            self._st, self.builder = structure, None
        elif callable(structure):
            self.builder = structure
            self._st = None if rig_params else structure({})
        else:
            raise ParameterError("structure", "a LinearStructure or a RigStructure builder",
                                 type(structure).__name__)
        auto = isinstance(oversample, str) and oversample == "auto"
        if not auto and (isinstance(oversample, bool | str) or int(oversample) != oversample
                         or oversample < 1):
            raise ParameterError("oversample", '"auto" or an integer >= 1 (integration '
                                 'rate / fs)', oversample)
        self.channels, self.runs = tuple(channels), tuple(runs)
        noise_sd = check_noise_sd(noise_sd, len(self.channels))
        self.oversample_tol, self.max_oversample = oversample_tol, max_oversample
        if order is None:
            # "auto" + stateless isolator: one order-4 integration (quintic force input)
            # passes the same check at the same r as the order-3 Richardson pair at ~1/3
            # of the cost (benchmarks/bench_td_order4.py); the order-4 scheme keeps its
            # internal states at order 3, so isolators with states keep Richardson
            order = 4 if auto and self.iso.n_states == 0 else 3
            if order == 4 and force_degree is None:
                force_degree = 5
        if extrapolate is None:
            extrapolate = auto and order != 4
        if extrapolate and order == 4:
            raise ParameterError("extrapolate", "False with order=4 (the Richardson model "
                                 "(4 y_2r - y_r) / 3 cancels an h^2 term; order 4 has none)",
                                 extrapolate)
        self.extrapolate, self.order = bool(extrapolate), order
        self.kw = dict(substeps=substeps, order=order, max_abs_dx=max_abs_dx,
                       max_abs_x=max_abs_x, threads=threads, force_degree=force_degree)
        orders = {ch.order for ch in self.channels}
        self.record = tuple(k for k, o in (("x", 0), ("v", 1), ("a", 2)) if o in orders)
        self.preroll_s = self._default_preroll(reference_theta) if preroll_s is None \
            else float(preroll_s)
        self._fines, self._refs = {}, {}
        if self._st is not None:
            self._w = [np.asarray(ch.weights(self._st)) for ch in self.channels]
        if auto:
            self.r, self.oversample_check = choose_oversample(
                lambda r: self._reference_model(reference_theta, r),
                [np.stack([run.responses[ch.name] for ch in self.channels])
                 for run in self.runs], noise_sd, oversample_tol, max_oversample)
        else:
            self.r = int(oversample)
            self.oversample_check = {"mode": "given", "oversample": self.r}
        self.oversample_check["extrapolate"] = self.extrapolate
        self.oversample_check["order"] = self.order
        self._fine = self._fine_for(self.r)
        self._fine2 = self._fine_for(2 * self.r) if self.extrapolate else None
        self._fines, self._refs = {}, {}  # the check's other rates are not needed any more

    def _fine_for(self, r: int):
        """Per run: (force on the grid r fs with the periodic pre-roll, n_pre)."""
        if r in self._fines:
            return self._fines[r]
        out = []
        for run in self.runs:
            u = _upsample(run.force, r, run.periodic)
            n_pre = int(round(self.preroll_s * r * run.fs_hz)) if run.periodic else 0
            if n_pre:
                reps = -(-n_pre // u.size)
                u = np.concatenate([np.tile(u, reps)[-n_pre:], u])
            out.append((np.ascontiguousarray(u), n_pre))
        self._fines[r] = out
        return out

    def _reference_model(self, theta, r: int):
        """The model's records at oversample r (plain or extrapolated) at the reference."""
        y1, ok1 = self._reference_records(theta, r)
        if not self.extrapolate:
            return y1, ok1
        y2, ok2 = self._reference_records(theta, 2 * r)
        return [(4.0 * b - a) / 3.0 for a, b in zip(y1, y2, strict=True)], ok1 and ok2

    def _reference_records(self, theta, r: int):
        """Channel records [(C, n)] of every run at the reference isolator parameters and
        the nominal rig, integrated at r fs; and whether every run simulated (cached)."""
        if r in self._refs:
            return self._refs[r]
        st = self._st if self._st is not None else self.builder({})
        th = self.iso.default_theta() if theta is None else np.asarray(theta, float)
        W = [np.asarray(ch.weights(st)) for ch in self.channels]
        fine = self._fine_for(r)
        out, ok = [], True
        for i in range(len(self.runs)):
            y, good = self._records(st, W, th[None, :], i, r, fine[i])
            out.append(y[0])
            ok = ok and bool(good[0]) and bool(np.all(np.isfinite(y)))
        self._refs[r] = out, ok
        return out, ok

    def _records(self, st, W, th_iso, i: int, r: int, fine):
        """(y (N, C, n) at fs, simulation OK (N,)) of run i for isolator rows th_iso."""
        run = self.runs[i]
        n = run.n_samples
        u, n_pre = fine
        b = simulate_batch(st, self.iso, th_iso, u, r * run.fs_hz, record=self.record,
                           **self.kw)
        good = b.status == Status.OK
        arrays = {0: b.x, 1: b.v, 2: b.a}
        y = np.zeros((th_iso.shape[0], len(self.channels), n))
        for c, (ch, w) in enumerate(zip(self.channels, W, strict=True)):
            A = arrays[ch.order][:, n_pre:n_pre + r * n]
            yf = A @ w if w.ndim == 1 else np.einsum("nkd,nd->nk", A, w)
            ys = _brickwall(yf, r, n) if run.periodic else _fir_down(yf, r, n)
            y[:, c] = np.where(good[:, None], ys, 0.0)
        return y, good

    def _default_preroll(self, theta):
        st = self._st if self._st is not None else self.builder({})
        th = self.iso.default_theta() if theta is None else np.asarray(theta, float)
        k, c = (float(np.asarray(a).reshape(-1)[0]) for a in
                self.iso.linear_coefficients(th[None, :]))
        n = st.n_dof
        a = st.isolator_vector()
        M = np.asarray(st.M).reshape(-1, n, n)[0]
        K = np.asarray(st.K).reshape(-1, n, n)[0] + k * np.outer(a, a)
        C = np.asarray(st.C).reshape(-1, n, n)[0] + c * np.outer(a, a)
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
        rates = -np.linalg.eigvals(A).real
        rates = rates[rates > 1e-9]
        t = math.log(1e6) / rates.min() if rates.size else _PREROLL_MAX_S
        return float(min(max(t, _PREROLL_MIN_S), _PREROLL_MAX_S))

    def recheck_oversample(self, t):
        """Re-run the "auto" rate check at the parameter row ``t`` (isolator, then rig
        parameters, as :meth:`simulate_run`; e.g. the MAP) and raise the rate if it fails
        there (:func:`calib.likelihood._td_oversample.recheck_oversample`). Returns its
        report, also stored as ``oversample_check["recheck"]``; None when the rate was
        given or never checked (no noise sd known)."""
        chk = self.oversample_check
        if chk.get("mode") != "auto" or "noise_sd" not in chk:
            return None
        t = np.asarray(t, float).reshape(1, -1)
        if not bool(self.cols.valid(t)[0]):
            return None
        st = self.structure(t)
        W = self._w if st is self._st else [np.asarray(ch.weights(st))
                                            for ch in self.channels]
        th = t[:, :self.cols.n_iso]
        self._fines = {self.r: self._fine}
        if self.extrapolate:
            self._fines[2 * self.r] = self._fine2

        def records(r):
            out, ok = [], True
            for i in range(len(self.runs)):
                y, g = self._records(st, W, th, i, r, self._fine_for(r)[i])
                if self.extrapolate:
                    y2, g2 = self._records(st, W, th, i, 2 * r, self._fine_for(2 * r)[i])
                    y, g = (4.0 * y2 - y) / 3.0, g & g2
                out.append(y[0])
                ok = ok and bool(g[0]) and bool(np.all(np.isfinite(y)))
            return out, ok

        r, rep = recheck_oversample(records, self.r, np.asarray(chk["noise_sd"]),
                                    self.oversample_tol, self.max_oversample)
        if r != self.r:
            self.r = r
            self._fine = self._fine_for(r)
            self._fine2 = self._fine_for(2 * r) if self.extrapolate else None
        self._fines = {}
        chk["recheck"] = rep
        chk["oversample"] = self.r
        return rep

    def structure(self, t):
        return self._st if self._st is not None else self.builder(self.cols.rig_values(t))

    def simulate_run(self, t, r: int):
        """Simulated channel records of run ``r`` at its sample rate; see class doc."""
        t = np.asarray(t, float)
        run = self.runs[r]
        N, n = t.shape[0], run.n_samples
        y = np.zeros((N, len(self.channels), n))
        ok = self.cols.valid(t)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return y, ok
        sub = t[idx]
        st = self.structure(sub)
        W = self._w if st is self._st else [np.asarray(ch.weights(st))
                                            for ch in self.channels]
        th = sub[:, :self.cols.n_iso]
        yr, good = self._records(st, W, th, r, self.r, self._fine[r])
        if self.extrapolate:
            # Richardson: the h^2 term of the first-order-hold error cancels
            y2, good2 = self._records(st, W, th, r, 2 * self.r, self._fine2[r])
            yr, good = (4.0 * y2 - yr) / 3.0, good & good2
        y[idx] = yr
        ok[idx] = good & np.all(np.isfinite(y[idx]), axis=(1, 2))
        y[~ok] = 0.0
        return y, ok


class TimeDomainLikelihood(Likelihood):
    """Output-error Gaussian likelihood of measured responses (module doc).

    Args:
        runs: :class:`RunData` sequence (one per force level or test).
        structure: :class:`LinearStructure` or :class:`RigStructure` builder.
        isolator: ``sim.effects`` Element / Isolator.
        channels: :class:`ResponseChannel` sequence (keys of ``RunData.responses``).
        rig_params: free rig parameter names.
        noise_names: names of the noise sd parameters, one per channel (default
            ``sigma_<channel>``; a name may be shared by channels of one unit).
        block_s: block length of the pointwise terms (s).
        decimate: compare at fs / decimate (module doc).
        skip_s: seconds dropped at the start of every record; default None: 0 for
            periodic records, the simulator's pre-roll (settling) time for the others,
            which start from rest.
        **simulator: options of :class:`RigSimulator` (oversample -- default "auto" --,
            noise_sd, oversample_tol, preroll_s, ...).

    ``param_names``: isolator parameters, ``rig_params``, then the noise sds.
    """

    def __init__(self, runs: Sequence[RunData], structure, isolator, channels, *,
                 rig_params=(), noise_names=None, block_s: float = 1.0, decimate: int = 1,
                 skip_s: float | None = None, **simulator):
        runs, channels = checked_runs(runs, channels)
        if isinstance(decimate, bool) or int(decimate) != decimate or decimate < 1:
            raise ParameterError("decimate", "an integer >= 1", decimate)
        self.q = int(decimate)
        noise_names = [f"sigma_{ch.name}" for ch in channels] if noise_names is None \
            else list(noise_names)
        if len(noise_names) != len(channels):
            raise ParameterError("noise_names", f"{len(channels)} names (one per channel)",
                                 noise_names)
        self.noise_names = tuple(noise_names)
        uniq = tuple(dict.fromkeys(noise_names))
        self.runs, self.channels = tuple(runs), tuple(channels)
        self.sim = RigSimulator(structure, isolator, channels, runs, rig_params=rig_params,
                                **simulator)
        iso_rig = self.sim.cols.names
        clash = [n for n in uniq if n in iso_rig]
        if clash:
            raise ParameterError(clash[0], "a noise sd name distinct from the model "
                                 "parameters")
        self.param_names = iso_rig + uniq
        self._sig_col = [self.param_names.index(n) for n in noise_names]
        self.skip_s = None if skip_s is None else float(skip_s)
        self.block_s = float(block_s)
        self._layout, self._obs = [], []
        for run in self.runs:
            fs = run.fs_hz / self.q
            sk = self.skip_s if self.skip_s is not None else \
                (0.0 if run.periodic else self.sim.preroll_s)
            skip = int(round(sk * fs))
            L = int(round(self.block_s * fs))
            n_dec = run.n_samples // self.q
            nb = (n_dec - skip) // L if L >= 1 else 0
            if nb < 1:
                raise ParameterError("block_s", f"blocks of >= 1 sample fitting at least once "
                                     f"in run '{run.label}' ({(n_dec - skip) / fs:g} s after "
                                     f"skip_s at {fs:g} Hz)", block_s)
            self._layout.append((skip, L, nb, fs))
            ys = np.stack([run.responses[ch.name] for ch in self.channels])
            self._obs.append(self._reduce(ys, run, skip, L, nb))  # (C, nb, L)
        self._names = [[f"y_{ch.name}_{r.label}" for ch in self.channels] for r in self.runs]

    @classmethod
    def from_dataset(cls, dataset, isolator, *, rig=None, rig_overrides=None, rig_params=(),
                     runs=None, channels=None, n_elements: int = 4, reduction="rotations",
                     periodic=None, **options):
        """Build from a :class:`sim.dataset.Dataset` (its random runs, motion sensors);
        ``rig`` defaults to :func:`calib.likelihood.spectral.rig_of_dataset`. The "auto"
        oversample check uses the sensors' declared ``noise_rms`` as ``noise_sd`` when
        every response channel declares one > 0 (and no ``noise_sd`` is given)."""
        rig = rig_of_dataset(dataset, rig_overrides, reduction=reduction) if rig is None \
            else rig
        chans = channels_from_dataset(dataset, channels)
        sens = {s.name: getattr(s, "noise_rms", None) for s in dataset.sensors}
        declared = [sens.get(c.name) for c in chans]
        if "noise_sd" not in options and all(d is not None and d > 0 for d in declared):
            options["noise_sd"] = declared
        rd = runs_from_dataset(dataset, runs, [c.name for c in chans], periodic=periodic)
        st = RigStructure(rig, rig_params, n_elements=n_elements, reduction=reduction)
        return cls(rd, st if rig_params else st.fixed(), isolator, chans,
                   rig_params=rig_params, **options)

    def _reduce(self, y, run, skip, L, nb):
        """(..., n) at fs -> (..., nb, L) at fs / q after skip."""
        n_dec = run.n_samples // self.q
        if self.q > 1:
            y = _brickwall(y[..., :n_dec * self.q], self.q, n_dec) if run.periodic else \
                _fir_down(y, self.q, n_dec)
        y = y[..., skip:skip + nb * L]
        return y.reshape(y.shape[:-1] + (nb, L))

    def noise_params(self, scale=None) -> list[Param]:
        """Half-normal prior ``Param`` of every noise sd, scale = the r.m.s. of the channel's
        measured signal (a weakly informative bound) unless ``scale`` is given."""
        out = []
        for n in dict.fromkeys(self.noise_names):
            c = self.noise_names.index(n)
            rms = float(np.sqrt(np.mean([np.mean(o[c] ** 2) for o in self._obs])))
            s = float(scale) if scale is not None else rms
            unit = {0: "m", 1: "m/s", 2: "m/s^2"}[self.channels[c].order]
            out.append(Param(n, unit, f"noise sd of channel {self.channels[c].name} at the "
                             f"compared rate", s / 10, (0.0, math.inf),
                             Prior("halfnormal", (s,)), (True, False)))
        return out

    def prepare_at(self, theta_full):
        """At the MAP: the "auto" integration rate re-checked there and raised if the
        construction's (checked at the reference parameters) fails
        (:meth:`RigSimulator.recheck_oversample`)."""
        t = self._check_theta(np.asarray(theta_full, float).reshape(1, -1))
        return self.sim.recheck_oversample(t[0])

    # model -------------------------------------------------------------------------------
    def simulate(self, theta_full):
        """Simulated channel blocks per run ``[(N, C, nb, L)]`` and ok (N,)."""
        t = self._check_theta(theta_full)
        out = []
        ok = np.ones(t.shape[0], bool)
        for r, run in enumerate(self.runs):
            y, okr = self.sim.simulate_run(t, r)
            ok &= okr
            skip, L, nb, _ = self._layout[r]
            out.append(self._reduce(y, run, skip, L, nb))
        return out, ok

    def log_likelihood_pointwise(self, theta_full):
        """(N, P) -> (N, n_obs): one Gaussian log density per block and channel."""
        t = self._check_theta(theta_full)
        sims, ok = self.simulate(t)
        sig = t[:, self._sig_col]  # (N, C)
        ok &= np.all(np.isfinite(sig) & (sig > 0), axis=1)
        blocks = []
        with np.errstate(all="ignore"):
            ls = np.log(sig)
            for r, ys in enumerate(sims):
                L = self._layout[r][1]
                d = self._obs[r][None] - ys  # (N, C, nb, L)
                ss = np.sum(d * d, axis=-1)
                ll = (-0.5 * ss / sig[:, :, None] ** 2 - L * ls[:, :, None]
                      - 0.5 * L * _LOG_2PI)
                blocks.append(ll.reshape(t.shape[0], -1))
        out = np.concatenate(blocks, axis=1)
        out[~ok] = -np.inf
        out[np.isnan(out)] = -np.inf
        return out

    def predict(self, theta_full, rng=None):
        """``y_<ch>_<run>``: per-block r.m.s. (N, nb); ``y_<ch>_<run>_series``: the record
        (N, nb, L) -- simulated (rng None) or with N(0, sigma^2) noise (posterior
        predictive). NaN rows where invalid."""
        t = self._check_theta(theta_full)
        sims, ok = self.simulate(t)
        g = None if rng is None else np.random.default_rng(rng)
        out = {}
        for r, ys in enumerate(sims):
            for c in range(len(self.channels)):
                y = ys[:, c]
                if g is not None:
                    y = y + np.abs(t[:, self._sig_col[c]])[:, None, None] * \
                        g.standard_normal(y.shape)
                y = np.where(ok[:, None, None], y, np.nan)
                n = self._names[r][c]
                out[n] = np.sqrt(np.mean(y * y, axis=-1))
                out[n + "_series"] = y
        return out

    # data / layout -------------------------------------------------------------------------
    def obs_shapes(self):
        return {self._names[r][c]: (self._layout[r][2],)
                for r in range(len(self.runs)) for c in range(len(self.channels))}

    def observed(self):
        out = {}
        for r in range(len(self.runs)):
            for c in range(len(self.channels)):
                y = self._obs[r][c]
                out[self._names[r][c]] = np.sqrt(np.mean(y * y, axis=-1))
                out[self._names[r][c] + "_series"] = y
        return out

    def obs_dims(self):
        d = {}
        for r, run in enumerate(self.runs):
            for c in range(len(self.channels)):
                n = self._names[r][c]
                d[n] = [f"block_{run.label}"]
                d[n + "_series"] = [f"block_{run.label}", f"sample_{run.label}"]
        return d

    def coords(self):
        out = {}
        for run, (skip, L, nb, fs) in zip(self.runs, self._layout, strict=True):
            out[f"block_{run.label}"] = (skip + L * np.arange(nb)) / fs
            out[f"sample_{run.label}"] = np.arange(L) / fs
        return out

    def constant_data(self):
        out = {}
        for run, (skip, L, nb, _) in zip(self.runs, self._layout, strict=True):
            f = self._reduce(run.force, run, skip, L, nb)
            out[f"force_{run.label}"] = f
            out[f"level_rms_n_{run.label}"] = np.array(run.level_rms_n)
        out["oversample"] = np.array(self.sim.r)  # integration rate / fs (chosen or given)
        return out

    def constant_dims(self):
        d = {}
        for run in self.runs:
            d[f"force_{run.label}"] = [f"block_{run.label}", f"sample_{run.label}"]
            d[f"level_rms_n_{run.label}"] = []
        d["oversample"] = []
        return d

    def residuals(self, theta_full):
        """Measured minus simulated records per observable, (N, nb, L)."""
        sims, _ = self.simulate(theta_full)
        return {self._names[r][c]: self._obs[r][c][None] - ys[:, c]
                for r, ys in enumerate(sims) for c in range(len(self.channels))}
