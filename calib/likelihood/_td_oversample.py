"""The time-domain simulator's integration grid: ``oversample="auto"`` (the rate from the
data), band-limited interpolation of the force to r fs and decimation back to fs.

The integrator holds the interpolated force piecewise linear between fine samples, a
second-order error in the step (relative FRF error ~ (pi f / (r fs))^2 / 3). Data from a
real rig come from continuous time, so the model's discretisation error delta must be
negligible against the noise -- not per sample, but over the whole record: for a Gaussian
output-error likelihood the (linearised) bias of any parameter, in posterior sd, is at most
||delta||_Sigma = sqrt(sum_c sum_k delta_ck^2 / sigma_c^2) (Cauchy-Schwarz on the
least-squares normal equations), so a long, informative record needs a finer step than a
short one (measured: 5 x 16 s at 256 Hz, noise 2 mm/s^2, oversample 4 biases c by ~160 sd,
and the per-sample r.m.s. of delta is then only ~2 sigma).

Rule (:func:`choose_oversample`): at the reference parameters (the isolator's default /
``reference_theta`` and the nominal rig) simulate every run at r = 1, 2, 4, ... and stop at
the smallest r whose step-halving change ||y_r - y_2r||_Sigma (all runs and channels, at
fs, the whole records) is below ``tol`` (default 0.1); y_r - y_2r ~ (3/4) delta_r for a
second-order error, so the bias bound is ~0.13 sd. The reference parameters can be far
from the data's, so :func:`calib.problem.calibrate` re-runs the check at the MAP
(:func:`recheck_oversample`, through ``Likelihood.prepare_at``) and raises r if it fails
there. The norm is the same after decimation
by q (noise variance and in-band error energy both scale by 1 / q), so it is computed at fs.
With ``extrapolate`` the records compared are the Richardson ones, E(r) = (4 y_2r - y_r) / 3
against E(2r) (error O(h^3) -- the non-linear remainder's AM3 rule -- or O(h^4) for linear
isolators, so the change overestimates E(r)'s error several-fold: conservative).

Noise sd sigma_c (at fs): ``noise_sd`` if given (a number or one per channel), else the
r.m.s. residual of the measured channel against the finer simulation at the reference
parameters -- an *upper* bound of the noise (it adds the model misfit at the reference),
so the check is lax when the reference parameters are far from the data: give
``noise_sd`` (``TimeDomainLikelihood.from_dataset`` passes the sensors' declared
``noise_rms``).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from scipy import signal

from sim.errors import ParameterError

__all__ = ["choose_oversample", "recheck_oversample", "check_noise_sd"]

_LOG = logging.getLogger("calib.likelihood.timedomain")
#: oversample used when the reference parameters never simulate (the former default)
_FALLBACK = 4


def check_noise_sd(noise_sd, n_channels: int):
    """None, or (n_channels,) positive noise sds (units of the channels) at fs."""
    if noise_sd is None:
        return None
    try:
        s = np.broadcast_to(np.asarray(noise_sd, dtype=float), (n_channels,)).copy()
    except (TypeError, ValueError):
        raise ParameterError("noise_sd", f"a positive number or {n_channels} (one per "
                             "channel, the channel's unit, at the sample rate)",
                             noise_sd) from None
    if not np.all(np.isfinite(s) & (s > 0)):
        raise ParameterError("noise_sd", "positive finite noise sds (channel units)",
                             noise_sd)
    return s


def choose_oversample(records, measured, noise_sd, tol: float, max_r: int):
    """The smallest power of two r <= max_r passing the step-halving check (module doc).

    Args:
        records: ``records(r) -> (y [(C, n_i)] per run at fs, ok: bool)``, the simulation
            at the reference parameters integrated at r fs.
        measured: ``[(C, n_i)]`` measured channel records per run (the residual estimate).
        noise_sd: None or (C,) noise sds at fs.
        tol: threshold of ||y_r - y_2r||_Sigma.
        max_r: largest oversample tried (a power of two).

    Returns:
        (r, report dict: oversample, tol, noise_sd, noise_sd_source, changes
        [[r, ||y_r - y_2r||_Sigma], ...], converged, reason).
    """
    if not (isinstance(tol, int | float) and not isinstance(tol, bool) and tol > 0
            and math.isfinite(tol)):
        raise ParameterError("oversample_tol", "a positive number (fraction of the noise sd "
                             "norm of the whole record)", tol)
    if isinstance(max_r, bool) or int(max_r) != max_r or max_r < 2 or \
            int(max_r) & (int(max_r) - 1):
        raise ParameterError("max_oversample", "a power of two >= 2", max_r)
    rep = {"mode": "auto", "tol": float(tol), "noise_sd_source":
           "given" if noise_sd is not None else "residual at the reference parameters",
           "changes": []}
    r = 1
    prev, ok = records(r)
    chosen, reason = None, ""
    while chosen is None:
        nxt, ok2 = records(2 * r)
        if ok and ok2:
            sig = noise_sd if noise_sd is not None else _residual_sd(measured, nxt)
            change = _change(prev, nxt, sig)
            rep["changes"].append([r, change])
            rep["noise_sd"] = [float(s) for s in sig]
            if change < tol:
                chosen, reason = r, "converged"
            elif 2 * r >= max_r:
                chosen, reason = 2 * r, (f"max_oversample {max_r} reached before the check "
                                         "passed")
        elif 2 * r >= max_r:
            # the reference parameters never simulate (a status other than OK at every
            # rate tried, e.g. Eq. 8 multi-valued at the top level): no check possible
            chosen, reason = _FALLBACK, ("simulation at the reference parameters failed at "
                                         f"every rate up to {max_r}: the fallback")
        # a failure at a coarse rate only (UNSTABLE_STEP of a stiff remainder) -> go on
        prev, ok, r = nxt, ok2, 2 * r
    rep.update(oversample=int(chosen), converged=reason == "converged", reason=reason)
    msg = (f"time-domain oversample {chosen} ({reason}; step-halving change "
           f"{rep['changes'][-1][1] if rep['changes'] else math.nan:.3g} x noise-sd norm, "
           f"tol {tol:g})")
    (_LOG.info if rep["converged"] else _LOG.warning)(msg)
    return int(chosen), rep


def recheck_oversample(records, r0: int, noise_sd, tol: float, max_r: int):
    """The check of :func:`choose_oversample` again, at other parameters (``records`` of
    the MAP, say), from the rate ``r0`` chosen at the reference parameters upwards.

    Why: the construction can only check at reference parameters (the isolator's
    defaults unless given), and the step-halving change grows with the stiffness of the
    non-linear remainder and with f_n (error ~ (pi f_n / (r fs))^2): measured on the
    32-s benchmark data set, r = 8 passed at the defaults but changed the model by 0.23
    noise-sd norm at the true parameters (tol 0.1). Only raises the rate (the
    construction's r stays if it passes here too).

    Returns:
        (r, report dict: oversample, changes [[r, change], ...], converged, reason).
    """
    r = int(r0)
    rep = {"changes": [], "oversample_before": r}
    prev, ok = records(r)
    while True:
        if 2 * r > max_r:
            reason = f"max_oversample {max_r}: no finer rate to compare with"
            break
        nxt, ok2 = records(2 * r)
        if not (ok and ok2):
            reason = "the simulation failed at these parameters: rate kept"
            break
        change = _change(prev, nxt, noise_sd)
        rep["changes"].append([r, change])
        if change < tol:
            reason = "converged"
            break
        if 2 * r >= max_r:
            r, reason = 2 * r, f"max_oversample {max_r} reached before the check passed"
            break
        prev, ok, r = nxt, ok2, 2 * r
    rep.update(oversample=r, converged=reason == "converged", reason=reason)
    if r != r0 or not rep["converged"]:
        (_LOG.info if rep["converged"] else _LOG.warning)(
            f"time-domain oversample re-checked at the MAP: {r0} -> {r} ({reason})")
    return r, rep


def _change(prev, nxt, sig) -> float:
    """||y_r - y_2r||_Sigma over all runs and channels (module doc)."""
    d2 = sum(np.sum((a - b) ** 2, axis=-1) for a, b in zip(prev, nxt, strict=True))
    return float(math.sqrt(np.sum(d2 / np.asarray(sig) ** 2)))


def _residual_sd(measured, sim):
    """Per channel r.m.s. of measured - simulated over all runs (floored above 0)."""
    ss = sum(np.sum((m - s) ** 2, axis=-1) for m, s in zip(measured, sim, strict=True))
    n = sum(m.shape[-1] for m in measured)
    scale = math.sqrt(sum(float(np.sum(m ** 2)) for m in measured) / n) or 1.0
    return np.maximum(np.sqrt(ss / n), 1e-12 * scale)


def _brickwall(y, q: int, n_out: int):
    """Ideal low-pass at fs_out / 2 and decimation of periodic records y (..., q n_out)."""
    if q == 1:
        return np.array(y[..., :n_out], dtype=float)
    Y = np.fft.rfft(y, axis=-1)[..., : n_out // 2 + 1] / q
    if n_out % 2 == 0:
        Y[..., -1] = Y[..., -1].real
    return np.fft.irfft(Y, n_out, axis=-1)


def _fir_down(y, q: int, n_out: int):
    if q == 1:
        return np.array(y[..., :n_out], dtype=float)
    return signal.resample_poly(y, 1, q, axis=-1)[..., :n_out]


def _upsample(f, r: int, periodic: bool):
    """Band-limited interpolation of f (n,) to r n samples (see module doc)."""
    if r == 1:
        return np.array(f, dtype=float)
    n = f.size
    if periodic:
        F = np.fft.rfft(f)
        Fp = np.zeros(r * n // 2 + 1, dtype=complex)
        Fp[:F.size] = F * r
        if n % 2 == 0:
            Fp[n // 2] = 0.0
        return np.fft.irfft(Fp, r * n)
    return signal.resample_poly(f, r, 1)[: r * n]
