"""Tension/compression asymmetry: the even part of the (residual) force.

Part of :mod:`calib.discrepancy.signatures` (the physics of each signature is in
that package's docstring)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._common import Z_CRIT, _blocks, _kc, _models, _runs, _Sig, _usable


@dataclass(frozen=True)
class Asymmetry(_Sig):
    """Even part of the (misfit) force against dx.

    Attributes: k2 (N/m^2) coefficient of dx^2 in misfit ~ dk dx + dc dv + k2 dx^2, k2_se;
    stiffness_ratio: tension/compression secant-stiffness ratio (k + k2 X)/(k - k2 X) at
    X = 2 x_rms with k the data's k_eq; bin_dx (n_bins,), even_part (n_bins,) N: the even
    part (g(d) + g(-d))/2 of the binned misfit after the linear fit, for plots.
    """

    k2: float
    k2_se: float
    stiffness_ratio: float
    bin_dx: np.ndarray
    even_part: np.ndarray


def asymmetry(samples, G_model=None, *, n_blocks: int = 8, n_bins: int = 12,
              z_crit: float = Z_CRIT, max_noise_ratio: float = 0.05) -> Asymmetry:
    """Tension/compression asymmetry of the restoring force (module docstring)."""
    runs, G_model = _usable(_runs(samples), G_model, max_noise_ratio)
    Gm = _models(runs, G_model)
    # the dx^2 feature sees the same band window as G (its low-frequency envelope is not
    # in the band-limited force); pooled fit, SE from the scatter of per-block fits
    q2 = [r.band(r.dx**2) for r in runs]
    dx = np.concatenate([r.dx[r.valid] for r in runs])
    dv = np.concatenate([r.dv[r.valid] for r in runs])
    x2 = np.concatenate([q[r.valid] for q, r in zip(q2, runs, strict=True)])
    res = np.concatenate([(r.G - g)[r.valid] for r, g in zip(runs, Gm, strict=True)])
    G = np.concatenate([r.G[r.valid] for r in runs])
    A = np.column_stack([dx, dv, x2, np.ones(dx.size)])
    coef, *_ = np.linalg.lstsq(A, res, rcond=None)
    blocks = []
    for r, gm, q in zip(runs, Gm, q2, strict=True):
        for b in _blocks(r.valid, n_blocks):
            Ab = np.column_stack([r.dx[b], r.dv[b], q[b], np.ones(b.size)])
            cb, *_ = np.linalg.lstsq(Ab, r.G[b] - gm[b], rcond=None)
            blocks.append(cb[2])
    k2 = float(coef[2])
    # blocks differ in amplitude: weight ~ their information sum(x^4); use plain scatter
    k2_se = float(np.std(blocks, ddof=1) / np.sqrt(len(blocks)))
    k_eq, _ = _kc(dx, dv, G)
    X = 2.0 * float(np.sqrt(np.mean(dx**2)))
    ratio = float((k_eq + k2 * X) / (k_eq - k2 * X))
    lin = res - A[:, [0, 1, 3]] @ np.linalg.lstsq(A[:, [0, 1, 3]], res, rcond=None)[0]
    edges = np.linspace(0, np.quantile(np.abs(dx), 0.98), n_bins + 1)
    bd, ev = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        p = (dx >= lo) & (dx < hi)
        q = (dx <= -lo) & (dx > -hi)
        if p.sum() > 5 and q.sum() > 5:
            bd.append(0.5 * (lo + hi))
            ev.append(0.5 * (np.mean(lin[p]) + np.mean(lin[q])))
    z = abs(k2) / k2_se
    sig = z > z_crit
    text = (f"asymmetric stiffness: tension/compression secant stiffness ratio "
            f"{ratio:.3f} at 2 x_rms (dx^2 term k2 = {k2:.3g} N/m^2)" if sig else
            "no significant tension/compression asymmetry")
    return Asymmetry(significance=float(z), significant=bool(sig),
                     family="asymmetric_stiffness" if sig else None, reading=text, k2=k2,
                     k2_se=k2_se, stiffness_ratio=ratio, bin_dx=np.array(bd),
                     even_part=np.array(ev))
