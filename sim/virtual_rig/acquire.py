"""The virtual data acquisition: anti-alias filtering + decimation, component force law.

* :func:`decimate_periodic` -- random runs: the simulated record is one period of the
  steady-state response to a periodic band-limited force, so the ideal anti-alias filter
  (a brick wall at fs/2) is exact in the DFT domain: keep the bins below fs/2, invert at
  the sample rate. The recorded force (band-limited below fs/2) passes unchanged.
* :func:`decimate_fir` -- sine and sweep runs (not periodic): a linear-phase, zero-delay
  Kaiser FIR low-pass (:func:`aa_filter`) applied to real simulated data on both sides of
  every output sample (pre- and post-roll), evaluated only at the output samples (polyphase,
  ``scipy.signal.upfirdn``). Pass band flat within 1e-5 up to 0.8 fs/2, >= 100 dB
  attenuation above 1.2 fs/2 (what folds into the pass band), -6 dB at fs/2.
* :func:`component_force` -- the force of an isolator under imposed relative motion
  (dx, dv): the numpy force law for stateless compositions; for compositions with internal
  states, z' from the compiled kernel integrated by classical RK4 on the fine grid (half
  steps from the fine waveform), with the event kernel after every step.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import signal

__all__ = ["aa_filter", "decimate_periodic", "decimate_fir", "component_force",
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


@numba.njit(cache=False)
def _rk4_states(kern, ev, has_ev, theta, dxh, dvh, z0, h, G, Z, zmax):
    """RK4 for z' on a grid of half steps (dxh, dvh have 2 N - 1 points): G, Z at steps."""
    nz = z0.size
    z = z0.copy()
    k1 = np.zeros(nz)
    k2 = np.zeros(nz)
    k3 = np.zeros(nz)
    k4 = np.zeros(nz)
    zt = np.zeros(nz)
    N = G.size
    for i in range(N):
        j = 2 * i
        G[i] = kern(theta, dxh[j], dvh[j], z, k1)
        Z[i, :] = z
        if not math.isfinite(G[i]):
            return i
        for q in range(nz):
            if not (abs(z[q]) <= zmax):
                return i
        if i == N - 1:
            break
        for q in range(nz):
            zt[q] = z[q] + 0.5 * h * k1[q]
        kern(theta, dxh[j + 1], dvh[j + 1], zt, k2)
        for q in range(nz):
            zt[q] = z[q] + 0.5 * h * k2[q]
        kern(theta, dxh[j + 1], dvh[j + 1], zt, k3)
        for q in range(nz):
            zt[q] = z[q] + h * k3[q]
        kern(theta, dxh[j + 2], dvh[j + 2], zt, k4)
        for q in range(nz):
            z[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        if has_ev:
            ev(theta, dxh[j + 2], dvh[j + 2], z)
    return N


def component_force(iso, theta, dx_half, dv_half, h, zmax=1e12):
    """Isolator force G (N) under imposed motion, and its states.

    Args:
        iso: ``sim.effects.Isolator``; theta: (n_params,).
        dx_half, dv_half: relative displacement (m) and velocity (m/s) at half steps,
            shape (2 N - 1,): samples 0, h/2, h, ... (N steps of length h, s).
        zmax: |z| bound beyond which the state integration is declared diverged.

    Returns:
        (G (N,), Z (N, n_states), n_valid): n_valid < N if the states diverged (a step too
        long for a stiff state: raise ``[simulation] substeps``/``oversample``).
    """
    dxs, dvs = dx_half[::2], dv_half[::2]
    if iso.n_states == 0:
        G = np.asarray(iso.force(theta, dxs, dvs), dtype=float)
        return G, np.zeros((G.size, 0)), int(G.size)
    N = dxs.size
    G = np.zeros(N)
    Z = np.zeros((N, iso.n_states))
    ev = iso.event_kernel()
    n_valid = _rk4_states(iso.kernel(), ev, bool(iso.has_events),
                          np.ascontiguousarray(theta, dtype=float),
                          np.ascontiguousarray(dx_half), np.ascontiguousarray(dv_half),
                          np.ascontiguousarray(iso.initial_state(), dtype=float), float(h),
                          G, Z, float(zmax))
    return G, Z, int(n_valid)
