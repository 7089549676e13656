"""Spectral estimates of the paper's FRF processing (§4-5) and of its sine tests.

* Welch-averaged auto/cross spectra, the H1 and H2 FRF estimators and the coherence
  (Bendat & Piersol, *Random Data*, ch. 9; the paper's refs [28, 29]): from a force x
  (the input, N) and responses y (output, e.g. m/s^2 -> accelerance in m/(s^2 N)).
* The random error of |H1| (Bendat & Piersol, *Random Data*, ch. 9, gain-factor estimates):
  std |H1| = |H1| sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d)), with n_d the number of
  *independent* averages -- for overlapped segments we use Welch's effective number.
* :func:`harmonics`: amplitudes of the fundamental and harmonics of a fixed-sine test by
  synchronous least squares (no leakage, no window).
* :func:`stepped_sine_frf`: per-step steady-state phasor ratio of a stepped sine.
* :func:`sweep_difference`: the up/down discrepancy of two stepped/swept FRFs.

Conventions: time is the last axis; x has shape (n,), y shape (n,) or (n_out, n); FRFs
have shape (n_f,) or (n_out, n_f); one-sided spectra in unit^2/Hz; phasors X such that
x(t) = Re(X exp(i 2 pi f t)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import signal

from .._validate import as_param
from ..errors import ParameterError

__all__ = [
    "Spectrum",
    "FRFEstimate",
    "Harmonics",
    "SineFRF",
    "SweepDifference",
    "auto_spectrum",
    "frf_estimate",
    "h1",
    "h2",
    "coherence",
    "h1_std",
    "effective_averages",
    "harmonics",
    "sine_phasors",
    "stepped_sine_frf",
    "sweep_difference",
]


class Spectrum(NamedTuple):
    """f_hz (n_f,) Hz; value (..., n_f); n_averages: number of Welch segments."""

    f_hz: np.ndarray
    value: np.ndarray
    n_averages: int


@dataclass(frozen=True)
class FRFEstimate:
    """All Welch estimates of one input x and responses y on the same segments.

    Attributes:
        f_hz: frequencies, shape (n_f,), Hz.
        sxx: input auto-spectrum, (n_f,), unit_x^2/Hz.
        syy: output auto-spectra, (..., n_f), unit_y^2/Hz.
        sxy: cross-spectra E[conj(X) Y], (..., n_f).
        n_averages: number of (overlapping) segments.
        n_effective: Welch's equivalent number of independent averages.
    """

    f_hz: np.ndarray
    sxx: np.ndarray
    syy: np.ndarray
    sxy: np.ndarray
    n_averages: int
    n_effective: float

    @property
    def h1(self) -> np.ndarray:
        """H1 = S_xy / S_xx (unbiased by output noise), shape (..., n_f)."""
        return self.sxy / self.sxx

    @property
    def h2(self) -> np.ndarray:
        """H2 = S_yy / S_yx (unbiased by input noise), shape (..., n_f)."""
        return self.syy / np.conj(self.sxy)

    @property
    def coherence(self) -> np.ndarray:
        """Ordinary coherence |S_xy|^2 / (S_xx S_yy) in [0, 1], shape (..., n_f)."""
        return np.clip(np.abs(self.sxy) ** 2 / (self.sxx * self.syy), 0.0, 1.0)

    @property
    def h1_std(self) -> np.ndarray:
        """Standard deviation of |H1| (unit of H), shape (..., n_f); see :func:`h1_std`."""
        return h1_std(self.h1, self.coherence, self.n_effective)


def _segmenting(n: int, fs: float, nperseg: int | None, overlap: float):
    fs = as_param("fs", fs, unit="Hz")
    if nperseg is None:
        nperseg = min(n, 256)
    if int(nperseg) != nperseg or not 8 <= nperseg <= n:
        raise ParameterError("nperseg", f"an integer in [8, n = {n}] (samples per segment)",
                             nperseg)
    if not 0.0 <= overlap < 1.0:
        raise ParameterError("overlap", "a fraction in [0, 1)", overlap)
    nperseg = int(nperseg)
    noverlap = int(round(overlap * nperseg))
    n_avg = (n - noverlap) // (nperseg - noverlap)
    return fs, nperseg, noverlap, n_avg


def effective_averages(n_segments: int, nperseg: int, noverlap: int,
                       window="hann") -> float:
    """Welch's (1967) equivalent number of independent averages of overlapped segments.

    n_eff = K / (1 + 2 sum_{j=1}^{K-1} (1 - j/K) rho(j)^2), rho(j) the normalised overlap
    correlation of the window shifted by j (nperseg - noverlap) samples. For a Hann
    window at 50 % overlap rho(1) = 1/6, so n_eff ~ K / 1.056.
    """
    w = signal.get_window(window, nperseg)
    hop = nperseg - noverlap
    w2 = np.sum(w**2)
    total = 1.0
    for j in range(1, n_segments):
        if j * hop >= nperseg:
            break
        rho = np.sum(w[j * hop:] * w[: nperseg - j * hop]) / w2
        total += 2.0 * (1.0 - j / n_segments) * rho**2
    return n_segments / total


def frf_estimate(x, y, fs: float, nperseg: int | None = None, window="hann",
                 overlap: float = 0.5, detrend="constant") -> FRFEstimate:
    """Welch auto/cross spectra of input x (n,) and outputs y (..., n) on common segments.

    Args:
        x: input (force), shape (n,), N.
        y: response(s), shape (n,) or (n_out, n).
        fs: sample rate (Hz).
        nperseg: samples per segment (frequency resolution fs / nperseg); default 256.
        window: scipy window name; the paper uses Hann ("Hanning").
        overlap: segment overlap fraction (0.5 default).
        detrend: per-segment detrend passed to scipy.signal ("constant", False, ...).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim != 1:
        raise ParameterError("x", "a 1-D input signal (n,)", x.shape)
    if y.shape[-1] != x.shape[-1]:
        raise ParameterError("y", f"signals of length n = {x.size} along the last axis",
                             y.shape)
    fs, nperseg, noverlap, n_avg = _segmenting(x.size, fs, nperseg, overlap)
    kw = dict(fs=fs, window=window, nperseg=nperseg, noverlap=noverlap, detrend=detrend)
    f, sxx = signal.welch(x, **kw)
    _, syy = signal.welch(y, axis=-1, **kw)
    _, sxy = signal.csd(x, y, axis=-1, **kw)
    if np.any(sxx <= 0):
        sxx = np.where(sxx > 0, sxx, np.finfo(float).tiny)
    return FRFEstimate(f, sxx, syy, sxy, n_avg,
                       effective_averages(n_avg, nperseg, noverlap, window))


