"""Up vs down stepped-sine FRFs of a softening isolator: the jump and why the paper saw none.

Richards & Singh swept a sine up and down over 5-105 Hz in 1 Hz steps (§4-5) and found
the two sweeps alike: "jump phenomenon is not observed ... likely a result of the high
damping of the isolator". This study simulates the s.d.o.f. rig (m1 on the isolator over
a rigid base, §4) with the Eq. 8 elastic force

    f^e(dx) = k_d dx - gamma dx |dx|^(alpha - 1)        (gamma > 0: softening)

plus linear viscous damping c = 2 zeta sqrt(k_d m1), driven by phase-continuous stepped
sines up and down through a band around f_n, for a low damping (default zeta = 0.5 %) and
the paper's (6.8 %, Table 2, Isolator 1), and compares with harmonic balance.

Harmonic balance (first harmonic, any alpha > 1): with the describing-function stiffness
k_eq(X) = k_d - gamma X^(alpha-1) (2/sqrt(pi)) Gamma(alpha/2 + 1) / Gamma(alpha/2 + 3/2)
(``sim.effects.equivalent_stiffness``; 3/4 gamma X^2 for alpha = 3) the amplitude X
at w satisfies X^2 [(k_eq(X) - m1 w^2)^2 + c^2 w^2] = F^2. Solved for W = w^2 at given X
it is a quadratic with the two branches

    W_+-(X) = [2 m1 k_eq - c^2 +- sqrt(c^4 - 4 m1 k_eq c^2 + 4 m1^2 F^2 / X^2)] / (2 m1^2),

which meet at the peak X_max. The response is multi-valued (a jump exists) iff a branch is
not monotonic in X; its turning points are the fold frequencies f_L < f_R (softening: on
the W_- branch). An up sweep follows the lower branch to f_R and jumps up; a down sweep
follows the upper branch to f_L and jumps down. Points with d/dX of the amplitude equation
< 0 at fixed w form the unstable (middle) branch. The cusp force F_cusp (smallest F with
folds) is found by bisection; for alpha = 3 it equals sqrt(8 s_c^3 / (27 a)),
s_c = sqrt(3) c w_c = k_d - m1 w_c^2, a = 3 gamma / 4 (tests/integration/test_sweep_jump.py).

Eq. 8 must stay single-valued (|gamma|_m, §7): the study reports X_max / x*, x* from
``sim.effects.multivalued_displacement``; runs that cross x* stop with status MULTIVALUED.

Measured jump: the largest change of |H| between adjacent steps of each sweep (frequency
of the first step on the new branch, and the ratio), and ``sweep_difference`` (peak
frequencies, max relative |H| difference).

Run: ``python studies/sweep_jump.py [--out DIR] [--alpha 3] [--force 1.2] ...``; writes
DIR/sweep_jump.png (|X/F| up/down with the HB curve per case) and DIR/summary.json, and
prints a table. Defaults are the acceptance test's: m1 = 1.3 kg, k_d = 81 kN/m, alpha = 3,
gamma = 0.16 |gamma|_m(1 mm), F = 1.2 N, 36-40 Hz in 0.1 Hz steps, settle 8 tau + 2 tau
steady (tau = 1 / (zeta w_n) of the lowest damping), fs = 1 kHz; a third case runs the
paper damping at 0.75 F_cusp (as softened as the low-damping case, still no jump), with
the linear rig (gamma = 0) as a grey reference.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.effects import (
    LinearSpring,
    PowerLawStiffness,
    ViscousDamper,
    equivalent_stiffness,
    multivalued_displacement,
    single_valued_limit,
)
from sim.errors import ParameterError
from sim.excitation import stepped_sine
from sim.integrate import Status, simulate_batch, status_name
from sim.measure.spectra import stepped_sine_frf, sweep_difference
from sim.rigs import SdofRig
from sim.structure import sdof_structure

__all__ = ["Oscillator", "hb_curve", "hb_folds", "cusp_force", "run_case", "measured_jump",
           "plot", "main"]


@dataclass(frozen=True)
class Oscillator:
    """s.d.o.f. rig with Eq. 8 stiffness: m1 (kg), k_d (N/m), c (N s/m), alpha (1),
    gamma (N/m^alpha)."""

    m1: float
    k_d: float
    c: float
    alpha: float
    gamma: float

    @classmethod
    def from_zeta(cls, m1, k_d, zeta, alpha, gamma) -> Oscillator:
        return cls(m1, k_d, 2.0 * zeta * math.sqrt(k_d * m1), alpha, gamma)

    @property
    def zeta(self) -> float:
        return self.c / (2.0 * math.sqrt(self.k_d * self.m1))

    @property
    def f_n(self) -> float:
        """Linear natural frequency sqrt(k_d / m1) / 2 pi (Hz)."""
        return math.sqrt(self.k_d / self.m1) / (2 * math.pi)

    @property
    def x_star(self) -> float:
        """|dx| (m) where Eq. 8 becomes multi-valued (inf when not softening)."""
        return float(multivalued_displacement(self.k_d, self.alpha, self.gamma))

    def k_eq(self, x):
        """Harmonic describing-function stiffness (N/m) at amplitude x (m), shape of x."""
        return equivalent_stiffness(self.k_d, self.alpha, self.gamma, x, "harmonic")


def hb_curve(osc: Oscillator, force: float, n: int = 4000) -> dict:
    """Harmonic-balance frequency response X(f) at peak force ``force`` (N).

    Returns a dict of arrays along the closed curve (low-frequency end -> peak -> high
    frequency end): ``f_hz`` (Hz), ``x`` (m), ``stable`` (bool: d/dX of the amplitude
    equation > 0 at fixed w), and ``x_max`` (m, the peak). Amplitudes are sampled up to
    the peak, where the discriminant of the quadratic in w^2 vanishes, and at most to x*.
    """
    m, c = osc.m1, osc.c
    x_top = min(osc.x_star, 1.0) * (1 - 1e-9)
    xs = np.geomspace(x_top * 1e-6, x_top, 20 * n)
    k = osc.k_eq(xs)
    disc = c**4 - 4 * m * k * c * c + 4 * m * m * force**2 / xs**2
    ok = disc >= 0
    if not np.any(~ok):
        raise ParameterError("force", f"a force whose HB peak stays below x* = {osc.x_star} m "
                             "(Eq. 8 single-valued range)", force)
    i_top = int(np.argmax(~ok))  # first amplitude without solutions: just past the peak
    lo, hi = xs[i_top - 1], xs[i_top]
    for _ in range(60):  # refine the peak amplitude by bisection on the discriminant
        mid = 0.5 * (lo + hi)
        d = c**4 - 4 * m * osc.k_eq(mid) * c * c + 4 * m * m * force**2 / mid**2
        lo, hi = (mid, hi) if d >= 0 else (lo, mid)
    x_max = lo
    # geometric in X from small amplitudes, and geometric in (X_max - X) near the peak,
    # where the light-damping folds sit and f(X) is steep
    x = np.union1d(np.geomspace(xs[0], x_max, n),
                   x_max * (1.0 - np.geomspace(1e-10, 0.5, n)))
    k = osc.k_eq(x)
    root = np.sqrt(np.maximum(c**4 - 4 * m * k * c * c + 4 * m * m * force**2 / x**2, 0.0))
    w2_lo = (2 * m * k - c * c - root) / (2 * m * m)
    w2_hi = (2 * m * k - c * c + root) / (2 * m * m)
    keep = w2_lo > 0
    w2 = np.concatenate([w2_lo[keep], w2_hi[-2::-1]])  # the peak (root 0) only once
    xx = np.concatenate([x[keep], x[-2::-1]])
    f = np.sqrt(w2) / (2 * math.pi)
    w = 2 * math.pi * f
    # stability: d/dX {X^2 [(k_eq - m w^2)^2 + c^2 w^2]} > 0 at fixed w
    h = 1e-6 * xx
    phi_p = (xx + h) ** 2 * ((osc.k_eq(xx + h) - m * w * w) ** 2 + (c * w) ** 2)
    phi_m = (xx - h) ** 2 * ((osc.k_eq(xx - h) - m * w * w) ** 2 + (c * w) ** 2)
    return {"f_hz": f, "x": xx, "stable": phi_p > phi_m, "x_max": float(x_max)}


def hb_folds(osc: Oscillator, force: float) -> tuple[float, float] | None:
    """(f_L, f_R) in Hz: the HB fold (jump) frequencies, or None when single-valued.

    Folds are the turning points of f along the curve (sign changes of df between
    consecutive points); the outermost pair bounds the hysteresis band.
    """
    cur = hb_curve(osc, force)
    f = cur["f_hz"]
    sgn = np.sign(np.diff(f))
    nz = np.nonzero(sgn)[0]  # ignore flat steps (repeated points)
    turn = nz[1:][sgn[nz[1:]] != sgn[nz[:-1]]]
    ext = []
    for i in turn:  # parabola through the three points around each turning point
        y = f[i - 1:i + 2]
        den = y[0] - 2 * y[1] + y[2]
        ext.append(y[1] - (y[2] - y[0]) ** 2 / (8 * den) if den != 0 else y[1])
    if len(ext) < 2:
        return None
    return float(min(ext)), float(max(ext))


def cusp_force(osc: Oscillator, f_hi: float | None = None) -> float:
    """Smallest peak force (N) with a multi-valued HB response (bisection on hb_folds).

    Returns inf when even the largest force keeping X_max below x* has no folds (Eq. 8
    turns multi-valued before the response does).
    """
    if f_hi is None:  # force of a linear peak at x*: above any admissible force
        f_hi = osc.c * 2 * math.pi * osc.f_n * min(osc.x_star, 1.0)
    lo, hi = 0.0, f_hi
    try:
        if hb_folds(osc, hi) is None:
            return math.inf
    except ParameterError:
        pass
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        try:
            has = hb_folds(osc, mid) is not None
        except ParameterError:
            has = True  # beyond the single-valued range: shrink
        lo, hi = (lo, mid) if has else (mid, hi)
        if hi - lo < 1e-6 * hi:
            break
    return hi


def measured_jump(frf) -> tuple[float, float]:
    """(frequency of the first step on the new branch (Hz), |H| ratio) of the largest
    change of |H| between adjacent steps of a stepped-sine FRF (drive order)."""
    mag = np.abs(frf.H)
    lr = np.log(mag[1:] / mag[:-1])
    j = int(np.argmax(np.abs(lr)))
    return float(frf.f_hz[j + 1]), float(np.exp(lr[j]))


def run_case(oscs, force, band, step, fs, dwell_s, settle_s):
    """Up and down stepped sines at ``force`` (N) for several oscillators (one batch).

    Returns a list (one per oscillator) of dicts: ``up`` / ``down`` (SineFRF of x1 / f1,
    m/N), ``max_dx`` (m) and ``status`` (names) of both sweeps.
    """
    iso = LinearSpring() + ViscousDamper() + PowerLawStiffness()
    thetas = np.array([[o.k_d, o.c, o.alpha, o.gamma] for o in oscs])
    m1 = {o.m1 for o in oscs}
    if len(m1) != 1:
        raise ParameterError("m1", "the same mass for every oscillator of a case", m1)
    structure = sdof_structure(SdofRig(m1=m1.pop(), k_d=oscs[0].k_d))
    out = [{} for _ in oscs]
    lo, hi = band
    for direction, (a, b) in (("up", (lo, hi)), ("down", (hi, lo))):
        ex = stepped_sine(a, b, step, dwell_s, fs, force, direction, settle_s=settle_s)
        sims = simulate_batch(structure, iso, thetas, ex.f, fs, record=("x",),
                              max_abs_dx=min(o.x_star for o in oscs))
        for i, o in enumerate(out):
            o[direction] = stepped_sine_frf(ex.f, sims.x[i, :, 0], ex.schedule, fs)
            o[f"max_dx_{direction}"] = float(np.max(np.abs(sims.dx[i])))
            o[f"status_{direction}"] = status_name(sims.status[i])
            if sims.status[i] != Status.OK:
                print(f"warning: {direction} sweep, zeta = {oscs[i].zeta:.3g}: "
                      f"{sims.messages[i]}", file=sys.stderr)
    return out


def _summary(name, osc, force, res):
    d = sweep_difference(res["up"], res["down"])
    folds = hb_folds(osc, force)
    fc = cusp_force(osc)
    cur = hb_curve(osc, force)
    ju, jd = measured_jump(res["up"]), measured_jump(res["down"])
    return {
        "case": name, "zeta": osc.zeta, "force_n": force, "cusp_force_n": fc,
        "hb_multivalued": folds is not None,
        "hb_fold_low_hz": None if folds is None else folds[0],
        "hb_fold_high_hz": None if folds is None else folds[1],
        "hb_x_max_m": cur["x_max"], "x_star_m": osc.x_star,
        "x_max_over_x_star": cur["x_max"] / osc.x_star,
        "gamma_over_gamma_m": osc.gamma / float(single_valued_limit(
            osc.k_d, osc.alpha, cur["x_max"])),
        "measured_max_dx_m": max(res["max_dx_up"], res["max_dx_down"]),
        "status": [res["status_up"], res["status_down"]],
        "up_jump_hz": ju[0], "up_jump_ratio": ju[1],
        "down_jump_hz": jd[0], "down_jump_ratio": jd[1],
        "peak_up_hz": float(d.peak_up_hz), "peak_down_hz": float(d.peak_down_hz),
        "peak_ratio": float(d.peak_ratio),
        "max_relative_difference": float(d.max_relative_difference),
    }


def plot(cases, path: Path) -> None:
    """|X/F| (m/N) of the up and down sweeps with the HB curve, one panel per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(cases), figsize=(5.0 * len(cases), 4.2), squeeze=False)
    for ax, (name, osc, force, res, summ) in zip(axes[0], cases, strict=True):
        cur = hb_curve(osc, force)
        f, x, st = cur["f_hz"], cur["x"] / force, cur["stable"]
        ax.plot(np.where(st, f, np.nan), np.where(st, x, np.nan), "k-", lw=1,
                label="harmonic balance (stable)")
        ax.plot(np.where(~st, f, np.nan), np.where(~st, x, np.nan), "k--", lw=1,
                label="harmonic balance (unstable)")
        ax.plot(res["up"].f_hz, np.abs(res["up"].H), "^", ms=4, mfc="none", color="C0",
                label="stepped sine up")
        ax.plot(res["down"].f_hz, np.abs(res["down"].H), "v", ms=4, mfc="none",
                color="C3", label="stepped sine down")
        if "linear" in res:
            ax.plot(res["linear"].f_hz, np.abs(res["linear"].H), "-", color="0.6", lw=1,
                    label="linear rig (gamma = 0)")
            ax.legend(fontsize=7, loc="lower center")
        if summ["hb_multivalued"]:
            for fk in (summ["hb_fold_low_hz"], summ["hb_fold_high_hz"]):
                ax.axvline(fk, color="0.6", lw=0.8, ls=":")
        lo = min(res["up"].f_hz.min(), res["down"].f_hz.min())
        hi = max(res["up"].f_hz.max(), res["down"].f_hz.max())
        ax.set_xlim(lo, hi)
        ax.set_xlabel("drive frequency (Hz)")
        ax.set_ylabel("|X1 / F1| (m/N)")
        ax.set_title(f"{name}\nzeta = {100 * osc.zeta:.2g} %, F = {force:.3g} N, "
                     f"max up/down diff. {100 * summ['max_relative_difference']:.2g} %",
                     fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="center left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/sweep_jump")
    ap.add_argument("--m1", type=float, default=1.3, help="kg")
    ap.add_argument("--k-d", type=float, default=81.0e3, help="N/m")
    ap.add_argument("--alpha", type=float, default=3.0)
    ap.add_argument("--gamma", type=float, default=None,
                    help="N/m^alpha (default: --gamma-fraction of |gamma|_m at --x-ref)")
    ap.add_argument("--gamma-fraction", type=float, default=0.16)
    ap.add_argument("--x-ref", type=float, default=1.0e-3, help="m")
    ap.add_argument("--force", type=float, default=1.2, help="peak force (N)")
    ap.add_argument("--zeta-low", type=float, default=0.005)
    ap.add_argument("--zeta-paper", type=float, default=0.068)
    ap.add_argument("--strong-fraction", type=float, default=0.75,
                    help="extra paper-damping case at this fraction of its cusp force "
                         "(0: skip)")
    ap.add_argument("--band", type=float, nargs=2, default=(36.0, 40.0), help="Hz")
    ap.add_argument("--step", type=float, default=0.1, help="Hz")
    ap.add_argument("--fs", type=float, default=1000.0, help="Hz")
    ap.add_argument("--settle-tau", type=float, default=8.0)
    ap.add_argument("--steady-tau", type=float, default=2.0)
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    gamma = a.gamma
    if gamma is None:
        gamma = a.gamma_fraction * float(single_valued_limit(a.k_d, a.alpha, a.x_ref))
    low = Oscillator.from_zeta(a.m1, a.k_d, a.zeta_low, a.alpha, gamma)
    paper = Oscillator.from_zeta(a.m1, a.k_d, a.zeta_paper, a.alpha, gamma)

    def dwell(osc):
        tau = 1.0 / (osc.zeta * 2 * math.pi * osc.f_n)
        return (a.settle_tau + a.steady_tau) * tau, a.settle_tau * tau

    d_s, s_s = dwell(low)
    res = run_case([low, paper], a.force, a.band, a.step, a.fs, d_s, s_s)
    cases = [("low damping", low, a.force, res[0]), ("paper damping", paper, a.force, res[1])]
    if a.strong_fraction > 0:
        fc = cusp_force(paper)
        if math.isfinite(fc):
            f2 = a.strong_fraction * fc
            d_s, s_s = dwell(paper)
            linear = Oscillator(paper.m1, paper.k_d, paper.c, paper.alpha, 0.0)
            r2, r_lin = run_case([paper, linear], f2, a.band, a.step, a.fs, d_s, s_s)
            r2["linear"] = r_lin["up"]  # reference: the same rig with gamma = 0
            cases.append((f"paper damping, {a.strong_fraction:g} F_cusp", paper, f2, r2))
    full = [(n, o, f, r, _summary(n, o, f, r)) for n, o, f, r in cases]
    plot(full, out / "sweep_jump.png")
    summ = [s for *_, s in full]
    meta = {"m1_kg": a.m1, "k_d_n_per_m": a.k_d, "alpha": a.alpha, "gamma": gamma,
            "zeta_low": a.zeta_low, "zeta_paper": a.zeta_paper, "band_hz": list(a.band),
            "step_hz": a.step, "fs_hz": a.fs, "settle_tau": a.settle_tau,
            "steady_tau": a.steady_tau}
    (out / "summary.json").write_text(json.dumps({"setup": meta, "cases": summ}, indent=2))
    hdr = (f"{'case':<30} {'F/Fcusp':>8} {'HB folds (Hz)':>16} {'up: max step':>15} "
           f"{'down: max step':>15} {'peaks up/down':>14} {'max rel':>8} {'Xmax/x*':>7}")
    print(hdr)
    for s in summ:
        folds = (f"{s['hb_fold_low_hz']:.2f}-{s['hb_fold_high_hz']:.2f}"
                 if s["hb_multivalued"] else "single-valued")
        print(f"{s['case']:<30} {s['force_n'] / s['cusp_force_n']:>8.3g} {folds:>16} "
              f"{s['up_jump_hz']:>6.2f} x{s['up_jump_ratio']:<7.3g} "
              f"{s['down_jump_hz']:>6.2f} x{s['down_jump_ratio']:<7.3g} "
              f"{s['peak_up_hz']:>6.2f}/{s['peak_down_hz']:<6.2f} "
              f"{100 * s['max_relative_difference']:>7.2g}% {s['x_max_over_x_star']:>7.2f}")
    print(f"wrote {out / 'sweep_jump.png'} and {out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
