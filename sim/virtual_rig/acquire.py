"""The virtual data acquisition: anti-alias filtering + decimation.

* :func:`decimate_periodic` -- random runs: the simulated record is one period of the
  steady-state response to a periodic band-limited force, so the ideal anti-alias filter
  (a brick wall at fs/2) is exact in the DFT domain: keep the bins below fs/2, invert at
  the sample rate. The recorded force (band-limited below fs/2) passes unchanged.
* :func:`decimate_fir` -- sine and sweep runs (not periodic): a linear-phase, zero-delay
  Kaiser FIR low-pass (:func:`aa_filter`) applied to real simulated data on both sides of
  every output sample (pre- and post-roll), evaluated only at the output samples (polyphase,
  ``scipy.signal.upfirdn``). Pass band flat within 1e-5 up to 0.8 fs/2, >= 100 dB
  attenuation above 1.2 fs/2 (what folds into the pass band), -6 dB at fs/2.
* the component rig's force-cell signal is the isolator's force law along the imposed
  motion, :func:`sim.integrate.simulate_component` (no anti-alias filter; see the runner).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

__all__ = ["aa_filter", "decimate_periodic", "decimate_fir", "fir_half_length",
           "AA_RIPPLE_DB", "AA_PASSBAND", "AA_STOPBAND"]

AA_RIPPLE_DB = 100.0
AA_PASSBAND = 0.8   # fraction of the output Nyquist frequency fs/2
AA_STOPBAND = 1.2


def aa_filter(r: int) -> np.ndarray:
    """Symmetric Kaiser FIR taps (odd length 2 m r + 1) for decimation by r (r >= 2)."""
    width = (AA_STOPBAND - AA_PASSBAND) / r  # in units of the fine Nyquist frequency
    numtaps, beta = signal.kaiserord(AA_RIPPLE_DB, width)
    m = max(1, math.ceil((numtaps - 1) / (2 * r)))
    return signal.firwin(2 * m * r + 1, 1.0 / r, window=("kaiser", beta))


def fir_half_length(r: int) -> int:
    """Half length m r of :func:`aa_filter` (fine samples needed on each side)."""
    return 0 if r == 1 else (aa_filter(r).size - 1) // 2


def decimate_periodic(y: np.ndarray, r: int, n: int) -> np.ndarray:
    """Ideal low-pass + decimation of one period y (shape (..., r n)) to n samples."""
    if r == 1:
        return np.array(y[..., :n], dtype=float)
    Y = np.fft.rfft(y, axis=-1)[..., : n // 2 + 1] / r
    if n % 2 == 0:
        Y[..., -1] = Y[..., -1].real  # bins +-fs/2 shared half and half
    return np.fft.irfft(Y, n, axis=-1)


def decimate_fir(y: np.ndarray, r: int, start: int, n: int) -> np.ndarray:
    """FIR-filtered samples of y (1-D, fine grid) at fine indices start + j r, j < n."""
    if r == 1:
        return np.array(y[start:start + n], dtype=float)
    h = aa_filter(r)
    half = (h.size - 1) // 2
    seg = y[start - half: start + (n - 1) * r + half + 1]
    out = signal.upfirdn(h, seg, 1, r)
    k0 = 2 * half // r
    return out[k0:k0 + n]