def auto_spectrum(x, fs: float, nperseg: int | None = None, window="hann",
                  overlap: float = 0.5, detrend="constant") -> Spectrum:
    """One-sided Welch PSD of x (..., n): unit^2/Hz, shape (..., n_f)."""
    x = np.asarray(x, dtype=float)
    fs, nperseg, noverlap, n_avg = _segmenting(x.shape[-1], fs, nperseg, overlap)
    f, s = signal.welch(x, fs=fs, window=window, nperseg=nperseg, noverlap=noverlap,
                        detrend=detrend, axis=-1)
    return Spectrum(f, s, n_avg)


def h1(x, y, fs, nperseg=None, window="hann", overlap=0.5) -> Spectrum:
    """H1 = S_xy / S_xx, shape (..., n_f): the paper's estimator (unbiased by output noise)."""
    e = frf_estimate(x, y, fs, nperseg, window, overlap)
    return Spectrum(e.f_hz, e.h1, e.n_averages)


def h2(x, y, fs, nperseg=None, window="hann", overlap=0.5) -> Spectrum:
    """H2 = S_yy / S_yx, shape (..., n_f) (unbiased by input noise; |H2| >= |H1|)."""
    e = frf_estimate(x, y, fs, nperseg, window, overlap)
    return Spectrum(e.f_hz, e.h2, e.n_averages)


def coherence(x, y, fs, nperseg=None, window="hann", overlap=0.5) -> Spectrum:
    """Ordinary coherence gamma^2 = H1 / H2, shape (..., n_f), in [0, 1]."""
    e = frf_estimate(x, y, fs, nperseg, window, overlap)
    return Spectrum(e.f_hz, e.coherence, e.n_averages)


