"""Data side of the restoring-force likelihood: runs from a data set, per-run constants
(taper, bins, blocks, measured spectra) and the compiled kernels.
See :mod:`calib.likelihood.restoring_force` for the model and noise derivation."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import PurePath

import numba
import numpy as np
from scipy import fft as sfft
from scipy.signal.windows import tukey

from sim.errors import DatasetFormatError, ParameterError
from sim.jit import cached_closure, cached_njit
from sim.measure.band_motion import ORDER
from sim.measure.motion import motion_estimate, passed_noise_fraction
from sim.measure.restoring_force import (
    RestoringForce,
    auto_band,
    band_window,
    component_band,
    component_restoring_force,
    component_signals,
    restoring_force_from_run,
)
from sim.measure.rf_dataset import component_edge_s, motion_sensor, sensor_noise, steady_run

__all__ = ["RFRun", "rf_runs_from_dataset", "run_label"]


def run_label(run, i: int) -> str:
    """Observable-safe run name: the run file's stem (as the spectral likelihood)."""
    stem = PurePath(run.file).stem if getattr(run, "file", None) else f"run{i}"
    return re.sub(r"[^0-9A-Za-z_]", "_", stem) or f"run{i}"


@dataclass(frozen=True)
class RFRun:
    """One run's reconstructed restoring force and its noise (SI).

    Attributes:
        label: name used in observable names; rf: the :class:`RestoringForce`.
        kind: "sdof" or "component"; m1: isolated mass (kg, s.d.o.f.).
        sigma_f: force noise r.m.s. (N); sigma_a: accelerometer noise at m1 (m/s^2,
            s.d.o.f.); sigma_b: base accelerometer (m/s^2, 0 if none); sigma_x:
            displacement noise (m, component).
        raw: the record the law is driven by below and above the band (component: the
            displacement's motion estimate, s.d.o.f.: the force f1).
        motion_order: s.d.o.f.: the derivative order of x that m1's motion sensor
            measures (2 acceleration, 1 velocity, 0 displacement); sigma_a is in its unit.
        periodic: the run is whole steady periods (multisine): plain DFT, no taper.
        x_gain: component tests: the Wiener gain (n // 2 + 1,) of the displacement's
            motion estimate (:func:`sim.measure.motion.motion_gain`; None:
            the measured displacement drives the law).
    """

    label: str
    rf: RestoringForce
    kind: str
    m1: float = 0.0
    sigma_f: float = 0.0
    sigma_a: float = 0.0
    sigma_b: float = 0.0
    sigma_x: float = 0.0
    raw: np.ndarray | None = None
    x_gain: np.ndarray | None = None
    motion_order: int = 2
    periodic: bool = False

    def accel_noise_power(self, om):
        """Per-bin power (m/s^2)^2 of m1's acceleration noise at angular frequencies om:
        sigma_a^2 w^(2 (2 - e)), e the motion sensor's order (acceleration 2, velocity 1,
        displacement 0; :mod:`sim.measure.band_motion`)."""
        return self.sigma_a**2 * np.asarray(om, float) ** (2 * (2 - self.motion_order))


@cached_njit(parallel=True, error_model="numpy")
def _ll_blocks(G, XW, VW, om, kl, cl, Gx, Kx, extra, sf2, sa2, sb2, sx2, m1, sw2, component,
               gx, block_of, out):
    """Fused block log-likelihood: per set and bin R = G - (k XW + c VW + Gx),
    K = k + i w c + Kx, S (module doc; component: sx2 gx[i] the displacement noise
    left in the motion estimate; sa2[i] m1's acceleration noise power per bin),
    out[set, block] += -log(pi S) - |R|^2 / S."""
    N, nb = out.shape[0], G.shape[0]
    lpi = math.log(math.pi)
    for j in numba.prange(N):
        for q in range(out.shape[1]):
            out[j, q] = 0.0
        for i in range(nb):
            gm = kl[j] * XW[i] + cl[j] * VW[i]
            kk = kl[j] + 1j * om[i] * cl[j]
            if extra:
                gm += Gx[j, i]
                kk += Kx[j, i]
            r = G[i] - gm
            if component:
                v = sf2 + sx2 * gx[i] * (kk.real**2 + kk.imag**2)
            else:
                w2 = om[i] * om[i]
                d = m1 - kk / w2
                v = sf2 + sa2[i] * (d.real**2 + d.imag**2) + sb2 * (kk.real**2 + kk.imag**2) \
                    / (w2 * w2)
            v *= sw2
            out[j, block_of[i]] += -lpi - math.log(v) - (r.real**2 + r.imag**2) / v


