"""Speed of the restoring-force likelihood per parameter set and run.

Run: ``python benchmarks/bench_rf_likelihood.py [--sets 64]``. A 32-s, 512-Hz
hidden_none virtual-rig run (the 2-N level, auto band) is built in a temporary directory;
the log-likelihood of ``--sets`` parameter sets is timed (after a compiling call) for
LinearSpring + ViscousDamper (closed form) and with CubicDamping, Maxwell and Bouc-Wen
added, and printed as ms per (set x run) with the ratio to the closed-form model measured
in the same run (the ratios, not the absolute times, are portable).

Measured (2026-12-13 05:05 UTC, 2 cores shared with other jobs, load average ~4.5):
linear 0.14 ms, cubic damping 4-9 ms, Maxwell 4.3 ms, Bouc-Wen 6.6 ms per (set x run).
2026-12-13 07:36 UTC, after the reversal-split RK4 and the DCT-form mirror transforms,
one pinned core (taskset, NUMBA_NUM_THREADS=1; load ~11), before / after in one process
(32 sets, min of 4): cubic damping 5.8 / 4.4 ms, Maxwell 2.6 / 3.4 (noise: path
unchanged), Bouc-Wen 5.2 / 5.8, Berg 38 / 37 (Berg added to this benchmark).
07:56 UTC, Berg by its closed-form path kernel (same pinned set-up, load ~9.5): Berg 2.0
ms per (set x run) in the likelihood (x8 the linear closed form; the rest is the per-set
band / DFT work), the force alone 0.155 ms per set vs 33.7 ms by RK4 (x217, min of 3,
interleaved), max |difference| 3.6e-6 of max |G| (RK4's error at 4 substeps).
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from calib.likelihood.restoring_force import RestoringForceLikelihood
from sim.effects import (
    BergFriction,
    BoucWen,
    CubicDamping,
    LinearSpring,
    Maxwell,
    ViscousDamper,
)
from sim.integrate.component import component_force_batch
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

PLAN = Path(__file__).resolve().parents[1] / "studies" / "plans" / "hidden_none.toml"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=64)
    a = ap.parse_args(argv)
    doc = tomllib.loads(PLAN.read_text())
    doc["runs"][0]["levels"] = [2.0]
    with tempfile.TemporaryDirectory() as tmp:
        ds, _ = simulate_plan(Plan.from_dict(doc), Path(tmp) / "ds")
    base = LinearSpring() + ViscousDamper()
    rng = np.random.default_rng(0)
    ref = None
    for label, iso in [("linear", base), ("cubic damping", base + CubicDamping()),
                       ("Maxwell", base + Maxwell()), ("Bouc-Wen", base + BoucWen()),
                       ("Berg", base + BergFriction())]:
        lik = RestoringForceLikelihood.from_dataset(ds, iso)
        th = iso.default_theta()
        th[:2] = (81.0e3, 20.0)
        T = np.tile(th, (a.sets, 1))
        T[:, 0] *= rng.uniform(0.99, 1.01, a.sets)
        lik.log_likelihood(T[:2])  # compile
        t0 = time.perf_counter()
        ll = lik.log_likelihood_pointwise(T)
        ms = (time.perf_counter() - t0) / (a.sets * len(lik.runs)) * 1e3
        ref = ms if ref is None else ref
        print(f"{label:14s} {lik.runs[0].rf.n} samples: {ms:7.3f} ms per (set x run) "
              f"(x{ms / ref:5.1f} the closed form), finite rows {np.isfinite(ll).all()}")
    # the model-force kernel alone on the run's motion: Berg by its closed-form path
    # kernel vs RK4 on its states (min of 3 repeats each, interleaved)
    rf = lik.runs[0].rf
    t_pk, G_pk = {True: np.inf, False: np.inf}, {}
    for _ in range(3):
        for pk in (True, False):
            component_force_batch(iso, T[:2], rf.dx, rf.dv, rf.fs_hz, path_kernels=pk)
            t0 = time.perf_counter()
            G, st, _ = component_force_batch(iso, T, rf.dx, rf.dv, rf.fs_hz,
                                             path_kernels=pk)
            t_pk[pk] = min(t_pk[pk], (time.perf_counter() - t0) / a.sets * 1e3)
            G_pk[pk] = G
    print(f"Berg force alone ({rf.dx.size} samples): closed form {t_pk[True]:.3f} ms, RK4 "
          f"{t_pk[False]:.3f} ms per set (x{t_pk[False] / t_pk[True]:.1f}); max |diff| / "
          f"max |G| {np.max(np.abs(G_pk[False] - G_pk[True])) / np.max(np.abs(G)):.1e}")


if __name__ == "__main__":
    main()
