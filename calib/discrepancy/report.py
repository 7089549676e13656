"""``diagnosis.json`` (stable script interface) and a self-contained ``report.html``.

diagnosis.json (keys guaranteed; more may be added, never renamed)::

    {"baseline": SPEC,                      # baseline model name
     "candidates": [{"effect": NAME, "delta_elpd": x, "delta_elpd_se": x,
                     "error_before": x, "error_after": x, "params": {...}, ...}, ...],
                                            # first round, ranked best first
     "selected": [NAME, ...],               # adopted effects ([] when none significant)
     "iterations": [{"model": SPEC, "error": x, "elpd": x, "heldout_error": x}, ...],
     "rounds": [[candidate, ...], ...],     # every round's ranking
     "settings": {...},
     "notes": [TEXT, ...],                  # what the data cannot tell apart
     "likelihood_choice": {"kind": K, "reason": TEXT, "unavailable": {K: TEXT}},
     "noise": {SENSOR: {"rms": x, "method": M, "dof": x, "band_hz": [lo, hi],
                        "note": TEXT}}}     # declared or estimated from the data

Each candidate also carries ``"screened"``: true when its evidence comes from the
loop's screen only (records cut to ``settings.screen.duration_s``; no full fit, never
selected, ``reason`` = "screened out: ..."), and ``screen_delta_elpd`` +-
``screen_delta_elpd_se``, its screened evidence (null without a screen).

Each candidate also carries ``"status"`` ("ok", "unreliable", "failed", "not evaluable",
"screened out") and ``"selection"``, the numbers of the selection rules
(:mod:`calib.discrepancy.selection`); the document has ``"ties"``: ``[{"round",
"models", "gap", "se", "separate_by"}]``, the top candidates within 2 paired se.

``notes`` (:func:`calib.discrepancy.loop.coverage_notes`): e.g. every run at one drive
frequency, where a Maxwell branch is indistinguishable from k_d and c; ``settings``
then carries ``drive_range_hz``, the declared drive frequencies' (lowest, highest).

``settings`` also carries ``dataset_path`` (the data set read, or null) and
``likelihood_options`` (the options given to the likelihood), from which the report
re-builds the likelihood for its model curves.

``error`` is the normalised r.m.s. residual over all observables (1.0: at the noise
level); ``delta_elpd`` +- ``delta_elpd_se`` the paired PSIS-LOO difference candidate -
current model (:mod:`calib.discrepancy.ranking`). Non-finite numbers are written as null.

report.html has no external resources: inline CSS and figures embedded as base64 PNG
(:mod:`calib.discrepancy.report_figures`): where the model fails (residual spectra per
band and level, marked above the noise), measured vs model per level (restoring force:
force-displacement / force-velocity loops and dynamic stiffness; spectral: FRF magnitude
and phase) with the normalised residual, effective f_n and zeta per level, the candidate
ranking (delta ELPD +- se, threshold) and the error history. The model curves come from
:func:`calib.discrepancy.curves.model_curves` (the data set: ``settings.dataset_path``);
when they cannot be computed the report says why and keeps the rest.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np

from .ranking import NOISE_LEVEL_ERROR

__all__ = ["write_json", "write_html", "write_report", "error_history_svg", "verdict",
           "figures_html", "curves_for"]


def write_json(diagnosis, path) -> Path:
    """Write ``diagnosis.to_dict()`` (or a dict) as JSON; returns the path."""
    d = diagnosis if isinstance(diagnosis, dict) else diagnosis.to_dict()
    path = Path(path)
    path.write_text(json.dumps(d, indent=2, allow_nan=False))
    return path


def _f(x, fmt="{:.3g}"):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) \
        else fmt.format(x)


def error_history_svg(iterations, width=520, height=220) -> str:
    """Inline SVG: normalised error (and held-out error) per model iteration, with the
    noise level 1.0 as a dashed line."""
    errs = [it.get("error") for it in iterations]
    ho = [it.get("heldout_error") for it in iterations]
    vals = [v for v in errs + ho if v is not None and math.isfinite(v)] + [1.0]
    top = max(vals) * 1.15
    n = max(len(errs), 1)
    x0, x1, y0, y1 = 60, width - 20, height - 40, 20

    def X(i):
        return x0 + (x1 - x0) * (i / max(n - 1, 1))

    def Y(v):
        return y0 - (y0 - y1) * v / top

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}">',
           f'<line x1="{x0}" y1="{y0}" x2="{x1}" y2="{y0}" stroke="#333"/>',
           f'<line x1="{x0}" y1="{y0}" x2="{x0}" y2="{y1}" stroke="#333"/>',
           f'<line x1="{x0}" y1="{Y(1.0):.1f}" x2="{x1}" y2="{Y(1.0):.1f}" stroke="#999" '
           'stroke-dasharray="4 3"/>',
           f'<text x="{x1 - 70}" y="{Y(1.0) - 4:.1f}" font-size="11" fill="#666">'
           'noise level</text>',
           f'<text x="8" y="{y1 + 10}" font-size="11">error</text>']
    for series, colour in ((errs, "#1f77b4"), (ho, "#ff7f0e")):
        pts = [(X(i), Y(v)) for i, v in enumerate(series) if v is not None
               and math.isfinite(v)]
        if len(pts) > 1:
            pl = " ".join(f"{a:.1f},{b:.1f}" for a, b in pts)
            out.append(f'<polyline fill="none" stroke="{colour}" stroke-width="2" '
                       f'points="{pl}"/>')
        out += [f'<circle cx="{a:.1f}" cy="{b:.1f}" r="4" fill="{colour}"/>' for a, b in pts]
    for i in range(len(iterations)):
        out.append(f'<text x="{X(i):.1f}" y="{y0 + 16}" font-size="10" text-anchor="middle">'
                   f'{html.escape(str(i))}</text>')
    out.append(f'<text x="{x0 + 4}" y="{height - 6}" font-size="11">model iteration '
               '(blue: all data, orange: held-out levels)</text>')
    for v in (0.0, top / 2, top):
        out.append(f'<text x="{x0 - 6}" y="{Y(v) + 4:.1f}" font-size="10" '
                   f'text-anchor="end">{v:.2g}</text>')
    out.append("</svg>")
    return "\n".join(out)


def _screen_note(d) -> str:
    """One paragraph on the loop's screen: record length and the screened-out count."""
    sc = (d.get("settings") or {}).get("screen")
    if not sc:
        return ""
    n_out = sum(1 for c in d["candidates"] if c.get("screened"))
    return (f"<p>Screen: candidates first fitted on the random runs cut to "
            f"{sc.get('duration_s'):g} s; {n_out} screened out (grey: screened evidence "
            "only, cut records, never selected).</p>")


