"""Restoring-force likelihood: the equation error of the isolator force, per frequency.

Data (per run). The isolator force G, relative displacement dx and velocity dv are
reconstructed from the measurements (:func:`sim.measure.restoring_force.
restoring_force_from_run`; Masri & Caughey's restoring-force surface): s.d.o.f. rig
G = W(f1 - m1 a1), dx = W A1 / (i w)^2, dv = W A1 / (i w) (band window W over
``band_hz``); component test G = W(f), dx = W(x), dv = i w dx (the displacement sensor at
"m1", or, the virtual rig's convention, the imposed dx on a sensor at "base"), W by default
only the mean removal (band (0, 0.8 f_s / 2): the displacement is measured, so nothing below
the drive needs cutting) and the ends two periods of the slowest declared drive (so a
2-s, 10-Hz sine record keeps 1.6 s). M.d.o.f. data are refused
(the beam motion at the isolator is interpolated between sensors, an error the noise
model below does not describe): use the spectral likelihood there.

Model. The isolator law is evaluated along the *measured* motion: G_model = W(g(dx, dv, z))
-- the same band window as the measured force, since a non-linear law puts power out of
the band (DC, harmonics). States z (Maxwell, Bouc-Wen, Berg, Prony, fractional) are
integrated along (dx, dv) from rest (:func:`sim.integrate.component.component_force_batch`,
compiled RK4, ``substeps`` per sample; Berg friction exactly, by its closed-form path
kernel); the start-up transient lies in the discarded ends.
An isolator made only of LinearSpring and ViscousDamper terms is evaluated in closed form
(G_model = k W(dx) + c W(dv), linear in theta: ~0.1 ms per set and 32-s run).

Motion outside the band (``quasi_static``). A non-linear law also feels the motion the band
removes: an asymmetric stiffness k2 dx^2 shifts the mean position by ~ -k2 <dx^2> / k_d and
the slow envelope of dx^2 modulates the stiffness, a misfit of 26 x the noise at 2 N with the
hidden_polynomial_stiffness plan at its true parameters. Component test: the model is
driven by the measured displacement itself (all of it). S.d.o.f., stateless laws: the part
below f_lo is completed from the model's own low-frequency force balance with the measured
force (:meth:`RestoringForceLikelihood._completed_force`: Newton steps to a tolerance in
noise units; mean |z|^2 at that truth 1.0125 over 5804 bins, sd of the mean 0.013).
S.d.o.f. with states (Bouc-Wen, Berg, ...): not completed (hysteresis depends on dv, whose
low-frequency part is small).

Observations. The residual r = G - G_model over the valid span of the record (away from
the window's edge transients, ``RestoringForce.valid``) is multiplied by a Tukey taper
(``taper`` = tapered fraction, default 0.1) and Fourier transformed; R_k at the bins inside
the pass band (W = 1) are the data. For white noise neighbouring bins are correlated by the
DFT of taper^2 at one bin (6.6 % for 0.1; their |R_k|^2 by 0.4 %): treated as independent,
while the taper keeps the leakage of the strongly coloured noise (below) small.

Noise model (derivation). The virtual rig and real acquisition add white sensor noise
*after* the anti-alias filter / decimation (``sim.virtual_rig.runner``: noise_rms per sample
at fs), so the noise of force F_n, accelerations A_n (and displacement X_n of a component
test) is white at fs with variances sigma_F^2, sigma_A^2 (sigma_X^2), independent between
sensors. S.d.o.f.: the measured motion carries X_n = A_n / (i w)^2 = -A_n / w^2 into the
model force through its linear(ised) stiffness K(w), so inside the band

    r_noise = F_n - m1 A_n - K(w) X_n = F_n - A_n (m1 - K(w) / w^2),
    S_k = E|R_k|^2 = sum(taper^2) [sigma_F^2 + sigma_A^2 |m1 - K(w_k) / w_k^2|^2
                                   (+ sigma_B^2 |K(w_k)|^2 / w_k^4 with a base sensor)];

component: r_noise = F_n - K X_n, S_k = sum(taper^2) [sigma_F^2 + sigma_X^2 g_k |K(w_k)|^2].

Displacement noise (component tests). Fed to the law, the displacement's sensor noise makes
model force K X_n wherever the record holds no motion (a sine test's bins away from its
lines, a random test's above its drive band), and there sigma_X^2 |K|^2 in S_k rewards a
small |K| (2 ln 2 per bin for halving it once sigma_X |K| >> sigma_F): on a null 10-Hz sine
test a Maxwell branch with the truth's 10-Hz stiffness and a smaller |K| above scored 5038
above the truth. The law is therefore driven by the motion's Wiener estimate from the
displacement record alone (:mod:`sim.measure.motion`: Blackman-Harris Welch
spectrum above the declared noise, and single lines), and g_k is the fraction of the noise
power its error carries to bin k (0 where no motion was measured, ~1 inside a random
drive's band); at that null test's truth the error is then 0.999 and the truth wins.
``denoise_displacement=False`` drives the law with the record itself (g_k = 1).
Under a correct model R_k ~ CN(0, S_k) (circular complex Gaussian), log p = -log(pi S_k)
- |R_k|^2 / S_k. K(w) per parameter set: k + i w c of the LinearSpring / ViscousDamper
terms and of the other linear elements (Maxwell, Prony, fractional) exactly, plus the best
linear approximation of the non-linear elements along the measured motion, the
least-squares fit G_nl ~ (a' + i a'' + i w b) X over the band (for a Gaussian motion and a
stateless law a' + i w b is E[dG/dx] + i w E[dG/dv], the mean tangent, by Price's theorem:
the sensitivity to a small independent error in dx; a'' the hysteretic loss stiffness;
one smooth law over the band, robust in bins where X is noise but the law's harmonics are
not). Near resonance |m1 w^2 - K| is small,
so a stiffness left out of K would misplace the noise notch. The noise r.m.s. values are the
data set's declared sensor ``noise_rms``; an undeclared one is an error naming the sensor
(a free white noise level would misdescribe a noise spectrum that varies by 40-50 dB over
the band); ``noise_rms={sensor: value}`` supplies or overrides values.

Pointwise terms: the bin log densities summed over frequency blocks of ``block_hz``
(default 1 Hz, ~30 bins of a 32-s record), one term per block, observable ``G_<run>``
(n_blocks,), coordinate ``freq_<run>`` (block centre, Hz). ``observed`` / ``predict`` give
the block-averaged one-sided PSD of the (measured / model, with ``rng`` a replicated)
restoring force (N^2/Hz); :meth:`RestoringForceLikelihood.residuals` the standardised
R_k / sqrt(S_k).

Band. ``band_hz="auto"`` (default): per run the contiguous range around the acceleration
PSD peak where S_aa >= ``auto_snr`` x the noise PSD (:func:`calib.discrepancy.
restoring_force.auto_band`; default snr 30). A run with no such band is left out
(``skipped``) -- its dx would be noise-dominated, and a non-linear (in particular a
hysteretic) law driven by noise motion misfits although it is the true law (errors in
variables). Above f_hi (and for state-carrying laws below f_lo) the missing motion limits
how exactly any law can reproduce the measured force at high SNR.

Invalid sets (out of the isolator's bounds, a MULTIVALUED / DIVERGED / UNSTABLE_STEP
state integration, non-finite values) give a row of -inf, never NaN.

Cost per parameter set and 32-s, 512-Hz run (benchmarks/bench_rf_likelihood.py;
2026-12-13 07:36 UTC, one pinned core, the machine at load ~11): LinearSpring +
ViscousDamper 0.09 ms (closed form, fused numba kernel); + Maxwell 2.5-3.4 ms (frequency
domain); + CubicDamping 4.4 ms (compiled law, two completion passes; the mirrored-record
transforms are n-point DCT/DSTs: 1.33x the former 2n-point FFTs); + Bouc-Wen 5.8 ms;
+ Berg 37 ms (RK4 states, 4 substeps; the kernel calls dominate); 07:56 UTC, Berg by its
closed-form path kernel: 2.0 ms (the force itself 0.155 ms). Accuracy of the states
(steps split at velocity reversals, :mod:`sim.integrate.component`): at the
hidden_bouc_wen truth the per-run log-likelihood at 4 substeps is within 0.003-0.10 of
its 32-substep limit (0.02-0.38 before the split), 3 substeps within 0.11, 2 within 0.68.
Quasi-static completion (hidden_polynomial_stiffness truth, 2-N run, 08:05 UTC): the former
fixed point (contraction 1 - L -> 1 at f_lo, no in-band inertia) gave -33925.4 at 2
iterations, -33880.5 at 12 and fell again beyond (-33887.4 at 40: a wrong fixed point); the
Newton completion reaches tol 0.1 in 4 steps (residual / noise 2e5, 3.5e3, 18, 0.17,
3e-3: contraction ~1e-2), log-likelihood -33872.44 at every tolerance from 1 to 1e-6 (0.04
from the 2-step value; mean |z|^2 1.0125 over 5804 bins). Cost, 32 sets near truth, one
pinned core: 7.7 ms per set (4 steps) vs 5.8 capped at 2 steps and 1.4 without completion.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from scipy import fft as sfft

from sim.effects import Isolator
from sim.effects.base import THETA_OK, Element
from sim.effects.linear import LinearSpring, ViscousDamper
from sim.errors import ParameterError
from sim.integrate.component import component_force_batch

from ._rf_completion import completed_force
from ._rf_data import (
    _STATELESS,
    RFRun,
    _ll_blocks,
    _make_stateless,
    _mirror,
    _Prepared,
    rf_runs_from_dataset,
    run_label,
)
from .base import Likelihood

__all__ = ["RestoringForceLikelihood", "RFRun", "run_label"]

_LOG_PI = math.log(math.pi)

class RestoringForceLikelihood(Likelihood):
    """Complex Gaussian likelihood of the restoring-force equation error (module doc).

    Args:
        runs: sequence of :class:`RFRun` (reconstructed runs with their sensor noise).
        isolator: ``sim.effects`` Element / Isolator; ``param_names`` are its names.
        block_hz: width of the frequency blocks of the pointwise terms (Hz, default 1).
        taper: Tukey taper fraction of the valid span (0: rectangular; default 0.1).
        substeps: RK4 steps per sample for state-carrying elements (default 4).
        chunk: parameter sets evaluated together (memory ~ chunk x 50 bytes x samples).
        max_abs_dx: |dx| bound (m) beyond which a set is MULTIVALUED (default none).
        quasi_static: for stateless non-linear isolators, the most Newton steps
            completing the motion below the band from the model's low-frequency force
            balance (:meth:`_completed_force`; default 12, 0: off; state-carrying
            isolators: off).
        quasi_static_tol: its stopping tolerance in noise units of the low-band force
            balance (default 0.1).
    """

    def __init__(self, runs, isolator, *, block_hz: float = 1.0, taper: float = 0.1,
                 substeps: int = 4, chunk: int = 128, max_abs_dx=None,
                 quasi_static: int = 12, quasi_static_tol: float = 0.1):
        runs = list(runs)
        if not runs or not all(isinstance(r, RFRun) for r in runs):
            raise ParameterError("runs", "a non-empty sequence of RFRun", runs)
        if isinstance(isolator, Element) and not isinstance(isolator, Isolator):
            isolator = Isolator(isolator)
        if not isinstance(isolator, Isolator):
            raise ParameterError("isolator", "a sim.effects Element or Isolator",
                                 type(isolator).__name__)
        if not (block_hz > 0 and math.isfinite(block_hz)):
            raise ParameterError("block_hz", "a block width > 0 in Hz", block_hz)
        if not 0.0 <= taper <= 1.0:
            raise ParameterError("taper", "a Tukey taper fraction in [0, 1]", taper)
        if len({r.label for r in runs}) != len(runs):
            raise ParameterError("runs", "unique run labels", [r.label for r in runs])
        self.runs = tuple(runs)
        self.iso = isolator
        self.param_names = isolator.param_names
        self.block_hz, self.taper = float(block_hz), float(taper)
        self.substeps, self.chunk = int(substeps), max(1, int(chunk))
        self.max_abs_dx = max_abs_dx
        if int(quasi_static) != quasi_static or quasi_static < 0:
            raise ParameterError("quasi_static", "an iteration count >= 0", quasi_static)
        if quasi_static and any(r.raw is None for r in runs):
            raise ParameterError("runs", "RFRun.raw records for quasi_static > 0 (or "
                                 "quasi_static=0)")
        self._qs_iter = int(quasi_static)
        if not (quasi_static_tol > 0 and math.isfinite(quasi_static_tol)):
            raise ParameterError("quasi_static_tol", "a tolerance > 0 in noise units",
                                 quasi_static_tol)
        self.quasi_static_tol = float(quasi_static_tol)
        self.quasi_static_iterations = 0  # Newton steps taken by the last completion
        self._prep = [_Prepared(r, self.block_hz, self.taper) for r in self.runs]
        ks, cs = isolator.linear_indices()
        self._ks, self._cs = list(ks), list(cs)
        self._closed = all(type(e) in (LinearSpring, ViscousDamper) for e in isolator)
        self._linear = all(e.linear for e in isolator)
        self._names = [f"G_{r.label}" for r in self.runs]
        self.skipped: dict[str, str] = {}

    @property
    def prepared_runs(self) -> list:
        """Per-run constants (bins, band weights, measured spectra), one per run."""
        return self._prep

    # construction --------------------------------------------------------------------
    @classmethod
    def from_dataset(cls, dataset, isolator, *, runs=None, band_hz="auto",
                     auto_snr: float = 30.0, edge_s=None, m1=None, noise_rms=None,
                     denoise_displacement: bool = True, **options):
        """Build from a :class:`sim.dataset.Dataset` (s.d.o.f. or component data).

        Args:
            runs: indices or file names (default every run whose restoring force can be
                reconstructed and, with ``band_hz="auto"``, has a usable band).
            band_hz: (f_lo, f_hi) Hz for every run, or "auto" (module doc).
            auto_snr: PSD ratio of the automatic band (s.d.o.f.; default 30).
            edge_s: discarded ends (s), default 4 / f_lo; component tests two periods of
                the slowest declared drive (``sim.measure.rf_dataset.component_edge_s``).
            m1: isolated mass (kg), default the data set's ``rig.m1_kg``.
            noise_rms: ``{sensor name: r.m.s.}`` supplying / overriding declared noise.
            denoise_displacement: component tests: drive the law with the motion
                estimate of the displacement, not the record itself (module doc,
                "Displacement noise"; default True).
            **options: :class:`RestoringForceLikelihood` options (block_hz, taper, ...).
        """
        out, skipped = rf_runs_from_dataset(dataset, runs=runs, band_hz=band_hz,
                                            auto_snr=auto_snr, edge_s=edge_s, m1=m1,
                                            noise_rms=noise_rms,
                                            denoise_displacement=denoise_displacement)
        lik = cls(out, isolator, **options)
        lik.skipped = skipped
        return lik

    # model ---------------------------------------------------------------------------
    def _model(self, t: np.ndarray, r: int):
        """(G_model (N, nb), K (N, nb) linear(ised) stiffness, ok (N,)) for run r."""
        kl, cl, Gx, Kx, ok = self._model_parts(t, r)
        p = self._prep[r]
        Gm = kl[:, None] * p.XW + cl[:, None] * p.VW
        K = kl[:, None] + 1j * p.om * cl[:, None]
        if Gx is not None:
            Gm = Gm + Gx
            K = K + Kx
        return Gm, K, ok

    def _model_parts(self, t: np.ndarray, r: int):
        """k_lin, c_lin (N,), the other elements' model force and BLA stiffness at the
        bins (N, nb) (None for a closed-form isolator) and ok (N,)."""
        p = self._prep[r]
        N = t.shape[0]
        kl = t[:, self._ks].sum(axis=1) if self._ks else np.zeros(N)
        cl = t[:, self._cs].sum(axis=1) if self._cs else np.zeros(N)
        ok = (self.iso.validate_theta(t) == THETA_OK) & np.all(np.isfinite(t), axis=1)
        if self._closed:
            return kl, cl, None, None, ok
        Glin = kl[:, None] * p.XW + cl[:, None] * p.VW
        Gm = np.zeros_like(Glin)
        run = self.runs[r]
        rf = run.rf
        idx = np.flatnonzero(ok)
        qs = self._qs_iter if self.iso.n_states == 0 and run.kind != "component" else 0
        x, v = rf.dx, rf.dv
        if run.kind == "component" and self._qs_iter:
            x, v = self._measured_completion(r)
        for s in range(0, idx.size, self.chunk):
            j = idx[s:s + self.chunk]
            if self._linear and run.kind != "component":
                Gm[j], good = self._linear_force(t[j], r)
                if np.all(good):
                    continue
                j = j[~good]  # e.g. k_m = 0 (tau = c_m / k_m infinite): integrate these
            if qs:
                g, good = self._completed_force(t[j], kl[j], cl[j], r, qs)
            else:
                g, st, _ = component_force_batch(self.iso, t[j], x, v, rf.fs_hz,
                                                 substeps=self.substeps,
                                                 max_abs_dx=self.max_abs_dx)
                good = st == 0
            Gj = p.dft(p.band(g))
            good &= np.all(np.isfinite(Gj), axis=1)
            Gm[j] = np.where(good[:, None], Gj, 0.0)
            ok[j[~good]] = False
        D = Gm - Glin
        return kl, cl, D, self._bla(t, D, r), ok

    def _linear_force(self, t, r: int):
        """Linear isolator with states (Maxwell, Prony, fractional): the steady-state
        model force of the (mirror-extended) record in the frequency domain, exactly
        W K(w) DX, as its time-domain model (fractional: the Prony approximation)."""
        with np.errstate(all="ignore"):
            G = self._steady_state_dft(self.iso.complex_stiffness(t, self._f2(r),
                                                                  exact=False), r)
        good = np.all(np.isfinite(G), axis=1)
        return np.where(good[:, None], G, 0.0), good

    def _f2(self, r: int):
        """rfft frequencies (Hz) of run r's mirror-extended (2n-sample) record."""
        rf = self.runs[r].rf
        return np.fft.rfftfreq(2 * rf.n, 1.0 / rf.fs_hz)

    def _steady_state_dft(self, K2, r: int):
        """Tapered DFT at the band bins of the steady-state force W K(w) DX of complex
        stiffness K2 (N, n + 1) at :meth:`_f2` along run r's mirror-extended dx."""
        p, rf = self._prep[r], self.runs[r].rf
        n = rf.n
        if p.DX2 is None:
            p.DX2 = sfft.rfft(_mirror(rf.dx))
        return p.dft(sfft.irfft(K2 * (p.W2n * p.DX2), 2 * n, axis=-1)[:, :n])

    def _bla(self, t, D, r: int):
        """Linear(ised) stiffness (N, nb) of the non-closed-form part D of the model force
        (module doc): other linear elements exactly (their complex stiffness), the rest by
        the least-squares fit D ~ (a' + i a'') X + b V over the band (a', a'', b real per
        set) -- the mean tangent for a stateless law, robust where X has no signal.

        Both sides of the fit are the tapered DFTs of time signals: the exact linear
        elements are subtracted as their steady-state force in the time domain (as
        :meth:`_linear_force`), and b multiplies the velocity's own DFT V, not i w X. The
        products K X and i w X differ from those DFTs by the taper's leakage (~1e-3 of the
        force in a drive's main lobe), and under a sine drive, whose few lobe bins carry
        all the weight of the fit and confound a'' with b (one frequency), that leakage
        set b: at a Maxwell component's truth b = -17 N s/m, and the high-frequency noise
        variance 2x too low."""
        p = self._prep[r]
        K = np.zeros(D.shape, complex)
        lin = [(e, ps) for e, ps in zip(self.iso.elements, self.iso.param_slices, strict=True)
               if e.linear and type(e) not in (LinearSpring, ViscousDamper)]
        Dn = D
        if lin:
            f2 = self._f2(r)
            K2 = np.zeros((t.shape[0], f2.size), complex)
            for e, ps in lin:
                kw = {"exact": False} if getattr(e, "_has_exact_option", False) else {}
                with np.errstate(all="ignore"):
                    K += e.complex_stiffness(t[:, ps], p.f, **kw)
                    K2 += e.complex_stiffness(t[:, ps], f2, **kw)
            # outside the window (DC: 0 * inf for k_m = 0, tau = c_m / k_m infinite) the
            # product is 0 whatever K is
            K2 = np.where(p.W2n > 0, K2, 0.0)
            with np.errstate(all="ignore"):
                Dn = D - self._steady_state_dft(K2, r)
        X, V = p.XW, p.VW
        # normal equations of min sum_k |Dn - (a' + i a'') X - b V|^2 (real a', a'', b)
        xx = np.sum(np.abs(X) ** 2)
        vv = np.sum(np.abs(V) ** 2)
        xv = np.sum(np.conj(X) * V)  # complex
        A = np.array([[xx, 0.0, xv.real], [0.0, xx, xv.imag],
                      [xv.real, xv.imag, vv]])
        A += 1e-12 * np.diag(np.diag(A))  # ridge: a narrow band confounds a'', b
        dx = np.sum(Dn * np.conj(X), axis=1)
        rhs = np.stack([dx.real, dx.imag, np.sum((Dn * np.conj(V)).real, axis=1)])
        with np.errstate(all="ignore"):
            ar, ai, b = np.linalg.solve(A, rhs)
        # the noise transfer: a noise n_X in dx enters dv as i w n_X
        return K + ar[:, None] + 1j * (ai[:, None] + p.om * b[:, None])

    def _stateless(self, t, x, v, check=True, mean_tangent=False):
        """Force (n, N) of a stateless isolator along per-set motions (n, N) and ok (n,):
        MULTIVALUED (static tangent < 0, or |dx| > max_abs_dx) and non-finite -> False
        (checked when ``check``); with ``mean_tangent`` also the mean dG/d(dx) (n,) along
        the motion. Compiled: the isolator's own kernels, sets in parallel."""
        kern, tan = self.iso.kernel(), self.iso.tangent_kernel()
        fn = _STATELESS.get((kern, tan))
        if fn is None:
            fn = _STATELESS[(kern, tan)] = _make_stateless(kern, tan)
        x = np.ascontiguousarray(np.broadcast_to(x, np.broadcast_shapes(x.shape, v.shape)))
        v = np.ascontiguousarray(np.broadcast_to(v, x.shape))
        G = np.empty(x.shape)
        ok = np.ones(x.shape[0], dtype=np.bool_)
        mdx = math.inf if self.max_abs_dx is None else float(self.max_abs_dx)
        KT = np.zeros(x.shape[0])
        fn(np.ascontiguousarray(t, dtype=float), x, v, bool(check), mdx, G, ok,
           bool(mean_tangent), KT)
        return (G, ok, KT) if mean_tangent else (G, ok)

    def _completed_force(self, t, kl, cl, r: int, n_iter: int):
        """Stateless model force along the measured motion completed below the band
        (:func:`calib.likelihood._rf_completion.completed_force`)."""
        return completed_force(self, t, kl, cl, r, n_iter)

    def _measured_completion(self, r: int):
        """Component test: the measured displacement itself (all of it, below and above
        the band) and its spectral derivative -- the transform component_restoring_force
        uses for dx, dv (a periodic DFT), so that inside the band the motion is dx, dv."""
        run = self.runs[r]
        rf = run.rf
        n = rf.n
        X = np.fft.rfft(run.raw)
        v = np.fft.irfft(2j * np.pi * np.fft.rfftfreq(n, 1.0 / rf.fs_hz) * X, n)
        return np.ascontiguousarray(run.raw, dtype=float), np.ascontiguousarray(v)

    def _variance(self, K, r: int):
        run, p = self.runs[r], self._prep[r]
        if run.kind == "component":
            v = run.sigma_f**2 + run.sigma_x**2 * p.gx * np.abs(K) ** 2
        else:
            w2 = p.om**2
            v = (run.sigma_f**2 + p.sa2 * np.abs(run.m1 - K / w2) ** 2
                 + run.sigma_b**2 * np.abs(K) ** 2 / w2**2)
        return p.sw2 * v

    def _evaluate(self, theta_full):
        t = self._check_theta(theta_full)
        res = []
        ok_all = np.ones(t.shape[0], bool)
        for r, p in enumerate(self._prep):
            Gm, K, ok = self._model(t, r)
            S = self._variance(K, r)
            R = p.G[None, :] - Gm
            ok &= np.all(np.isfinite(S) & (S > 0), axis=1) & np.all(np.isfinite(R), axis=1)
            ok_all &= ok
            res.append((Gm, R, S))
        return res, ok_all

    def log_likelihood_pointwise(self, theta_full):
        """(N, P) -> (N, n_obs): per run and frequency block the sum of the bins' complex
        Gaussian log densities; -inf rows where invalid. Sets are evaluated in chunks of
        ``chunk`` (memory ~ chunk x bins, not N x bins)."""
        t = self._check_theta(theta_full)
        N = t.shape[0]
        out = np.empty((N, self.n_obs))
        ok = np.ones(N, bool)
        empty = np.zeros((1, 1), complex)
        step = N if self._closed else self.chunk
        for a in range(0, N, step):
            tc = t[a:a + step]
            col = 0
            for r, (run, p) in enumerate(zip(self.runs, self._prep, strict=True)):
                kl, cl, Gx, Kx, okr = self._model_parts(tc, r)
                ok[a:a + step] &= okr
                o = np.zeros((tc.shape[0], p.starts.size))
                extra = Gx is not None
                _ll_blocks(p.G, p.XW, p.VW, p.om, np.ascontiguousarray(kl, float),
                           np.ascontiguousarray(cl, float), Gx if extra else empty,
                           Kx if extra else empty, extra, run.sigma_f**2, p.sa2,
                           run.sigma_b**2, run.sigma_x**2, run.m1, p.sw2,
                           run.kind == "component", p.gx, p.block_of, o)
                out[a:a + step, col:col + o.shape[1]] = o
                col += o.shape[1]
        out[~ok] = -np.inf
        out[~np.isfinite(out)] = -np.inf
        return out

    def residuals(self, theta_full):
        """Standardised complex residuals R_k / sqrt(S_k), ``{G_<run>: (N, n_bins)}``
        (NaN rows where invalid; E|z|^2 = 1 under a correct model)."""
        res, ok = self._evaluate(theta_full)
        out = {}
        for n, (_, R, S) in zip(self._names, res, strict=True):
            with np.errstate(all="ignore"):
                z = R / np.sqrt(S)
            z[~ok] = np.nan
            out[n] = z
        return out

    def model_force(self, theta_full):
        """``({G_<run>: (N, n_bins) complex}, ok (N,))``: the model force's tapered DFT at
        the likelihood's bins (what the data's R_k are compared with; NaN rows invalid)
        -- with :meth:`noise_variance` the Gaussian mean / variance pair of the Fisher
        identifiability analysis."""
        res, ok = self._evaluate(theta_full)
        out = {}
        for n, (Gm, _, _) in zip(self._names, res, strict=True):
            G = np.array(Gm, dtype=complex)
            G[~ok] = np.nan
            out[n] = G
        return out, ok

    def predict(self, theta_full, rng=None):
        """``{G_<run>: (N, n_blocks)}`` block PSD of the model force (rng None) or of a
        replicated measured force, model + CN(0, S_k) noise (N^2/Hz); NaN rows invalid."""
        res, ok = self._evaluate(theta_full)
        g = None if rng is None else np.random.default_rng(rng)
        out = {}
        for n, p, (Gm, _, S) in zip(self._names, self._prep, res, strict=True):
            G = Gm
            if g is not None:
                s = np.sqrt(np.where(np.isfinite(S) & (S > 0), S, 0.0) / 2.0)
                G = Gm + s * (g.standard_normal(Gm.shape) + 1j * g.standard_normal(Gm.shape))
            v = self._psd(G, p)
            v[~ok] = np.nan
            out[n] = v
        return out

    @staticmethod
    def _psd(G, p):
        return p.block_sum(np.abs(G) ** 2) / p.count * 2.0 / (p.fs * p.sw2)

    # data ----------------------------------------------------------------------------
    def observed(self):
        return {n: self._psd(p.G, p) for n, p in zip(self._names, self._prep, strict=True)}

    def obs_dims(self):
        return {n: [f"freq_{r.label}"] for n, r in zip(self._names, self.runs, strict=True)}

    def coords(self):
        return {f"freq_{r.label}": p.f_block for r, p in zip(self.runs, self._prep,
                                                               strict=True)}

    def constant_data(self):
        out = {}
        for r, p in zip(self.runs, self._prep, strict=True):
            out[f"band_hz_{r.label}"] = np.array(r.rf.band_hz)
            out[f"noise_ratio_{r.label}"] = np.array(r.rf.noise_ratio)
            out[f"bins_per_block_{r.label}"] = p.count
        return out

    def constant_dims(self):
        d = {}
        for r in self.runs:
            d[f"band_hz_{r.label}"] = ["band_edge"]
            d[f"noise_ratio_{r.label}"] = []
            d[f"bins_per_block_{r.label}"] = [f"freq_{r.label}"]
        return d

    def noise_variance(self, theta_full) -> Mapping[str, np.ndarray]:
        """S_k, the predicted variance of the residual DFT values (N^2, module doc),
        ``{G_<run>: (N, n_bins)}``."""
        res, _ = self._evaluate(theta_full)
        return {n: S for n, (_, _, S) in zip(self._names, res, strict=True)}

    def bins(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(bin frequencies (n_bins,) Hz, block index of every bin) of observable name."""
        if name not in self._names:
            raise ParameterError("name", "an observable: " + ", ".join(self._names), name)
        p = self._prep[self._names.index(name)]
        return p.f.copy(), p.block_of.copy()
