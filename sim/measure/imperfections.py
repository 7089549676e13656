"""Imperfections of a real measurement chain, as pure functions of a sampled record.

What a sensor + conditioning + ADC adds to the ideal signal x (shape (n,), sensor unit,
fs in Hz): coloured sensor noise of a given r.m.s. (:func:`coloured_noise`), mains hum
(:func:`mains_hum`), slow drift (:func:`drift`), saturation and quantisation of the ADC
(:func:`adc`). Gain errors and DC offsets are a product and a sum. Every random function
takes a seed or Generator. Used by the virtual rig's chain stage
(:mod:`sim.virtual_rig._chain`), usable on any record.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_param
from ..errors import ParameterError

__all__ = ["NOISE_SHAPES", "noise_psd_shape", "coloured_noise", "mains_hum", "drift", "adc",
           "range_125"]

#: spectral shapes of :func:`coloured_noise`
NOISE_SHAPES = ("white", "pink", "flicker", "lowpass")


def _rng(rng):
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def noise_psd_shape(f_hz, shape: str, corner_hz: float = 1.0, exponent: float = 1.0):
    """Relative one-sided PSD S(f) (1 at and below/above the corner, see below), shape of f.

    * "white": 1;
    * "pink": 1 below ``corner_hz``, (f / f_c)^-a above (coloured above a corner);
    * "flicker": (f_c / f)^a + 1 (1/f^a electronics noise below f_c, white above); the DC
      bin takes the value of the lowest positive frequency given (finite);
    * "lowpass": 1 / (1 + (f / f_c)^a) (a low-pass coloured noise, slope -a above f_c).
    """
    f = np.abs(np.asarray(f_hz, dtype=float))
    if shape not in NOISE_SHAPES:
        raise ParameterError("shape", "one of " + ", ".join(NOISE_SHAPES), shape)
    if shape == "white":
        return np.ones_like(f)
    fc = as_param("corner_hz", corner_hz, unit="Hz")
    a = as_param("exponent", exponent)
    if shape == "pink":
        return np.where(f <= fc, 1.0, (np.maximum(f, fc) / fc) ** -a)
    if shape == "lowpass":
        return 1.0 / (1.0 + (f / fc) ** a)
    pos = f[f > 0]
    fl = np.where(f > 0, f, pos.min() if pos.size else fc)
    return (fc / fl) ** a + 1.0


def coloured_noise(n: int, fs: float, rms: float, shape: str = "white",
                   corner_hz: float = 1.0, exponent: float = 1.0, rng=None) -> np.ndarray:
    """Gaussian noise, n samples at fs (Hz), expected r.m.s. ``rms``, PSD shape
    :func:`noise_psd_shape`, by shaping white noise in the DFT domain (a periodic record).

    The shape is normalised so that E[mean(x^2)] = rms^2 exactly (for "white" the result
    is ``rms * standard_normal(n)``, as :func:`sim.measure.add_sensor_noise`).
    """
    rms = as_param("rms", rms, allow_zero=True)
    g = _rng(rng)
    w = g.standard_normal(int(n))
    if shape == "white":
        return rms * w
    f = np.fft.rfftfreq(int(n), 1.0 / fs)
    h = np.sqrt(noise_psd_shape(f, shape, corner_hz, exponent))
    # E|X_k|^2 = n |h_k|^2, so E mean(x^2) = (1/n) sum over all n bins of |h_k|^2: the
    # rfft bins count twice except DC and (n even) the Nyquist bin
    mult = np.full(f.size, 2.0)
    mult[0] = 1.0
    if n % 2 == 0:
        mult[-1] = 1.0
    h = h / np.sqrt(np.sum(mult * h**2) / n)
    return rms * np.fft.irfft(np.fft.rfft(w) * h, int(n))


def mains_hum(n: int, fs: float, mains_hz: float, amplitudes, phases) -> np.ndarray:
    """sum_k A_k sin(2 pi k f_mains t + phi_k), t = i / fs; A_k peak (sensor unit) of the
    k-th harmonic (k = 1, 2, ...), phases phi_k (rad)."""
    t = np.arange(int(n)) / fs
    out = np.zeros(int(n))
    for k, (a, p) in enumerate(zip(amplitudes, phases, strict=True), start=1):
        if a:
            out += a * np.sin(2 * np.pi * k * mains_hz * t + p)
    return out


def drift(n: int, fs: float, per_s: float = 0.0, per_sqrt_s: float = 0.0,
          rng=None) -> np.ndarray:
    """Slow drift from 0 at t = 0: a linear ramp ``per_s`` (unit/s) plus a Gaussian random
    walk whose increments over dt have s.d. ``per_sqrt_s`` sqrt(dt) (unit/sqrt(s))."""
    t = np.arange(int(n)) / fs
    out = per_s * t
    if per_sqrt_s:
        steps = _rng(rng).standard_normal(int(n))
        steps[0] = 0.0
        out = out + per_sqrt_s * np.sqrt(1.0 / fs) * np.cumsum(steps)
    return out


def adc(x, full_scale: float, bits: int | None = None):
    """ADC saturation at +-``full_scale`` and, with ``bits``, mid-tread quantisation.

    Without bits: clip to [-FS, FS]. With bits: codes round(x / q) with q = 2 FS / 2^bits,
    clipped to [-2^(bits-1), 2^(bits-1) - 1] (the range -FS .. FS - q), times q.
    Returns (y, n_clipped) -- n_clipped: samples at a rail because x was beyond it.
    """
    x = np.asarray(x, dtype=float)
    fs_ = as_param("full_scale", full_scale)
    if bits is None:
        y = np.clip(x, -fs_, fs_)
        return y, int(np.count_nonzero(np.abs(x) > fs_))
    q = 2.0 * fs_ / 2.0**bits
    lo, hi = -(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1
    c = np.rint(x / q)
    n_clip = int(np.count_nonzero((c < lo) | (c > hi)))
    return np.clip(c, lo, hi) * q, n_clip


def range_125(peak: float) -> float:
    """The smallest range of the 1-2-5 series (..., 0.1, 0.2, 0.5, 1, 2, 5, ...) >= peak."""
    peak = float(peak)
    if not peak > 0:
        return 1.0
    e = np.floor(np.log10(peak))
    for m in (1.0, 2.0, 5.0, 10.0):
        v = m * 10.0**e
        if v >= peak * (1 - 1e-12):
            return float(v)
    return float(10.0 ** (e + 1))