def verdict(diagnosis) -> str:
    """One line on the outcome: the effects selected, or why nothing was -- the final
    model at the noise level (error <= ranking.NOISE_LEVEL_ERROR), a first-ranked
    candidate at the noise level whose evidence did not pass the rule, or a misfit that
    no candidate explains (an effect outside the library, or a candidate fit that stayed
    out of its basin: its fitted parameters show which)."""
    d = diagnosis if isinstance(diagnosis, dict) else diagnosis.to_dict()
    its = d.get("iterations") or []
    err = its[-1].get("error") if its else None
    if d.get("selected"):
        tail = "" if err is None else f" (error {err:.3g})"
        return ", ".join(d["selected"]) + tail
    best = next((c for c in d.get("candidates") or [] if c.get("evaluable")
                 and not c.get("screened")), None)
    if (err is not None and err > NOISE_LEVEL_ERROR and best is not None
            and best.get("error_after") is not None
            and best["error_after"] <= NOISE_LEVEL_ERROR):
        return (f"nothing significant, but {best['effect']} (ranked first) brings the "
                f"error {err:.3g} to the noise level ({best['error_after']:.3g}); its "
                f"evidence, delta ELPD {best.get('delta_elpd', float('nan')):.4g} +- "
                f"{best.get('delta_elpd_se', float('nan')):.3g}, did not pass the "
                "significance rule: consider it, with its fitted parameters")
    if err is not None and err > NOISE_LEVEL_ERROR:
        return (f"nothing significant, but the error {err:.3g} is above the noise level "
                f"({NOISE_LEVEL_ERROR:g}): a misfit no candidate explains -- an effect "
                "outside the library, or a candidate fit that did not reach its basin "
                "(see the candidates' fitted parameters)")
    tail = "" if err is None else f" (error {err:.3g}, at the noise level)"
    return "nothing significant: the baseline explains the data" + tail


def curves_for(diagnosis, dataset=None):
    """(:class:`calib.discrepancy.curves.ModelCurves` or None, note): the model curves of
    a diagnosis, or None and why they could not be computed (never an exception: the
    report is written without them)."""
    from .curves import model_curves
    try:
        return model_curves(diagnosis, dataset), ""
    except Exception as e:  # noqa: BLE001 - a report without curves beats no report
        return None, f"{type(e).__name__}: {e}"


