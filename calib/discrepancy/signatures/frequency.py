"""Frequency dependence of the complex-stiffness misfit (Maxwell-type, hysteretic).

Part of :mod:`calib.discrepancy.signatures` (the physics of each signature is in
that package's docstring)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.errors import ParameterError

from ._common import Z_CRIT, _models, _runs, _Sig, _usable, _wls_slope


@dataclass(frozen=True)
class FrequencyDependence(_Sig):
    """Complex-stiffness misfit dk*(f) = H1(dx -> G - G_model) of random runs, pooled.

    Attributes: f_hz (n_f,), dk (n_f,) complex N/m, dk_se (n_f,) N/m (per component);
    storage_slope (N/m per Hz) of Re dk and loss_slope of Im dk over the fitted bins,
    with standard errors; fit_band_hz.
    """

    f_hz: np.ndarray
    dk: np.ndarray
    dk_se: np.ndarray
    storage_slope: float
    storage_slope_se: float
    loss_slope: float
    loss_slope_se: float
    fit_band_hz: tuple[float, float]


def frequency_dependence(samples, G_model=None, *, nperseg: int | None = None,
                         fit_band_hz=None, z_crit: float = Z_CRIT,
                         min_change: float = 0.003,
                         max_noise_ratio: float = 0.05) -> FrequencyDependence:
    """Frequency dependence of the stiffness misfit (module docstring).

    Welch H1 from dx to the misfit force per run (Hann, 50 % overlap; default segment:
    the largest power of two <= a quarter of the valid samples -- leakage bias of H1 near
    the sharp resonance of S_xx grows with the bin width), pooled over runs
    by inverse variance; the per-bin standard error is the Bendat-Piersol random error of
    H1 (``sim.measure.h1_std``), inflated by sqrt(1.5) for the correlation of adjacent Hann
    bins. The slopes are weighted least squares over ``fit_band_hz`` (default: the bins
    where the motion's PSD is above 5 % of its peak). A slope is significant when its z
    exceeds z_crit *and* the change over the fit band exceeds ``min_change`` times the
    data's |k*| there (sensor noise on dx biases H1 by -k S_nn/S_xx, which varies across
    the band: statistically visible in long records, physically small).

    Only the storage slope has a family (Maxwell: k' rising); the loss slope is reported
    but is not specific (cubic damping and friction both change k'' near resonance).
    """
    from sim.measure import frf_estimate

    runs, G_model = _usable(_runs(samples), G_model, max_noise_ratio)
    bb = [i for i, r in enumerate(runs) if not r.frequency_hz]
    if not bb:
        raise ParameterError("samples", "at least one broadband (random) run")
    Gm = _models([runs[i] for i in bb], None if G_model is None else
                 [G_model[i] for i in bb])
    runs = [runs[i] for i in bb]
    num = den = 0.0
    sxx_sum = kdat = 0.0
    f = None
    for r, gm in zip(runs, Gm, strict=True):
        m = r.valid
        nps = nperseg or int(2 ** np.floor(np.log2(max(64, m.sum() // 4))))
        e = frf_estimate(r.dx[m], r.G[m] - gm[m], r.fs_hz, nperseg=nps)
        f = e.f_hz
        h = e.h1
        with np.errstate(divide="ignore", invalid="ignore"):
            var = e.syy * np.clip(1 - e.coherence, 1e-12, 1) / (e.sxx * 2 * e.n_effective)
        var = np.where(np.isfinite(var) & (var > 0), var, np.inf)
        num = num + h / var
        den = den + 1.0 / var
        sxx_sum = sxx_sum + e.sxx
        kd = frf_estimate(r.dx[m], r.G[m], r.fs_hz, nperseg=nps).h1
        kdat = kdat + np.abs(kd) / len(runs)
    dk = num / den
    se = np.sqrt(1.5 / den)
    if fit_band_hz is None:
        sel = sxx_sum >= 0.05 * np.max(sxx_sum)
        lo, hi = float(f[sel].min()), float(f[sel].max())
    else:
        lo, hi = (float(b) for b in fit_band_hz)
    sel = (f >= lo) & (f <= hi) & np.isfinite(se)
    if sel.sum() < 4:
        raise ParameterError("fit_band_hz", "a band with at least 4 frequency bins", (lo, hi))
    bs, ss = _wls_slope(f[sel], dk.real[sel], se[sel])
    bl, sl = _wls_slope(f[sel], dk.imag[sel], se[sel])
    zs, zl = bs / ss, bl / sl
    k_ref = float(np.mean(np.abs(kdat[sel])))
    big = abs(bs) * (hi - lo) > min_change * k_ref
    if zs > z_crit and big:
        fam, text = "viscoelastic", ("Maxwell-type: the storage stiffness k' rises with "
                                     "frequency (viscoelastic relaxation)")
        sig = zs
    else:
        fam = None
        text = "no significant frequency dependence of the storage stiffness misfit"
        if abs(zl) > z_crit and abs(bl) * (hi - lo) > min_change * k_ref:
            text += (f"; the loss stiffness misfit {'falls' if bl < 0 else 'rises'} with "
                     "frequency (amplitude-dependent or rate-independent damping)")
        sig = abs(zs) if big else 0.0
    return FrequencyDependence(significance=float(sig), significant=fam is not None,
                               family=fam, reading=text, f_hz=f, dk=dk, dk_se=se,
                               storage_slope=bs, storage_slope_se=ss, loss_slope=bl,
                               loss_slope_se=sl, fit_band_hz=(lo, hi))
