"""Figures of the diagnosis report (matplotlib Figures, no pyplot state) and their
embedding as base64 PNG ``<img>`` tags (:func:`img_tag`): the report stays one file.

* :func:`fig_run` -- per level, measured vs model (baseline and selected) with the
  residual normalised by the noise sd under it: restoring force (force-displacement and
  force-velocity loops, dynamic stiffness) or FRF (magnitude, phase);
* :func:`fig_residual_spectra` -- band means of |z|^2 per level, marked where they
  exceed the noise (:func:`calib.discrepancy.curves.band_excess`);
* :func:`fig_level_trend` -- effective f_n and zeta against level, measured +- sd, model
  bands (5-95 %) before / after;
* :func:`fig_ranking` -- delta ELPD +- se per candidate with the significance threshold;
* :func:`fig_error_history` -- error and held-out error per iteration, noise level 1.
Axes in readable units (mm, um, N, Hz, %), tick labels by matplotlib's locators.
"""

from __future__ import annotations

import base64
import html
import io
import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from .curves import band_excess

__all__ = ["img_tag", "fig_run", "fig_residual_spectra", "fig_level_trend", "fig_ranking",
           "fig_error_history"]

#: model colours: measured black/grey, baseline orange, selected blue
COLOURS = {"baseline": "#d95f02", "selected": "#1f77b4"}
_DPI = 96