def _fig(fig, alt):
    from .report_figures import img_tag
    return f'<figure>{img_tag(fig, alt)}</figure>'


def figures_html(d: dict, curves=None, why: str = "") -> dict:
    """HTML fragments {"fails", "runs", "trend", "ranking", "history"} with the embedded
    figures of a diagnosis dict and its curves (None: a note saying why)."""
    from . import report_figures as rf
    out = {"fails": "", "runs": "", "trend": "", "ranking": "", "history": ""}
    s = d.get("settings") or {}
    if d.get("candidates"):
        out["ranking"] = _fig(rf.fig_ranking(d["candidates"], float(s.get("k_se") or 3.0),
                                             float(s.get("min_elpd") or 0.0)),
                              "candidate ranking: delta ELPD +- se")
    if d.get("iterations"):
        out["history"] = _fig(rf.fig_error_history(d["iterations"]),
                              "error and held-out error per model iteration")
    if curves is None:
        out["fails"] = ("<p><i>Model curves not available" + (f": {html.escape(why)}"
                        if why else "") + ".</i></p>")
        return out
    if curves.runs:
        out["fails"] = _fig(rf.fig_residual_spectra(curves.runs, curves.models),
                            "residual spectra per level")
        out["runs"] = "".join(_fig(rf.fig_run(rc, curves.models),
                                   f"measured vs model, {rc.label}") for rc in curves.runs)
    if curves.trend is not None:
        out["trend"] = _fig(rf.fig_level_trend(curves.trend, curves.models),
                            "effective f_n and zeta per level")
    out["fails"] += "".join(f"<p><i>{html.escape(n)}.</i></p>" for n in curves.notes)
    return out


