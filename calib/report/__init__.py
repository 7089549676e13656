"""Calibration reports: a self-contained ``report.html`` with embedded PNG figures.

Sections: problem and model, summary table (median, mean, sd, 5-95 %, R-hat, ESS, units),
identifiability at the MAP, sampler diagnostics (with every failed check), trace plots
(a few walkers of every ensemble + marginal histograms per ensemble), pair plot, posterior
predictive against the measurements (f and zeta against force level with 50 % and 90 %
bands of replicated data; level-independent observations at the lowest level), and
standardised residuals (observed - posterior-predictive median) / predictive sd.
Spectral calibrations show instead the posterior predictive FRFs per run (level):
magnitude and phase bands over the measured H1; time-domain calibrations a short window of
measured vs replicated records with bands (:mod:`calib.report.series`). The report
ends with a fit-adequacy verdict (posterior-predictive check of the residuals against
the noise, :mod:`calib.report.adequacy`).
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

__all__ = ["write_report", "figures"]


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    _mpl().close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _trace(idata, max_walkers=4):
    plt = _mpl()
    post = idata.posterior
    names = list(post.data_vars)
    E, W = int(post.attrs["n_ensembles"]), int(post.attrs["n_walkers"])
    fig, ax = plt.subplots(len(names), 2, figsize=(10, 2.0 * len(names)), squeeze=False)
    for i, n in enumerate(names):
        x = post[n].values.reshape(E, W, -1)
        for e in range(E):
            col = f"C{e}"
            for w in range(min(W, max_walkers)):
                ax[i, 0].plot(x[e, w], color=col, lw=0.5, alpha=0.7)
            ax[i, 1].hist(x[e].ravel(), bins=40, histtype="step", color=col, density=True)
        u = post[n].attrs.get("units", "")
        ax[i, 0].set_ylabel(f"{n} [{u}]")
        ax[i, 1].set_xlabel(f"{n} [{u}]")
    ax[-1, 0].set_xlabel("draw (thinned) -- colours: ensembles")
    fig.tight_layout()
    return _png(fig)


def _pair(idata, max_points=2000, seed=0):
    plt = _mpl()
    post = idata.posterior
    names = list(post.data_vars)
    X = np.column_stack([post[n].values.ravel() for n in names])
    rng = np.random.default_rng(seed)
    if X.shape[0] > max_points:
        X = X[rng.choice(X.shape[0], max_points, replace=False)]
    k = len(names)
    fig, ax = plt.subplots(k, k, figsize=(2.2 * k, 2.2 * k), squeeze=False)
    for i in range(k):
        for j in range(k):
            a = ax[i, j]
            if i == j:
                a.hist(X[:, i], bins=30, color="C0")
            elif i > j:
                a.plot(X[:, j], X[:, i], ".", ms=1, alpha=0.4, color="C0")
            else:
                a.axis("off")
                r = np.corrcoef(X[:, j], X[:, i])[0, 1]
                a.text(0.5, 0.5, f"r = {r:+.2f}", ha="center", va="center",
                       transform=a.transAxes)
            if i == k - 1:
                a.set_xlabel(names[j], fontsize=8)
            if j == 0 and i > 0:
                a.set_ylabel(names[i], fontsize=8)
            a.tick_params(labelsize=6)
    fig.tight_layout()
    return _png(fig)


def _ppc_groups(idata):
    """{obs_kind: list of (label, levels (n,), idx (n,))} grouping observations by mode."""
    cd = idata.constant_data
    out = {}
    for k in ("f", "zeta"):
        if k not in idata.observed_data:
            continue
        modes = np.asarray(cd[f"{k}_mode"].values)
        lv = np.asarray(cd[f"{k}_level_rms_n"].values)
        groups = []
        for md in np.unique(modes):
            idx = np.flatnonzero(modes == md)
            groups.append((f"mode {md}", lv[idx], idx))
        out[k] = groups
    return out


def _ppc(idata):
    plt = _mpl()
    groups = _ppc_groups(idata)
    fig, axes = plt.subplots(1, len(groups), figsize=(6 * len(groups), 4), squeeze=False)
    for a, (k, gs) in zip(axes[0], groups.items(), strict=True):
        y = idata.observed_data[k].values
        pp = idata.posterior_predictive[k].values.reshape(-1, y.size)
        sd = idata.constant_data[f"{k}_sd_measurement"].values
        lmin = np.nanmin(idata.constant_data[f"{k}_level_rms_n"].values)
        scale = 100.0 if k == "zeta" else 1.0
        for gi, (label, lv, idx) in enumerate(gs):
            x = np.where(np.isfinite(lv), lv, lmin)
            o = np.argsort(x)
            xi, ii = x[o], idx[o]
            q = np.nanquantile(pp[:, ii], [0.05, 0.25, 0.5, 0.75, 0.95], axis=0) * scale
            col = f"C{gi}"
            a.fill_between(xi, q[0], q[4], color=col, alpha=0.15, lw=0)
            a.fill_between(xi, q[1], q[3], color=col, alpha=0.3, lw=0)
            a.plot(xi, q[2], "-", color=col, lw=1)
            a.errorbar(xi, y[ii] * scale, yerr=2 * sd[ii] * scale, fmt="o", color=col,
                       ms=4, label=f"{label}: measured (+-2 sd)")
        a.set_xscale("log")
        a.set_xlabel("force level (N r.m.s.)")
        a.set_ylabel("f (Hz)" if k == "f" else "zeta (%)")
        a.set_title(f"posterior predictive {k}: median, 50 % and 90 % bands")
        a.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def residuals(idata) -> dict:
    """{obs_kind: (names, standardised residuals)}: (observed - predictive median) /
    predictive sd of the replicated data."""
    out = {}
    for k in idata.observed_data.data_vars:
        y = idata.observed_data[k].values
        pp = idata.posterior_predictive[k].values.reshape(-1, y.size)
        r = (y - np.nanmedian(pp, 0)) / np.nanstd(pp, 0)
        out[k] = (list(idata.observed_data[k].coords[f"{k}_obs"].values), r)
    return out


def _resid(idata):
    plt = _mpl()
    res = residuals(idata)
    fig, axes = plt.subplots(1, len(res), figsize=(6 * len(res), 3.5), squeeze=False)
    for a, (k, (names, r)) in zip(axes[0], res.items(), strict=True):
        a.axhspan(-2, 2, color="0.9")
        a.plot(np.arange(r.size), r, "o")
        a.axhline(0, color="k", lw=0.5)
        a.set_xticks(np.arange(r.size))
        a.set_xticklabels(names, rotation=70, fontsize=7)
        a.set_ylabel("standardised residual")
        a.set_title(f"{k}: (observed - predictive median) / predictive sd")
    fig.tight_layout()
    return _png(fig)


def figures(idata) -> dict[str, str]:
    """Base64 PNGs {trace, pair, ppc, residuals} (modal table), {trace, pair, frf,
    residuals} (spectral), {trace, pair, timeseries, residuals} (time-domain) or {trace,
    pair, psd, residuals} (restoring force)."""
    from .series import (
        force_psd_figure,
        frf_figure,
        likelihood_kind,
        series_residuals_figure,
        timeseries_figure,
    )
    kind = likelihood_kind(idata)
    if kind == "restoring-force":
        return {"trace": _trace(idata), "pair": _pair(idata), "psd": force_psd_figure(idata),
                "residuals": series_residuals_figure(idata)}
    if kind == "spectral":
        return {"trace": _trace(idata), "pair": _pair(idata), "frf": frf_figure(idata),
                "residuals": series_residuals_figure(idata)}
    if kind == "time-domain":
        return {"trace": _trace(idata), "pair": _pair(idata),
                "timeseries": timeseries_figure(idata),
                "residuals": series_residuals_figure(idata)}
    return {"trace": _trace(idata), "pair": _pair(idata), "ppc": _ppc(idata),
            "residuals": _resid(idata)}


def _table(rows, head):
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def _g(x):
    if x is None:  # e.g. a heavy-tailed quantity's mean / sd (summary "moments")
        return "n/a"
    return f"{x:.5g}" if isinstance(x, float) else str(x)


def noise_html(noise: dict | None) -> str:
    """The "Sensor noise" section of both reports: per sensor rms, method, dof, band and
    note (summary.json / diagnosis.json ``noise``: declared or estimated from the data)."""
    if not noise:
        return ""
    rows = [[k, "none" if v.get("rms") is None else _g(float(v["rms"])),
             v.get("method") or "not estimated",
             "inf" if v.get("dof") is None else f"{v['dof']:.0f}",
             "" if v.get("band_hz") is None else "-".join(f"{b:.4g}" for b in v["band_hz"]),
             v.get("note") or ""] for k, v in noise.items()]
    return ("<h2 id='noise'>Sensor noise</h2>" + _table(
        rows, ["sensor", "rms (sensor unit)", "method", "dof", "band (Hz)", "note"]))


def write_report(idata, summary: dict, problem, path) -> Path:
    """Write the self-contained HTML report to ``path``; returns the path."""
    from .adequacy import adequacy
    path = Path(path)
    figs = figures(idata)
    pars = summary["parameters"]
    rows = [[n, p["unit"], _g(p["median"]), _g(p["mean"]), _g(p["sd"]), _g(p["q05"]),
             _g(p["q95"]), f"{p['r_hat']:.4f}", f"{p['ess_bulk']:.0f}"]
            for n, p in pars.items()]
    d = summary["diagnostics"]
    idf = summary["identifiability"]
    pb = summary["problem"]
    warn = list(summary.get("warnings", [])) + d["warnings"] + idf["warnings"]
    wl = "".join(f"<li>{html.escape(w)}</li>" for w in warn) or "<li>none</li>"
    drows = [[k, _g(v)] for k, v in d.items() if not isinstance(v, dict | list)]
    irows = [[n, _g(idf["relative_sd"][n]), _g(idf["info_ratio"][n])]
             for n in idf["parameters"]]
    fixed = ", ".join(f"{k} = {v:g}" for k, v in summary["fixed"].items()) or "none"
    rig = ", ".join(f"{k} = {v}" for k, v in pb["rig"].items()) or "not used"
    img = "<img src='data:image/png;base64,{}' style='max-width:100%'>".format
    if "psd" in figs:
        ppc = (f"<h2 id='force-psd'>Posterior predictive isolator force spectra per run vs "
               f"measured</h2>{img(figs['psd'])}")
    elif "frf" in figs:
        ppc = (f"<h2 id='frf'>Posterior predictive FRFs per level vs measured H1</h2>"
               f"{img(figs['frf'])}")
    elif "timeseries" in figs:
        ppc = (f"<h2 id='timeseries'>Posterior predictive records vs measurements</h2>"
               f"{img(figs['timeseries'])}")
    if "frf" in figs or "timeseries" in figs:
        from .series import modal_vs_level_figure
        mfig, why = modal_vs_level_figure(idata, problem)
        ppc += ("<h2 id='modes-vs-level'>f_n and zeta against level</h2>" +
                (img(mfig) if mfig else f"<p>not available: {html.escape(why)}</p>"))
    elif "ppc" in figs:
        ppc = f"<h2>Posterior predictive vs measurements</h2>{img(figs['ppc'])}"
    doc = f"""<!DOCTYPE html><html><head><meta charset="utf-8">
