"""``isocal data ...``: check, show and import isolator-dataset/1 data sets.

* ``isocal data check DATASET`` -- validate and print a summary (exit 0 valid, 1 invalid).
* ``isocal data show DATASET --out DIR`` -- PNG plots: per run, time histories and Welch
  auto-spectra of every sensor; static.csv load-deflection in load order; modal.csv f_n
  and zeta against force level.
* ``isocal data import uff|mat FILES... --rig RIG.toml --out DIR ...`` -- convert.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib.paper import resolve_dataset
from sim.dataset import EXCITATIONS, read_dataset
from sim.dataset.importers import import_mat, import_uff

__all__ = ["register", "summary_lines"]

_RIG_HELP = (
    "TOML file with the rig description: a [rig] table exactly as in dataset.toml "
    "(kind, m1_kg, [rig.beam], [rig.m2], [rig.isolator]); optional top-level name and "
    "description"
)


def register(sub) -> None:
    p = sub.add_parser("data", help="check, show and import data sets",
                       description="Check, plot and import isolator-dataset/1 data sets.")
    dsub = p.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    dsub.required = True

    c = dsub.add_parser("check", help="validate a data set and print a summary",
                        description="Validate DATASET against isolator-dataset/1 and print a "
                        "summary: rig, sensors, runs (excitation, samples, seconds, r.m.s. of "
                        "every sensor), static/modal tables. Exit 0 if valid, 1 otherwise "
                        "(with a message naming the file and field).")
    c.add_argument("dataset", help="data-set directory (or its dataset.toml)")
    c.set_defaults(func=_check)

    s = dsub.add_parser("show", help="plot every run and table to PNG files",
                        description="Write PNG plots: per run the time history and the Welch "
                        "auto-spectrum (PSD) of every sensor; static.csv as load-deflection "
                        "with the load order marked; modal.csv as f_n and zeta against the "
                        "r.m.s. force level.")
    s.add_argument("dataset", help="data-set directory (or its dataset.toml)")
    s.add_argument("--out", required=True, help="output directory for the PNG files")
    s.set_defaults(func=_show)

    i = dsub.add_parser("import", help="convert UFF or MATLAB files into a data set",
                        description="Convert measurements into an isolator-dataset/1 "
                        "directory. Each input file becomes one run; the excitation options "
                        "apply to every run. Data must already be SI (N, m/s^2, m/s, m, s).")
    isub = i.add_subparsers(dest="import_format", metavar="FORMAT")
    isub.required = True
    u = isub.add_parser("uff", help="UFF data set 58 time responses (function type 1)",
                        description="Import UFF 58 time-response records (one file per run). "
                        "Channel quantity from the ordinate data type (13/9 force, 12 "
                        "acceleration, 11 velocity, 8 displacement) or its SI unit label; "
                        "direction from the sign of the response direction; sensor names "
                        "<f|a|v|d><node>. Map each response node to a rig location with "
                        "--node. Other records (FRFs, geometry) are listed, not imported.")
    u.add_argument("files", nargs="+", help=".uff/.unv files, one per run")
    u.add_argument("--node", action="append", required=True, metavar="NODE=AT",
                   help="location of a response node: AT is m1, base or beam@LOCATION_M, "
                   "e.g. --node 1=m1 --node 2=beam@0.335 (repeat)")
    u.add_argument("--axis", type=int, choices=(1, 2, 3),
                   help="UFF translation axis of the isolator (default: the only one used)")
    u.add_argument("--fs", type=float, help="sample rate in Hz (default: from the abscissa "
                   "increment; must agree with it)")
    _common_import(u)
    u.set_defaults(func=_import_uff)
    m = isub.add_parser("mat", help="MATLAB .mat files (v4-v7), one vector per sensor",
                        description="Import .mat files (one per run): one vector per sensor, "
                        "named as the sensor. The sensor map comes from --sensor or from a "
                        "char/cell variable isocal_sensors in the file holding the same "
                        "strings; the rate from --fs or a scalar variable fs; an optional "
                        "vector t is the time column. Other vectors of the same length are "
                        "kept as extra columns.")
    m.add_argument("files", nargs="+", help=".mat files, one per run")
    m.add_argument("--sensor", action="append", metavar="NAME=QUANTITY:AT[:DIR]",
                   help="a sensor: variable NAME, QUANTITY force|acceleration|velocity|"
                   "displacement, AT m1|base|beam@LOCATION_M, DIR +x (default) or -x; e.g. "
                   "--sensor f1=force:m1 --sensor a2=acceleration:beam@0.335 (repeat)")
    m.add_argument("--fs", type=float, help="sample rate in Hz (else the file's fs)")
    _common_import(m)
    m.set_defaults(func=_import_mat)


def _common_import(p) -> None:
    p.add_argument("--rig", required=True, metavar="RIG.toml", help=_RIG_HELP)
    p.add_argument("--out", required=True, metavar="DIR", help="data-set directory to write")
    p.add_argument("--name", help="data-set name (default: the rig file's name, else the "
                   "first input file's stem)")
    p.add_argument("--description", help="free-text description (provenance)")
    p.add_argument("--excitation", required=True, choices=EXCITATIONS,
                   help="excitation type of the runs")
    p.add_argument("--level-rms-n", type=float, help="nominal r.m.s. force in N (default: "
                   "computed from the force sensor at m1)")
    p.add_argument("--band-hz", type=float, nargs=2, metavar=("LOW", "HIGH"),
                   help="excitation band in Hz")
    p.add_argument("--frequency-hz", type=float, help="sine frequency in Hz (sine)")
    p.add_argument("--start-hz", type=float, help="sweep start in Hz (sweeps)")
    p.add_argument("--stop-hz", type=float, help="sweep stop in Hz (sweeps)")
    p.add_argument("--rate-hz-per-s", type=float, help="continuous sweep rate in Hz/s")
    p.add_argument("--step-hz", type=float, help="stepped sweep: step in Hz")
    p.add_argument("--dwell-s", type=float, help="stepped sweep: dwell per step in s")
    p.add_argument("--run-format", choices=("npz", "csv"), default="npz",
                   help="run file format to write (default npz, lossless binary)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing data set")


def _excitation(args) -> dict:
    keys = ("excitation", "level_rms_n", "band_hz", "frequency_hz", "start_hz", "stop_hz",
            "rate_hz_per_s", "step_hz", "dwell_s")
    return {k: getattr(args, k) for k in keys if getattr(args, k) is not None}


def _import_uff(args) -> int:
    ds = import_uff(args.files, args.rig, args.node, excitation=_excitation(args),
                    out=args.out, name=args.name, description=args.description,
                    axis=args.axis, fs=args.fs, run_format=args.run_format,
                    overwrite=args.overwrite)
    return _report_import(ds, args.out)


def _import_mat(args) -> int:
    ds = import_mat(args.files, args.rig, excitation=_excitation(args), sensors=args.sensor,
                    fs=args.fs, out=args.out, name=args.name, description=args.description,
                    run_format=args.run_format, overwrite=args.overwrite)
    return _report_import(ds, args.out)


def _report_import(ds, out) -> int:
    print(f"wrote {out}: {len(ds.sensors)} sensors, {len(ds.runs)} runs")
    for r in ds.runs:
        for k in ("uff_ignored_records", "mat_not_imported"):
            if k in r.meta:
                print(f"  {r.file}: not imported ({k}): " + ", ".join(map(str, r.meta[k])))
    return 0


# check ---------------------------------------------------------------------------------
def _g(x) -> str:
    return f"{x:.10g}"


def summary_lines(ds) -> list[str]:
    """Human-readable summary of a data set (r.m.s. values with 10 significant digits).

    User text (names, the description) is shown escaped (control characters as ``\\x1b``)
    and cut at ``sim.limits`` max_text_chars per line with a note."""
    r = ds.rig
    out = [f"data set: {ds.name}  ({ds.path})", f"format: {ds.format}"]
    if ds.description:
        out.append(f"description: {ds.description}")
    m1 = "unknown (to be inferred)" if r.m1_kg is None else f"{_g(r.m1_kg)} kg"
    out.append(f"rig: kind {r.kind}; m1 {m1}")
    if r.beam is not None:
        b = r.beam
        out.append(f"  beam: L {_g(b.length_m)} m, width {_g(b.width_m)} m, thickness "
                   f"{_g(b.thickness_m)} m, E {_g(b.youngs_modulus_pa)} Pa, rho "
                   f"{_g(b.density_kg_m3)} kg/m^3, {b.boundary}")
    if r.m2 is not None:
        i2 = r.m2.rotary_inertia
        out.append(f"  m2: {_g(r.m2.mass_kg)} kg at y = {_g(r.m2.location_m)} m; I2 "
                   + ("unknown" if i2 is None else f"{_g(i2)} kg m^2"))
    iso = r.isolator
    bits = [f"{k} {getattr(iso, k)}" for k in ("name", "location_m", "stiffness_n_per_m",
                                               "durometer_shore_a", "material")
            if getattr(iso, k) is not None]
    out.append("  isolator: " + (", ".join(bits) or "(no details)"))
    out.append(f"sensors ({len(ds.sensors)}):")
    for s in ds.sensors:
        where = s.at + ("" if s.location_m is None else f" y = {_g(s.location_m)} m")
        noise = "" if s.noise_rms is None else f", noise r.m.s. {_g(s.noise_rms)} {s.unit}"
        out.append(f"  {s.name}: {s.quantity} ({s.unit}) at {where}, {s.direction}{noise}")
    out.append(f"runs ({len(ds.runs)}):")
    for run in ds.runs:
        exc = [run.excitation]
        for k, u in (("frequency_hz", "Hz"), ("start_hz", "Hz"), ("stop_hz", "Hz"),
                     ("rate_hz_per_s", "Hz/s"), ("step_hz", "Hz"), ("dwell_s", "s")):
            if getattr(run, k) is not None:
                exc.append(f"{k} {_g(getattr(run, k))} {u}")
        if run.band_hz is not None:
            exc.append(f"band {_g(run.band_hz[0])}-{_g(run.band_hz[1])} Hz")
        if run.excitation == "multisine":
            k = run.excited_lines
            df = run.sample_rate_hz / run.samples_per_period
            exc.append(f"{run.periods} periods of {run.samples_per_period} samples "
                       f"({run.transient_periods or 0} transient), {len(k)} excited lines "
                       f"{_g(k[0] * df)}-{_g(k[-1] * df)} Hz")
        lvl = run.level_rms_n
        exc.append("level unknown" if lvl is None else
                   f"level {_g(lvl)} N r.m.s. ({run.level_source})")
        f = run.force_sensor
        if run.level_source == "declared" and f is not None:
            measured = run.rms(f.name)
            exc.append(f"measured {f.name} r.m.s. {_g(measured)} N "
                       f"({100 * (measured / lvl - 1):+.1f} % from declared)")
        out.append(f"  {run.file}: " + ", ".join(exc))
        out.append(f"    {run.n_samples} samples at {_g(run.sample_rate_hz)} Hz = "
                   f"{_g(run.duration_s)} s" + ("; t column present" if run.t_column is not
                                                None else ""))
        for s in ds.sensors:
            out.append(f"    rms {s.name} = {_g(run.rms(s.name))} {s.unit}")
        for k in run.extra:
            out.append(f"    rms {k} = {_g(run.rms(k))} (undeclared column)")
    if ds.static is not None:
        st = ds.static
        out.append(f"static.csv: {st.n_points} points, displacement "
                   f"{_g(st.displacement_m.min())}..{_g(st.displacement_m.max())} m, force "
                   f"{_g(st.force_n.min())}..{_g(st.force_n.max())} N")
    if ds.modal is not None:
        mt = ds.modal
        lv = mt.level_rms_n[~np.isnan(mt.level_rms_n)]
        out.append(f"modal.csv: {mt.n_rows} rows, modes {', '.join(map(str, mt.modes))}, "
                   f"{np.unique(lv).size} levels"
                   + (", level-independent rows present" if lv.size < mt.n_rows else ""))
    return [_safe_line(ln) for ln in out]


def _safe_line(line: str) -> str:
    from sim.errors import quote_user_text
    from sim.limits import FLAGS, current_limits

    lim = current_limits().max_text_chars
    text = quote_user_text(line, lim)
    if len(line) > lim:
        text += f" [cut; isocal {FLAGS['max_text_chars']} N shows more]"
    return text


def _check(args) -> int:
    ds = read_dataset(resolve_dataset(args.dataset))
    print("\n".join(summary_lines(ds)))
    print("valid: isolator-dataset/1")
    return 0


# show ----------------------------------------------------------------------------------
def _show(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    ds = read_dataset(resolve_dataset(args.dataset))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = [plot_run(ds, run, out) for run in ds.runs]
    if ds.static is not None:
        written.append(plot_static(ds, out))
    if ds.modal is not None:
        written.append(plot_modal(ds, out))
    for p in written:
        print(f"wrote {p}")
    return 0



_QUANTITY_LABEL = {"force": "force", "acceleration": "accel.", "velocity": "velocity",
                   "displacement": "displ."}


def _png_name(file: str) -> str:
    return file.replace("/", "__").replace("\\", "__").rsplit(".", 1)[0] + ".png"


def _welch(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided auto-spectral density (unit^2/Hz), Hann segments of ~1 s, 50 % overlap."""
    from scipy.signal import welch

    nper = int(min(x.size, max(256, 2 ** round(np.log2(fs)))))
    return welch(x, fs=fs, window="hann", nperseg=nper, detrend="constant")


