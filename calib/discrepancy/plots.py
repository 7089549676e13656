"""Plots of the discrepancy loop (matplotlib, no pyplot state: each function builds and
returns a ``matplotlib.figure.Figure``, rendered by the Agg canvas; ``path`` saves it).

* :func:`plot_hysteresis` -- measured and model hysteresis loops G(dx);
* :func:`plot_residual_force` -- residual force r = G - G_model against dx and against dv
  (binned means with their standard errors over the raw points);
* :func:`plot_amplitude_trend` -- k_eq and c_eq (or zeta with m1) against level, measured
  vs predicted;
* :func:`plot_residual_map` -- a level x frequency map of residuals (e.g. |H_meas -
  H_model| / |H_model| per run and frequency bin);
* :func:`plot_term_search` -- inclusion probabilities of the ranked terms.

SI units on the axes, scaled for reading (mm, um, N).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from sim.errors import ParameterError
from sim.measure.restoring_force import RestoringForce

__all__ = [
    "plot_hysteresis",
    "plot_residual_force",
    "plot_amplitude_trend",
    "plot_residual_map",
    "plot_term_search",
]


def _save(fig: Figure, path) -> Figure:
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def _runs(samples):
    if isinstance(samples, RestoringForce):
        return [samples]
    out = list(samples)
    if not out or not all(isinstance(s, RestoringForce) for s in out):
        raise ParameterError("samples", "a RestoringForce or a non-empty sequence of them")
    return out


def plot_hysteresis(samples, G_model=None, *, duration_s: float = 0.25, path=None) -> Figure:
    """Measured (and model) G against dx over the first ``duration_s`` of valid samples
    of each run (one panel per run)."""
    runs = _runs(samples)
    fig = Figure(figsize=(4.0 * len(runs), 3.6), layout="constrained")
    axes = fig.subplots(1, len(runs), squeeze=False)[0]
    for i, (ax, r) in enumerate(zip(axes, runs, strict=True)):
        idx = np.flatnonzero(r.valid)
        idx = idx[: max(2, int(duration_s * r.fs_hz))]
        ax.plot(r.dx[idx] * 1e6, r.G[idx], lw=0.8, label="measured")
        if G_model is not None:
            ax.plot(r.dx[idx] * 1e6, np.asarray(G_model[i])[idx], lw=0.8, ls="--",
                    label="model")
        ax.set_xlabel("dx (um)")
        ax.set_ylabel("G (N)")
        ax.set_title(r.name or f"run {i}", fontsize=9)
        ax.legend(fontsize=8)
    return _save(fig, path)


def _binned(x, y, n_bins):
    edges = np.quantile(x, np.linspace(0.01, 0.99, n_bins + 1))
    c, m, s = [], [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        k = (x >= lo) & (x < hi)
        if k.sum() > 3:
            c.append(0.5 * (lo + hi))
            m.append(np.mean(y[k]))
            s.append(np.std(y[k]) / np.sqrt(k.sum()))
    return np.array(c), np.array(m), np.array(s)


def plot_residual_force(samples, G_model, *, n_bins: int = 20, path=None) -> Figure:
    """Residual force G - G_model against dx (left) and dv (right), pooled over runs."""
    runs = _runs(samples)
    if G_model is None or len(G_model) != len(runs):
        raise ParameterError("G_model", "one model force array per run")
    dx = np.concatenate([r.dx[r.valid] for r in runs])
    dv = np.concatenate([r.dv[r.valid] for r in runs])
    res = np.concatenate([(r.G - np.asarray(g))[r.valid]
                          for r, g in zip(runs, G_model, strict=True)])
    fig = Figure(figsize=(8.0, 3.6), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    for ax, x, scale, lab in ((a1, dx, 1e6, "dx (um)"), (a2, dv, 1e3, "dv (mm/s)")):
        ax.plot(x * scale, res, ",", alpha=0.3, color="0.6")
        c, m, s = _binned(x, res, n_bins)
        ax.errorbar(c * scale, m, yerr=s, fmt="o-", ms=3, lw=1)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xlabel(lab)
        ax.set_ylabel("G - G_model (N)")
    return _save(fig, path)


def plot_amplitude_trend(trend, *, m1: float | None = None, path=None) -> Figure:
    """k_eq and c_eq (zeta = c / 2 sqrt(k m1) if m1 is given) against r.m.s. amplitude,
    measured (misfit + model) with standard errors vs the model's prediction."""
    x = trend.x_rms * 1e6
    k_meas, c_meas = trend.k_eq + trend.k_model, trend.c_eq + trend.c_model
    fig = Figure(figsize=(8.0, 3.6), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    a1.errorbar(x, k_meas / 1e3, yerr=trend.k_se / 1e3, fmt="o", label="measured")
    a1.plot(x, trend.k_model / 1e3, "s--", label="model")
    a1.set_ylabel("k_eq (kN/m)")
    if m1 is None:
        a2.errorbar(x, c_meas, yerr=trend.c_se, fmt="o", label="measured")
        a2.plot(x, trend.c_model, "s--", label="model")
        a2.set_ylabel("c_eq (N s/m)")
    else:
        def zeta(c, k):
            return c / (2 * np.sqrt(np.abs(k) * m1))
        a2.errorbar(x, 100 * zeta(c_meas, k_meas), yerr=100 * zeta(trend.c_se, k_meas),
                    fmt="o", label="measured")
        a2.plot(x, 100 * zeta(trend.c_model, trend.k_model), "s--", label="model")
        a2.set_ylabel("zeta (%)")
    for ax in (a1, a2):
        ax.set_xscale("log")
        ax.set_xlabel("dx r.m.s. (um)")
        ax.legend(fontsize=8)
    fig.suptitle(trend.reading, fontsize=8)
    return _save(fig, path)


def plot_residual_map(levels, f_hz, residual, *, level_label: str = "level (N r.m.s.)",
                      value_label: str = "residual", path=None) -> Figure:
    """Level x frequency map: residual (n_levels, n_f) per run (row) and bin (column)."""
    lv = np.asarray(levels, dtype=float)
    f = np.asarray(f_hz, dtype=float)
    R = np.asarray(residual, dtype=float)
    if R.shape != (lv.size, f.size):
        raise ParameterError("residual", f"an array of shape (n_levels, n_f) = "
                             f"({lv.size}, {f.size})", R.shape)
    fig = Figure(figsize=(7.0, 3.6), layout="constrained")
    ax = fig.subplots()
    m = ax.pcolormesh(f, np.arange(lv.size), R, shading="nearest")
    ax.set_yticks(np.arange(lv.size), [f"{v:g}" for v in lv])
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(level_label)
    fig.colorbar(m, ax=ax, label=value_label)
    return _save(fig, path)


def plot_term_search(result, *, top: int = 12, path=None) -> Figure:
    """Horizontal bars of the inclusion probabilities of the top-ranked terms."""
    rk = result.ranked[:top]
    fig = Figure(figsize=(6.0, 0.3 * len(rk) + 1.2), layout="constrained")
    ax = fig.subplots()
    y = np.arange(len(rk))[::-1]
    ax.barh(y, [r.inclusion_probability for r in rk])
    ax.set_yticks(y, [f"{r.term.name} [{r.family}]" for r in rk], fontsize=7)
    ax.axvline(result.inclusion_threshold, color="k", ls="--", lw=0.8)
    ax.set_xlim(0, 1)
    ax.set_xlabel("inclusion probability")
    return _save(fig, path)
