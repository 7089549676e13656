"""The motion a component test's displacement sensor saw: its Wiener estimate and the
sensor noise it still carries (:mod:`calib.likelihood.restoring_force`, "Displacement
noise").

Why. The restoring-force likelihood drives the isolator law with the measured
displacement. Where that record holds only sensor noise (every bin away from a sine
test's drive lines, a random test above its drive band) the model force is K(w) X_n,
pure noise, and the residual variance sigma_F^2 + sigma_X^2 |K(w)|^2 there rewards a
small |K(w)| -- by 2 ln 2 per bin for halving it once sigma_X |K| >> sigma_F, over
thousands of bins. On a null 10-Hz sine test (Eq. 8 isolator, 0.1 um / 1 mN noise) a
Maxwell branch tuned to the truth's 10-Hz complex stiffness but with a smaller |K| above
it scored 5038 above the truth. The cure is the textbook one: condition on the motion,
not on its noisy measurement. Per frequency bin j of the record's DFT, with a true-motion
power s_j^2 and a noise power N = n sigma_X^2, the motion's posterior mean is the Wiener
estimate beta_j X_j, beta_j = s_j^2 / (s_j^2 + N), and its error has power beta_j N
(its autocovariance sigma_X^2 irfft(beta)). The law is driven by the estimate; the error
enters the residual variance through |K|^2 at the fraction of the noise
power that reaches each likelihood bin (:func:`passed_noise_fraction`). Where no motion
was measured beta = 0: the variance is sigma_F^2 alone, whatever K.

The motion spectrum s^2 (:func:`motion_gain`) comes from the displacement record alone
(never from the force, which would let a model's force explain its own input):
- a Welch estimate with Blackman-Harris segments (sidelobes -92 dB, so a drive line does
  not leak into the noise floor), minus the white noise level, where it exceeds that
  level by 5 standard errors of the estimate (else 0);
- and every single DFT bin whose power exceeds ln(10 n_bins) x N (0.1 noise-only bins
  expected above it per record): drive lines and their harmonics, Wiener-weighted
  1 - N / |X_j|^2.
The larger of the two gains holds. A line a Welch segment resolves keeps its
neighbourhood (the Blackman-Harris lobe, +-4 segment bins); a sine record of a whole
number of periods puts its line into one bin of the record's DFT, one not in a whole
number leaks into the neighbouring bins of its DFT, and the parts of that leakage below
the noise are removed with the noise (an error near the record's ends, which the
likelihood's discarded edges mostly hold).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import fft as sfft
from scipy import signal

__all__ = ["denoise", "motion_estimate", "motion_gain", "passed_noise_fraction"]

# standard errors of the Welch estimate by which it must exceed the noise level
_WELCH_Z = 5.0


def motion_gain(x, fs_hz: float, sigma: float, *, threshold=None) -> np.ndarray:
    """Wiener gain beta (n // 2 + 1,) in [0, 1] at the rfft bins of record x (module doc).

    Args:
        x: (n,) measured displacement (m); fs_hz: sample rate (Hz);
        sigma: the sensor's white-noise r.m.s. (m), > 0.
        threshold: single-bin power ratio |X_j|^2 / N above which a bin is a line
            (default ln(10 n_bins)).
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    X = sfft.rfft(x - x.mean())
    N = n * sigma**2
    nb = X.size
    thr = math.log(10.0 * nb) if threshold is None else float(threshold)
    p = np.abs(X) ** 2 / N
    beta = np.where(p >= thr, 1.0 - 1.0 / np.maximum(p, 1.0), 0.0)
    nps = int(2 ** math.floor(math.log2(max(64, n // 8))))
    if n >= 2 * nps:
        f_w, S = signal.welch(x, fs=fs_hz, window="blackmanharris", nperseg=nps,
                              noverlap=3 * nps // 4, detrend="constant")
        noise = 2.0 * sigma**2 / fs_hz * np.ones_like(S)
        noise[0] /= 2.0
        if nps % 2 == 0:
            noise[-1] /= 2.0
        # independent averages: about one per non-overlapping segment
        k_eff = n / nps
        sig = S > noise * (1.0 + _WELCH_Z / math.sqrt(k_eff))
        bw = np.where(sig, 1.0 - noise / np.where(sig, S, 1.0), 0.0)
        bw[0] = 0.0  # the mean is removed by the segments' detrend: not a measurement
        f = np.fft.rfftfreq(n, 1.0 / fs_hz)
        beta = np.maximum(beta, np.interp(f, f_w, bw))
    beta[0] = 1.0  # the mean (static preload, sensor zero): measured, not noise
    return beta


def denoise(x, beta) -> np.ndarray:
    """The Wiener estimate irfft(beta rfft(x)) of the motion in record x (n,)."""
    x = np.asarray(x, dtype=float)
    return sfft.irfft(beta * sfft.rfft(x), x.size)


def motion_estimate(x, fs_hz: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """(the motion estimate of record x, its Wiener gain): :func:`denoise` with
    :func:`motion_gain`."""
    beta = motion_gain(x, fs_hz, sigma)
    return denoise(x, beta), beta


def passed_noise_fraction(beta, n: int, i0: int, i1: int, w, bins) -> np.ndarray:
    """Fraction g_k of the displacement noise power N_k = sigma^2 sum(w^2) that the
    estimate's error carries into the tapered DFT of the span [i0, i1) at rfft bins
    ``bins`` of that span (taper w): E|DFT_w(e)_k|^2 / N_k for an error e of
    autocovariance sigma^2 c(tau), c = irfft(beta, n) (module doc). Exact:
    sum_tau c(tau) A(tau) e^{-i w_k tau} / A(0), A the taper's autocorrelation."""
    w = np.asarray(w, dtype=float)
    nv = i1 - i0
    c = sfft.irfft(np.asarray(beta, dtype=float), n)
    m = 2 * nv
    A = sfft.irfft(np.abs(sfft.rfft(w, m)) ** 2, m)  # A(tau) at tau mod m, |tau| < nv
    tau = np.arange(m)
    lag = np.where(tau < nv, tau, tau - m)  # -nv..nv-1 (A is 0 at lag -nv)
    h = c[lag % n] * A
    H = sfft.rfft(h)
    return H.real[2 * np.asarray(bins)] / A[0]