def plot_run(ds, run, out: Path) -> Path:
    """PNG of one run: per sensor, the time history (left) and Welch auto-spectrum (right)."""
    import matplotlib.pyplot as plt

    cols = [(s.name, s.unit, f"{s.name}: {_QUANTITY_LABEL[s.quantity]} at {s.at}")
            for s in ds.sensors] + [(k, "?", f"{k} (undeclared)") for k in run.extra]
    n = len(cols)
    fig, axes = plt.subplots(n, 2, figsize=(11, 2.2 * n + 0.8), squeeze=False)
    t = run.t
    for (name, unit, title), (ax_t, ax_f) in zip(cols, axes, strict=True):
        x = run.data[name] if name in run.data else run.extra[name]
        ax_t.plot(t, x, lw=0.5)
        ax_t.set_ylabel(f"{name} ({unit})")
        ax_t.set_title(title, fontsize=9, loc="left")
        f, pxx = _welch(x, run.sample_rate_hz)
        if np.any(pxx[1:] > 0):
            ax_f.semilogy(f[1:], pxx[1:], lw=0.7)
        else:
            ax_f.plot(f, pxx, lw=0.7)
        ax_f.set_ylabel(f"PSD ({unit}$^2$/Hz)")
        if run.band_hz is not None:
            for v in run.band_hz:
                ax_f.axvline(v, color="0.6", ls=":", lw=0.8)
    axes[-1, 0].set_xlabel("time t (s)")
    axes[-1, 1].set_xlabel("frequency (Hz)")
    lvl = run.level_rms_n
    fig.suptitle(f"{ds.name}: {run.file} ({run.excitation}, {_g(run.sample_rate_hz)} Hz"
                 + ("" if lvl is None else f", {lvl:.4g} N r.m.s.") + ")", fontsize=10)
    fig.tight_layout()
    p = out / _png_name(run.file)
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p


