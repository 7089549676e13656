"""Speed of the compiled integrator (sim.integrate) against scipy, measured in one run.

Prints:
  * numba first-call time (compile, or load from the kernel cache), excluded below;
  * per-record time of the compiled integrator on the paper-size case: 192 s at 2048 Hz
    (393,216 samples), reduced N_be = 4 m.d.o.f. FE model (4 DOFs), Eq. 8 isolator;
  * scipy on a short record scaled to 192 s: RK45 (rtol 1e-6, the paper's RKF45 class) and
    the reference (DOP853, rtol 1e-10), and the speed-up ratios;
  * cost per set of an ensemble of 32 (simulate_batch) vs 32 single calls;
  * how the cost grows with record length and with N_be (FE model, rotations reduced).

Usage: python benchmarks/bench_integrate.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from sim.beam.fe import mdof_structure
from sim.effects import paper_model
from sim.integrate import simulate, simulate_batch
from sim.integrate.reference import integrate_reference
from sim.rigs import MdofRig

FS = 2048.0
N_PAPER = 192 * 2048
THETA = np.array([81.0e3, 7.0 * 2.0 * np.pi, 2.0, 50.0e6])


def _rig():
    return MdofRig(L=0.67, width=0.1, thickness=9.56e-3, E=70e9, rho=2700.0, m1=1.3,
                   k_d=81.0e3, m2=6.7, zeta_beam=0.02)


def _best(fn, repeat, clock=time.process_time):
    """(best, median) of ``repeat`` runs. The default clock is this process's CPU time:
    on a shared machine it measures the cost on one core without the time spent waiting
    for it (use perf_counter for wall time of multi-threaded runs)."""
    ts = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        ts.append(clock() - t0)
    return min(ts), float(np.median(ts))


def main(quick: bool = False) -> None:
    iso = paper_model()
    st = mdof_structure(_rig(), 4, reduction="rotations")
    rng = np.random.default_rng(0)
    f = rng.normal(0.0, 3.0, N_PAPER)  # white 0-1024 Hz, 3 N r.m.s.
    print(f"case: N_be = 4 reduced FE ({st.n_dof} DOFs), Eq. 8, {N_PAPER} samples "
          f"({N_PAPER / FS:.0f} s at {FS:.0f} Hz); cpu_count = {os.cpu_count()}")

    t0 = time.perf_counter()
    simulate(st, iso, THETA, f[:256], FS)
    print(f"numba first call (compile, or load from the on-disk cache; excluded below; "
          f"cold vs warm: benchmarks/bench_startup.py): {time.perf_counter() - t0:.2f} s")

    rep = 3 if quick else 7
    t_full, t_full_med = _best(lambda: simulate(st, iso, THETA, f, FS), rep)
    t_min, t_min_med = _best(lambda: simulate(st, iso, THETA, f, FS, record=()), rep)
    # what the likelihoods record: the accelerations (sensors) and the isolator force
    t_acc, t_acc_med = _best(lambda: simulate(st, iso, THETA, f, FS, record=("a",)), rep)
    print("times below: CPU time of this process (one core) unless marked wall")
    print(f"compiled, per record (x, v, a recorded): best {t_full * 1e3:.1f} ms, "
          f"median {t_full_med * 1e3:.1f} ms ({t_full / N_PAPER * 1e9:.0f} ns/sample)")
    print(f"compiled, per record (a recorded):       best {t_acc * 1e3:.1f} ms, "
          f"median {t_acc_med * 1e3:.1f} ms ({t_acc / N_PAPER * 1e9:.0f} ns/sample)")
    print(f"compiled, per record (dx, G only):       best {t_min * 1e3:.1f} ms, "
          f"median {t_min_med * 1e3:.1f} ms ({t_min / N_PAPER * 1e9:.0f} ns/sample)")

    n_short = 1024 if quick else 2048
    M, C, K = st.M, st.C, st.K
    a = st.isolator_vector()
    s0 = np.zeros(2 * st.n_dof)
    kern, tan = iso.kernel(), iso.tangent_kernel()
    for label, solver, rtol in (("scipy RK45, rtol 1e-6", "RK45", 1e-6),
                                ("reference DOP853, rtol 1e-10", "DOP853", 1e-10)):
        t0 = time.process_time()
        integrate_reference(M, C, K, a, st.drive, kern, tan, 0, THETA, f[:n_short], FS, s0,
                            np.zeros(0), rtol=rtol, solver=solver)
        t_ref = (time.process_time() - t0) * N_PAPER / n_short
        print(f"{label}: {n_short} samples scaled to 192 s: {t_ref:.0f} s -> ratio "
              f"{t_ref / t_full:,.0f}x (x, v, a) / {t_ref / t_acc:,.0f}x (a) / "
              f"{t_ref / t_min:,.0f}x (dx, G only)")

    # ensembles --------------------------------------------------------------------------
    n_ens = 32
    n_rec = 2**16
    fe = f[:n_rec]
    T = THETA * (1.0 + 0.05 * rng.standard_normal((n_ens, THETA.size)))
    T[:, 2] = 2.0
    simulate_batch(st, iso, T[:2], fe[:64], FS)
    t_single, _ = _best(lambda: [simulate(st, iso, T[i], fe, FS) for i in range(n_ens)], 2)
    t_b1, _ = _best(lambda: simulate_batch(st, iso, T, fe, FS, threads=1), 2)
    t_bn, _ = _best(lambda: simulate_batch(st, iso, T, fe, FS), 2, clock=time.perf_counter)
    t_sw, _ = _best(lambda: [simulate(st, iso, T[i], fe, FS) for i in range(n_ens)], 2,
                    clock=time.perf_counter)
    print(f"ensemble of {n_ens} sets, {n_rec} samples, per set: CPU {t_single / n_ens * 1e3:.2f}"
          f" ms (32 single calls) vs {t_b1 / n_ens * 1e3:.2f} ms (batch, 1 thread); wall "
          f"{t_sw / n_ens * 1e3:.2f} ms (singles) vs {t_bn / n_ens * 1e3:.2f} ms (batch, "
          f"{min(os.cpu_count() or 1, n_ens)} threads): batch/singles wall = "
          f"{t_bn / t_sw:.2f}")

    # record length --------------------------------------------------------------------
    print("record length -> compiled time (dx, G only):")
    for p in (14, 16, 18, 19) if not quick else (14, 16):
        n = min(2**p, N_PAPER)
        tb, _ = _best(lambda n=n: simulate(st, iso, THETA, f[:n], FS, record=()), 3)
        print(f"  {n:7d} samples: {tb * 1e3:8.2f} ms  ({tb / n * 1e9:5.0f} ns/sample)")

    # N_be -----------------------------------------------------------------------------
    print("N_be (FE, rotations reduced; 2^16 samples) -> DOFs, compile, time per sample:")
    for nbe in (2, 4, 8, 12) if not quick else (2, 4):
        s_nbe = mdof_structure(_rig(), nbe, reduction="rotations")
        t0 = time.perf_counter()
        simulate(s_nbe, iso, THETA, f[:64], FS)
        tc = time.perf_counter() - t0
        tb, _ = _best(lambda s_nbe=s_nbe: simulate(s_nbe, iso, THETA, f[:n_rec], FS,
                                                    record=()), 3)
        print(f"  N_be = {nbe:2d}: {s_nbe.n_dof:2d} DOFs, compile {tc:5.2f} s, "
              f"{tb / n_rec * 1e9:6.0f} ns/sample -> {tb / n_rec * N_PAPER * 1e3:7.1f} ms "
              f"per 192 s record")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and sizes")
    main(ap.parse_args().quick)
