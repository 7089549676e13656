"""``isocal modal DATASET``: effective modal parameters of every run (paper §4-5, Tables 2-3).

Per run, from the force on m1 to every response sensor:

* **random** runs and continuous sweeps (``rate_hz_per_s``): the paper's chain and H1.
  When the sample rate allows it, the signals are low-passed by the eighth-order
  Chebyshev I filter (zero-phase; cut-off max(100 Hz, band top)) and decimated by the
  largest power of two q leaving fs / q >= 2.56 x cut-off -- 2048 Hz -> 256 Hz as in
  the paper; data sampled below 512 Hz are used as they are. H1 uses Hann-windowed
  segments at 50 % overlap, 2^round(log2(n / 24)) samples long (the paper's 24 blocks ->
  47 averages); then a resolution check: if the window's noise bandwidth 1.5 fs / nperseg
  exceeds 1/6 of the narrowest fitted half-power bandwidth 2 zeta f_n (leakage would
  bias |H| at resonance by more than ~1 % and inflate zeta), the segment is lengthened
  (keeping >= 15 averages) and the fit repeated. ``--nperseg`` fixes it instead.
* **stepped sweeps** (``step_hz`` + ``dwell_s``): the steady-state ratio at each step
  (second half of each dwell: the dwell must be long enough for the step transient to
  decay, ~4 / (zeta 2 pi f_n) per half, or a weak "ghost" mode one step away appears).
  Each sweep-up run is compared with the sweep-down run of the nearest level
  (``sweep_comparisons``: max relative |H| difference, peak ratio and peak shift).
* **sine** runs: no FRF; the harmonic content of each response over the second half of
  the record (orders 1..5 below Nyquist, relative to the fundamental) is reported.

Sensors at "base" are not responses to the force on m1 and are left out.

Velocity and displacement responses are converted to accelerance ((i w) and (i w)^2), so
all FRFs of a run are fitted together (:func:`sim.measure.fit_modes`: LSCF +
stabilisation + LSFD, weighted by 1 / std|H1|), with standard errors of f_n and zeta
(random error only: not leakage, not non-linearity). Mode shapes are mass-normalised
(1/sqrt(kg)) when a response sensor sits at m1 (the driving point), otherwise scaled to 1
at their largest component.
"""

from __future__ import annotations

import json
import math

import numpy as np

__all__ = ["register", "modal_report"]

_RESPONSE_ORDER = {"acceleration": 0, "velocity": 1, "displacement": 2}


def register(sub) -> None:
    p = sub.add_parser(
        "modal", help="effective natural frequencies, damping ratios and mode shapes per run",
        description="Estimate FRFs from the force on m1 to every response sensor of each "
        "run (random: anti-alias + decimation chain and H1; stepped sweep: steady-state "
        "ratio per step) and curve-fit them (LSCF poles with a stabilisation diagram, LSFD "
        "mode shapes): f_n, zeta and mode shapes per run, as in the paper's Tables 2-3.")
    p.add_argument("dataset", help="data-set directory (or its dataset.toml)")
    p.add_argument("--json", action="store_true", help="print a JSON document instead")
    p.add_argument("--band", nargs=2, type=float, metavar=("LO", "HI"),
                   help="fit band in Hz (default 5 Hz to min(100 Hz, 0.4 x analysis rate))")
    p.add_argument("--n-modes", type=int, default=None,
                   help="number of modes to keep (default: every mode stable in the "
                   "stabilisation diagram)")
    p.add_argument("--max-order", type=int, default=32, help="highest LSCF model order")
    p.add_argument("--nperseg", type=int, default=None,
                   help="H1 segment length in samples after decimation")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from calib.paper import resolve_dataset
    from sim.dataset import read_dataset

    ds = read_dataset(resolve_dataset(args.dataset))
    report = modal_report(ds, band_hz=args.band, n_modes=args.n_modes,
                          max_order=args.max_order, nperseg=args.nperseg)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print("\n".join(_text(report)))
    return 0


def _decimation(fs: float, cutoff_hz: float) -> int:
    """Largest power of two q with fs / q >= 2.56 cutoff (2048 Hz, 100 Hz -> 8); 1: none."""
    q = 1
    while fs / (2 * q) >= 2.56 * cutoff_hz:
        q *= 2
    return q


def _default_band(fs_eff: float, band_hz) -> tuple[float, float]:
    if band_hz is not None:
        return float(band_hz[0]), float(band_hz[1])
    return 5.0, min(100.0, 0.4 * fs_eff)


def _channels(ds, run):
    from sim.errors import DatasetFormatError

    force = run.force_sensor
    if force is None or force.name not in run.data:
        raise DatasetFormatError("dataset.toml", "sensors", "a sensor with quantity "
                                 "'force' at 'm1' (the drive) for a modal analysis")
    resp = [s for s in ds.sensors if s.quantity in _RESPONSE_ORDER and s.at != "base"
            and s.name in run.data]
    if not resp:
        raise DatasetFormatError("dataset.toml", "sensors", "at least one acceleration, "
                                 "velocity or displacement sensor at m1 or on the beam for "
                                 "a modal analysis")
    return force, resp


