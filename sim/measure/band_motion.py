"""Band-limited motion (x, v, a) from any motion sensor, in the frequency domain.

A displacement, velocity or acceleration record y fixes the motion; with e its order of
derivative of x (displacement 0, velocity 1, acceleration 2) and W the band window of
:mod:`sim.measure.restoring_force`, X = W Y / (i w)^e, V = W Y / (i w)^(e-1) and
A = W Y (i w)^(2-e). A non-periodic record is evenly extended first (continuous wrap; its
ends are discarded by the caller's ``edge_s``); the steady periods of a multisine run are
periodic as they are (``periodic=True``: the plain DFT, exact lines, no edge transient).
White sensor noise of r.m.s. s then has per-sample r.m.s. s g(e - p) in the p-th
derivative, g(q) = sqrt(mean_k |W_k|^2 / w_k^(2q)) over the two-sided bins (:func:`gains`),
and a per-bin power s^2 w^(2(p - e)) (what the restoring-force likelihood propagates).
"""

from __future__ import annotations

import numpy as np

from sim.errors import ParameterError

__all__ = ["ORDER", "motion_order", "band_motion", "gains"]

#: derivative order of x that each motion quantity measures
ORDER = {"displacement": 0, "velocity": 1, "acceleration": 2}


def motion_order(quantity: str) -> int:
    """The derivative order e of a motion quantity (ParameterError for another)."""
    if quantity not in ORDER:
        raise ParameterError("quantity", "displacement, velocity or acceleration", quantity)
    return ORDER[quantity]


def _spectrum(y, periodic):
    if periodic:
        return np.fft.rfft(y, axis=-1), y.shape[-1]
    return np.fft.rfft(np.concatenate([y, y[..., ::-1]], axis=-1), axis=-1), 2 * y.shape[-1]


def band_motion(y, fs_hz: float, band_hz, quantity: str = "acceleration", *,
                periodic: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, v, a) band-limited over ``band_hz`` from the record y (..., n) of a motion
    ``quantity`` (module docstring); SI units of y's quantity (m, m/s, m/s^2)."""
    from .restoring_force import _band, band_window

    e = motion_order(quantity)
    y = np.asarray(y, dtype=float)
    n = y.shape[-1]
    if e > 0:
        _band(fs_hz, band_hz)  # f_lo > 0: 1 / w^e amplifies the lowest bins without bound
    Y, m = _spectrum(y, periodic)
    f, W = band_window(m, fs_hz, band_hz)
    Y = Y * W
    iw = 2j * np.pi * f
    iw[0] = 1.0  # W = 0 there (or the mean: kept for a displacement only)
    return tuple(np.fft.irfft(Y * iw ** float(p - e), m, axis=-1)[..., :n]
                 for p in (0, 1, 2))


def gains(n: int, fs_hz: float, band_hz) -> dict[int, float]:
    """{q: g(q)} for q = -2..2: sqrt(mean_k |W_k|^2 / w_k^(2q)) over the n two-sided DFT
    bins (k = 0 excluded where q > 0: W = 0 there)."""
    from .restoring_force import band_window

    f, W = band_window(n, fs_hz, band_hz)
    w = 2 * np.pi * f
    mult = np.full(f.size, 2.0)
    mult[0] = 1.0
    if n % 2 == 0:
        mult[-1] = 1.0
    w[0] = 1.0
    return {q: float(np.sqrt(np.sum(mult * W**2 / w ** (2 * q)) / n)) for q in range(-2, 3)}
