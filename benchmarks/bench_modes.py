"""Benchmark: first three natural frequencies of the m.d.o.f. rig for many parameter sets.

Vectorised Wittrick-Williams solver (:func:`sim.beam.continuous.natural_frequencies`) on
N parameter sets (k_d and E varied at random around the paper's rig) against a plain
scalar reference measured in the same run: for each set, the paper's own 9 x 9 system
(Eq. 5-6, :func:`sim.beam.analytic.eq6_matrix`) is scanned in frequency with a fixed step
and every sign change of its determinant is refined by scipy.optimize.brentq. The
reference runs on a subset and is scaled to N. Prints both timings, the speed-up and the
largest difference between the two methods' frequencies.

Usage: python benchmarks/bench_modes.py [--n 10000] [--n-ref 200] [--seed 0] [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.beam.analytic import eq6_matrix  # noqa: E402
from sim.beam.continuous import natural_frequencies  # noqa: E402
from sim.rigs import MdofRig, cylinder_rotary_inertia  # noqa: E402

PAPER = dict(L=0.670, width=0.100, thickness=0.00956, rho=2700.0, m1=1.3, m2=6.7)
I2 = cylinder_rotary_inertia(6.7, 0.06, 0.075)


def make_rig(n: int, seed: int) -> MdofRig:
    rng = np.random.default_rng(seed)
    k_d = rng.uniform(1.0e4, 2.0e5, n)  # isolators 1-3 span 12-149 kN/m
    E = 70e9 * rng.uniform(0.7, 1.1, n)  # nominal and softened (clamp compliance, §6)
    return MdofRig(E=E, k_d=k_d, I2=I2, **PAPER)


def scalar_reference(rig: MdofRig, i: int, n_modes: int = 3, df_hz: float = 1.0):
    """Plain scalar loop: scan det(Eq. 6) with step df, brentq on each sign change (Hz)."""
    kw = dict(EI=float(rig.EI[i]), rhoA=float(rig.rhoA), L=rig.L, a=rig.a, m1=rig.m1,
              k_d=float(rig.k_d[i]), m2=rig.m2, I2=rig.I2)

    def det(w):
        return float(np.linalg.det(eq6_matrix(w, **kw)))

    roots = []
    w0, d0 = 2 * np.pi * 0.5, det(2 * np.pi * 0.5)
    while len(roots) < n_modes:
        w1 = w0 + 2 * np.pi * df_hz
        d1 = det(w1)
        if d0 == 0.0 or d0 * d1 < 0:
            roots.append(brentq(det, w0, w1, xtol=1e-12, rtol=1e-14))
        w0, d0 = w1, d1
    return np.array(roots) / (2 * np.pi)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="parameter sets")
    ap.add_argument("--n-ref", type=int, default=200, help="sets for the scalar reference")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="timing repeats (best is kept)")
    args = ap.parse_args(argv)

    rig = make_rig(args.n, args.seed)
    print(f"m.d.o.f. rig, {args.n} parameter sets (k_d, E random), first 3 natural "
          "frequencies", flush=True)
    natural_frequencies(make_rig(8, args.seed + 1), 3)  # warm-up: numba cache, imports

    times = []
    for r in range(args.repeat):
        t0 = time.perf_counter()
        f = natural_frequencies(rig, 3)
        times.append(time.perf_counter() - t0)
        print(f"  vectorised run {r + 1}/{args.repeat}: {times[-1]:.3f} s", flush=True)
    t_vec = min(times)

    n_ref = min(args.n_ref, args.n)
    idx = np.linspace(0, args.n - 1, n_ref).astype(int)
    ref = np.empty((n_ref, 3))
    t0 = time.perf_counter()
    for j, i in enumerate(idx):
        ref[j] = scalar_reference(rig, i)
        if (j + 1) % max(1, n_ref // 5) == 0:
            el = time.perf_counter() - t0
            print(f"  scalar reference {j + 1}/{n_ref} sets, {el:.1f} s", flush=True)
    t_ref = (time.perf_counter() - t0) / n_ref * args.n

    diff = np.abs(f[idx] - ref)
    print(f"vectorised (Wittrick-Williams + Chandrupatla): {t_vec:.3f} s for {args.n} sets "
          f"({1e6 * t_vec / args.n:.1f} us/set), target <= 1 s per 10,000 sets")
    print(f"scalar scan + brentq on det(Eq. 6), scaled from {n_ref} sets: {t_ref:.1f} s")
    print(f"speed-up: {t_ref / t_vec:.0f}x")
    print(f"max |difference|: {diff.max():.3e} Hz (relative {np.max(diff / ref):.3e})")
    print(f"frequency ranges (Hz): f1 {f[:, 0].min():.1f}-{f[:, 0].max():.1f}, "
          f"f2 {f[:, 1].min():.1f}-{f[:, 1].max():.1f}, f3 {f[:, 2].min():.1f}-"
          f"{f[:, 2].max():.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
