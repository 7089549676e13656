"""The paper's measurement chain (§4): Chebyshev type I anti-alias low-pass, decimation by 8.

Richards & Singh sample force and acceleration at 2048 Hz, apply "an eighth-order
Chebyshev type I digital low-pass filter with a cut-off frequency at 100 Hz", then
decimate by 8 (fs = 256 Hz, f_max = 128 Hz). The paper does not give the pass-band
ripple; we use ``ripple_db = 0.05`` (an analyser-grade 0.6 % amplitude ripple) by default.

Causal or zero-phase. A real-time analyser filters causally, so the paper's filter is the
causal one (``zero_phase=False``): it delays and phase-shifts every channel. For FRFs
this is harmless -- force and response pass the *same* filter, which cancels in
H1 = S_fy / S_ff -- but time histories (hysteresis loops, time-domain likelihoods) would
carry the filter's phase. The default here is therefore zero-phase
(``scipy.signal.sosfiltfilt``): the filter runs forward and backward, so the applied
magnitude is |H|^2 (pass-band ripple 2 ripple_db, stop-band attenuation doubled) and the
phase is exactly zero. Use :func:`anti_alias_response` for the applied response in
either mode.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy import signal

from .._validate import as_param
from ..errors import ParameterError

__all__ = [
    "PAPER_CUTOFF_HZ",
    "PAPER_ORDER",
    "PAPER_DECIMATION",
    "anti_alias_sos",
    "anti_alias_response",
    "anti_alias",
    "decimate",
    "process_paper_chain",
]

PAPER_CUTOFF_HZ = 100.0
PAPER_ORDER = 8
PAPER_DECIMATION = 8
DEFAULT_RIPPLE_DB = 0.05


def anti_alias_sos(fs: float, cutoff_hz: float = PAPER_CUTOFF_HZ, order: int = PAPER_ORDER,
                   ripple_db: float = DEFAULT_RIPPLE_DB) -> np.ndarray:
    """Second-order sections, shape (ceil(order/2), 6), of the Chebyshev I low-pass.

    Its gain is within [-ripple_db, 0] dB over 0-cutoff_hz and exactly -ripple_db at
    cutoff_hz (scipy.signal.cheby1's pass-band edge).
    """
    fs = as_param("fs", fs, unit="Hz")
    fc = as_param("cutoff_hz", cutoff_hz, unit="Hz")
    rp = as_param("ripple_db", ripple_db, unit="dB")
    if not fc < fs / 2:
        raise ParameterError("cutoff_hz", f"below the Nyquist frequency fs/2 = {fs / 2} Hz", fc)
    if int(order) != order or order < 1:
        raise ParameterError("order", "a positive integer", order)
    return signal.cheby1(int(order), rp, fc, btype="low", output="sos", fs=fs)


def anti_alias_response(f_hz, fs: float, cutoff_hz: float = PAPER_CUTOFF_HZ,
                        order: int = PAPER_ORDER, ripple_db: float = DEFAULT_RIPPLE_DB,
                        zero_phase: bool = True) -> np.ndarray:
    """Complex response of the filter *as applied* by :func:`anti_alias` at f_hz (Hz).

    Shape of f_hz. Zero-phase: |H(f)|^2 (real); causal: H(f).
    """
    sos = anti_alias_sos(fs, cutoff_hz, order, ripple_db)
    _, h = signal.sosfreqz(sos, worN=np.atleast_1d(np.asarray(f_hz, dtype=float)), fs=fs)
    h = np.abs(h) ** 2 if zero_phase else h
    return h.reshape(np.shape(f_hz))


def anti_alias(x, fs: float, cutoff_hz: float = PAPER_CUTOFF_HZ, order: int = PAPER_ORDER,
               ripple_db: float = DEFAULT_RIPPLE_DB, zero_phase: bool = True,
               axis: int = -1) -> np.ndarray:
    """Low-pass x (shape (..., n), time along ``axis``) with the Chebyshev I filter.

    zero_phase=True: sosfiltfilt (no phase, magnitude |H|^2); False: causal sosfilt (the
    analyser's filter, as in the paper).
    """
    x = np.asarray(x, dtype=float)
    sos = anti_alias_sos(fs, cutoff_hz, order, ripple_db)
    if zero_phase:
        # sosfiltfilt's default edge padding
        padlen = 3 * (2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()),
                                             int((sos[:, 5] == 0).sum())))
        if x.ndim == 0 or x.shape[axis] <= padlen:
            raise ParameterError("x", f"more than {padlen} samples for the zero-phase filter",
                                 np.shape(x))
        return signal.sosfiltfilt(sos, x, axis=axis)
    return signal.sosfilt(sos, x, axis=axis)


def decimate(x, factor: int = PAPER_DECIMATION, axis: int = -1) -> np.ndarray:
    """Keep every ``factor``-th sample (x[..., ::factor]); no filtering is done here.

    Apply :func:`anti_alias` first (or use :func:`process_paper_chain`): anything above
    the new Nyquist frequency fs / (2 factor) folds into the band.
    """
    if int(factor) != factor or factor < 1:
        raise ParameterError("factor", "a positive integer", factor)
    x = np.asarray(x)
    idx = [slice(None)] * x.ndim
    idx[axis] = slice(None, None, int(factor))
    return x[tuple(idx)]


def process_paper_chain(signals, fs: float, cutoff_hz: float = PAPER_CUTOFF_HZ,
                        order: int = PAPER_ORDER, factor: int = PAPER_DECIMATION,
                        ripple_db: float = DEFAULT_RIPPLE_DB, zero_phase: bool = True):
    """Anti-alias filter then decimate every signal, as in the paper (§4).

    Args:
        signals: an array (..., n) (time last) or a mapping {name: array (n,)}.
        fs: sample rate of the input (Hz); the paper's 2048 Hz.
        cutoff_hz, order, ripple_db, zero_phase: the filter (see :func:`anti_alias`).
        factor: decimation factor; fs / factor must exceed 2 cutoff_hz.

    Returns:
        (signals_dec, fs_dec): the same structure as ``signals`` with n' = ceil(n/factor)
        samples, and fs_dec = fs / factor (Hz).
    """
    fs = as_param("fs", fs, unit="Hz")
    if int(factor) != factor or factor < 1:
        raise ParameterError("factor", "a positive integer", factor)
    fs_dec = fs / factor
    if not cutoff_hz < fs_dec / 2:
        raise ParameterError("factor", f"a decimation leaving fs/factor > 2 cutoff_hz = "
                             f"{2 * cutoff_hz} Hz (fs = {fs} Hz)", factor)

    def one(x):
        return decimate(anti_alias(x, fs, cutoff_hz, order, ripple_db, zero_phase), factor)

    if isinstance(signals, Mapping):
        return {k: one(v) for k, v in signals.items()}, fs_dec
    return one(signals), fs_dec