<title>isocal calibration: {html.escape(pb['dataset'])}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #aaa;padding:2px 6px;
font-size:13px}}</style></head><body>
<h1>Calibration of {html.escape(pb['dataset'])} ({html.escape(pb['rig_kind'])})</h1>
<p>Model: <b>{html.escape(pb['model']['name'])}</b> ({html.escape(pb['model']['source'])}):
{html.escape(pb['model']['equation'])}. Likelihood: {html.escape(pb['likelihood'])};
prediction: {html.escape(pb['prediction'])};
white force on {pb['band_hz']} Hz at levels {pb['levels_rms_n']} N r.m.s.
Fixed isolator parameters: {html.escape(fixed)}. Rig: {html.escape(rig)}.</p>
<h2>Posterior summary</h2>
{_table(rows, ['parameter', 'unit', 'median', 'mean', 'sd', '5 %', '95 %', 'R-hat', 'ESS'])}
<p>From the saved posterior (posterior.nc); R-hat across independent ensembles.</p>
<h2>Warnings</h2><ul>{wl}</ul>
{noise_html(summary.get("noise"))}
<h2>Identifiability at the MAP</h2>
<p>Rank {idf['rank']} of {idf['n_parameters']}; prior-scaled Fisher eigenvalues
{', '.join(f'{x:.3g}' for x in idf['eigenvalues_prior_scaled'])}.</p>
{_table(irows, ['parameter', 'local posterior sd / prior sd', 'data/prior information'])}
<h2>Sampler diagnostics</h2>{_table(drows, ['quantity', 'value'])}
{ppc}
<h2>Residuals</h2>{img(figs['residuals'])}
<h2>Traces</h2>{img(figs['trace'])}
<h2>Pair plot</h2>{img(figs['pair'])}
<h2 id="adequacy">Fit adequacy</h2><p><b>{html.escape(adequacy(idata)['text'])}.</b>
Posterior-predictive check: mean squared standardised residual of the measurements
against that of replicated data, per observable (calib.report.adequacy).</p>
</body></html>"""
    path.write_text(doc)
    return path
