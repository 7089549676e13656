"""Model FRFs of rig + isolator at the runs' force levels (:class:`FRFModel`).

The three methods of :mod:`calib.likelihood.spectral` (module doc): the exact linear FRF
(linear isolators), ``"linearized"`` (Gaussian equivalent linearisation per level,
:func:`sim.linearize.equivalent_linearization`; Bouc-Wen by Wen's method as the complex
stiffness k_bw C_e i w / (i w - K_e)) and ``"simulated"`` (H1 of a time simulation with
the measured force). Re-exported by :mod:`calib.likelihood.spectral`.
"""

from __future__ import annotations

import numpy as np

from sim.errors import ParameterError
from sim.measure import frf_estimate
from sim.structure import LinearStructure

from ._spectral_data import _as_iso, _Columns

__all__ = ["FRFModel"]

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
        from sim.linearize import unsupported_reason
        why = unsupported_reason(self.iso) if self.method == "linearized" else ""
        if why:
            raise ParameterError("frf_method", "'simulated' (or the time-domain "
                                 "likelihood) for this isolator: 'linearized' needs "
                                 "sim.linearize, and " + why, frf_method)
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
            # Wen's linearised Bouc-Wen elements, k_bw C_e i w / (i w - K_e) (0 if none)
            out[:, r] += e.hysteretic_stiffness(f).reshape(N, f.size)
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
