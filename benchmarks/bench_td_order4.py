"""Benchmark: the time-domain likelihood's integration order -- order 3 Richardson-
extrapolated (the default "auto") against a plain order-4 integration (``order=4``: cubic
force input, exponential AM4 remainder; ``sim.integrate.compiled``).

Problem: ``bench_likelihoods``'s (s.d.o.f. rig, Eq. 8 isolator k_d = 81e3, c = 44.6,
alpha = 2, gamma = 1.2e8; 5 x 32 s at 256 Hz, 2 mm/s^2 noise), ``decimate=2``, reference
parameters = the truth. Printed: the "auto" step-halving changes (noise-sd norm of the
whole data, tol 0.1) and the chosen r of both settings; the full change sequences up to
r = 64 (tol 1e-9, so the check never stops early); the per-set cost of
``log_likelihood`` for a batch of 16 sets (best of ``--repeats``, settings interleaved).

Usage: python benchmarks/bench_td_order4.py [--repeats 5] [--no-sequence]

Measured 2026-12-13 10:55 UTC (2 cores, load ~5 from another study):
- order 3 extrapolated: changes r = 1..32: 157, 14.5, 1.76, 0.226, 0.0276, 0.00328
  (ratios 10.8, 8.3, 7.8, 8.2, 8.4) -> auto r = 16 (integrations at 16 and 32);
- order 4 plain (cubic force input): 1290, 102, 7.09, 0.506, 0.0426, 0.00497 (ratios
  12.7, 14.3, 14.0, 11.9, 8.6) -> auto r = 16 (one integration). r = 8 does NOT pass.
  With gamma = 0 the changes are 1240, 102, 6.87, 0.437, 0.0275 against 122, 6.53, 0.396,
  0.0246, 0.00154 for order 3 extrapolated: the cubic's interpolation error (its step
  integral is off by 11/720 h^5 f'''') is ~20x the Richardson-extrapolated first-order
  hold's, so the force input, not the AM4 remainder, sets the constant;
- order 4 plain, ``force_degree=5`` (quintic force input): 754, 36.1, 2.92, 0.288, 0.0341,
  0.00474 (ratios 20.9, 12.4, 10.1, 8.4, 7.2) -> auto r = 16. With gamma = 0: 614, 18.8,
  0.346, 0.00564, 9e-5 (r = 8 passes; ratio ~60). With gamma the remainder is the limit
  and converges at ~8 per halving at fine steps: Eq. 8's -gamma dx |dx| is only C^1 in
  time (d^2 r/dt^2 jumps at every zero crossing of dx), an O(h^3) term AM4 cannot remove;
- log_likelihood of 16 sets: order 3 extrapolated 3638 ms (227 ms per set), order 4 1221
  ms (76 ms), order 4 quintic 1059 ms (66 ms): x3.0 and x3.4 cheaper (10:48 run: x3.7);
  log L at the reference differs by 0.02 (the 16 sets, 1 % perturbations, lie 5e4-5e7
  below it; differences there up to 48, i.e. < 1e-5 relative).

Diagnosis of the remaining O(h^3) (11:08 UTC, an experiment NOT committed: every order-4
step redone as a one-step scheme -- r(s) along the cubic Hermite path of dx, projected
onto cubics by its moments, Gauss-Legendre split at the root of dx, fixed-point iterated;
~3x the cost per step). Top-level run (run 4), quintic force, r = 4, 8, 16: the r.m.s.
step-halving change of the *pointwise* fine acceleration at the sample times fell to
7.6e-6, 2.5e-7, 1.4e-8 m/s^2 (ratios 30, 18; the committed AM4: 6.0e-5, 5.8e-6, 6.8e-7,
ratios 10, 8.5), but after the DFT brick-wall decimation of the likelihood it stays at
2.8e-5, 3.1e-6, 3.8e-7 (ratios 8.8, 8.2): the fine acceleration contains
r(t) = -gamma dx |dx| (only C^1 in time), so *sampling* it at r fs aliases an O(h^3)
tail into the band, whatever the integrator. The likelihood's check for this problem is
therefore floored at ratio ~8 by its decimation of the acceleration channel, not only by
the integrator's remainder rule. (Doing the moment step only on the 3 steps around each
zero crossing of dx instead gave larger errors than plain AM4 at r <= 8.)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_likelihoods as bl  # noqa: E402

from calib.likelihood.timedomain import TimeDomainLikelihood  # noqa: E402
from sim.effects import paper_model  # noqa: E402
from sim.virtual_rig import simulate_plan  # noqa: E402

REF = np.array([81e3, 44.6, 2.0, 1.2e8])
SETTINGS = {"order 3, extrapolated": dict(order=3, extrapolate=True),
            "order 4, plain": dict(order=4, extrapolate=False),
            "order 4, plain, quintic force": dict(order=4, extrapolate=False,
                                                  force_degree=5)}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-sequence", action="store_true")
    a = ap.parse_args(argv)
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load average "
          f"{os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        ds = simulate_plan(bl._plan(32.0), Path(tmp) / "bench32")[0]
        tds = {}
        for name, kw in SETTINGS.items():
            t0 = time.perf_counter()
            td = TimeDomainLikelihood.from_dataset(ds, paper_model(), decimate=2,
                                                   reference_theta=REF, **kw)
            chk = td.sim.oversample_check
            print(f"{name}: auto r = {td.sim.r} ({chk['reason']}), changes "
                  f"{[[r, round(c, 4)] for r, c in chk['changes']]} "
                  f"({time.perf_counter() - t0:.1f} s to build)")
            tds[name] = td
        if not a.no_sequence:
            for name, kw in SETTINGS.items():
                td = TimeDomainLikelihood.from_dataset(
                    ds, paper_model(), decimate=2, reference_theta=REF,
                    oversample_tol=1e-9, max_oversample=64, **kw)
                ch = td.sim.oversample_check["changes"]
                rat = [ch[i][1] / ch[i + 1][1] for i in range(len(ch) - 1)]
                print(f"{name}: changes to r = 64 {[[r, float(f'{c:.3g}')] for r, c in ch]}"
                      f"; ratios per halving {[round(x, 1) for x in rat]}")
        rng = np.random.default_rng(0)
        th = np.column_stack([REF * (1.0 + 0.01 * rng.standard_normal((16, 4))),
                              np.full(16, bl.NOISE)])
        best = {}
        for name, td in tds.items():
            td.log_likelihood(th[:1])  # compile
            best[name] = np.inf
        ll = {}
        for _ in range(a.repeats):
            for name, td in tds.items():
                t0 = time.perf_counter()
                ll[name] = td.log_likelihood(th)
                best[name] = min(best[name], time.perf_counter() - t0)
        for name, td in tds.items():
            steps = td.sim.r * (3 if td.sim.extrapolate else 1)
            print(f"{name}: r = {td.sim.r} ({steps} fine steps per sample in all), "
                  f"log_likelihood of 16 sets {best[name] * 1e3:.0f} ms = "
                  f"{best[name] / 16 * 1e3:.1f} ms per set")
        n3, n4, n5 = SETTINGS
        l0 = {k: float(td.log_likelihood(np.array([[*REF, bl.NOISE]]))[0])
              for k, td in tds.items()}
        print(f"log L at the reference: {l0[n3]:.2f} (order 3 extrapolated), "
              f"{l0[n4]:.2f} (order 4); over the 16 sets: order 3 "
              f"{np.round(l0[n3] - ll[n3], 0).tolist()} below the reference, difference "
              f"order 3 - order 4 {np.round(ll[n3] - ll[n4], 2).tolist()}")
        print(f"cost ratio (order 3 extrapolated / order 4 plain): "
              f"{best[n3] / best[n4]:.2f}, (/ order 4 quintic) {best[n3] / best[n5]:.2f}; "
              f"max |log L difference| over the 16 sets "
              f"{np.max(np.abs(ll[n3] - ll[n4])):.3g}")
        for name, kw in SETTINGS.items():
            td = TimeDomainLikelihood.from_dataset(
                ds, paper_model(), decimate=2, reference_theta=np.array([*REF[:3], 0.0]),
                oversample_tol=1e-9, max_oversample=32, **kw)
            ch = td.sim.oversample_check["changes"]
            print(f"gamma = 0 at the reference, {name}: changes to r = 32 "
                  f"{[[r, float(f'{c:.3g}')] for r, c in ch]}")
        print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
