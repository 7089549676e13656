"""Non-parametric restoring-force reconstruction (the isolator force G from measurements).

The isolator force G(dx, dv, z) acts on m1 (Richards & Singh §4: m1 x1'' + G = f1; §7,
Eq. 7: the row of m1), so with the measured drive force f1 and acceleration a1 of m1

    G(t) = f1(t) - m1 a1(t)                                                    (s.d.o.f./m.d.o.f.)

and the relative motion across the isolator is dx = x1 - w(a) (w(a) = 0 on the rigid base
of the s.d.o.f. rig; the beam deflection at the isolator for the m.d.o.f. rig). In a
component test G and dx are measured directly (signs of a data set's force cell and
base / m1 displacement sensors: :mod:`sim.measure.rf_dataset`).

Band (what is measurable). Displacements come from accelerations integrated in the
*frequency domain* over the whole record: X(f) = A(f) W(f) / (i 2 pi f)^2. The DC and
very-low-frequency content of an accelerometer record is not measurable (offset, drift,
1/f^2 noise amplification), so every signal -- dx, dv *and* G -- is passed through the
same zero-phase band window W(f):

    W = 0                       for f < f_lo / 2,
    W = raised cosine 0 -> 1    for f_lo / 2 <= f < f_lo,
    W = 1                       for f_lo <= f <= f_hi,
    W = raised cosine 1 -> 0    for f_hi < f <= min(1.25 f_hi, f_s / 2),
    W = 0                       above.

Because the same linear (circular) operator is applied to all signals, a linear law
G = k dx + c dv holds *exactly* between the reconstructed samples; for non-linear laws the
reconstruction differs from the true law only through the out-of-band content of the motion
and near the record's ends (the circular wrap of a non-periodic record), which ``valid``
excludes (``edge_s`` each end, default 4 / f_lo: the window's edge transient has
decayed below 0.1 % of the signal there). The even extension of every record before the
FFT keeps the wrap continuous. Term searches apply W to their non-linear candidate
features too (``RestoringForce.band``), so that G and features see the same band; W is
not a projector (its ramps), so a model's *linear* part is compared on dx, dv directly.
Default band: f_lo = 2 Hz, f_hi = 0.8 f_s / 2, or ``band_hz="auto"`` (:func:`auto_band`,
the default of :func:`restoring_force_from_run` when the accelerometer noise is declared):
the range where the acceleration PSD is >= 1000 x its noise PSD. Displacement noise from
white accelerometer noise grows like f_lo^(-3/2), and errors in dx, being correlated with
those in G through a1, bias the apparent stiffness towards m1 w^2 at the band edges --
a level- and frequency-dependent artefact that mimics non-linear and viscoelastic terms;
``RestoringForce.noise_ratio`` = sigma_dx / x_rms tells how much of dx is noise (the term
search and signatures leave out runs above 5 %). Choose f_hi below the anti-alias
cut-off of the data (the paper's 100 Hz at 256 Hz after decimation). Motion outside the
band (e.g. quasi-static motion below f_lo) still acts on a non-linear isolator but is not
measurable: it limits how well any law evaluated on the reconstructed motion can
reproduce the band-limited force.

Uncertainty from sensor noise. With white sensor noise of r.m.s. sigma_f (force, N) and
sigma_a (each accelerometer, m/s^2), independent between sensors, the per-sample standard
deviations of the reconstructed signals are exact for the linear operator:

    sigma_G^2  = (sigma_f^2 + m1^2 sigma_a1^2) mean_k |W_k|^2
    sigma_dx^2 = s_a^2 mean_k |W_k|^2 / w_k^4,   sigma_dv^2 = s_a^2 mean_k |W_k|^2 / w_k^2

over all two-sided DFT bins k (w_k = 2 pi f_k), with s_a^2 the summed noise variance of the
accelerometers entering dx (a1, and the beam sensor(s) in the m.d.o.f. case, weighted by
their interpolation weights squared). Unknown noise (None) gives NaN.

M.d.o.f. beam motion at the isolator. ``beam_at="nearest"`` (default) uses the beam
accelerometer nearest to the isolator location a -- on the paper's rig sensor 2 sits at the
beam centre under the isolator (Fig. 8: H_21) -- and records its distance
(``RestoringForce.beam_offset_m``); ``"interpolate"`` linearly interpolates between the
two sensors bracketing a (second-order error in the sensor spacing times the beam
curvature, so only for closely spaced sensors). A sensor exactly at a is always exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from sim.errors import ParameterError

# the data-set side (which sensors, which signs)
from .rf_dataset import ComponentSignals, component_signals, restoring_force_from_run

__all__ = [
    "as_runs",
    "RestoringForce",
    "band_window",
    "band_apply",
    "band_integrate",
    "auto_band",
    "sdof_restoring_force",
    "mdof_restoring_force",
    "component_restoring_force",
    "component_band",
    "edge_transient_s",
    "ComponentSignals",
    "component_signals",
    "restoring_force_from_run",
]


@dataclass(frozen=True)
class RestoringForce:
    """Reconstructed restoring-force samples of one run (SI units, n samples).

    Attributes:
        t: (n,) sample times (s).
        dx: (n,) relative displacement across the isolator (m), band-limited.
        dv: (n,) relative velocity (m/s), band-limited.
        G: (n,) isolator force (N), band-limited with the same window.
        sigma_dx, sigma_dv, sigma_G: per-sample noise standard deviations (m, m/s, N) from
            the sensor noise (NaN when the noise is unknown).
        valid: (n,) bool, samples away from the record's ends (``edge_s``).
        fs_hz: sample rate (Hz); band_hz: (f_lo, f_hi) of the window W (Hz).
        kind: "sdof", "mdof" or "component".
        excitation: "random", "fixed-sine", ... (free text; None if unknown).
        frequency_hz: drive frequency of a fixed-sine run (Hz) or None.
        level_rms_n: r.m.s. drive force (N) or None.
        name: the run's name (e.g. its file) or None.
        beam_offset_m: m.d.o.f.: distance from the isolator to the beam sensor used (m).
    """

    t: np.ndarray
    dx: np.ndarray
    dv: np.ndarray
    G: np.ndarray
    sigma_dx: float
    sigma_dv: float
    sigma_G: float
    valid: np.ndarray
    fs_hz: float
    band_hz: tuple[float, float]
    kind: str = "sdof"
    excitation: str | None = None
    frequency_hz: float | None = None
    level_rms_n: float | None = None
    name: str | None = None
    beam_offset_m: float = 0.0
    meta: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n(self) -> int:
        return int(self.t.size)

    def band(self, x) -> np.ndarray:
        """Apply this run's band window W to a signal (or signals) of shape (..., n)."""
        return band_apply(x, self.fs_hz, self.band_hz)

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dx, dv, G) over the valid samples, each (n_valid,)."""
        m = self.valid
        return self.dx[m], self.dv[m], self.G[m]

    @property
    def x_rms(self) -> float:
        """r.m.s. of dx over the valid samples (m)."""
        return float(np.sqrt(np.mean(self.dx[self.valid] ** 2)))

    @property
    def noise_ratio(self) -> float:
        """sigma_dx / x_rms: the displacement noise share (NaN if the noise is unknown)."""
        return float(self.sigma_dx / self.x_rms) if self.x_rms > 0 else np.inf

    @property
    def v_rms(self) -> float:
        return float(np.sqrt(np.mean(self.dv[self.valid] ** 2)))

    @property
    def G_rms(self) -> float:
        return float(np.sqrt(np.mean(self.G[self.valid] ** 2)))

    def with_G(self, G) -> RestoringForce:
        """A copy with another force record (e.g. a model's G along the same motion)."""
        G = np.asarray(G, dtype=float)
        if G.shape != self.G.shape:
            raise ParameterError("G", f"an array of shape {self.G.shape}", G.shape)
        return replace(self, G=G)


# ---------------------------------------------------------------------------------------
def as_runs(samples) -> list[RestoringForce]:
    """A RestoringForce or a sequence of them as a non-empty list (else a ParameterError
    naming ``samples``): the input check of the term search and the signatures."""
    if isinstance(samples, RestoringForce):
        samples = [samples]
    out = list(samples)
    if not out or not all(isinstance(s, RestoringForce) for s in out):
        raise ParameterError("samples", "a RestoringForce or a non-empty sequence of them")
    return out


def _band(fs: float, band_hz, n: int | None = None, *,
          dc: bool = False) -> tuple[float, float]:
    """Checked (f_lo, f_hi); ``dc``: f_lo = 0 (mean removal only) is allowed -- only where
    the displacement is measured, not integrated (component tests)."""
    if band_hz is None:
        return 2.0, 0.8 * fs / 2.0
    try:
        lo, hi = (float(b) for b in band_hz)
    except (TypeError, ValueError):
        raise ParameterError("band_hz", "a pair (f_lo, f_hi) in Hz", band_hz) from None
    if dc and lo == 0.0 and 0.0 < hi <= fs / 2.0:
        return lo, hi
    if not (0.0 < lo < hi <= fs / 2.0):
        what = "0 <= f_lo" if dc else "0 < f_lo"
        raise ParameterError("band_hz", f"{what} < f_hi <= f_s/2 = {fs / 2} Hz", band_hz)
    if n is not None and lo / 2.0 < fs / n:
        raise ParameterError("band_hz", f"f_lo >= 2 f_s / n = {2 * fs / n:.4g} Hz (the record "
                             "must resolve the window's lower ramp)", band_hz)
    return lo, hi


def component_band(fs_hz: float, band_hz=None, n: int | None = None) -> tuple[float, float]:
    """A component test's checked band: default (0, 0.8 f_s / 2), the mean removed only
    (the displacement is measured, not integrated); f_lo = 0 allowed."""
    return _band(fs_hz, (0.0, 0.8 * fs_hz / 2.0) if band_hz is None else band_hz, n, dc=True)


def auto_band(a_rel, fs_hz: float, noise_accel: float, *, snr: float = 1000.0,
              f_lo_min: float = 2.0, f_hi_max=None) -> tuple[float, float]:
    """The band (f_lo, f_hi) in which the acceleration is well above its white noise.

    Errors in the regressor dx are correlated with the errors in G = f1 - m1 a1 (the same
    accelerometer), and with S_nn / S_xx of order one at a band edge they bias the
    apparent dynamic stiffness towards the mass line m1 w^2 there -- a frequency- and
    level-dependent artefact that mimics viscoelastic and amplitude-dependent terms. The
    band is therefore the contiguous range around the peak of the acceleration PSD
    (Welch, Hann) in which S_aa(f) >= snr x the noise PSD 2 sigma_a^2 / f_s (one-sided),
    i.e. noise below 1/snr of the signal's spectral density (default 0.1 %), clipped to
    [f_lo_min, f_hi_max] (f_hi_max default 0.8 f_s / 2) and to f_lo >= 8 f_s / n.

    Args:
        a_rel: (n,) acceleration whose double integral is dx (m/s^2).
        noise_accel: summed white-noise r.m.s. of the accelerometers entering a_rel.
    """
    from scipy import signal

    a = _rec("a_rel", a_rel)
    fs = _pos("fs_hz", fs_hz)
    s = _sig("noise_accel", noise_accel)
    if not np.isfinite(s):
        raise ParameterError("noise_accel", "a known accelerometer noise r.m.s. for an "
                             "automatic band (or give band_hz)")
    hi_max = 0.8 * fs / 2.0 if f_hi_max is None else float(f_hi_max)
    lo_min = max(float(f_lo_min), 8.0 * fs / a.size)
    nps = int(2 ** np.floor(np.log2(max(64, a.size // 8))))
    f, S = signal.welch(a, fs=fs, nperseg=nps)
    ok = S >= snr * 2.0 * s**2 / fs
    inside = (f >= lo_min) & (f <= hi_max)
    cand = np.flatnonzero(inside)
    if cand.size == 0:
        raise ParameterError("a_rel", "a record resolving frequencies in the band", a.size)
    k = int(cand[np.argmax(S[cand])])
    if not ok[k]:
        raise ParameterError("noise_accel", f"an accelerometer noise below the signal: the "
                             f"PSD peak is < {snr:g} x the noise PSD", s)
    i = k
    while i - 1 >= 0 and ok[i - 1] and f[i - 1] >= lo_min:
        i -= 1
    j = k
    while j + 1 < f.size and ok[j + 1] and f[j + 1] <= hi_max:
        j += 1
    lo, hi = max(lo_min, float(f[i])), min(hi_max, float(f[j]))
    if hi <= 1.5 * lo:
        raise ParameterError("noise_accel", f"a noise leaving a usable band (only "
                             f"{lo:.3g}-{hi:.3g} Hz has S_aa >= {snr:g} x noise)", s)
    return lo, hi


def band_window(n: int, fs_hz: float, band_hz=None) -> tuple[np.ndarray, np.ndarray]:
    """The band window W at the rfft bins of an n-sample record (module docstring).

    Returns:
        (f_hz, W), each of shape (n // 2 + 1,).
    """
    lo, hi = _band(fs_hz, band_hz, dc=True)
    f = np.fft.rfftfreq(n, 1.0 / fs_hz)
    W = np.zeros_like(f)
    W[(f >= lo) & (f <= hi) & (f > 0)] = 1.0  # f_lo = 0: the mean removed, no lower ramp
    r = (f >= lo / 2.0) & (f < lo)
    W[r] = 0.5 - 0.5 * np.cos(np.pi * (f[r] - lo / 2.0) / (lo / 2.0))
    top = min(1.25 * hi, fs_hz / 2.0)
    if top > hi:
        r = (f > hi) & (f <= top)
        W[r] = 0.5 + 0.5 * np.cos(np.pi * (f[r] - hi) / (top - hi))
    return f, W


def band_apply(x, fs_hz: float, band_hz=None) -> np.ndarray:
    """Zero-phase band window W applied over the last axis of x (..., n)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[-1]
    _, W = band_window(2 * n, fs_hz, band_hz)
    return np.fft.irfft(np.fft.rfft(_mirror(x), axis=-1) * W, 2 * n, axis=-1)[..., :n]


def _mirror(x):
    """Even extension (x, reversed x), length 2n: continuous at both joins (module doc)."""
    return np.concatenate([x, x[..., ::-1]], axis=-1)


def band_integrate(a, fs_hz: float, band_hz=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Band-limited frequency-domain integration of an acceleration record.

    Args:
        a: acceleration (m/s^2), shape (..., n).
        fs_hz: sample rate (Hz); band_hz: (f_lo, f_hi) Hz (module docstring).

    Returns:
        (x m, v m/s, a_band m/s^2), each (..., n): W A / (i w)^2, W A / (i w), W A.
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[-1]
    _band(fs_hz, band_hz)  # f_lo > 0: 1 / w^2 amplifies the lowest bins without bound
    f, W = band_window(2 * n, fs_hz, band_hz)
    A = np.fft.rfft(_mirror(a), axis=-1) * W
    iw = 2j * np.pi * f
    iw[0] = 1.0  # W = 0 there
    v = np.fft.irfft(A / iw, 2 * n, axis=-1)[..., :n]
    x = np.fft.irfft(A / iw**2, 2 * n, axis=-1)[..., :n]
    return x, v, np.fft.irfft(A, 2 * n, axis=-1)[..., :n]


def _noise_gains(n: int, fs: float, band) -> tuple[float, float, float]:
    """sqrt(mean_k |W|^2 / w^(2p)) for p = 0, 1, 2 over the two-sided DFT bins."""
    from .band_motion import gains  # band_motion imports this module

    g = gains(n, fs, band)
    return g[0], g[1], g[2]


def _sig(name, s):
    if s is None:
        return np.nan
    s = float(s)
    if not np.isfinite(s) or s < 0:
        raise ParameterError(name, "a non-negative finite noise r.m.s. (sensor unit) or None", s)
    return s


def _rec(name, x, n=None):
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 16 or not np.all(np.isfinite(x)):
        raise ParameterError(name, "a finite 1-D record of at least 16 samples",
                             x.shape if x.ndim != 1 else x.size)
    if n is not None and x.size != n:
        raise ParameterError(name, f"{n} samples, the length of the force record", x.size)
    return x


def edge_transient_s(fs_hz: float, band) -> float:
    """The default discarded end (s) of a band-windowed record: 4 / f_lo (the lower ramp's
    transient below 0.1 %, module docstring); with f_lo = 0 (no lower ramp), 4 / the upper
    ramp's width (0 without one)."""
    lo, hi = band
    if lo > 0:
        return 4.0 / lo
    top = min(1.25 * hi, fs_hz / 2.0)
    return 4.0 / (top - hi) if top > hi else 0.0


def _valid(n, fs, band, edge_s):
    e = edge_transient_s(fs, band) if edge_s is None else float(edge_s)
    if e < 0:
        raise ParameterError("edge_s", "a non-negative time (s)", edge_s)
    k = int(np.ceil(e * fs))
    if 2 * k >= n - 8:
        raise ParameterError("edge_s", f"edges leaving samples in a record of {n / fs:.3g} s "
                             f"(2 x {e:.3g} s requested; lengthen the record, raise f_lo or pass a "
                             "shorter edge_s)", e)
    m = np.zeros(n, dtype=bool)
    m[k:n - k] = True
    return m


def sdof_restoring_force(force, accel, fs_hz: float, m1: float, *, band_hz=None,
                         noise_force=None, noise_accel=None, edge_s=None,
                         quantity: str = "acceleration", periodic: bool = False,
                         **info) -> RestoringForce:
    """Restoring force of the s.d.o.f. rig: G = f1 - m1 a1, dx = x1 (rigid base, §4).

    Args:
        force: (n,) drive force f1 on m1 (N). accel: (n,) motion of m1 in ``quantity``
            (acceleration m/s^2 by default; velocity m/s or displacement m:
            :func:`sim.measure.band_motion.band_motion`).
        fs_hz: sample rate (Hz). m1: isolated mass (kg) -- the dynamic mass m_d of §4.
        band_hz: (f_lo, f_hi) Hz of the band window (module docstring), or "auto"
            (:func:`auto_band` on the motion record: where its PSD exceeds 1000 x its
            noise PSD; needs noise_accel).
        noise_force, noise_accel: white-noise r.m.s. of the sensors (N, the motion
            sensor's unit) or None.
        edge_s: samples within edge_s (s) of either end are not ``valid`` (default 4/f_lo;
            ``periodic``: 0).
        periodic: the record is whole steady periods (multisine): plain DFT, exact lines.
        **info: excitation, frequency_hz, level_rms_n, name (stored as given).
    """
    from .band_motion import band_motion, gains, motion_order

    fs = _pos("fs_hz", fs_hz)
    m = _pos("m1", m1)
    f = _rec("force", force)
    a = _rec("accel", accel, f.size)
    e = motion_order(quantity)
    if isinstance(band_hz, str) and band_hz == "auto":
        band_hz = auto_band(a, fs, noise_accel)
    band = _band(fs, band_hz, f.size)
    x, v, a_b = band_motion(a, fs, band, quantity, periodic=periodic)
    if periodic:
        _, W = band_window(f.size, fs, band)
        fb = np.fft.irfft(np.fft.rfft(f) * W, f.size)
    else:
        fb = band_apply(f, fs, band)
    G = fb - m * a_b
    g = gains(f.size, fs, band)
    sf, sa = _sig("noise_force", noise_force), _sig("noise_accel", noise_accel)
    return RestoringForce(t=np.arange(f.size) / fs, dx=x, dv=v, G=G, sigma_dx=sa * g[e],
                          sigma_dv=sa * g[e - 1],
                          sigma_G=np.sqrt((sf * g[0]) ** 2 + (m * sa * g[e - 2]) ** 2),
                          valid=_valid(f.size, fs, band, 0.0 if periodic and edge_s is None
                                       else edge_s), fs_hz=fs, band_hz=band,
                          kind="sdof", **_info(info))


def mdof_restoring_force(force, accel_m1, accel_beam, beam_locations_m, isolator_location_m,
                         fs_hz: float, m1: float, *, band_hz=None, beam_at: str = "nearest",
                         noise_force=None, noise_accel=None, edge_s=None,
                         **info) -> RestoringForce:
    """Restoring force of the m.d.o.f. rig from m1's equation (Eq. 7, row of m1).

    G = f1 - m1 a1, dx = x1 - w(a), dv = v1 - w'(a) with x1, w(a) integrated (band window)
    from the accelerations of m1 and of the beam at the isolator (module docstring).

    Args:
        force: (n,) f1 (N). accel_m1: (n,) acceleration of m1 (m/s^2).
        accel_beam: (n_s, n) (or (n,)) beam accelerations (m/s^2, +x like m1) at
            ``beam_locations_m`` (n_s,) positions y (m).
        isolator_location_m: the isolator's position a (m).
        fs_hz, m1, band_hz, noise_*, edge_s, **info: as :func:`sdof_restoring_force`
            (noise_accel applies to every accelerometer).
        beam_at: "nearest" or "interpolate" (module docstring).
    """
    fs = _pos("fs_hz", fs_hz)
    m = _pos("m1", m1)
    f = _rec("force", force)
    a1 = _rec("accel_m1", accel_m1, f.size)
    ab = np.atleast_2d(np.asarray(accel_beam, dtype=float))
    ys = np.atleast_1d(np.asarray(beam_locations_m, dtype=float))
    if ab.ndim != 2 or ab.shape[1] != f.size or not np.all(np.isfinite(ab)):
        raise ParameterError("accel_beam", f"finite beam records of shape (n_s, {f.size})",
                             ab.shape)
    if ys.shape != (ab.shape[0],) or not np.all(np.isfinite(ys)):
        raise ParameterError("beam_locations_m", f"{ab.shape[0]} finite positions (m), one "
                             "per beam record", ys.shape)
    ya = float(isolator_location_m)
    d = np.abs(ys - ya)
    if beam_at == "nearest" or np.min(d) == 0.0:
        i = int(np.argmin(d))
        wts = {i: 1.0}
        off = float(d[i])
    elif beam_at == "interpolate":
        lo = np.where(ys <= ya)[0]
        hi = np.where(ys >= ya)[0]
        if lo.size == 0 or hi.size == 0:
            raise ParameterError("beam_at", "'nearest' unless beam sensors bracket the "
                                 f"isolator at a = {ya} m", beam_at)
        i = int(lo[np.argmax(ys[lo])])
        j = int(hi[np.argmin(ys[hi])])
        s = (ya - ys[i]) / (ys[j] - ys[i])
        wts = {i: 1.0 - s, j: s}
        off = float(min(d[i], d[j]))
    else:
        raise ParameterError("beam_at", "'nearest' or 'interpolate'", beam_at)
    a_rel = a1 - sum(w * ab[k] for k, w in wts.items())
    if isinstance(band_hz, str) and band_hz == "auto":
        band_hz = auto_band(a_rel, fs, _sig("noise_accel", noise_accel) * np.sqrt(
            1.0 + sum(w**2 for w in wts.values())))
    band = _band(fs, band_hz, f.size)
    x, v, _ = band_integrate(a_rel, fs, band)
    _, _, a1b = band_integrate(a1, fs, band)
    G = band_apply(f, fs, band) - m * a1b
    g0, g1, g2 = _noise_gains(f.size, fs, band)
    sf, sa = _sig("noise_force", noise_force), _sig("noise_accel", noise_accel)
    s_rel = sa * np.sqrt(1.0 + sum(w**2 for w in wts.values()))
    return RestoringForce(t=np.arange(f.size) / fs, dx=x, dv=v, G=G, sigma_dx=s_rel * g2,
                          sigma_dv=s_rel * g1, sigma_G=np.sqrt(sf**2 + (m * sa) ** 2) * g0,
                          valid=_valid(f.size, fs, band, edge_s), fs_hz=fs, band_hz=band,
                          kind="mdof", beam_offset_m=off, **_info(info))


def component_restoring_force(force, displacement, fs_hz: float, *, band_hz=None,
                              noise_force=None, noise_displacement=None, edge_s=None,
                              **info) -> RestoringForce:
    """Component (non-resonant) test: G and dx measured directly; dv = i w W X (spectral).

    The displacement is measured, not integrated, so nothing below the drive needs
    cutting: the default band is (0, 0.8 f_s / 2), f_lo = 0 meaning only the mean is
    removed (a sensor's zero and the static preload), and the default ``edge_s`` is then
    the upper ramp's transient only (:func:`edge_transient_s`, a few ms). A likelihood that
    integrates states from rest along the record needs more: ``edge_s`` of a few periods
    of the slowest drive (:func:`sim.measure.rf_dataset.component_edge_s`, what
    :func:`restoring_force_from_run` and the restoring-force likelihood pass).

    Args:
        force: (n,) transmitted force G (N). displacement: (n,) relative displacement (m).
        noise_force (N), noise_displacement (m): white-noise r.m.s. or None.
        band_hz: (f_lo, f_hi) Hz with 0 <= f_lo; default (0, 0.8 f_s / 2).
        Other arguments: as :func:`sdof_restoring_force`.
    """
    fs = _pos("fs_hz", fs_hz)
    f = _rec("force", force)
    x = _rec("displacement", displacement, f.size)
    band = component_band(fs, band_hz, f.size)
    # the even extension, as for G (band_apply): G = k dx + c dv holds exactly for a
    # linear law (a circular transform of dx left ~3e-4 of x_rms on non-periodic records)
    n = f.size
    f2, W2 = band_window(2 * n, fs, band)
    X = np.fft.rfft(_mirror(x)) * W2
    dx = np.fft.irfft(X, 2 * n)[:n]
    dv = np.fft.irfft(2j * np.pi * f2 * X, 2 * n)[:n]
    fr, W = band_window(n, fs, band)
    g0, _, _ = _noise_gains(f.size, fs, band)
    w = 2 * np.pi * fr
    mult = np.where((np.arange(fr.size) == 0) | ((f.size % 2 == 0) & (np.arange(fr.size)
                                                                     == fr.size - 1)), 1.0, 2.0)
    gv = float(np.sqrt(np.sum(mult * (W * w) ** 2) / f.size))
    sf, sx = _sig("noise_force", noise_force), _sig("noise_displacement", noise_displacement)
    return RestoringForce(t=np.arange(f.size) / fs, dx=dx, dv=dv, G=band_apply(f, fs, band),
                          sigma_dx=sx * g0, sigma_dv=sx * gv, sigma_G=sf * g0,
                          valid=_valid(f.size, fs, band, edge_s), fs_hz=fs, band_hz=band,
                          kind="component", **_info(info))


def _pos(name, v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ParameterError(name, "a positive number", v) from None
    if not (np.isfinite(v) and v > 0):
        raise ParameterError(name, "a positive finite number", v)
    return v


def _info(info):
    allowed = ("excitation", "frequency_hz", "level_rms_n", "name", "meta")
    for k in info:
        if k not in allowed:
            raise ParameterError(k, "one of " + ", ".join(allowed))
    return info