_STATELESS: dict = {}


def _make_stateless(kern, tan):
    """Compiled stateless force along per-set motions; ``mean_kt``: also the mean of the
    tangent dG/d(dx) at the actual (dx, dv) into KT[j] (the quasi-static Jacobian)."""
    @cached_closure("rf_stateless", parallel=True, error_model="numpy")
    def run(thetas, x, v, check, max_dx, G, ok, mean_kt, KT):
        for j in numba.prange(x.shape[0]):
            z = np.zeros(1)
            zd = np.zeros(1)
            th = thetas[j]
            good = True
            acc = 0.0
            for k in range(x.shape[1]):
                g = kern(th, x[j, k], v[j, k], z, zd)
                G[j, k] = g
                if check:
                    kt, _ = tan(th, x[j, k], 0.0, z)
                    if not (kt >= 0.0 and math.isfinite(g)) or abs(x[j, k]) > max_dx:
                        good = False
                if mean_kt:
                    acc += tan(th, x[j, k], v[j, k], z)[0]
            ok[j] = good
            if mean_kt:
                KT[j] = acc / x.shape[1]

    return run


def _dct(x, m):
    """The first m DCT-II coefficients over the last axis (scipy's unnormalised form:
    ``_mirror_rfft(x, m) = _dct(x, m) e^{i pi k / 2n}``)."""
    return sfft.dct(np.asarray(x, dtype=float), type=2, axis=-1, workers=-1)[..., :m]


def _mirror_rfft(x, m=None):
    """``rfft(_mirror(x))[..., :m]`` (m <= n, default n) without the 2n-point transform.

    The mirror extension is even about j = n - 1/2, so its spectrum is
    e^{i pi k / 2n} DCT-II(x)_k (real DCT of length n; the Nyquist bin is 0): one
    n-point DCT instead of a 2n-point FFT of a doubled copy (~2-3x faster, exact to
    rounding; tests/unit/test_rf_likelihood.py)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[-1]
    m = n if m is None else m
    D = sfft.dct(x, type=2, axis=-1, workers=-1)[..., :m]
    return D * np.exp(1j * np.pi * np.arange(m) / (2 * n))


def _mirror_irfft(X, n):
    """``irfft(X, 2n)[..., :n]`` for a spectrum X of m <= n + 1 bins (zero-padded):
    with X_k = e^{i pi k / 2n} (A_k + i B_k), the even part A gives an inverse DCT-II and
    the odd part B an inverse DST-II (index shifted by one bin); two n-point transforms
    instead of one 2n-point transform -- worth it for a real (B = 0) or short spectrum."""
    m = X.shape[-1]
    Y = X * np.exp(-1j * np.pi * np.arange(m) / (2 * n))
    a = np.zeros(X.shape[:-1] + (n,))
    a[..., :min(m, n)] = Y.real[..., :n]
    out = sfft.idct(a, type=2, axis=-1, overwrite_x=True, workers=-1)
    if np.iscomplexobj(Y) and m > 1:
        b = np.zeros(X.shape[:-1] + (n,))
        b[..., :m - 1] = Y.imag[..., 1:]
        out -= sfft.idst(b, type=2, axis=-1, overwrite_x=True, workers=-1)
    return out


def _mirror(x):
    """Even extension (x, reversed x) over the last axis, length 2n (a new array)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[-1]
    y = np.empty(x.shape[:-1] + (2 * n,))
    y[..., :n] = x
    y[..., n:] = x[..., ::-1]
    return y