def img_tag(fig: Figure, alt: str) -> str:
    """``<img>`` with the figure as an embedded PNG (width scales down to the page)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    b64 = base64.b64encode(buf.getvalue()).decode("ascii")
    w = int(round(fig.get_figwidth() * _DPI))
    return (f'<img src="data:image/png;base64,{b64}" alt="{html.escape(alt)}" '
            f'style="max-width:100%;height:auto" width="{w}">')


def _tick(v, _=None):
    """Log-axis tick text: plain numbers at mantissas 1, 2 and 5, nothing between."""
    if not (v > 0 and math.isfinite(v)):
        return ""
    mant = v / 10 ** math.floor(math.log10(v) + 1e-9)
    return f"{v:g}" if min(abs(mant - q) for q in (1, 2, 5)) < 1e-6 else ""


def _log_axis(axis):
    """Readable log-axis ticks (0.3, 0.5, 1, 2 instead of 3 x 10^-1)."""
    axis.set_major_formatter(FuncFormatter(_tick))
    axis.set_minor_formatter(FuncFormatter(_tick))


def _label(m, models):
    return f"{m}: {models.get(m, m)}"


def _window(rc, seconds=0.25, n_max=2000):
    """A stretch of ``seconds`` (at most n_max samples) from the middle of the record."""
    n = rc.t_s.size
    fs = 1.0 / np.median(np.diff(rc.t_s)) if n > 1 else 1.0
    k = int(min(n, n_max, max(64, seconds * fs)))
    a = max(0, n // 2 - k // 2)
    return slice(a, a + k)


def _n_eff(rc):
    """Independent samples per sample of the band-limited residual: 2 B / f_s."""
    fs = 1.0 / np.median(np.diff(rc.t_s))
    band = float(rc.f_bins.max() - rc.f_bins.min())
    return min(1.0, 2.0 * band / fs)


def _binned(x, y, frac, n_bins=16):
    """Means of y in quantile bins of x (whole record), se = sd / sqrt(n frac)."""
    edges = np.quantile(x, np.linspace(0.005, 0.995, n_bins + 1))
    k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_bins - 1)
    inside = (x >= edges[0]) & (x <= edges[-1])
    n = np.bincount(k[inside], minlength=n_bins).astype(float)
    sy = np.bincount(k[inside], weights=y[inside], minlength=n_bins)
    sx = np.bincount(k[inside], weights=x[inside], minlength=n_bins)
    sq = np.bincount(k[inside], weights=y[inside] ** 2, minlength=n_bins)
    ok = n > 3
    mean = sy[ok] / n[ok]
    sd = np.sqrt(np.maximum(sq[ok] / n[ok] - mean**2, 0.0))
    return sx[ok] / n[ok], mean, sd / np.sqrt(n[ok] * frac)


def fig_run(rc, models) -> Figure:
    """One run: restoring force (3 columns: G-dx, G-dv loops, dynamic stiffness) or FRF
    (magnitude, phase), the normalised residual in the row below."""
    if rc.kind == "restoring-force":
        return _fig_rf(rc, models)
    return _fig_frf(rc, models)


def _fig_rf(rc, models) -> Figure:
    fig = Figure(figsize=(11.0, 5.4), layout="constrained")
    ax = fig.subplots(2, 3, sharex="col")
    w = _window(rc)
    for j, (x, scale, lab) in enumerate(((rc.dx_m, 1e6, "dx (µm)"),
                                         (rc.dv_m_s, 1e3, "dv (mm/s)"))):
        a, b = ax[0, j], ax[1, j]
        a.plot(x[w] * scale, rc.g_n[w], ".", ms=3, color="k", label="measured",
               zorder=3)
        for m, g in rc.model.items():
            a.plot(x[w] * scale, g[w], "-", lw=0.8, color=COLOURS[m],
                   label=_label(m, models), alpha=0.8)
            c, mean, se = _binned(x, rc.resid[m], _n_eff(rc))
            b.fill_between(c * scale, mean - 2 * se, mean + 2 * se, color=COLOURS[m],
                           alpha=0.2, lw=0)
            b.plot(c * scale, mean, "o-", ms=3, lw=1, color=COLOURS[m])
        b.axhline(0, color="k", lw=0.5)
        a.set_ylabel("force G (N)")
        b.set_ylabel("mean residual / noise sd")
        b.set_title("residual over the whole record: bin means ± 2 se", fontsize=8)
        b.set_xlabel(lab)
        a.set_title(f"force-{'displacement' if j == 0 else 'velocity'} "
                    f"({rc.t_s[w][-1] - rc.t_s[w][0]:.2f} s)", fontsize=9)
    ax[0, 0].legend(fontsize=7, loc="upper left")
    # dynamic stiffness per block: magnitude and loss angle
    ks = rc.kstar
    a, b = ax[0, 2], ax[1, 2]
    f = ks["f_hz"]
    a.plot(f, np.abs(ks["measured"]) / 1e3, ".", ms=3, color="0.25", label="measured")
    b.plot(f, np.degrees(np.angle(ks["measured"])), ".", ms=3, color="0.25")
    for m in rc.model:
        a.plot(f, np.abs(ks[m]) / 1e3, "-", lw=1.2, color=COLOURS[m])
        b.plot(f, np.degrees(np.angle(ks[m])), "-", lw=1.2, color=COLOURS[m])
    a.set_ylabel("|K*| = |G/X| (kN/m)")
    a.set_title("dynamic stiffness (per 1-Hz block)", fontsize=9)
    b.set_ylabel("loss angle (°)")
    b.set_xlabel("frequency (Hz)")
    sd = ", ".join(f"{m} {v * 1e3:.3g} mN" for m, v in rc.noise_sd.items())
    fig.suptitle(f"{rc.label}: {rc.level_rms_n:.3g} N r.m.s. (noise sd of the force "
                 f"residual: {sd})", fontsize=10)
    return fig


def _fig_frf(rc, models) -> Figure:
    fig = Figure(figsize=(11.0, 5.0), layout="constrained")
    ax = fig.subplot_mosaic([["mag", "ph"], ["res", "res"]], height_ratios=[3, 2])
    a, p, b = ax["mag"], ax["ph"], ax["res"]
    a.semilogy(rc.f_hz, np.abs(rc.h), ".", ms=3, color="k", label="measured H1", zorder=3)
    p.plot(rc.f_hz, np.degrees(np.angle(rc.h)), ".", ms=3, color="k", zorder=3)
    for m, h in rc.model.items():
        a.semilogy(rc.f_hz, np.abs(h), "-", lw=1.0, color=COLOURS[m], label=_label(m, models))
        p.plot(rc.f_hz, np.degrees(np.angle(h)), "-", lw=1.0, color=COLOURS[m])
        b.plot(rc.f_hz, np.abs(rc.resid[m]), ".-", ms=3, lw=0.4, color=COLOURS[m],
               alpha=0.8)
    b.axhline(2, color="0.5", ls=":", lw=0.8)
    _log_axis(a.yaxis)
    a.set_ylabel(f"|H| ({rc.unit})")
    p.set_ylabel("phase (°)")
    b.set_ylabel("|H1 - H| / noise sd")
    for x in (a, p, b):
        x.set_xlabel("frequency (Hz)")
    a.legend(fontsize=7)
    fig.suptitle(f"{rc.label}: {rc.level_rms_n:.3g} N r.m.s.", fontsize=10)
    return fig


def fig_residual_spectra(runs, models, n_bands=40, p=1e-3) -> Figure:
    """Band means of |z|^2 (1 = noise) per level (one row each), exceedances marked."""
    n = max(len(runs), 1)
    fig = Figure(figsize=(11.0, 1.35 * n + 1.0), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for ax, rc in zip(axes, runs, strict=False):
        for m in rc.z2:
            fc, mean, thr, ex = band_excess(rc.f_bins, rc.z2[m], n_bands, p)
            ax.plot(fc, mean, "-", lw=1.2, color=COLOURS[m], label=_label(m, models))
            ax.plot(fc[ex], mean[ex], "v", ms=6, color=COLOURS[m], mec="k", mew=0.5)
            if m == next(iter(rc.z2)):
                ax.plot(fc, thr, ":", color="0.4", lw=0.9, label=f"noise {1 - p:.1%} limit")
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_yscale("log")
        _log_axis(ax.yaxis)
        ax.set_ylabel(f"{rc.level_rms_n:.3g} N r.m.s.", fontsize=9)
    axes[0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[-1].set_xlabel("frequency (Hz)")
    fig.supylabel("band mean of |z|²", fontsize=9)
    fig.suptitle("mean |residual|² / noise variance per band (1 = noise; ▼ above the "
                 "limit)", fontsize=10)
    return fig


def fig_level_trend(trend, models) -> Figure:
    """Effective f_n (Hz) and zeta (%) against level (N r.m.s., log axis)."""
    fig = Figure(figsize=(11.0, 3.6), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    kc = trend.quantity == "k/c"
    scales = (1e-3, 1.0) if kc else (1.0, 100.0)
    labels = ("k_eq (kN/m)", "c_eq (N s/m)") if kc else ("effective f_n (Hz)",
                                                         "effective ζ (%)")
    x = trend.levels
    for ax, key, s, lab in ((a1, "f", scales[0], labels[0]), (a2, "zeta", scales[1],
                                                              labels[1])):
        mk = "f_n" if key == "f" else "zeta"
        for m, d in trend.model.items():
            c = COLOURS[m]
            if f"{key}_lo" in d:
                ax.fill_between(x, d[f"{key}_lo"] * s, d[f"{key}_hi"] * s, color=c,
                                alpha=0.25, lw=0)
            ax.plot(x, d[mk] * s, "-", color=c, lw=1.2, label=_label(m, models))
        if trend.measured:
            sd = np.asarray(trend.measured[f"{key}_sd"], float)
            has = bool(np.any(np.isfinite(sd)))
            ax.errorbar(x, trend.measured[mk] * s,
                        yerr=np.where(np.isfinite(sd), sd, 0.0) * s if has else None,
                        fmt="o", color="k", ms=4, capsize=3,
                        label="measured ± sd" if has else "measured (no sd given)")
        ax.set_xscale("log")
        ax.set_xticks(x, [f"{v:.3g}" for v in x])
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        ax.set_xlabel("level (N r.m.s.)")
        ax.set_ylabel(lab)
    a1.legend(fontsize=7)
    fig.suptitle("effective (best linear fit over the band) properties per level; "
                 "bands: 5-95 % of the posterior", fontsize=10)
    return fig


def fig_ranking(candidates, k_se, min_elpd) -> Figure:
    """delta ELPD +- se per candidate (best first); the threshold max(k se, min_elpd)
    drawn per candidate; screened-out candidates grey. Symmetric-log axis."""
    cs = [c for c in candidates if c.get("delta_elpd") is not None]
    fig = Figure(figsize=(9.0, 0.42 * len(cs) + 1.3), layout="constrained")
    ax = fig.subplots()
    y = np.arange(len(cs))[::-1]
    for yi, c in zip(y, cs, strict=True):
        d, se = c["delta_elpd"], c.get("delta_elpd_se") or 0.0
        col = "0.6" if c.get("screened") else ("#2ca02c" if c.get("significant")
                                               else "#1f77b4")
        ax.errorbar([d], [yi], xerr=[[se], [se]], fmt="o", color=col, capsize=3)
        thr = max(k_se * se, min_elpd)
        ax.plot([thr], [yi], "|", ms=14, mew=2, color="#d62728")
    ax.plot([], [], "|", ms=10, mew=2, color="#d62728",
            label=f"threshold max({k_se:g} se, {min_elpd:g})")
    if any(c.get("significant") for c in cs):
        ax.plot([], [], "o", color="#2ca02c", label="significant")
    if any(c.get("screened") for c in cs):
        ax.plot([], [], "o", color="0.6", label="screened out (cut records)")
    ax.axvline(0, color="k", lw=0.6)
    ax.set_yticks(y, [c["effect"] for c in cs], fontsize=8)
    vals = [abs(c["delta_elpd"]) + abs(c.get("delta_elpd_se") or 0) for c in cs] or [1]
    lin = max(1.0, min(10.0, float(np.median(vals))))
    ax.set_xscale("symlog", linthresh=lin)
    ax.set_xlabel("ΔELPD-LOO vs the current model (± se; symmetric log axis)")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(axis="x", alpha=0.3)
    return fig


def fig_error_history(iterations) -> Figure:
    """Error (all data) and held-out error per model iteration, side by side; the noise
    level 1 drawn in both."""
    fig = Figure(figsize=(10.0, 3.2), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    full = [str(it.get("model")) for it in iterations]
    # each iteration adds one effect: label it by what it adds
    names = [n if i == 0 or not n.startswith(full[i - 1] + " + ")
             else "+ " + n[len(full[i - 1]) + 3:] for i, n in enumerate(full)]
    x = np.arange(len(names))
    for ax, key, title in ((axes[0], "error", "error, all data"),
                           (axes[1], "heldout_error", "held-out levels")):
        v = np.array([np.nan if it.get(key) is None else float(it[key])
                      for it in iterations])
        ax.plot(x, v, "o-", color="#1f77b4" if key == "error" else "#ff7f0e")
        for xi, vi in zip(x, v, strict=True):
            if math.isfinite(vi):
                ax.annotate(f"{vi:.3g}", (xi, vi), textcoords="offset points",
                            xytext=(0, 6), ha="center", fontsize=8)
        ax.axhline(1.0, color="0.4", ls="--", lw=1, label="noise level (error = 1)")
        ax.set_xticks(x, names, fontsize=8, rotation=0 if len(names) <= 2 else 15,
                      ha="center" if len(names) <= 2 else "right")
        ax.set_xlim(-0.5, len(names) - 0.5)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("model iteration")
        ax.legend(fontsize=7, loc="upper right")
    allv = [float(it[k]) for it in iterations for k in ("error", "heldout_error")
            if it.get(k) is not None and math.isfinite(float(it[k]))] + [1.0]
    lo, hi = min(allv), max(allv)
    pad = 0.15 * (hi - lo) if hi > lo else 0.05
    axes[0].set_ylim(max(0.0, lo - pad), hi + 2 * pad)
    axes[0].yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
    axes[0].set_ylabel("normalised r.m.s. residual")
    return fig
