"""Convergence estimators and the stopping rule of :func:`calib.sampling.sample`
(private): integrated autocorrelation time tau on the kept window, the burn-in window,
and the rule (burn-in, length in tau, tau stability, R-hat across ensembles)."""

from __future__ import annotations

import math

import numpy as np

__all__: list[str] = []


def _model_chain(backend, discard: int, transform=None) -> np.ndarray:
    """A backend's chain after ``discard`` in the model's coordinates."""
    x = backend.get_chain(discard=discard)
    return x if transform is None else transform.to_model(x)[0]


def _tau(backend, discard: int, transform=None) -> np.ndarray:
    """(n_free,) integrated autocorrelation time (steps) of the chain after ``discard``
    (model coordinates: the parameters reported)."""
    x = _model_chain(backend, discard, transform)
    with np.errstate(invalid="ignore", divide="ignore"):  # frozen walkers: NaN, not a crash
        return _integrated_time(x, c=5.0)


def _integrated_time(x: np.ndarray, c: float = 5.0) -> np.ndarray:
    """``emcee.autocorr.integrated_time(x, c, tol=0, quiet=True)`` of x (n_steps,
    n_walkers, n_free) with one real FFT over all walkers and parameters instead of one
    complex FFT per walker and parameter (same estimator: walker-averaged normalised
    autocorrelation, Sokal's window c tau; emcee pads to 2 next_pow_two(n), any padding
    >= 2 n - 1 gives the same linear autocorrelation; ~2x faster at every check)."""
    from scipy import fft as sfft
    n_t = x.shape[0]
    n = sfft.next_fast_len(2 * n_t, real=True)  # any zero padding >= 2 n_t - 1 is exact
    y = np.ascontiguousarray(np.transpose(x - np.mean(x, axis=0), (1, 2, 0)))  # time last
    F = sfft.rfft(y, n=n, axis=-1)
    acf = sfft.irfft(F.real ** 2 + F.imag ** 2, n=n, axis=-1)[..., :n_t]
    acf /= acf[..., :1]
    taus = (2.0 * np.cumsum(np.mean(acf, axis=0), axis=-1) - 1.0).T  # (n_t, n_free)
    out = np.empty(x.shape[2])
    for d in range(x.shape[2]):
        m = np.arange(n_t) < c * taus[:, d]
        out[d] = taus[np.argmin(m) if np.any(m) else n_t - 1, d]
    return out


def _nanmax(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.max(x[np.isfinite(x)])) if np.any(np.isfinite(x)) else float("nan")


def _window(cur, history, burn, burn_tau) -> int:
    """Burn-in (steps) for the check at ``cur``: the user's, else burn_tau x the tau of
    the previous check, capped at half the chain (the first check uses half)."""
    if burn is not None:
        return int(burn) if int(burn) < cur else cur // 2
    if history and math.isfinite(history[-1][1]):
        return int(min(cur // 2, math.ceil(burn_tau * history[-1][1])))
    return cur // 2


def _converged(backends, it, b, tmax, history, mult, user_burn, burn_tau, rtol,
               rhat_max, transform=None, out=None) -> bool:
    """The stopping rule; tau was measured on the window [b, it) the result will keep."""
    if not math.isfinite(tmax) or not history:
        return False
    if not user_burn and b < burn_tau * tmax:
        return False
    if it - b < mult * tmax:
        return False
    prev = history[-1][1]
    if not (math.isfinite(prev) and abs(tmax - prev) / tmax < rtol):
        return False
    if rhat_max is not None and len(backends) > 1:
        from ..diagnostics import rhat_ensembles

        chain = np.stack([_model_chain(be, b, transform) for be in backends])
        rh = rhat_ensembles(chain)
        if out is not None:
            out["rhat"] = rh
        if not np.all(rh < rhat_max):
            return False
    return True