class _Prepared:
    """Per-run constants: taper, bins, blocks, spectra of the measured signals."""

    def __init__(self, run: RFRun, block_hz: float, taper: float):
        rf = run.rf
        idx = np.flatnonzero(rf.valid)
        self.i0, self.i1 = int(idx[0]), int(idx[-1]) + 1
        nv = self.i1 - self.i0
        self.n, self.nv, self.fs = rf.n, nv, rf.fs_hz
        self.periodic = run.periodic
        # whole steady periods: the plain DFT has exact lines (no taper, no leakage)
        self.w = tukey(nv, taper) if taper > 0 and not run.periodic else np.ones(nv)
        self.sw2 = float(np.sum(self.w**2))
        f = np.fft.rfftfreq(nv, 1.0 / rf.fs_hz)
        lo, hi = rf.band_hz
        self.bins = np.flatnonzero((f >= lo) & (f <= hi) & (f > 0))
        if self.bins.size == 0:
            raise ParameterError("band_hz", f"a band containing DFT bins of run "
                                 f"'{run.label}'", rf.band_hz)
        self.f = f[self.bins]
        self.om = 2.0 * np.pi * self.f
        blk = np.floor((self.f - self.f[0]) / block_hz).astype(int)
        _, self.starts = np.unique(blk, return_index=True)
        self.block_of = np.searchsorted(self.starts, np.arange(self.f.size), side="right") - 1
        self.f_block = np.add.reduceat(self.f, self.starts) / np.diff(
            np.append(self.starts, self.f.size))
        self.count = np.diff(np.append(self.starts, self.f.size)).astype(float)
        _, self.W2n = band_window(2 * rf.n, rf.fs_hz, rf.band_hz)
        _, self.Wn = band_window(rf.n, rf.fs_hz, rf.band_hz)
        self.sa2 = np.ascontiguousarray(run.accel_noise_power(self.om))
        self.G = self.dft(rf.G)
        self.XW = self.dft(self.band(rf.dx))
        self.VW = self.dft(self.band(rf.dv))
        # fraction of the displacement noise power left at each bin (component tests
        # driven by the motion estimate; else all of it)
        self.gx = np.ones(self.f.size)
        if run.x_gain is not None:
            self.gx = passed_noise_fraction(run.x_gain, rf.n, self.i0, self.i1, self.w,
                                            self.bins)
        self.DX2 = None  # rfft of the mirrored dx, on demand (linear state elements)
        self.FL = None  # measured force below f_lo, on demand (quasi-static completion)

    def band(self, x):
        """W applied over the last axis (mirror extension, as the reconstruction)."""
        # the mirrored record's spectrum is real up to a known phase (_mirror_rfft), and
        # W is real: W applied = inverse DCT of (W x DCT), two n-point transforms
        if self.periodic:  # as the reconstruction: the plain (periodic) DFT
            return sfft.irfft(sfft.rfft(np.asarray(x, dtype=float), axis=-1, workers=-1)
                              * self.Wn, self.n, axis=-1, workers=-1)
        D = sfft.dct(np.asarray(x, dtype=float), type=2, axis=-1, workers=-1)
        D *= self.W2n[:self.n]
        return sfft.idct(D, type=2, axis=-1, overwrite_x=True, workers=-1)

    def dft(self, x):
        """Tapered DFT of the valid span at the band bins, (..., n_bins) complex."""
        seg = x[..., self.i0:self.i1] * self.w
        return sfft.rfft(seg, axis=-1, workers=-1)[..., self.bins]

    def block_sum(self, v):
        return np.add.reduceat(v, self.starts, axis=-1)



