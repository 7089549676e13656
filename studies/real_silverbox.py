"""Import the Silverbox (a real electronic Duffing oscillator) as an isolator data set.

The Silverbox is an analogue circuit that behaves like m y'' + d y' + a y + b y^3 = u: the
input voltage u plays the force, the output voltage y the displacement. Its multi-level
multisine records (J.P. Noel; README of the data folder) become an s.d.o.f. data set:

* ``kind = "sdof"``, ``m1_kg`` omitted (the mass is unknown); sensor ``f1`` = u (quantity
  force), ``x1`` = y (quantity displacement, at m1). **The values are volts as given**: V
  standing for N and for m. No scaling; the description and each sensor's ``unit_as_given =
  "V"`` say so.
* one ``multisine`` run per level with the file's ``periods``, ``samples_per_period``,
  excited bins (``excited_lines``) and ``transient_periods`` (kept in the record).
* DC offsets (about 16 mV on both channels) are kept: an offset is a measurement fact. It
  sits in the DFT's DC line only, which no multisine line uses; each run records the means
  of both channels as ``dc_offset_v_f1`` / ``dc_offset_v_x1``.

``--excerpt DIR`` writes the small bundled excerpt instead (calib/data/real/silverbox-excerpt):
transients dropped, the first ``--excerpt-periods`` steady periods, decimated by 4 by an
exact periodic method (the record's DFT truncated below the new Nyquist frequency, 305 Hz,
above every excited line, 300.1 Hz); this also removes the noise and distortion above 305 Hz.

Run: ``python studies/real_silverbox.py --data /path/to/silverbox --out DIR [--run]``.
``--run`` then runs ``isocal diagnose DIR --model paper`` with defaults (stub: the command is
printed and run as is). Cite Wigren & Schoukens (ECC 2013) and Noel & Schoukens (IJC 2018).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

from sim.dataset import Dataset, Rig, Run, Sensor, write_dataset

__all__ = ["load_npz", "build_dataset", "periodic_decimate", "main"]

FILE = "silverbox_noel_multilevel.npz"
CITATION = ("T. Wigren and J. Schoukens, Three free data sets for development and benchmarking "
            "in nonlinear system identification, ECC 2013, pp. 2933-2938; J.P. Noel and J. "
            "Schoukens, Grey-box state-space identification of nonlinear mechanical "
            "vibrations, Int. J. Control 91(5), 1118-1139, 2018")


def load_npz(data_dir) -> dict:
    """The multi-level file's arrays as plain Python / float64 numpy values."""
    p = Path(data_dir) / FILE
    if not p.is_file():
        sys.exit(f"real_silverbox: {p} not found (pass --data, the folder holding {FILE})")
    with np.load(p, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    return {"fs": float(d["fs"]), "levels_mV": [int(v) for v in d["level_mVrms"]],
            "u": np.asarray(d["u"], dtype=float), "y": np.asarray(d["y"], dtype=float),
            "periods": int(d["periods"]), "N": int(d["samples_per_period"]),
            "lines": [int(k) for k in d["excited_bins"]],
            "transient": int(d["transient_periods"])}


def periodic_decimate(x: np.ndarray, factor: int) -> np.ndarray:
    """Exact decimation of a record of whole periods: keep its DFT below the new Nyquist
    line (that line itself zeroed), inverse DFT on n / factor points. A periodic signal
    band-limited below fs / (2 factor) is reproduced exactly at the kept samples."""
    n = x.size
    if n % (2 * factor):
        raise ValueError(f"record length {n} not a multiple of 2 x factor {factor}")
    m = n // factor
    X = np.fft.rfft(x)[: m // 2 + 1].copy()
    X[-1] = 0.0
    return np.fft.irfft(X, m) / factor


def build_dataset(d: dict, *, excerpt_periods: int | None = None, factor: int = 1) -> Dataset:
    """The data set (module doc); ``excerpt_periods``: keep only that many steady periods
    (transients dropped), decimated by ``factor``."""
    N, P, tr, fs = d["N"], d["periods"], d["transient"], d["fs"]
    runs = []
    for i, lev in enumerate(d["levels_mV"]):
        u, y = d["u"][i], d["y"][i]
        kw = dict(periods=P, samples_per_period=N, transient_periods=tr)
        if excerpt_periods is not None:
            sl = slice(tr * N, (tr + excerpt_periods) * N)
            u, y = periodic_decimate(u[sl], factor), periodic_decimate(y[sl], factor)
            kw = dict(periods=excerpt_periods, samples_per_period=N // factor)
        if max(d["lines"]) >= kw["samples_per_period"] / 2:
            raise ValueError(f"decimation by {factor} cuts excited lines")
        meta = {"level_mvrms_nominal": lev, "dc_offset_v_f1": float(np.mean(u)),
                "dc_offset_v_x1": float(np.mean(y))}
        runs.append(Run(f"multisine_{lev:03d}mV.npz", "multisine", fs / factor,
                        {"f1": u, "x1": y}, excited_lines=tuple(d["lines"]), meta=meta, **kw))
    sensors = (Sensor("f1", "force", "m1", meta={"unit_as_given": "V",
                                                 "signal": "input voltage u"}),
               Sensor("x1", "displacement", "m1", meta={"unit_as_given": "V",
                                                        "signal": "output voltage y"}))
    what = ("Excerpt: transient periods dropped, " f"{excerpt_periods} steady periods per "
            f"level, decimated by {factor} (exact periodic DFT truncation below "
            f"{fs / factor / 2:.2f} Hz). " if excerpt_periods else "")
    desc = ("Silverbox, a real electronic Duffing oscillator (VUB), five multisine levels "
            "(J.P. Noel's multi-level records). " + what + "UNITS: volts as measured, V "
            "standing for N (f1 = input voltage u) and for m (x1 = output voltage y); no "
            "scaling; the mass is unknown (m1 omitted). DC offsets (about 16 mV) are kept in "
            "the records (dc_offset_v_* per run). Cite: " + CITATION + ".")
    return Dataset("silverbox-multilevel" + ("-excerpt" if excerpt_periods else ""),
                   Rig("sdof"), sensors, tuple(runs), description=desc)


def _write_readme(root: Path, ds: Dataset) -> None:
    r0 = ds.runs[0]
    (root / "README.md").write_text(
        "# Silverbox excerpt (bundled for tests)\n\n"
        "Real measurements of the Silverbox, an electronic Duffing oscillator (analogue "
        "circuit, Vrije Universiteit Brussel): five random-phase multisine levels "
        "(5, 20, 50, 100, 150 mV r.m.s.), J.P. Noel's multi-level records "
        "(`SNJP_*m_full_FNSI_*.mat`, as mirrored in pawsen/pyvib_old "
        "`examples/pnlss/data/`).\n\n"
        f"Excerpt made by `studies/real_silverbox.py --excerpt`: the 5 transient periods "
        f"dropped, {r0.periods} steady periods per level, decimated from 2441.40625 Hz to "
        f"{r0.sample_rate_hz} Hz by exact periodic DFT truncation (every excited line, "
        "0.30-300.1 Hz, kept; noise and distortion above the new Nyquist frequency "
        "removed). Units: **volts as given**, f1 = input voltage u standing for a force "
        "(N), x1 = output voltage y standing for a displacement (m); the mass is unknown. "
        "DC offsets (about 16 mV) are kept.\n\n"
        "No formal data licence is stated; the benchmark is given out freely for research "
        "with the request to cite:\n\n"
        "- T. Wigren and J. Schoukens, \"Three free data sets for development and "
        "benchmarking in nonlinear system identification\", European Control Conference "
        "(ECC), Zurich, 2013, pp. 2933-2938.\n"
        "- J.P. Noel and J. Schoukens, \"Grey-box state-space identification of nonlinear "
        "mechanical vibrations\", International Journal of Control 91(5), 1118-1139, 2018.\n",
        encoding="utf-8")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help=f"folder holding {FILE}")
    ap.add_argument("--out", default="out/silverbox", help="data-set folder to write")
    ap.add_argument("--excerpt", action="store_true", help="write the small test excerpt")
    ap.add_argument("--excerpt-periods", type=int, default=4)
    ap.add_argument("--factor", type=int, default=4, help="excerpt decimation factor")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--run", action="store_true", help="then run isocal diagnose on it")
    a = ap.parse_args(argv)
    d = load_npz(a.data)
    if a.excerpt:
        ds = build_dataset(d, excerpt_periods=a.excerpt_periods, factor=a.factor)
    else:
        ds = build_dataset(d)
    root = write_dataset(ds, a.out, overwrite=a.overwrite)
    if a.excerpt:
        _write_readme(root, ds)
    print(f"wrote {root} ({len(ds.runs)} multisine runs)")
    if a.run:  # stub: the loop with defaults, as a user types it
        cmd = ["isocal", "diagnose", str(root), "--model", "paper", "--out",
               str(Path(a.out).with_name(Path(a.out).name + "-diagnosis"))]
        print("running:", " ".join(cmd))
        return subprocess.call(cmd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