def _excess_table(curves) -> str:
    """Per level and model: bands above the noise (count and frequency span)."""
    from .curves import band_excess
    rows = []
    for rc in curves.runs if curves is not None else []:
        cells = []
        for m in rc.z2:
            fc, _, _, ex = band_excess(rc.f_bins, rc.z2[m])
            span = (f"{np.min(fc[ex]):.0f}-{np.max(fc[ex]):.0f} Hz" if ex.any() else "")
            cells.append(f"{int(ex.sum())} of {ex.size}" + (f" ({span})" if span else ""))
        rows.append(f"<tr><td>{html.escape(rc.label)}</td><td>{rc.level_rms_n:.3g}</td>"
                    + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    if not rows:
        return ""
    heads = "".join(f"<th>{html.escape(m)}: bands above noise</th>"
                    for m in curves.runs[0].z2)
    return (f"<table><tr><th>run</th><th>level (N r.m.s.)</th>{heads}</tr>"
            f"{''.join(rows)}</table>")


def write_html(diagnosis, path, curves=None, curves_note: str = "") -> Path:
    """Write the self-contained HTML report; returns the path. ``curves``: the model
    curves (:func:`curves_for`; None: the report without them, ``curves_note`` says
    why)."""
    d = diagnosis if isinstance(diagnosis, dict) else diagnosis.to_dict()
    figs = figures_html(d, curves, curves_note)
    e = html.escape
    rows = []
    for i, c in enumerate(d["candidates"], 1):
        conf = ", ".join(f"{k} {v['shift_sd']:+.1f} sd" for k, v in
                         (c.get("confounding") or {}).items() if v.get("confounded"))
        params = ", ".join(f"{k} = {v:.4g}" for k, v in (c.get("params") or {}).items()
                           if v is not None)
        rows.append(
            "<tr{}><td>{}</td><td><b>{}</b>{}</td><td>{} ± {}</td><td>{} → {}</td>"
            "<td>{} → {}</td><td>{}</td><td>{}</td><td>{}</td></tr>".format(
                ' style="color:#777"' if c.get("screened") else "",
                i, e(c["effect"]), " ✔" if c.get("significant") else
                (" (screened out)" if c.get("screened") else
                 f" ({c['status']})" if c.get("status") in ("failed", "unreliable")
                 else ""),
                _f(c.get("delta_elpd"), "{:.1f}"), _f(c.get("delta_elpd_se"), "{:.1f}"),
                _f(c.get("error_before")), _f(c.get("error_after")),
                _f(c.get("heldout_before")), _f(c.get("heldout_after")),
                e(params), e(conf or "none"),
                e((c.get("reading") or c.get("reason") or "")
                  + ("" if c.get("sindy_probability") is None
                     else f" [SINDy P = {c['sindy_probability']:.2f}]"))))
    per_obs = []
    if d["candidates"]:
        c0 = d["candidates"][0]
        for k, v in (c0.get("errors_before") or {}).items():
            after = (c0.get("errors_after") or {}).get(k)
            per_obs.append(f"<tr><td>{e(k)}</td><td>{_f(v)}</td><td>{_f(after)}</td></tr>")
    its = "".join(f"<tr><td>{i}</td><td>{e(str(it['model']))}</td><td>{_f(it['error'])}"
                  f"</td><td>{_f(it.get('heldout_error'))}</td><td>"
                  f"{_f(it['elpd'], '{:.1f}')}</td></tr>"
                  for i, it in enumerate(d["iterations"]))
    sel = verdict(d)
    s = d.get("settings", {})
    skipped = "".join(f"<p>Run <b>{e(str(k))}</b> left out: {e(str(v))}.</p>"
                      for k, v in (s.get("skipped_runs") or {}).items())
    skipped += "".join(f"<p><b>Note:</b> {e(str(n))}.</p>" for n in d.get("notes") or [])
    from ..report import noise_html
    ch = d.get("likelihood_choice") or {}
    if ch:
        skipped += (f"<p>Likelihood <b>{e(str(ch.get('kind')))}</b>: {e(str(ch.get('reason')))}"
                    + "".join(f"; {e(k)} not available: {e(str(v))}"
                              for k, v in (ch.get("unavailable") or {}).items()) + ".</p>")
    skipped += noise_html(d.get("noise"))
    doc = f"""<!DOCTYPE html><html><head><meta charset="utf-8">
<title>isocal diagnose: {e(str(s.get('dataset', '')))}</title>
<style>body{{font-family:sans-serif;margin:2em auto;max-width:1100px;padding:0 1em}}
table{{border-collapse:collapse;margin:1em 0;display:block;overflow-x:auto;max-width:100%}}
td,th{{border:1px solid #ccc;padding:4px 8px;
font-size:13px;vertical-align:top;overflow-wrap:anywhere}}th{{background:#eee}}
figure{{margin:1em 0}}img{{max-width:100%;height:auto}}</style></head><body>
<h1>Discrepancy diagnosis: {e(str(s.get('dataset', '')))}</h1>
<p>Baseline model <b>{e(str(d['baseline']))}</b>; likelihood {e(str(s.get('likelihood')))};
levels {e(", ".join(f"{x * 1e3:.4g} mN" for x in s.get('levels_rms_n', [])))}.</p>
{skipped}<p><b>Selected:</b> {e(sel)}.</p>
<p>Significance: ΔELPD &gt; {s.get('k_se')} se and ΔELPD &gt; {s.get('min_elpd')} and the
error falls. Error = normalised r.m.s. residual (1.0 = measurement noise).</p>
{_screen_note(d)}
<h2>Where the model fails</h2>
<p>Residual z = (measured - model) / noise sd per frequency bin of the likelihood; a band
mean of |z|² near 1 is noise, above the dotted limit a misfit (▼).</p>
{figs['fails']}{_excess_table(curves)}
<h2>Measured vs model, per level</h2>{figs['runs']}
<h2>Effective natural frequency and damping per level</h2>{figs['trend']}
<h2>Error history</h2>{figs['history']}
<table><tr><th>iteration</th><th>model</th><th>error</th><th>held-out error</th>
<th>ELPD-LOO</th></tr>{its}</table>
<h2>Candidates (first round, best first)</h2>{figs['ranking']}
<table><tr><th>#</th><th>effect</th><th>ΔELPD ± se</th><th>error before → after</th>
<th>held-out before → after</th><th>fitted parameters (SI)</th>
<th>confounded (shift)</th><th>physical reading</th></tr>{''.join(rows)}</table>
<h2>Error per observable, best candidate</h2>
<table><tr><th>observable</th><th>before</th><th>after</th></tr>{''.join(per_obs)}</table>
</body></html>"""
    path = Path(path)
    path.write_text(doc)
    return path


def write_report(diagnosis, out_dir, *, curves="auto", dataset=None) -> tuple[Path, Path]:
    """``out_dir/diagnosis.json`` and ``out_dir/report.html``.

    ``curves``: "auto" (default) computes the model curves (:func:`curves_for`, from the
    diagnosis's data set or ``dataset``), None leaves them out, or a ModelCurves."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    d = diagnosis if isinstance(diagnosis, dict) else diagnosis.to_dict()
    note = ""
    if isinstance(curves, str) and curves == "auto":
        curves, note = curves_for(diagnosis, dataset)
    js = write_json(d, out / "diagnosis.json")
    return js, write_html(d, out / "report.html", curves, note)
