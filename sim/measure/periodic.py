"""Periodic (multisine) runs: period averaging, noise, best linear approximation, distortion.

The standard non-parametric analysis of Pintelon & Schoukens (System Identification, 2nd
ed., 2012, ch. 2-3), for a record of whole periods of N samples in steady state:

* each steady period p (transients discarded) gives a DFT X_p(k) = rfft(period)/N, so a
  line k (frequency k fs / N) of cosine amplitude A has |X(k)| = A / 2;
* the mean over P periods X(k) is the signal; the sample variance over periods
  s2(k) = sum_p |X_p - X|^2 / (P - 1) is the noise variance of one period's DFT, and
  s2(k) / P that of the mean. Everything periodic (the signal *and* the non-linear
  distortion) cancels from s2: it sees only noise;
* the noise r.m.s. in the time domain follows by Parseval, sigma^2 = sum of s2 over all
  N two-sided bins: comparable to a sensor's ``noise_rms`` (sensor unit);
* the best linear approximation G_BLA(k) = Y(k) / U(k) on the excited lines, with its
  first-order noise variance (input and output noise and their covariance);
* the non-excited detection lines: power above the noise there is non-linear distortion;
  odd lines see odd non-linearities (x^3), even lines even ones (x^2) (odd multisines).

Functions are pure; results are frozen dataclasses (SI; the signals' own units).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = [
    "PeriodSpectra",
    "BestLinearApproximation",
    "Distortion",
    "PeriodicAnalysis",
    "steady_periods",
    "period_spectra",
    "noise_rms",
    "best_linear_approximation",
    "distortion",
    "analyse_periodic",
    "analyse_run",
]


@dataclass(frozen=True, eq=False)
class PeriodSpectra:
    """Per-line statistics of one signal over its P steady periods.

    Attributes:
        frequency_hz: line frequencies k fs / N (Hz), shape (N//2 + 1,), k = 0..N//2.
        periods: P, number of periods averaged (transients excluded).
        samples_per_period: N.
        mean: mean over periods of X_p(k) = rfft(period p) / N, complex, (N//2 + 1,).
        variance: sample variance over periods of X_p(k) (one period's noise), (N//2 + 1,).
    """

    frequency_hz: np.ndarray
    periods: int
    samples_per_period: int
    mean: np.ndarray
    variance: np.ndarray

    @property
    def variance_of_mean(self) -> np.ndarray:
        """Noise variance of ``mean``: variance / P, (N//2 + 1,)."""
        return self.variance / self.periods

    @property
    def noise_rms(self) -> float:
        """Time-domain noise r.m.s. (signal unit): sqrt of s2 summed over the N two-sided
        bins (Parseval; the rfft's interior bins count twice)."""
        return float(np.sqrt(np.sum(_two_sided_weights(self.samples_per_period)
                                    * self.variance)))


@dataclass(frozen=True, eq=False)
class BestLinearApproximation:
    """G_BLA(k) = Y(k) / U(k) on the excited lines, with its noise variance.

    Attributes:
        lines: excited line numbers k, (n,); frequency_hz: k fs / N (Hz), (n,).
        G: complex FRF (unit of y per unit of u), (n,).
        variance: first-order noise variance of G, (n,) (|G|^2 (s2_Y/|Y|^2 + s2_U/|U|^2
            - 2 Re(s2_YU / (Y conj U))), all of the means).
        periods: P.
    """

    lines: np.ndarray
    frequency_hz: np.ndarray
    G: np.ndarray
    variance: np.ndarray
    periods: int


@dataclass(frozen=True, eq=False)
class Distortion:
    """Power of the mean spectrum at non-excited detection lines, against its noise.

    Attributes:
        odd_lines, even_lines: detection line numbers by parity.
        odd_power, even_power: |X(k)|^2 of the mean there (signal unit^2).
        odd_noise, even_noise: noise variance of the mean there (s2 / P).
    Properties ``odd_ratio`` / ``even_ratio``: mean power / mean noise variance; about 1
    with noise only (E|X|^2 = s2/P), >> 1 where non-linear distortion sits (NaN: no line).
    """

    odd_lines: np.ndarray
    even_lines: np.ndarray
    odd_power: np.ndarray
    even_power: np.ndarray
    odd_noise: np.ndarray
    even_noise: np.ndarray

    @staticmethod
    def _ratio(p, s):
        return float(np.mean(p) / np.mean(s)) if p.size and np.mean(s) > 0 else float("nan")

    @property
    def odd_ratio(self) -> float:
        return self._ratio(self.odd_power, self.odd_noise)

    @property
    def even_ratio(self) -> float:
        return self._ratio(self.even_power, self.even_noise)


@dataclass(frozen=True, eq=False)
class PeriodicAnalysis:
    """Everything of one periodic input/output pair: spectra, BLA, output distortion."""

    u: PeriodSpectra
    y: PeriodSpectra
    bla: BestLinearApproximation
    distortion: Distortion


def _two_sided_weights(N: int) -> np.ndarray:
    w = np.full(N // 2 + 1, 2.0)
    w[0] = 1.0
    if N % 2 == 0:
        w[-1] = 1.0
    return w


def _int(name, v, lo):
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer) or v < lo:
        raise ParameterError(name, f"an integer >= {lo}", v)
    return int(v)


def steady_periods(x, samples_per_period: int, transient_periods: int = 0) -> np.ndarray:
    """The record ``x`` (n,) as (P, N) periods, the first ``transient_periods`` dropped.

    Raises:
        ParameterError: n not a multiple of N, or fewer than 2 steady periods (a noise
            variance needs two).
    """
    N = _int("samples_per_period", samples_per_period, 2)
    tr = _int("transient_periods", transient_periods, 0)
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size % N:
        raise ParameterError("x", f"a 1-D record of whole periods of {N} samples",
                             f"shape {a.shape}")
    P = a.size // N - tr
    if P < 2:
        raise ParameterError("transient_periods", f"at least 2 steady periods after "
                             f"discarding {tr} of {a.size // N}", tr)
    return a[tr * N:].reshape(P, N)


def period_spectra(x, samples_per_period: int, fs_hz: float,
                   transient_periods: int = 0) -> PeriodSpectra:
    """Mean and between-period variance of the per-period DFT of ``x`` (module doc)."""
    X = np.fft.rfft(steady_periods(x, samples_per_period, transient_periods), axis=1)
    N = int(samples_per_period)
    X /= N
    P = X.shape[0]
    m = X.mean(axis=0)
    s2 = np.sum(np.abs(X - m) ** 2, axis=0) / (P - 1)
    fs = float(fs_hz)
    if not fs > 0:
        raise ParameterError("fs_hz", "a positive sample rate in Hz", fs_hz)
    return PeriodSpectra(np.arange(N // 2 + 1) * fs / N, P, N, m, s2)


def noise_rms(x, samples_per_period: int, transient_periods: int = 0) -> float:
    """Time-domain noise r.m.s. of ``x`` from its between-period variance (signal unit)."""
    return period_spectra(x, samples_per_period, 1.0, transient_periods).noise_rms


def _lines(name, lines, N) -> np.ndarray:
    k = np.asarray(lines)
    if k.ndim != 1 or k.size == 0 or k.dtype.kind not in "iu" or k.min() < 0 \
            or k.max() > N // 2:
        raise ParameterError(name, f"a non-empty 1-D array of line numbers 0..{N // 2}", lines)
    return k.astype(int)


def best_linear_approximation(u, y, samples_per_period: int, fs_hz: float, excited_lines,
                              transient_periods: int = 0) -> BestLinearApproximation:
    """G_BLA = mean Y / mean U on ``excited_lines`` with its noise variance (module doc)."""
    N = _int("samples_per_period", samples_per_period, 2)
    k = _lines("excited_lines", excited_lines, N)
    U = np.fft.rfft(steady_periods(u, N, transient_periods), axis=1)[:, k] / N
    Y = np.fft.rfft(steady_periods(y, N, transient_periods), axis=1)[:, k] / N
    P = U.shape[0]
    Um, Ym = U.mean(axis=0), Y.mean(axis=0)
    if np.any(Um == 0):
        raise ParameterError("excited_lines", "lines where the input u has power",
                             int(k[np.flatnonzero(Um == 0)[0]]))
    dU, dY = U - Um, Y - Ym
    s_uu = np.sum(np.abs(dU) ** 2, axis=0) / (P - 1) / P
    s_yy = np.sum(np.abs(dY) ** 2, axis=0) / (P - 1) / P
    s_yu = np.sum(dY * np.conj(dU), axis=0) / (P - 1) / P
    G = Ym / Um
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = (s_yy / np.abs(Ym) ** 2 + s_uu / np.abs(Um) ** 2
               - 2.0 * np.real(s_yu / (Ym * np.conj(Um))))
    var = np.abs(G) ** 2 * rel
    var = np.where(np.isfinite(var), np.maximum(var, 0.0), s_yy / np.abs(Um) ** 2)
    return BestLinearApproximation(k, k * float(fs_hz) / N, G, var, P)


def distortion(spectra: PeriodSpectra, excited_lines, detection_lines=None) -> Distortion:
    """Mean power against noise at the detection lines, odd and even separately.

    ``detection_lines`` default: every non-excited line from 1 to the highest excited
    line (the excitation band; DC excluded).
    """
    N = spectra.samples_per_period
    k = _lines("excited_lines", excited_lines, N)
    if detection_lines is None:
        d = np.setdiff1d(np.arange(1, int(k.max()) + 1), k)
    else:
        d = _lines("detection_lines", detection_lines, N)
        if np.intersect1d(d, k).size:
            raise ParameterError("detection_lines", "lines that are not excited",
                                 np.intersect1d(d, k)[:5].tolist())
    p = np.abs(spectra.mean[d]) ** 2
    s = spectra.variance_of_mean[d]
    odd = d % 2 == 1
    return Distortion(d[odd], d[~odd], p[odd], p[~odd], s[odd], s[~odd])


def analyse_periodic(u, y, samples_per_period: int, fs_hz: float, excited_lines,
                     transient_periods: int = 0, detection_lines=None) -> PeriodicAnalysis:
    """Spectra of u and y, the BLA y/u and the distortion of y, in one call."""
    su = period_spectra(u, samples_per_period, fs_hz, transient_periods)
    sy = period_spectra(y, samples_per_period, fs_hz, transient_periods)
    g = best_linear_approximation(u, y, samples_per_period, fs_hz, excited_lines,
                                  transient_periods)
    return PeriodicAnalysis(su, sy, g, distortion(sy, excited_lines, detection_lines))


def analyse_run(run, input_name: str, output_name: str,
                detection_lines=None) -> PeriodicAnalysis:
    """:func:`analyse_periodic` of a multisine :class:`~sim.dataset.Run` (its declared
    periods, lines and transients; signals in the +x convention)."""
    if getattr(run, "excitation", None) != "multisine":
        raise ParameterError("run", "a multisine run (excitation = \"multisine\")",
                             getattr(run, "excitation", run))
    return analyse_periodic(run.plus_x(input_name), run.plus_x(output_name),
                            run.samples_per_period, run.sample_rate_hz, run.excited_lines,
                            run.transient_periods or 0, detection_lines)