def rf_runs_from_dataset(dataset, *, runs=None, band_hz="auto", auto_snr=30.0, edge_s=None,
                         m1=None, noise_rms=None, denoise_displacement=True
                         ) -> tuple[list[RFRun], dict[str, str]]:
    """(runs, skipped) of a data set: see ``RestoringForceLikelihood.from_dataset``."""
    kind = dataset.rig.kind
    if kind == "mdof":
        raise ParameterError("dataset", "an s.d.o.f. or component data set: the "
                             "m.d.o.f. beam motion at the isolator is interpolated "
                             "between beam sensors, an error this noise model does not "
                             "describe -- use the spectral likelihood "
                             "(calib.likelihood.spectral.SpectralLikelihood)", kind)
    noise_of = sensor_noise(dataset, noise_rms)  # checks the override's sensor names

    def sensor(q, at, required=True):
        for s in dataset.sensors:
            if s.quantity == q and s.at == at:
                sig = noise_of(s)
                if sig is None:
                    raise DatasetFormatError(
                        "dataset.toml", f"sensors[{s.name}].noise_rms",
                        "the sensor's noise r.m.s. (the restoring-force likelihood's "
                        "noise model needs it; or pass noise_rms={"
                        f"'{s.name}': value}})", None)
                return s, float(sig)
        if required:
            raise DatasetFormatError("dataset.toml", "sensors", f"a '{q}' sensor at "
                                     f"'{at}' for the restoring force")
        return None, 0.0

    if kind == "component":
        # the force cell and dx = x_m1 - x_base per run (component_signals: the README's
        # signs); every sensor used needs its declared (or overridden) noise
        def declared(name):
            s = next(s for s in dataset.sensors if s.name == name)
            sig = noise_of(s)
            if sig is None:
                raise DatasetFormatError(
                    "dataset.toml", f"sensors[{name}].noise_rms", "the sensor's noise "
                    "r.m.s. (the restoring-force likelihood's noise model needs it; or "
                    f"pass noise_rms={{'{name}': value}})", None)
            return float(sig)

        asen = bsen = None
        sa = sb = 0.0
    else:
        fsen, sf = sensor("force", "m1")
        mot = motion_sensor(dataset, "m1")
        asen, sa = sensor(mot.quantity if mot is not None else "acceleration", "m1")
        bsen, sb = sensor("acceleration", "base", required=False)
        sx = 0.0
    mass = dataset.rig.m1_kg if m1 is None else m1
    sel = []
    for i, r in enumerate(dataset.runs):
        if runs is None or i in runs or r.file in runs:
            sel.append(i)
    if not sel:
        raise DatasetFormatError("dataset.toml", "runs", f"the runs {runs}")
    out, skipped = [], {}
    for i in sel:
        r = steady_run(dataset.runs[i])
        lab = run_label(r, i)
        band = band_hz
        if isinstance(band_hz, str):
            if band_hz != "auto":
                raise ParameterError("band_hz", "'auto' or (f_lo, f_hi) in Hz", band_hz)
            band = None
            if kind != "component":
                a = r.plus_x(asen.name)
                s = sa
                if bsen is not None:
                    a = a - r.plus_x(bsen.name)
                    s = math.hypot(sa, sb)
                try:
                    band = auto_band(a, r.sample_rate_hz, s, snr=auto_snr)
                except ParameterError as e:
                    if runs is not None:
                        raise
                    skipped[lab] = f"no automatic band: {e}"
                    continue
        try:
            if kind == "component":
                cs = component_signals(dataset, r, noise_rms=noise_rms)
                sf = declared(cs.force_sensor)
                sx = math.hypot(*[declared(n) for n in cs.dx_sensors.values()
                                  if n is not None])
                cband = component_band(r.sample_rate_hz, band)
                dx, gain = cs.dx, None
                if denoise_displacement and sx > 0.0:
                    dx, gain = motion_estimate(cs.dx, r.sample_rate_hz, sx)
                rf = component_restoring_force(
                    cs.G, dx, r.sample_rate_hz, band_hz=cband, noise_force=sf,
                    noise_displacement=sx,
                    edge_s=component_edge_s(r, cband) if edge_s is None else edge_s,
                    excitation=r.excitation, frequency_hz=r.frequency_hz,
                    level_rms_n=r.level_rms_n, name=r.file)
            else:
                rf = restoring_force_from_run(dataset, r, m1=mass, band_hz=band,
                                              edge_s=edge_s)
        except ParameterError as e:  # e.g. a record too short for the window's edges
            if runs is not None:
                raise
            skipped[lab] = f"no reconstruction: {e}"
            continue
        raw, xg = (r.plus_x(fsen.name), None) if kind != "component" else (dx, gain)
        out.append(RFRun(lab, rf, kind, m1=float(mass or 0.0), sigma_f=sf, sigma_a=sa,
                         sigma_b=sb, sigma_x=sx, raw=raw, x_gain=xg,
                         motion_order=2 if asen is None else ORDER[asen.quantity],
                         periodic=kind != "component" and r.excitation == "multisine"))
    if not out:
        raise DatasetFormatError("dataset.toml", "runs", "at least one run with a usable "
                                 f"restoring-force band (skipped: {skipped})")
    return out, skipped
