"""Harmonic content of sine runs and up/down sweep differences (§4-5).

Part of :mod:`calib.discrepancy.signatures` (the physics of each signature is in
that package's docstring)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.errors import ParameterError

from ._common import Z_CRIT, _models, _runs, _Sig


@dataclass(frozen=True)
class HarmonicContent(_Sig):
    """Harmonics of the (residual) force of sine runs, relative to the force fundamental.

    Attributes: orders (n_h,), relative (n_runs, n_h) |F_k| / |G_1|, z (n_runs, n_h)
    |F_k| / se; z_odd, z_even: the largest z of odd (>= 3) and even orders over runs.
    """

    orders: np.ndarray
    relative: np.ndarray
    z: np.ndarray
    z_odd: float
    z_even: float


def harmonic_content(samples, G_model=None, *, n: int = 5,
                     z_crit: float = Z_CRIT) -> HarmonicContent:
    """Harmonic content of sine runs (module docstring). The standard error of each phasor
    is from the least-squares residual of the harmonic fit (white-noise approximation)."""
    all_runs = _runs(samples)
    Gm = _models(all_runs, G_model)
    pairs = [(r, g) for r, g in zip(all_runs, Gm, strict=True) if r.frequency_hz]
    if not pairs:
        raise ParameterError("samples", "at least one sine run (frequency_hz set)")
    orders = np.arange(1, int(n) + 1)
    rel, zz = [], []
    for r, gm in pairs:
        m = r.valid
        t = r.t[m]
        fk = orders * r.frequency_hz
        if fk[-1] >= r.band_hz[1]:
            raise ParameterError("n", f"orders below the band edge {r.band_hz[1]} Hz "
                                 f"(n f0 = {fk[-1]} Hz)", n)
        arg = 2 * np.pi * fk[None, :] * t[:, None]
        A = np.column_stack([np.ones(t.size), np.cos(arg), np.sin(arg)])
        y = np.column_stack([r.G[m], r.G[m] - gm[m]])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        resid = y[:, 1] - A @ coef[:, 1]
        s = np.sqrt(np.sum(resid**2) / (t.size - A.shape[1]))
        se = s * np.sqrt(2.0 / t.size)
        amp = np.hypot(coef[1:1 + orders.size], coef[1 + orders.size:])
        rel.append(amp[:, 1] / amp[0, 0])
        zz.append(amp[:, 1] / se)
    rel, zz = np.array(rel), np.array(zz)
    hz = zz[:, orders >= 2]
    horders = orders[orders >= 2]
    z_odd = float(np.max(hz[:, horders % 2 == 1])) if np.any(horders % 2 == 1) else 0.0
    z_even = float(np.max(hz[:, horders % 2 == 0])) if np.any(horders % 2 == 0) else 0.0
    if z_even > z_crit:
        fam, text = "asymmetric_stiffness", ("even harmonics: an asymmetric non-linearity "
                                             "(tension/compression asymmetry, dx^2)")
    elif z_odd > z_crit:
        fam, text = "power_stiffness", ("odd harmonics only: a symmetric non-linearity "
                                        "(power-law stiffness, friction, hysteresis)")
    else:
        fam, text = None, "no significant harmonics: linear under sine excitation (§4)"
    return HarmonicContent(significance=max(z_odd, z_even),
                           significant=bool(max(z_odd, z_even) > z_crit), family=fam,
                           reading=text, orders=orders, relative=rel, z=zz, z_odd=z_odd,
                           z_even=z_even)


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepJump(_Sig):
    """Up/down sweep comparison: sim.measure.SweepDifference plus significance."""

    difference: object
    peak_shift_hz: float


def sweep_jump(frf_up, frf_down, *, rel_noise: float = 0.01,
               z_crit: float = Z_CRIT) -> SweepJump:
    """Sweep-direction signature (§4-5) of the driving-point FRFs (f_hz, H (n_f,)).

    Args:
        frf_up, frf_down: SineFRF (or (f_hz, H) pairs) of the up and down sweeps.
        rel_noise: relative standard error of |H| per frequency step (e.g. from the
            steady-part noise of the stepped sine), > 0.
    """
    from sim.measure import sweep_difference

    if not (rel_noise > 0):
        raise ParameterError("rel_noise", "a positive relative standard error of |H|",
                             rel_noise)
    d = sweep_difference(frf_up, frf_down)
    mrd = float(np.max(np.atleast_1d(d.max_relative_difference)))
    shift = float(np.atleast_1d(d.peak_shift_hz)[0])
    z = mrd / (np.sqrt(2.0) * rel_noise)
    if z <= z_crit:
        fam, text = None, "up and down sweeps agree: no jump (linear or heavily damped)"
    elif shift < 0:
        fam, text = "power_stiffness", (f"softening: the down-sweep peak is {-shift:.2f} Hz "
                                        "lower (jump phenomenon, low damping)")
    else:
        fam, text = "power_stiffness", (f"hardening: the down-sweep peak is {shift:.2f} Hz "
                                        "higher (jump phenomenon, low damping)")
    return SweepJump(significance=float(z), significant=bool(z > z_crit), family=fam,
                     reading=text, difference=d, peak_shift_hz=shift)
