"""Sensor noise estimated from random-excitation data (when ``noise_rms`` is not declared).

Methods, in order of preference per sensor (docs/noise-estimation.md: why, validation):
``quiet`` -- a declared noise-only segment (run key ``quiet_s = [t0, t1]``, s);
``lpm`` -- a response in the excited band: the residual of the local polynomial method
(Pintelon, Schoukens et al., MSSP 2010; :mod:`sim.measure._lpm`) against the input;
``out-of-band`` -- above the band (declared ``band_hz``, else a detected edge): the input's
(force on m1, or base displacement) spectrum, a response's LPM residual on the input.
Sub-band PSDs give the profile; floors leave out sub-bands that stand out (the resonance
in band; harmonics and leakage near the band out of band, grown from the far end). Over
runs the estimate must not change with the level (distortion does). The chi-square dof
are exact for white noise. No valid method: rms None, the reason, an upper bound if any.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .._validate import as_param
from ..errors import DatasetFormatError, ParameterError
from ._lpm import MIN_BINS, _bins, _far_floor, _lpm, _plateau, _sub_bands, lpm

__all__ = ["NoiseEstimate", "lpm", "estimate_run_noise", "run_noise_methods",
           "estimate_noise", "pool_estimates", "noise_input", "QUIET_KEY"]

#: run key (dataset.toml ``[[runs]]``, kept in ``Run.meta``) of a noise-only segment [t0, t1] s
QUIET_KEY = "quiet_s"


@dataclass(frozen=True)
class NoiseEstimate:
    """A sensor's noise r.m.s. and how it was obtained.

    Attributes:
        sensor: sensor name.
        rms: noise r.m.s. at the sample rate (sensor unit): sqrt(PSD_mean fs / 2), the
            white noise with the band's mean one-sided PSD; None when no method is valid.
        method: "declared", "quiet", "out-of-band", "lpm", or None.
        dof: chi-square degrees of freedom of rms^2 (relative s.e. of rms ~ 1/sqrt(2 dof)).
        band_hz: (low, high) band the estimate comes from (Hz), or None.
        note: why this method, what was excluded, or why none applies.
        bands: ((f_lo, f_hi, psd), ...): one-sided noise PSD (unit^2/Hz) per sub-band.
        white: False when the sub-band PSDs differ beyond their scatter (coloured noise:
            rms is then a white equivalent only over ``band_hz``).
        upper_rms: an upper bound (about 2 s.e.) when rms is None but one exists.
    """

    sensor: str
    rms: float | None
    method: str | None
    dof: float
    band_hz: tuple[float, float] | None
    note: str = ""
    bands: tuple = ()
    white: bool = True
    upper_rms: float | None = None

    def to_dict(self) -> dict:
        """JSON-safe dict (summary.json / diagnosis.json): dof None when infinite
        (declared), bands as [f_lo_hz, f_hi_hz, psd] lists."""
        return {"sensor": self.sensor, "rms": self.rms, "method": self.method,
                "dof": None if not np.isfinite(self.dof) else float(self.dof),
                "band_hz": None if self.band_hz is None else [float(b) for b in self.band_hz],
                "note": self.note, "white": bool(self.white), "upper_rms": self.upper_rms,
                "bands": [[float(a), float(b), float(p)] for a, b, p in self.bands]}


def _from_bands(name, method, bands, n, fs, nu, band, note, tol, pick, min_frac=0.0):
    """NoiseEstimate from sub-bands (v units E|V|^2); pick: True the plateau, "far" the
    floor from the far end (:func:`_far_floor`), False all; a floor needs two sub-bands; a
    plateau narrower than min_frac of the band counts as colour (all sub-bands used)."""
    i0, i1 = (_far_floor(bands) if pick == "far" else _plateau(bands, tol) if pick
              else (0, len(bands) - 1))
    if pick and i1 == i0:
        return NoiseEstimate(name, None, None, 0.0, band, note + "; no two adjacent "
                             "sub-bands agree: no flat floor",
                             tuple((b[0], b[1], 2.0 * b[2] / (n * fs)) for b in bands), False)
    if bands[i1][6] - bands[i0][5] < min_frac * (bands[-1][6] - bands[0][5]):
        i0, i1, pick = 0, len(bands) - 1, False  # no floor over min_frac of the band: colour
    seg = bands[i0:i1 + 1]
    w = np.array([b[6] - b[5] for b in seg], float)
    vm = float(np.sum(w * [b[2] for b in seg]) / w.sum())
    dof = float(nu(seg[0][5], seg[-1][6]))
    allw = np.array([b[6] - b[5] for b in bands], float)
    pooled = float(np.sum(allw * [b[2] for b in bands]) / allw.sum())
    white = all(abs(b[2] - pooled) <= pooled * (3 * b[3] + tol) for b in bands)
    psd = tuple((b[0], b[1], 2.0 * b[2] / (n * fs)) for b in bands)
    if pick and (i0 > 0 or i1 < len(bands) - 1):
        note += (f"; floor from the consistent sub-bands {seg[0][0]:.4g}-{seg[-1][1]:.4g} Hz "
                 f"(others differ: harmonics, roll-off or colour)")
    elif not white:
        note += ("; coloured: the sub-band PSDs differ beyond their scatter and no flat "
                 "floor covers half the band (see bands; rms: the band's mean PSD)")
    if vm <= 0:
        return NoiseEstimate(name, None, None, dof, band, note + "; no positive floor", psd,
                             white)
    rms = float(np.sqrt(vm / n))
    return NoiseEstimate(name, rms, method, dof, (seg[0][0], seg[-1][1]), note, psd, white)


def estimate_run_noise(signals: dict, fs: float, *, input: str, band_hz=None,
                       quiet_s=None, order: int = 2, half_width: int = 4,
                       n_bands: int = 8, tol: float = 0.05,
                       guard: float = 0.05) -> dict[str, NoiseEstimate]:
    """Noise estimates of every channel of one random-excitation run.

    Args:
        signals: {sensor name: samples (n,)} in sensor units (sign irrelevant).
        fs: sample rate (Hz).
        input: name of the excitation channel (force on m1, or base displacement).
        band_hz: declared excitation band (low, high) Hz, or None (then the whole 0-fs/2).
        quiet_s: (t0, t1) s of a noise-only segment (time 0 = first sample), or None.
        order, half_width: LPM polynomial degree and window half width (bins).
        n_bands: sub-bands for the PSD profile and the plateau rule.
        tol: relative PSD difference tolerated between sub-bands of one white floor.
        guard: relative gap kept between the band edge / fs/2 and an out-of-band region.

    Returns:
        {name: NoiseEstimate}, in the order of ``signals``: per channel the first method
        that gave a value, in the order quiet, out-of-band (input), lpm, out-of-band
        (responses); else the input's "not identifiable" estimate or the last reason.
    """
    allm = run_noise_methods(signals, fs, input=input, band_hz=band_hz, quiet_s=quiet_s,
                             order=order, half_width=half_width, n_bands=n_bands, tol=tol,
                             guard=guard)
    out = {}
    for k, ests in allm.items():
        ok = [e for e in ests.values() if e.rms is not None]
        out[k] = ok[0] if ok else list(ests.values())[0]
    return out


def run_noise_methods(signals: dict, fs: float, *, input: str, band_hz=None, quiet_s=None,
                      order: int = 2, half_width: int = 4, n_bands: int = 8,
                      tol: float = 0.05, guard: float = 0.05) -> dict[str, dict]:
    """Every applicable estimate of one run: {name: {method: NoiseEstimate}} in the order
    of preference (arguments as :func:`estimate_run_noise`)."""
    fs = as_param("fs", fs, unit="Hz")
    if input not in signals:
        raise ParameterError("input", "one of the signal names " + ", ".join(signals), input)
    if int(n_bands) != n_bands or n_bands < 2:
        raise ParameterError("n_bands", "an integer >= 2", n_bands)
    x = {k: np.asarray(v, dtype=float) for k, v in signals.items()}
    n = x[input].size
    for k, a in x.items():
        if a.shape != (n,):
            raise ParameterError(f"signals['{k}']", f"shape ({n},) like '{input}'", a.shape)
    nyq = fs / 2.0
    if quiet_s is not None:
        return {k: {"quiet": _quiet(k, a, fs, quiet_s, n_bands)} for k, a in x.items()}
    f_all = np.fft.rfftfreq(n, 1.0 / fs)
    X = {k: np.fft.rfft(a - a.mean()) for k, a in x.items()}
    out = {k: {} for k in x}
    detected = None
    if band_hz is None:
        detected = _detect_band(X[input], f_all, fs, order, half_width, guard)
    lo, hi = ((0.0, nyq) if band_hz is None and detected is None else (0.0, detected)
              if band_hz is None else (float(band_hz[0]), float(band_hz[1])))
    # the input: its spectrum above the excitation band
    lo_o, hi_o = hi * (1 + guard), nyq * (1 - guard)
    ob = _bins(n, fs, lo_o, hi_o)
    if np.count_nonzero(ob) >= max(8 * n_bands, 2 * (2 * half_width + 1)):  # = enough
        c, v, _, q, nu = _lpm(X[input][ob], None, order, half_width)
        bands = _sub_bands(f_all[ob][c], v, np.zeros_like(v), n_bands, nu)
        out[input]["out-of-band"] = _from_bands(
            input, "out-of-band", bands, n, fs, nu, (lo_o, hi_o),
            f"input above the excitation band ({hi:.4g} Hz"
            + (", not declared: detected" if detected else "") + ")", tol, pick="far")
    e_u = out[input].get("out-of-band")
    s_u2 = None if e_u is None or e_u.rms is None else e_u.rms ** 2
    # responses: LPM residual against the input in the excited band
    inb = _bins(n, fs, lo, hi)
    bounds = []
    enough = max(8 * n_bands, 2 * (2 * half_width + 1))
    for k in x:
        if k == input:
            continue
        if np.count_nonzero(inb) < enough:
            out[k]["lpm"] = NoiseEstimate(k, None, None, 0.0, (lo, hi), f"too few DFT bins "
                                          f"in the band ({np.count_nonzero(inb)} < {enough})")
            continue
        c, v, G, q, nu = _lpm(X[input][inb], X[k][inb], order, half_width)
        f, g = f_all[inb][c], np.abs(G) ** 2
        corr = np.zeros_like(v) if s_u2 is None else n * s_u2 * g
        note = "LPM residual in the excited band"
        note += (" (includes the input's noise through |G|^2: not separable)" if s_u2 is None
                 else " less the input's noise through |G|^2")
        bands = _sub_bands(f, v, corr, n_bands, nu)
        out[k]["lpm"] = _from_bands(k, "lpm", bands, n, fs, nu, (float(f[0]), float(f[-1])),
                                    note, tol, pick=True, min_frac=0.5)
        # v_k >= N |G_k|^2 s_u^2 in every bin: each sub-band bounds the input's noise
        ub = _sub_bands(f, v / np.maximum(g, 1e-300), np.zeros_like(v), n_bands, nu)
        bounds += [(b[2] * (1 + 2 * b[3]) / n, k) for b in ub]
        if np.count_nonzero(ob) >= enough:
            reg = X[input][ob] if np.any(X[input][ob]) else None  # noise-free input
            c, v, _, q, nu = (_lpm(X[k][ob], None, order, half_width) if reg is None else
                              _lpm(reg, X[k][ob], order, half_width))
            bands = _sub_bands(f_all[ob][c], v, np.zeros_like(v), n_bands, nu)
            out[k]["out-of-band"] = _from_bands(
                k, "out-of-band", bands, n, fs, nu, (lo_o, hi_o), "response above the "
                f"excitation band ({hi:.4g} Hz; LPM against the input)", tol, pick="far")
    if not out[input]:
        why = ("no band_hz declared and no band edge detected (the input's spectrum has "
               "no floor >= 10x below it): the excitation is taken to fill 0-fs/2"
               if band_hz is None and detected is None
               else "the band fills 0-fs/2" if hi_o <= lo_o else
               f"too few bins above the band ({lo_o:.4g}-{hi_o:.4g} Hz)")
        if bounds:
            b2, k = min(bounds)
            up = float(np.sqrt(b2))
            why += (f"; the input's noise is not separable from the input (upper bound "
                    f"{up:.3g} from the residual of '{k}')")
        else:
            up = None
        out[input]["none"] = NoiseEstimate(input, None, None, 0.0, None,
                                   f"not identifiable: {why}; declare noise_rms, a "
                                   f"{QUIET_KEY} segment, or leave a band above the "
                                   "excitation", upper_rms=up)
    return out


def _detect_band(U, f_all, fs, order, half_width, guard, ratio=10.0):
    """Upper edge (Hz) of an undeclared excitation band, or None: the input's LPM
    spectrum (16 sub-bands up to fs/2 (1 - guard)) has a floor grown from the top
    (:func:`_far_floor`) and is >= ``ratio`` x that floor in every sub-band below it.
    A flat excitation to fs/2 has no such edge (its "floor" would be the signal)."""
    keep = _bins(U.size * 2 - 2, fs, 0.0, fs / 2 * (1 - guard))
    if np.count_nonzero(keep) < 16 * MIN_BINS:
        return None
    c, v, _, _, nu = _lpm(U[keep], None, order, half_width)
    bands = _sub_bands(f_all[keep][c], v, np.zeros_like(v), 16, nu)
    i0, _ = _far_floor(bands)
    floor = np.mean([b[2] for b in bands[i0:]])
    if i0 == 0 or min(b[2] for b in bands[:i0]) < ratio * floor:
        return None
    return bands[i0 - 1][1]


def _quiet(name, a, fs, quiet_s, n_bands):
    t0, t1 = (float(t) for t in quiet_s)
    i0, i1 = int(np.ceil(t0 * fs)), int(np.floor(t1 * fs)) + 1
    seg = a[max(i0, 0):min(i1, a.size)]
    if not 0 <= t0 < t1 <= a.size / fs or seg.size < 16:
        raise ParameterError(QUIET_KEY, f"[t0, t1] s, 0 <= t0 < t1 <= {a.size / fs:g} s (the "
                             "record) with >= 16 samples",
                             list(quiet_s))
    k = np.arange(seg.size)
    seg = seg - np.polyval(np.polyfit(k, seg, 1), k)
    Xq = np.fft.rfft(seg)
    f = np.fft.rfftfreq(seg.size, 1.0 / fs)
    keep = (f > 0) & (f < fs / 2)
    v = np.abs(Xq[keep]) ** 2
    def nu(i0, i1):
        return 2.0 * (i1 - i0)

    bands = _sub_bands(f[keep], v, np.zeros_like(v), n_bands, nu)
    est = _from_bands(name, "quiet", bands, seg.size, fs, nu, (0.0, fs / 2),
                      f"declared quiet segment {t0:g}-{t1:g} s ({seg.size} samples)", 0.05,
                      pick=False)
    return NoiseEstimate(name, float(np.sqrt(np.mean(seg**2) * seg.size / (seg.size - 2))),
                         "quiet", float(seg.size - 2), est.band_hz, est.note, est.bands,
                         est.white)


def _agree(v1, d1, v2, d2, tol):
    """Two chi-square variance estimates agree within 3 s.e. + tol (relative)."""
    v = (d1 * v1 + d2 * v2) / (d1 + d2)
    return abs(v1 - v2) <= 3.0 * v * np.sqrt(2.0 / d1 + 2.0 / d2) + tol * v


def pool_estimates(name: str, per_run, levels, *, tol: float = 0.05) -> NoiseEstimate:
    """Pool one sensor's per-run estimates of one method: sensor noise does not depend on
    the excitation level, distortion (and LPM bias at a resonance) grows with it.

    From the lowest level up, a run joins while its variance agrees with the pool within
    3 s.e. + ``tol``; the first that does not, and every run above it, are left out and
    named in the note. If the two lowest-level runs already disagree the residual grows
    with the level everywhere: no estimate (rms None, the lowest run's value as
    ``upper_rms``). A single run is accepted with a note (no level check possible).
    """
    order = [int(i) for i in np.argsort(levels)]
    good = [(levels[i], per_run[i]) for i in order if per_run[i].rms is not None]
    ups = [e.upper_rms for e in per_run if e.upper_rms is not None]
    if not good:
        why = per_run[order[0]].note if per_run else "no usable run"
        if len(per_run) > 1:
            why += f" (lowest level; {len(per_run) - 1} more run(s) alike)"
        return NoiseEstimate(name, None, None, 0.0, None, why,
                             upper_rms=min(ups) if ups else None)
    (l0, e0), pool, left = good[0], [good[0]], []
    if len(good) >= 2 and not _agree(e0.rms**2, e0.dof, good[1][1].rms**2, good[1][1].dof,
                                     tol):
        return NoiseEstimate(name, None, None, 0.0, e0.band_hz,
                             f"{e0.method}: the estimate changes with the level already "
                             f"between the two lowest levels ({l0:.3g}: {e0.rms:.3g}, "
                             f"{good[1][0]:.3g}: {good[1][1].rms:.3g}): distortion, not "
                             "noise", e0.bands, e0.white, upper_rms=min([e0.rms, *ups]))
    for lev, e in good[1:]:
        d = sum(g.dof for _, g in pool)
        v = sum(g.dof * g.rms**2 for _, g in pool) / d
        if left or not _agree(v, d, e.rms**2, e.dof, tol):
            left.append(lev)
        else:
            pool.append((lev, e))
    d = sum(g.dof for _, g in pool)
    rms = float(np.sqrt(sum(g.dof * g.rms**2 for _, g in pool) / d))
    note = f"pooled over {len(pool)} run(s); " + e0.note
    if len(good) == 1:
        note += "; one level only: distortion cannot be told from noise by its level"
    if left:
        note += (f"; runs at levels {', '.join(f'{x:.3g}' for x in left)} left out (their "
                 "estimate differs: distortion grows with level)")
    bad = [i for i in order if per_run[i].rms is None]
    if bad:
        note += (f"; no estimate from the runs at levels "
                 f"{', '.join(f'{levels[i]:.3g}' for i in bad)} ({per_run[bad[0]].note})")
    return NoiseEstimate(name, rms, e0.method, float(d), e0.band_hz, note, e0.bands,
                         all(g.white for _, g in pool))


def noise_input(dataset):
    """The excitation channel: the force on m1 (sdof/mdof) or the base displacement
    (component); None if the data set has neither."""
    for q, at in (("force", "m1"), ("displacement", "base")):
        if dataset.rig.kind == "component" and q == "force":
            continue
        for s in dataset.sensors:
            if s.quantity == q and s.at == at:
                return s.name
    return None


def estimate_noise(dataset, **options) -> dict[str, NoiseEstimate]:
    """Every sensor's noise: declared ``noise_rms`` kept, else pooled over random runs.

    Per sensor, each method of :func:`run_noise_methods` is pooled over the runs
    (:func:`pool_estimates`); the first method, in its order of preference, whose pool
    is valid gives the value. ``options`` go to :func:`run_noise_methods`. A run may
    declare a noise-only segment ``quiet_s = [t0, t1]`` (s) in its ``[[runs]]`` table.
    Only ``excitation = "random"`` runs are used (periodic runs: the between-period
    variance, sim.measure.periodic).

    Returns:
        {sensor name: NoiseEstimate} for every sensor of the data set.
    """
    inp = noise_input(dataset)
    runs = [r for r in dataset.runs if r.excitation == "random"]
    per, levels = {s.name: {} for s in dataset.sensors}, []
    for r in runs if inp is not None else ():
        q = r.meta.get(QUIET_KEY)
        field = f'runs["{r.file}"].{QUIET_KEY}'
        want = (f"[t0, t1] in s, 0 <= t0 < t1, inside the record (0-{r.duration_s:g} s) "
                "with >= 16 samples: a noise-only segment")
        if q is not None and (not isinstance(q, list | tuple) or len(q) != 2 or not all(
                isinstance(t, int | float) and not isinstance(t, bool) for t in q)):
            raise DatasetFormatError("dataset.toml", field, want, q)
        try:
            allm = run_noise_methods(dict(r.data), r.sample_rate_hz, input=inp,
                                     band_hz=r.band_hz, quiet_s=q, **options)
        except ParameterError as err:
            if err.name != QUIET_KEY:
                raise
            raise DatasetFormatError("dataset.toml", field, want, q) from None
        for k, ests in allm.items():
            for m, e in ests.items():
                per[k].setdefault(m, {})[len(levels)] = e
        levels.append(r.rms(inp))
    out = {}
    for s in dataset.sensors:
        if s.noise_rms is not None:
            out[s.name] = NoiseEstimate(s.name, s.noise_rms, "declared", np.inf, None,
                                        "noise_rms declared in dataset.toml")
            continue
        if inp is None:
            out[s.name] = NoiseEstimate(s.name, None, None, 0.0, None, "no excitation "
                                        "channel (force at m1 / displacement at base)")
            continue
        if not runs:
            out[s.name] = NoiseEstimate(s.name, None, None, 0.0, None,
                                        "no random-excitation run")
            continue
        tried = []
        rank = {"quiet": 0, "lpm": 1, "out-of-band": 2}
        for _, byrun in sorted(per[s.name].items(), key=lambda kv: rank.get(kv[0], 3)):
            idx = sorted(byrun)
            e = pool_estimates(s.name, [byrun[i] for i in idx], [levels[i] for i in idx])
            if e.rms is not None:
                if tried:
                    e = replace(e, note=e.note + "; not used: " + "; ".join(
                        t.note for t in tried))
                break
            tried.append(e)
        else:
            ups = [t.upper_rms for t in tried if t.upper_rms is not None]
            e = NoiseEstimate(s.name, None, None, 0.0, None, "; ".join(t.note for t in tried),
                              upper_rms=min(ups) if ups else None)
        out[s.name] = e
    return out