def _analyse(run, force, resp, band_hz, n_modes, max_order, nperseg):
    """FRFs (accelerance, (n_out, n_f)) of one run, the fit and how they were obtained."""
    from sim.excitation import step_schedule
    from sim.measure import fit_modes, frf_estimate, process_paper_chain, stepped_sine_frf

    fs = run.sample_rate_hz
    x = np.asarray(run.plus_x(force.name), dtype=float)
    y = np.stack([np.asarray(run.plus_x(s.name), dtype=float) for s in resp])
    drive = next((i for i, sen in enumerate(resp) if sen.at == "m1"), None)

    def fit(f, H, weights):
        f, H, weights = _to_accelerance(f, H, weights, resp)
        return fit_modes(f, H, band_hz=_default_band(fs, band_hz), n_modes=n_modes,
                         max_order=max_order, quantity="accelerance", weights=weights,
                         drive_index=drive), (f, H)

    if run.excitation in ("sweep-up", "sweep-down") and run.step_hz is not None:
        direction = "up" if run.excitation == "sweep-up" else "down"
        sched = step_schedule(run.start_hz, run.stop_hz, run.step_hz, run.dwell_s, fs,
                              direction)
        f, H = stepped_sine_frf(x, y, sched, fs)
        order = np.argsort(f)
        result, frf = fit(f[order], H[:, order], None)
        info = {"method": "stepped-sine", "analysis_rate_hz": fs}
    else:
        cutoff = max(100.0, _default_band(fs, band_hz)[1])
        q = _decimation(fs, cutoff)
        if q > 1:
            (x, y), fs = _chain(x, y, fs, cutoff, q, process_paper_chain)
        n = x.size
        seg = min(nperseg or int(2 ** round(math.log2(max(n / 24, 64)))), n)
        while True:
            est = frf_estimate(x, y, fs, nperseg=seg)
            with np.errstate(divide="ignore", invalid="ignore"):
                w = 1.0 / np.maximum(est.h1_std, 1e-3 * np.abs(est.h1))
            result, frf = fit(est.f_hz, est.h1, w)
            if nperseg is not None or result.n_modes == 0:
                break
            # resolution check: Hann noise bandwidth 1.5 fs/seg <= (2 zeta f_n)_min / 6
            b_min = float(np.min(2 * result.damping_ratios * result.frequencies_hz))
            need = int(2 ** math.ceil(math.log2(9 * fs / max(b_min, 1e-9))))
            need = min(need, 2 ** int(math.log2(max(n // 8, 8))))
            if need <= seg:
                break
            seg = need
        info = {"method": "H1", "analysis_rate_hz": fs, "decimation": q, "nperseg": seg,
                "n_averages": est.n_averages}
    info["band_hz"] = list(result.band_hz)
    return result, info, frf


def _to_accelerance(f, H, weights, resp):
    """Velocity (x i w) and displacement (x (i w)^2) FRFs to accelerance; the std of |H|
    scales by |w|^d, so the weights by 1 / |w|^d."""
    H = np.array(H, dtype=complex)
    weights = None if weights is None else np.array(weights, dtype=float)
    s = 2j * np.pi * np.asarray(f)
    for i, sen in enumerate(resp):
        d = _RESPONSE_ORDER[sen.quantity]
        if d:
            H[i] *= s**d
            if weights is not None:
                with np.errstate(divide="ignore", invalid="ignore"):
                    weights[i] /= np.abs(s) ** d
    return f, H, weights


def _chain(x, y, fs, cutoff, q, chain):
    out, fs_dec = chain(np.vstack([x[None, :], y]), fs, cutoff_hz=cutoff, factor=q)
    return (out[0], out[1:]), fs_dec


def _harmonics(run, resp):
    from sim.measure import harmonics

    fs, f0 = run.sample_rate_hz, run.frequency_hz
    n = max(1, min(5, int(math.ceil(fs / (2 * f0))) - 1))
    half = run.n_samples // 2  # steady second half of the record
    out = {}
    for sen in resp:
        h = harmonics(np.asarray(run.plus_x(sen.name))[half:], fs, f0, n=n)
        out[sen.name] = [float(v) for v in h.relative]
    return out


def modal_report(ds, band_hz=None, n_modes=None, max_order: int = 32,
                 nperseg: int | None = None) -> dict:
    """The ``--json`` document: ``{"dataset", "runs": [{file, excitation, level_rms_n,
    method, band_hz, modes: [{frequency_hz, damping_ratio, frequency_sd_hz,
    damping_ratio_sd, shape: {sensor: [re, im]}}],
    ...}], "sweep_comparisons": [{up, down, sensors: {sensor: {max_relative_difference,
    peak_ratio, peak_shift_hz}}}]}``; sine runs carry ``harmonics`` ({sensor: relative
    amplitudes}) and no modes.
    """
    runs, sweeps = [], []
    for run in ds.runs:
        force, resp = _channels(ds, run)
        level = run.level_rms_n
        entry = {"file": run.file, "excitation": run.excitation,
                 "level_rms_n": None if level is None else float(level)}
        if run.excitation == "sine":
            entry.update(method="harmonics", modes=[], harmonics=_harmonics(run, resp))
            runs.append(entry)
            continue
        fit, info, frf = _analyse(run, force, resp, band_hz, n_modes, max_order, nperseg)
        if run.excitation.startswith("sweep"):
            sweeps.append((run, resp, frf))
        shapes = fit.mode_shapes
        entry.update(info)
        entry["shape_normalisation"] = "mass" if fit.drive_index is not None else "unit"
        entry["normalised_residual"] = float(fit.normalised_residual)
        entry["modes"] = [
            {"frequency_hz": float(fit.frequencies_hz[r]),
             "damping_ratio": float(fit.damping_ratios[r]),
             "frequency_sd_hz": _num(fit.frequency_sd_hz[r]),
             "damping_ratio_sd": _num(fit.damping_ratio_sd[r]),
             "shape": {sen.name: [float(shapes[i, r].real), float(shapes[i, r].imag)]
                       for i, sen in enumerate(resp)}}
            for r in range(fit.n_modes)]
        runs.append(entry)
    return {"dataset": ds.name, "runs": runs, "sweep_comparisons": _compare_sweeps(sweeps)}


def _num(v) -> float | None:
    return float(v) if np.isfinite(v) else None


def _compare_sweeps(sweeps) -> list[dict]:
    """Pair each sweep-up run with the sweep-down run of the nearest r.m.s. level (within
    10 %) and report their discrepancy per sensor (paper §4-5, Fig. 12)."""
    from sim.measure import sweep_difference

    ups = [s for s in sweeps if s[0].excitation == "sweep-up"]
    downs = [s for s in sweeps if s[0].excitation == "sweep-down"]
    out = []
    for run_u, resp, frf_u in ups:
        lu = run_u.level_rms_n
        cands = [d for d in downs if d[0].level_rms_n and lu
                 and abs(d[0].level_rms_n / lu - 1) <= 0.1]
        if not cands:
            continue
        run_d, resp_d, frf_d = min(cands, key=lambda d: abs(d[0].level_rms_n - lu))
        names = [s.name for s in resp]
        if names != [s.name for s in resp_d]:
            continue
        d = sweep_difference(frf_u, frf_d)
        out.append({"up": run_u.file, "down": run_d.file, "sensors": {
            n: {"max_relative_difference": float(d.max_relative_difference[i]),
                "peak_ratio": float(d.peak_ratio[i]),
                "peak_shift_hz": float(d.peak_shift_hz[i])}
            for i, n in enumerate(names)}})
    return out


def _text(report: dict) -> list[str]:
    lines = [f"data set {report['dataset']}"]
    if not report["runs"]:
        lines.append("  no time-series runs (nothing to curve-fit; tabulated modal estimates "
                     "are shown by 'isocal data check')")
    for r in report["runs"]:
        lvl = "?" if r["level_rms_n"] is None else f"{r['level_rms_n']:.4g} N rms"
        lines.append("")
        lines.append(f"{r['file']}  {r['excitation']}  {lvl}  ({r['method']})")
        if r["method"] == "harmonics":
            for name, rel in r["harmonics"].items():
                lines.append(f"  {name}: harmonics/fundamental " +
                             "  ".join(f"{v:.2e}" for v in rel[1:]))
            continue
        lines.append(f"  band {r['band_hz'][0]:g}-{r['band_hz'][1]:g} Hz, normalised "
                     f"residual {r['normalised_residual']:.3g}, shapes "
                     f"{r['shape_normalisation']}-normalised")
        if not r["modes"]:
            lines.append("  no stable mode found")
        for k, m in enumerate(r["modes"], 1):
            shape = "  ".join(f"{n}={complex(*v):.4g}" for n, v in m["shape"].items())
            sd = ""
            if m["frequency_sd_hz"] is not None:
                sd = (f"  (s.e. {m['frequency_sd_hz']:.2g} Hz, "
                      f"{100 * m['damping_ratio_sd']:.2g} %)")
            lines.append(f"  mode {k}: f_n = {m['frequency_hz']:.3f} Hz, zeta = "
                         f"{100 * m['damping_ratio']:.2f} %{sd}   {shape}")
    for c in report["sweep_comparisons"]:
        lines.append("")
        lines.append(f"sweep up {c['up']} vs down {c['down']}:")
        for name, v in c["sensors"].items():
            lines.append(f"  {name}: max |dH|/|H| = {100 * v['max_relative_difference']:.1f} %,"
                         f" peak ratio down/up - 1 = {100 * v['peak_ratio']:+.1f} %, peak "
                         f"shift = {v['peak_shift_hz']:+.2f} Hz")
    return lines
