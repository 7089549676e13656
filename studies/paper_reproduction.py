"""Reproduce the quasi-linear study of Richards & Singh §6 (Figure 13) from the bundled data.

Procedure (paper §6):

1. k_d of each isolator at each s.d.o.f. level: k_d = m_d (2 pi f_n)^2 from Table 2's f_n and
   the dynamic mass m_d of the bundled sets (computed, not the printed column).
2. The continuous quasi-linear model (Eq. 1-2 with 5-6, ``sim.beam.continuous``) with the
   nominal aluminium beam over-predicts the measured peaks: the paper attributes this to
   compliance of the clamps. ONE beam parameter is calibrated by least squares (Hz
   residuals) on Table 3's lowest-level f1, f2 of all three isolators (6 data):

   * ``k_r`` -- a rotational spring k_r0 = k_rL = k_r (N m/rad) at both clamps (default);
   * ``E``   -- an effective Young's modulus (Pa), for comparison.

   Both are fitted and reported. k_r is the one used: it models the cause the paper names
   (clamp compliance), keeps the beam's material and mass as they are, and reaches the same
   misfit; the E fit needs a modulus ~20 % below any aluminium alloy (68-72 GPa), i.e. it
   is a clamp correction in disguise, and unlike k_r it also lowers the beam's higher
   modes everywhere.
3. With that beam, Delta f1 and Delta f2 are predicted at the five s.d.o.f. levels from
   Table 2's k_d (plotted against the s.d.o.f. levels, as the paper does) and compared with
   Table 3's measured changes at the four m.d.o.f. levels (the first four s.d.o.f. levels
   are within 10 % of them; compared level by level, by index).

Sensitivity: the worst lowest-level misfit is Isolator 2's f2 (under-predicted by ~0.9 Hz
with either parameter). It depends on the dynamic mass: with m_d = 1.330 kg (implied by
Table 2's k_d and c columns, docs/paper-data.md) all six peaks match within 0.92 Hz; with the
caption's rounded 1.3 kg (k_d recomputed consistently) the worst misfit is 1.04 Hz.

m2's rotary inertia I2 is unknown (docs/paper-data.md) and set to 0: peaks 1-2 are modes
symmetric about the centre (zero slope at a = L/2), where I2 does no work, so they do not
depend on it; the antisymmetric f3 (63 Hz measured) does and is not used.

Run: ``python studies/paper_reproduction.py [--out DIR] [--param k_r|E]``; prints the table
of predicted vs measured values (all computed) and saves ``figure13.png`` in DIR
(default ``out/paper_reproduction``).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from calib.paper import load_bundled, published_table
from sim.beam.continuous import natural_frequencies
from sim.dataset import rig_from_dataset
from sim.sdof import effective_stiffness

__all__ = ["Reproduction", "run", "calibrate", "main"]

ISOLATORS = (1, 2, 3)
PARAMETERS = ("k_r", "E")
#: search ranges of the calibrated parameter (log-uniform bracket)
_BOUNDS = {"k_r": (1e2, 1e8), "E": (20e9, 120e9)}


@dataclass
class Reproduction:
    """Everything the study computes (SI, Hz). Isolator index i -> row i - 1.

    Attributes:
        param, value: the calibrated parameter ("k_r" N m/rad or "E" Pa) and its value.
        fits: {param: (value, rms misfit Hz, max |misfit| Hz)} for every candidate.
        fixity: k_r L / EI of the nominal beam (dimensionless clamp fixity), k_r fits only.
        nominal_misfit_hz: (3, 2) predicted - measured lowest-level f1, f2 with the nominal
            beam (rigid clamps, E = 70 GPa).
        misfit_hz: (3, 2) the same with the calibrated beam.
        sdof_level_n: (3, 5) s.d.o.f. levels (N); k_d: (3, 5) computed k_d (N/m).
        f_pred_hz, df_pred_hz: (3, 5, 2) predicted f1, f2 and their changes.
        mdof_level_n: (3, 4) measured m.d.o.f. levels (N, NaN unreadable).
        f_meas_hz, df_meas_hz: (3, 4, 2) measured f1, f2 and their changes (NaN missing).
    """

    param: str
    value: float
    fits: dict = field(default_factory=dict)
    nominal_misfit_hz: np.ndarray | None = None
    misfit_hz: np.ndarray | None = None
    sdof_level_n: np.ndarray | None = None
    k_d: np.ndarray | None = None
    f_pred_hz: np.ndarray | None = None
    df_pred_hz: np.ndarray | None = None
    mdof_level_n: np.ndarray | None = None
    f_meas_hz: np.ndarray | None = None
    df_meas_hz: np.ndarray | None = None
    fixity: float | None = None

    @property
    def max_misfit_hz(self) -> float:
        return float(np.max(np.abs(self.misfit_hz)))


def _data():
    sd = [published_table(f"sdof-isolator-{i}", "table2") for i in ISOLATORS]
    md = [published_table(f"mdof-isolator-{i}", "table3") for i in ISOLATORS]
    ds = load_bundled("mdof-isolator-1")
    m_d = load_bundled("sdof-isolator-1").rig.m1_kg
    level = np.array([t["level_rms_n"] for t in sd])
    k_d = effective_stiffness(m_d, np.array([t["f_n_hz"] for t in sd]))
    f_meas = np.stack([np.column_stack([t["f1_hz"], t["f2_hz"]]) for t in md])
    df_meas = np.stack([np.column_stack([t["delta_f1_hz"], t["delta_f2_hz"]]) for t in md])
    mlevel = np.array([t["level_rms_n"] for t in md])
    return ds, m_d, level, k_d, mlevel, f_meas, df_meas


def _rig(ds, m_d, k_d, param: str | None, value):
    """The m.d.o.f. rig with isolator stiffness k_d (any shape) and the beam parameter."""
    over = dict(k_d=k_d, m1=m_d, I2=0.0)
    if param == "k_r":
        over.update(k_r0=value, k_rL=value)
    elif param == "E":
        over.update(E=value)
    return rig_from_dataset(ds, **over)


def _first_two(rig) -> np.ndarray:
    return natural_frequencies(rig, 2)


def calibrate(param: str, ds, m_d, k_d0, f0_meas) -> tuple[float, float, float]:
    """Least-squares value of ``param`` on the lowest-level f1, f2 of the three isolators.

    Args:
        k_d0: (3,) lowest-level k_d (N/m); f0_meas: (3, 2) measured f1, f2 (Hz).

    Returns:
        (value, rms misfit Hz, max |misfit| Hz).
    """
    if param not in PARAMETERS:
        raise ValueError(f"param must be one of {PARAMETERS}, got {param!r}")
    lo, hi = np.log(_BOUNDS[param])

    def sse(logv):
        r = _first_two(_rig(ds, m_d, k_d0, param, np.exp(logv))) - f0_meas
        return float(np.sum(r**2))

    # coarse scan, then a bounded Brent search around the best grid point
    grid = np.linspace(lo, hi, 41)
    vals = [sse(g) for g in grid]
    j = int(np.argmin(vals))
    a, b = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
    res = minimize_scalar(sse, bounds=(a, b), method="bounded", options={"xatol": 1e-7})
    v = float(np.exp(res.x))
    r = _first_two(_rig(ds, m_d, k_d0, param, v)) - f0_meas
    return v, float(np.sqrt(np.mean(r**2))), float(np.max(np.abs(r)))


def run(param: str = "k_r", out_dir=None, verbose: bool = True) -> Reproduction:
    """Run the reproduction; optionally save ``figure13.png`` in ``out_dir``."""
    ds, m_d, level, k_d, mlevel, f_meas, df_meas = _data()
    f0 = f_meas[:, 0, :]
    k0 = k_d[:, 0]
    fits = {p: calibrate(p, ds, m_d, k0, f0) for p in PARAMETERS}
    value = fits[param][0]
    nominal = _first_two(_rig(ds, m_d, k0, None, None)) - f0
    f_pred = _first_two(_rig(ds, m_d, k_d, param, value))  # (3, 5, 2)
    rep = Reproduction(param=param, value=value, fits=fits, nominal_misfit_hz=nominal,
                       misfit_hz=f_pred[:, 0, :] - f0, sdof_level_n=level, k_d=k_d,
                       f_pred_hz=f_pred, df_pred_hz=f_pred - f_pred[:, :1, :],
                       mdof_level_n=mlevel, f_meas_hz=f_meas, df_meas_hz=df_meas)
    if param == "k_r":
        b = ds.rig.beam
        EI = b.youngs_modulus_pa * b.width_m * b.thickness_m**3 / 12.0
        rep.fixity = value * b.length_m / EI
    if verbose:
        print(report(rep))
    if out_dir is not None:
        path = Path(out_dir)
        path.mkdir(parents=True, exist_ok=True)
        figure13(rep, path / "figure13.png")
        if verbose:
            print(f"\nsaved {path / 'figure13.png'}")
    return rep


def _fmt(v, w=7, p=2):
    return f"{'-':>{w}}" if not np.isfinite(v) else f"{v:{w}.{p}f}"


def report(rep: Reproduction) -> str:
    """The text table of predicted vs measured values (every number computed)."""
    unit = {"k_r": "N m/rad", "E": "Pa"}
    lines = ["Richards & Singh §6 / Figure 13: quasi-linear continuous model",
             "calibration on Table 3 lowest-level f1, f2 (3 isolators, 6 values):"]
    for p, (v, rms, mx) in rep.fits.items():
        mark = "  <- used" if p == rep.param else ""
        lines.append(f"  {p:>4} = {v:.4g} {unit[p]:<8}  rms misfit {rms:.3f} Hz, "
                     f"max {mx:.3f} Hz{mark}")
    if rep.param == "k_r" and rep.fixity is not None:
        lines.append(f"  clamp fixity k_r L / EI = {rep.fixity:.1f} (0: pinned, inf: rigid)")
    lines.append(f"  nominal beam (rigid clamps, E = 70 GPa): max misfit "
                 f"{np.max(np.abs(rep.nominal_misfit_hz)):.3f} Hz")
    lines.append("")
    lines.append("lowest level      f1 pred  f1 meas    f2 pred  f2 meas")
    for i in ISOLATORS:
        fp, fm = rep.f_pred_hz[i - 1, 0], rep.f_meas_hz[i - 1, 0]
        lines.append(f"  Isolator {i}     {_fmt(fp[0])}  {_fmt(fm[0])}    {_fmt(fp[1])}  "
                     f"{_fmt(fm[1])}")
    lines.append(f"largest misfit: {rep.max_misfit_hz:.3f} Hz")
    lines.append("")
    lines.append("changes with level: predicted at s.d.o.f. levels (k_d from Table 2), "
                 "measured at m.d.o.f. levels (Table 3)")
    lines.append("iso lvl  sdof mN   k_d kN/m   df1 pred  df2 pred | mdof mN  df1 meas  "
                 "df2 meas")
    for i in ISOLATORS:
        for j in range(rep.sdof_level_n.shape[1]):
            row = (f" {i}   {j + 1}  {_fmt(rep.sdof_level_n[i - 1, j] * 1e3, 7, 1)}  "
                   f"{_fmt(rep.k_d[i - 1, j] / 1e3, 9, 2)}   {_fmt(rep.df_pred_hz[i - 1, j, 0])}"
                   f"   {_fmt(rep.df_pred_hz[i - 1, j, 1])} |")
            if j < rep.mdof_level_n.shape[1]:
                row += (f" {_fmt(rep.mdof_level_n[i - 1, j] * 1e3, 7, 1)}  "
                        f"{_fmt(rep.df_meas_hz[i - 1, j, 0], 8)}  "
                        f"{_fmt(rep.df_meas_hz[i - 1, j, 1], 8)}")
            lines.append(row)
    n = rep.mdof_level_n.shape[1]
    d = rep.df_pred_hz[:, :n, :] - rep.df_meas_hz
    lines.append(f"largest |predicted - measured| change at matched levels 1-{n}: "
                 f"{np.nanmax(np.abs(d)):.3f} Hz")
    return "\n".join(lines)


def figure13(rep: Reproduction, path) -> None:
    """Figure 13 (a) Delta f1, (b) Delta f2 vs r.m.s. level, Isolators 1 and 3 (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 3.8))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    style = {1: ("o", "C0"), 3: ("s", "C3")}
    for k, ax in enumerate(axes):
        for i, (mk, col) in style.items():
            lm = rep.mdof_level_n[i - 1] * 1e3
            dm = rep.df_meas_hz[i - 1, :, k]
            ok = np.isfinite(lm) & np.isfinite(dm)
            ax.plot(lm[ok], dm[ok], mk + "-", color=col, mfc="none",
                    label=f"measured, m.d.o.f.{i}")
            ax.plot(rep.sdof_level_n[i - 1] * 1e3, rep.df_pred_hz[i - 1, :, k], "x--",
                    color=col, label=f"quasi-linear model, m.d.o.f.{i}")
        ax.set_xlabel("|f(t)| r.m.s. (mN)")
        ax.set_ylabel(f"Δf{k + 1} (Hz)")
        ax.set_title(f"({'ab'[k]}) Δf{k + 1}")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Figure 13 reproduction ({rep.param} = {rep.value:.3g}); "
                 "m.d.o.f.1 row 2 omitted (level unreadable)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/paper_reproduction", help="output directory")
    ap.add_argument("--param", choices=PARAMETERS, default="k_r",
                    help="the calibrated beam parameter (default k_r: clamp compliance)")
    args = ap.parse_args(argv)
    run(args.param, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