def h1_std(h, coh, n_averages: float) -> np.ndarray:
    """Random error of |H1|: |H| sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d)) (B&P, ch. 9).

    Args:
        h: the H1 estimate, shape (..., n_f).
        coh: coherence gamma^2, same shape, in (0, 1].
        n_averages: number of independent averages n_d (use ``n_effective`` for
            overlapped segments).

    Returns:
        std of |H1| in the unit of H, shape (..., n_f); inf where gamma^2 = 0.
    """
    coh = np.clip(np.asarray(coh, dtype=float), 0.0, 1.0)
    with np.errstate(divide="ignore"):
        eps = np.sqrt(1.0 - coh) / (np.sqrt(coh) * np.sqrt(2.0 * n_averages))
    return np.abs(h) * eps


# --- sine tests -----------------------------------------------------------------------------

class Harmonics(NamedTuple):
    """Harmonic content of a sine test: order k = 1..n at frequency k f0.

    ``phasor`` (..., n) complex (x = Re(phasor exp(i 2 pi k f0 t))); ``amplitude`` its
    modulus (peak, unit of x); ``relative`` = amplitude / amplitude of the fundamental.
    """

    order: np.ndarray
    frequency_hz: np.ndarray
    phasor: np.ndarray

    @property
    def amplitude(self) -> np.ndarray:
        return np.abs(self.phasor)

    @property
    def relative(self) -> np.ndarray:
        a = self.amplitude
        return a / a[..., :1]


def sine_phasors(x, fs: float, freqs_hz) -> np.ndarray:
    """Least-squares phasors of x (..., n) at the frequencies freqs_hz (m,), with a mean.

    Fits x(t) ~ c + sum_k Re(X_k exp(i 2 pi f_k t)) over the whole record (synchronous
    detection): exact for stationary sums of sines, with no window and no leakage even
    for a non-integer number of periods. Returns X of shape (..., m).
    """
    x = np.asarray(x, dtype=float)
    freqs = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    t = np.arange(x.shape[-1]) / fs
    arg = 2 * np.pi * freqs[None, :] * t[:, None]
    A = np.concatenate([np.ones((t.size, 1)), np.cos(arg), -np.sin(arg)], axis=1)
    rhs = x.reshape(-1, x.shape[-1]).T
    coef, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    m = freqs.size
    X = (coef[1:1 + m] + 1j * coef[1 + m:]).T
    return X.reshape(x.shape[:-1] + (m,))


def harmonics(x, fs: float, f0: float, n: int = 5) -> Harmonics:
    """Fundamental and harmonics 2..n of a fixed-sine response (paper §4: super-harmonics).

    Args:
        x: signal(s), shape (..., n_samples), over a steady (transient-free) part.
        fs: sample rate (Hz).
        f0: drive frequency (Hz), known exactly (the generator's).
        n: number of orders, n f0 < fs / 2; the record must span >= 2 periods.
    """
    fs = as_param("fs", fs, unit="Hz")
    f0 = as_param("f0", f0, unit="Hz")
    if int(n) != n or n < 1:
        raise ParameterError("n", "a positive integer number of orders", n)
    if not n * f0 < fs / 2:
        raise ParameterError("n", f"n f0 below the Nyquist frequency, n < {fs / (2 * f0)}", n)
    x = np.asarray(x, dtype=float)
    if x.shape[-1] < 2 * fs / f0:
        raise ParameterError("x", f"a record of at least two periods ({2 * fs / f0:.0f} "
                             "samples)", x.shape)
    orders = np.arange(1, int(n) + 1)
    return Harmonics(orders, orders * f0, sine_phasors(x, fs, orders * f0))


class SineFRF(NamedTuple):
    """f_hz (n_steps,) in drive order; H (..., n_steps) complex response/force ratio."""

    f_hz: np.ndarray
    H: np.ndarray


