"""Speed of a calibration: posterior on (k_d, c, alpha, gamma) of Eq. 8 from a 5-level
s.d.o.f. modal table with the modal-table likelihood (equivalent linearisation).

Run: ``python benchmarks/bench_calibrate.py [--processes 2]``. Target: <= 10 s on 2 cores
for the full run (MAP + adaptive ensemble MCMC to 50 tau and R-hat < 1.01, no report).

In the same run, on reduced problems: (1) the vectorised log posterior (one call per
half-ensemble) against a Python loop calling it one parameter set at a time (emcee's
``vectorize=False``); (2) 200 steps of 4 ensembles x 32 walkers with the naive baseline
(one ``emcee.EnsembleSampler`` per ensemble, scalar log-probability) against the
lock-step engine of ``calib.sampling`` (one log-posterior batch for all ensembles per
half-step, bit-identical chains). The ratios, not the absolute times, are portable.

With ``--processes N`` the pool's workers start up (interpreter, numpy/scipy/numba/calib
imports, ~2 s CPU each) before the clock, like this script's own imports. calibrate then
keeps the work in-process anyway: the MAP starts take < 2 s serially and one lock-step
batch (64 sets) < 10 ms, below a pool round trip (``calib.sampling._SERIAL_MAP_S``,
``_MIN_CHUNK_S``); the second core runs the convergence checks (tau, R-hat) on a thread
while the next block is sampled. ``--compare-coordinates`` repeats the full run sampling
(k_d, c, alpha, eps_gamma) directly (``reparametrise=False``).

Measured 2026-12-13 05:33 UTC, 2 cores shared with the other engineers' jobs (load
average 3.6 before, 2.9 after), ``--processes 2 --compare-coordinates``: full run 7.2 s
wall, 9.1 s CPU of this process (both threads; workers idle), 3000 steps, tau_max 48.4,
N/tau 58.8, R-hat max 1.0017, burn 152; tau per parameter (k_d, c, alpha, eps_gamma) =
(46.8, 43.1, 47.6, 48.4) steps. Sampling (k_d, c, alpha, eps_gamma) directly in the same
code: 3300 steps, tau (60.0, 59.6, 60.9, 59.8). Earlier runs of the same path at load
~4-5: 5.9 s and 7.5 s wall (2400 steps). Over calibrate seeds 0-3 (bench problem):
3000 / 2600 / 2800 / 2700 steps, tau_max 48 / 48 / 51 / 46 in pivot coordinates vs
3300 / 3600 / 5200 / 4900 steps, tau_max 61 / 62 / 97 / 71 sampled directly. Reduced
problems: vectorised 121 k sets/s vs scalar loop 13 k sets/s (x9.2); reduced MCMC naive
2.88 s vs engine 0.23 s (x12.3); naive baseline extrapolated to 3000 steps 43 s (x6.0
the full run; the compiled Eq. 8 path made the scalar baseline faster too). The 10 s
target is met on this loaded machine.

Re-run 2026-12-13 ~08:00 UTC, ``--processes 2 --compare-moves``, load 9.2-10.2 (the
other helpers' jobs): the same chain (3000 steps, tau_max 48.4, R-hat 1.0017, burn 152)
in 46.8 / 53.2 s wall (15.6 ms per step vs 2.4 at 05:33: the load, not the code; the
reduced-problem ratios x6.0 and x11.1 held). The 10 s target could not be re-confirmed
on this machine at that load. ``moves="t-mixture"`` in the same runs: 2100 steps,
tau_max 3.1, N/tau 159, R-hat 1.0002, burn 1600 (the proposal kept being refitted while
walkers from the local-Gaussian starts spread into the posterior's long k_d - eps_gamma
tail), 23.0 / 28.2 s: x2.0 / x1.9 faster than the stretch move; medians and sds agree
within MC error (k_d 81761 vs 81794, eps_gamma sd 0.0128 vs 0.0129).

Before: 22.5 s for 5600 steps, tau_max 102 (03:32 UTC, load ~3.3); the same code at
04:22 UTC (load rising to 3.4) took 89 s, 16 ms per step: every half-step's 64 sets went
through the 2-process pool (pickling the posterior per task). What changed
(calib/reparam.py and calib/problem.py docstrings have the measurements):
(1) the sampler moves in (k_eq(sigma_lo), c, alpha, k_eq(sigma_hi)), the equivalent
stiffnesses at the data's lowest / highest r.m.s. deflection, with the log-Jacobian (same
posterior); tau per parameter on 6000 fixed steps: (57, 48, 62, 63) direct vs
(46, 48, 45, 43) pivots, a 4-D Gaussian through the same engine gives (45, 47, 45, 48).
A single pivot (eps at the geometric-mean deflection, x the Gaussian moment c(alpha))
made it worse: (89, 53, 102, 104). (2) in those coordinates the walkers start from half
the local Gaussian posterior instead of a ball of <= 1e-3 prior sd: the 3-tau burn-in
then holds the whole start-up transient (seeds 1-3: 2700 / 6600 / 4100 steps with the
ball, 2600 / 2800 / 2700 now). (3) per step: one compiled call per batch for the
s.d.o.f. Eq. 8 prediction (validity, eps -> gamma, fixed point), a one-pass log prior
and log-likelihood: 1.1 ms CPU per step (4 x 32 walkers, sampling alone); no pool round
trips for cheap batches and MAP starts (above). (4) checks:
tau with one real FFT over all walkers, rank R-hat and bulk/tail ESS in numpy (arviz's
formulas, equal to 1e-10), diagnostics.check reuses the rule's tau and R-hat, no netCDF
re-read. Not done: 16 walkers per ensemble (0.76 vs 1.14 ms CPU per step) -- with 16 the
stopping rule cycles (tau alternates ~55 / ~270 between checks as the 3-tau burn-in
drops / keeps a slow start-up excursion) and never stops in 6000-20000 steps.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
import warnings

import numpy as np

from calib.models import builtin_spec
from calib.paper import load_bundled
from calib.problem import CalibrationProblem, calibrate
from sim.dataset import ModalTable

LEVELS = [0.05, 0.2, 0.5, 1.0, 2.0]
TRUTH = (8.1e4, 44.7, 2.0, 3.0e8)  # k_d N/m, c N s/m, alpha, gamma N/m^2


def problem():
    ds = load_bundled("sdof-isolator-1")
    t = ModalTable(level_rms_n=LEVELS, mode=[1] * 5, frequency_hz=[39.0] * 5,
                   damping_ratio=[0.068] * 5)
    pb = CalibrationProblem(dataclasses.replace(ds, modal=t),
                            builtin_spec("paper", model_error=False))
    k, c, a, g = TRUTH
    truth = np.array([k, c, a, g * pb.spec.gamma_ref_m ** (a - 1) / k])
    return pb.with_observed(pb.simulate(truth, rng=1)), truth


def _reduced(pb, truth, n_steps=200, n_walkers=32):
    rng = np.random.default_rng(0)
    pts = truth * (1 + 1e-3 * rng.standard_normal((n_steps * 2, n_walkers // 2, 4)))
    lp = pb.log_post
    lp(pts[0])  # compile
    t0 = time.perf_counter()
    for p in pts:
        lp(p)
    t_vec = time.perf_counter() - t0
    t0 = time.perf_counter()
    for p in pts[: max(2, n_steps // 10)]:
        for row in p:
            lp(row[None])
    t_loop = (time.perf_counter() - t0) * (pts.shape[0] / max(2, n_steps // 10))
    return t_vec, t_loop, pts.shape[0] * pts.shape[1]


class _Scalar:
    """Naive baseline log-probability: one parameter set per call (emcee vectorize=False)."""

    def __init__(self, lp):
        self.lp = lp

    def __call__(self, x):
        return float(self.lp.evaluate(x[None])[0][0])


def _reduced_mcmc(pb, truth, n_steps=200, n_ens=4, n_walkers=32):
    """Same MCMC work (n_ens ensembles x n_walkers, n_steps): the naive baseline (one
    emcee sampler per ensemble, scalar log-probability) vs the lock-step engine."""
    import emcee

    from calib.sampling import sample
    rng = np.random.default_rng(2)
    init = truth * (1 + 1e-4 * rng.standard_normal((n_ens, n_walkers, 4)))
    t0 = time.perf_counter()
    for e in range(n_ens):
        st = emcee.State(init[e], random_state=np.random.RandomState(e).get_state())
        emcee.EnsembleSampler(n_walkers, 4, _Scalar(pb.log_post)).run_mcmc(st, n_steps)
    t_naive = time.perf_counter() - t0
    t0 = time.perf_counter()
    sample(pb.log_post, n_steps=n_steps, n_ensembles=n_ens, n_walkers=n_walkers,
           init=init, seed=0, check_every=100)
    return t_naive, time.perf_counter() - t0


def _full(pb, a, reparametrise, moves=None):
    """The timed full run: calibrate() with the benchmark's settings -> (result, wall s,
    (CPU s of this process, CPU s of finished worker processes), warnings)."""
    ex = None
    if a.processes > 1:
        from calib.executors import PoolExecutor
        ex = PoolExecutor(processes=a.processes)
        # workers start up (interpreter, numpy/scipy/numba/calib imports: ~2 s CPU each)
        # before the clock, like this script's own imports; calibrate's work is timed
        ex.map(_ready, range(a.processes))
    c0, k0 = time.process_time(), os.times()
    try:
        with tempfile.TemporaryDirectory() as d, warnings.catch_warnings(record=True) as wl:
            warnings.simplefilter("always")
            t0 = time.perf_counter()
            r = calibrate(pb, d, seed=0, report=False, executor=ex, n_starts=4,
                          n_ensembles=4, n_walkers=32, check_every=a.check_every,
                          reparametrise=reparametrise, moves=moves)
            t_full = time.perf_counter() - t0
            cpu = time.process_time() - c0
    finally:
        if ex is not None:
            ex.close()
    k1 = os.times()
    kids = (k1.children_user - k0.children_user) + (k1.children_system - k0.children_system)
    return r, t_full, (cpu, kids), wl


def _ready(_):
    import calib.problem  # noqa: F401 - what a worker needs for calibrate's tasks
    return os.getpid()


def _print_tau(title, r):
    tau = np.nanmax(r.diagnostics.tau, axis=0)
    print(title + " " + ", ".join(f"{n} {t:.1f}" for n, t in
                                 zip(r.diagnostics.names, tau, strict=True)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--processes", type=int, default=1,
                    help="worker processes for walker chunks (default 1: serial)")
    ap.add_argument("--check-every", type=int, default=100,
                    help="steps between convergence checks (tau, R-hat; default 100)")
    ap.add_argument("--compare-coordinates", action="store_true",
                    help="also run the full calibration sampling (k_d, c, alpha, eps_gamma) "
                         "directly (reparametrise=False) and print its tau per parameter")
    ap.add_argument("--compare-moves", action="store_true",
                    help="also run the full calibration with moves='t-mixture' "
                         "(independence t 0.8 + stretch 0.2, calib.sampling.indep)")
    a = ap.parse_args(argv)
    pb, truth = problem()
    t_vec, t_loop, n = _reduced(pb, truth)
    print(f"reduced problem ({n} log-posterior evaluations = 200 steps x 32 walkers):")
    print(f"  vectorised (16 sets per call): {t_vec:8.3f} s   "
          f"({n / t_vec:9.0f} sets/s)")
    print(f"  scalar loop (baseline)       : {t_loop:8.3f} s   "
          f"({n / t_loop:9.0f} sets/s)   speed-up x{t_loop / t_vec:.1f}")
    t_naive, t_fast = _reduced_mcmc(pb, truth)
    print("reduced MCMC (4 ensembles x 32 walkers x 200 steps):")
    print(f"  naive (emcee per ensemble, scalar log-prob): {t_naive:7.2f} s")
    print(f"  lock-step engine (one batch per half-step) : {t_fast:7.2f} s   "
          f"speed-up x{t_naive / t_fast:.1f}")
    r, t_full, cpu, wl = _full(pb, a, reparametrise=True)
    s = r.summary
    print(f"full calibration (MAP + MCMC to the stopping rule, 4 ensembles x 32 walkers, "
          f"{s['diagnostics']['n_steps']} steps, converged={s['diagnostics']['converged']}): "
          f"{t_full:.1f} s wall (target <= 10 s), CPU {cpu[0]:.1f} s this process + "
          f"{cpu[1]:.1f} s worker processes; load average {os.getloadavg()[0]:.1f}")
    d = s["diagnostics"]
    print(f"  tau_max {d['tau_max']:.1f} steps, N/tau {d['n_over_tau']:.1f} (rule >= 50), "
          f"R-hat max {max(d['r_hat'].values()):.4f} (rule < 1.01), burn {d['burn']}")
    _print_tau("  tau per parameter (max over ensembles), pivot coordinates sampled:", r)
    if a.compare_coordinates:
        r0, t0_, cpu0, _ = _full(pb, a, reparametrise=False)
        d0 = r0.summary["diagnostics"]
        print(f"  same run sampling (k_d, c, alpha, eps_gamma) directly: {d0['n_steps']} "
              f"steps, tau_max {d0['tau_max']:.1f}, {t0_:.1f} s wall, CPU {cpu0[0]:.1f} s")
        _print_tau("  tau per parameter (max over ensembles), direct coordinates:", r0)
    if a.compare_moves:
        r1, t1_, cpu1, _ = _full(pb, a, reparametrise=True, moves="t-mixture")
        d1 = r1.summary["diagnostics"]
        print(f"  same run, moves='t-mixture': {d1['n_steps']} steps "
              f"(converged={d1['converged']}), tau_max {d1['tau_max']:.1f}, N/tau "
              f"{d1['n_over_tau']:.1f}, R-hat max {max(d1['r_hat'].values()):.4f}, burn "
              f"{d1['burn']}, {t1_:.1f} s wall (x{t_full / t1_:.2f} vs stretch), CPU "
              f"{cpu1[0]:.1f} s")
        for n_ in pb.space.names:
            p0, p1 = s["parameters"][n_], r1.summary["parameters"][n_]
            print(f"    {n_:<10} median stretch {p0['median']:<10.5g} t-mixture "
                  f"{p1['median']:<10.5g} sd {p0['sd']:<9.3g} {p1['sd']:<9.3g}")
    print(f"  per step (4 ensembles): {1e3 * t_full / d['n_steps']:.2f} ms; naive baseline "
          f"extrapolated to {d['n_steps']} steps: {t_naive * d['n_steps'] / 200:.1f} s "
          f"(x{t_naive * d['n_steps'] / 200 / t_full:.1f} slower than the full run)")
    for j, n_ in enumerate(pb.space.names):
        p = s["parameters"][n_]
        print(f"  {n_:<10} truth {truth[j]:<10.4g} median {p['median']:<10.4g} "
              f"90 % [{p['q05']:.4g}, {p['q95']:.4g}]")
    for w in wl:
        print(f"  warning: {str(w.message).splitlines()[0]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