def plot_static(ds, out: Path) -> Path:
    """PNG of static.csv: force against displacement, points joined and numbered in load
    order with arrows (the load history shows the hysteresis, paper Fig. 3-5(b))."""
    import matplotlib.pyplot as plt

    st = ds.static
    x_mm, f = st.displacement_m * 1e3, st.force_n
    fig, ax = plt.subplots(figsize=(6.5, 5))
    ax.plot(x_mm, f, "o-", ms=4, lw=0.8)
    for i in range(st.n_points - 1):
        ax.annotate("", xy=(x_mm[i + 1], f[i + 1]), xytext=(x_mm[i], f[i]),
                    arrowprops={"arrowstyle": "->", "color": "C1", "lw": 0.8})
    for i in range(st.n_points):
        ax.annotate(str(i + 1), (x_mm[i], f[i]), textcoords="offset points", xytext=(4, 4),
                    fontsize=7, color="0.3")
    ax.axhline(0, color="0.7", lw=0.5)
    ax.axvline(0, color="0.7", lw=0.5)
    ax.set_xlabel("static displacement x_s (mm)")
    ax.set_ylabel("static force f_s (N), tension positive")
    ax.set_title(f"{ds.name}: static.csv (numbers: load order)", fontsize=10)
    fig.tight_layout()
    p = out / "static.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p