def stepped_sine_frf(force, response, schedule, fs: float) -> SineFRF:
    """Steady-state FRF of a stepped sine: Y(f_k) / F(f_k) at each drive frequency.

    Both phasors are least-squares fits at the step's frequency over the steady part
    [steady_start, stop) of each dwell (see :class:`sim.excitation.StepSchedule`), so
    the transient after each step and any harmonics are rejected.

    Args:
        force: shape (n,), N.  response: shape (n,) or (n_out, n).
        schedule: a StepSchedule (frequency_hz, start, steady_start, stop).
        fs: sample rate (Hz) of the signals (the schedule's indices refer to it).
    """
    fs = as_param("fs", fs, unit="Hz")
    force = np.asarray(force, dtype=float)
    response = np.asarray(response, dtype=float)
    n = force.shape[-1]
    if response.shape[-1] != n:
        raise ParameterError("response", f"signals of length {n} like force", response.shape)
    if int(np.max(schedule.stop)) > n:
        raise ParameterError("schedule", f"step indices within the record of {n} samples",
                             int(np.max(schedule.stop)))
    H = np.empty(response.shape[:-1] + (len(schedule),), dtype=complex)
    for k, (fk, a, b) in enumerate(zip(schedule.frequency_hz, schedule.steady_start,
                                       schedule.stop, strict=True)):
        F = sine_phasors(force[a:b], fs, [fk])[0]
        Y = sine_phasors(response[..., a:b], fs, [fk])[..., 0]
        H[..., k] = Y / F
    return SineFRF(np.asarray(schedule.frequency_hz, dtype=float), H)


@dataclass(frozen=True)
class SweepDifference:
    """Up/down discrepancy of two sine FRFs (paper §4-5: a sign of non-linearity).

    Attributes (per output, shape (...)):
        max_relative_difference: max_f ||H_up| - |H_down|| / max(|H_up|, |H_down|).
        peak_ratio: max|H_down| / max|H_up| - 1 (the paper's "50 % discrepancy").
        peak_up_hz, peak_down_hz: peak frequencies (parabolic interpolation), Hz.
        peak_shift_hz: peak_down_hz - peak_up_hz.
    """

    f_hz: np.ndarray
    relative_difference: np.ndarray
    max_relative_difference: np.ndarray
    peak_ratio: np.ndarray
    peak_up_hz: np.ndarray
    peak_down_hz: np.ndarray

    @property
    def peak_shift_hz(self) -> np.ndarray:
        return self.peak_down_hz - self.peak_up_hz


def _peak(f, mag):
    """Peak frequency and height of |H| (..., n_f) by a parabola through the top 3 points."""
    i = np.argmax(mag, axis=-1)
    i = np.clip(i, 1, f.size - 2)
    out_f = np.empty(mag.shape[:-1])
    out_m = np.empty(mag.shape[:-1])
    for idx in np.ndindex(mag.shape[:-1]):
        j = i[idx]
        c = np.polyfit(f[j - 1:j + 2] - f[j], mag[idx][j - 1:j + 2], 2)
        if c[0] < 0:
            df = -c[1] / (2 * c[0])
            out_f[idx] = f[j] + np.clip(df, f[j - 1] - f[j], f[j + 1] - f[j])
            out_m[idx] = np.polyval(c, out_f[idx] - f[j])
        else:
            out_f[idx], out_m[idx] = f[j], mag[idx][j]
    return out_f, out_m


def sweep_difference(frf_up, frf_down) -> SweepDifference:
    """Compare an up- and a down-sweep FRF, each (f_hz (n_f,), H (..., n_f)).

    The down FRF's magnitude is interpolated onto the up frequencies inside their common
    range (both are sorted by frequency first).
    """
    fu, Hu = (np.asarray(a) for a in frf_up)
    fd, Hd = (np.asarray(a) for a in frf_down)
    ou, od = np.argsort(fu), np.argsort(fd)
    fu, mu = fu[ou], np.abs(Hu)[..., ou]
    fd, md = fd[od], np.abs(Hd)[..., od]
    keep = (fu >= fd[0]) & (fu <= fd[-1])
    if np.count_nonzero(keep) < 3:
        raise ParameterError("frf_down", "a frequency range overlapping frf_up in >= 3 "
                             "points", (float(fd[0]), float(fd[-1])))
    f = fu[keep]
    mu = mu[..., keep]
    md_i = np.empty_like(mu)
    for idx in np.ndindex(mu.shape[:-1]):
        md_i[idx] = np.interp(f, fd, md[idx])
    rel = np.abs(mu - md_i) / np.maximum(np.maximum(mu, md_i), np.finfo(float).tiny)
    pu_f, pu_m = _peak(f, mu)
    pd_f, pd_m = _peak(f, md_i)
    return SweepDifference(f, rel, rel.max(axis=-1), pd_m / pu_m - 1.0, pu_f, pd_f)