def plot_modal(ds, out: Path) -> Path:
    """PNG of modal.csv: f_n and zeta of each mode against the r.m.s. force level (error
    bars: the sd columns); level-independent rows as dashed horizontal lines."""
    import matplotlib.pyplot as plt

    mt = ds.modal
    fig, (ax_f, ax_z) = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, mode in enumerate(mt.modes):
        sel = mt.mode == mode
        lv = mt.level_rms_n[sel]
        has = ~np.isnan(lv)
        for ax, val, sd, scale in ((ax_f, mt.frequency_hz, mt.frequency_sd_hz, 1.0),
                                   (ax_z, mt.damping_ratio, mt.damping_ratio_sd, 100.0)):
            v = val[sel] * scale
            e = None if sd is None else sd[sel] * scale
            ok = has & ~np.isnan(v)
            if ok.any():
                order = np.argsort(lv[ok])
                ax.errorbar(lv[ok][order] * 1e3, v[ok][order],
                            yerr=None if e is None else np.nan_to_num(e[ok][order]),
                            fmt="o-", color=f"C{k}", capsize=2, label=f"mode {mode}")
            for y in v[~has & ~np.isnan(v)]:
                ax.axhline(y, color=f"C{k}", ls="--", lw=0.8,
                           label=f"mode {mode} (level-independent)")
    for ax, lab in ((ax_f, "effective natural frequency f_n (Hz)"),
                    (ax_z, "effective damping ratio zeta (%)")):
        ax.set_xlabel("r.m.s. force level (mN)")
        ax.set_ylabel(lab)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        pos = mt.level_rms_n[~np.isnan(mt.level_rms_n)]
        if pos.size and pos.max() / pos.min() > 20:
            ax.set_xscale("log")
    fig.suptitle(f"{ds.name}: modal.csv", fontsize=10)
    fig.tight_layout()
    p = out / "modal.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p
