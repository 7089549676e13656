"""Benchmark: full posteriors with the spectral and time-domain likelihoods on 32-s records.

Problem: the virtual s.d.o.f. rig with the Eq. 8 isolator (k_d = 81 kN/m, c = 44.6 N s/m,
alpha = 2, gamma = 1.2e8 N/m^2: ~3 % f_n shift at the top level), five random runs at the
Table 2 levels, 32 s each at 256 Hz, accelerometer noise 2 mm/s^2.

For each likelihood (the spectral one with both model FRFs, simulated and linearised):
MAP + Laplace covariance (BFGS in log gamma with batched finite-difference gradients),
then emcee (one ensemble, started in a ball of half the Laplace sd), timed end to end; the
posterior medians and sds are printed against the truth. Target: <= 3 min each on 2 cores.

Baseline (same run, reduced problem: one level, 2-s record): the naive scalar
log-probability -- one parameter set at a time, the scipy reference integrator
(``method="reference"``) -- against the compiled batched simulation of the time-domain
likelihood; the ratio is printed and used to extrapolate the naive cost of the full run.

Usage: python benchmarks/bench_likelihoods.py [--steps N] [--walkers W]

Measured 2026-12-13 06:46 UTC (2 cores, load ~3 from a parallel test run): spectral
linearised 9.7 s, simulated 169 s; time domain at its default integration rate (auto:
Richardson, r = 8 and 16) 303 s -- over the 180 s target (it was 128 s at the plain 4x,
which is biased on converged data); naive scipy baseline 7648x slower per set. These are
300 fixed steps x 12 walkers, not the 50-tau stopping rule.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from calib.laplace import laplace
from calib.likelihood.spectral import SpectralLikelihood
from calib.likelihood.timedomain import TimeDomainLikelihood
from calib.posterior import LogPosterior
from calib.sampling import initial_ball, sample
from calib.space import ParameterSpace
from sim.effects import Prior, paper_model
from sim.integrate import simulate
from sim.virtual_rig import simulate_plan

TRUTH = {"k_d": 81e3, "c": 44.6, "alpha": 2.0, "gamma": 1.2e8}
LEVELS = [0.0128, 0.0862, 0.1577, 0.2937, 0.8842]
NOISE = 2e-3
PRIORS = {"k_d": Prior("uniform", (5e4, 1.2e5)), "c": Prior("uniform", (10.0, 100.0)),
          "alpha": Prior("uniform", (1.5, 3.0)), "gamma": Prior("uniform", (0.0, 1e9)),
          "sigma_a1": Prior("halfnormal", (0.01,))}


def _plan(duration):
    return {"format": "isocal-rig-plan/1", "name": "bench", "seed": 11,
            "rig": {"kind": "sdof", "m1_kg": 1.33},
            "isolator": {"effects": ["linear_spring", "viscous_damper",
                                     "power_law_stiffness"], "params": TRUTH},
            "sensors": [{"name": "f1", "quantity": "force", "at": "m1", "noise_rms": 0.0},
                        {"name": "a1", "quantity": "acceleration", "at": "m1",
                         "noise_rms": NOISE}],
            "runs": [{"type": "random", "levels": LEVELS, "duration_s": duration,
                      "sample_rate_hz": 256.0, "band_hz": [0.0, 100.0]}]}


def _map(f, x0, scale):
    """MAP + Laplace covariance (``calib.laplace.laplace``) and the batched calls it took."""
    n = [0]

    def counted(x):
        n[0] += 1
        return f(x)

    r = laplace(counted, x0, scale, refine=2)
    return r.x, r.cov, n[0]


def _posterior(name, lik, n_walkers, n_steps, seed=0):
    names = lik.param_names
    truth = np.array([TRUTH.get(n, NOISE / np.sqrt(2)) for n in names])
    lg = np.array([n == "gamma" for n in names])  # MAP in log gamma: straight ridge

    def f(z):
        t = np.array(z, float)
        t[:, lg] = np.exp(t[:, lg])
        return lik.log_likelihood(t)

    z0 = np.where(lg, np.log(truth), truth * (1 + 1e-3))
    t0 = time.perf_counter()
    z, cov, nfev = _map(f, z0, np.where(lg, 0.1, truth * 1e-2))
    t_map = time.perf_counter() - t0
    x = z.copy()
    x[lg] = np.exp(z[lg])
    sd = np.sqrt(np.diag(cov)) * np.where(lg, x, 1.0)
    space = ParameterSpace([(n, PRIORS[n]) for n in names], order=names)
    lp = LogPosterior(space, lik)
    init = initial_ball(x, 0.5 * sd, n_walkers, rng=seed, space=space, log_post=lp)[None]
    t1 = time.perf_counter()
    res = sample(lp, space, n_walkers=n_walkers, n_ensembles=1, n_steps=n_steps,
                 burn=n_steps // 3, init=init, seed=seed, store_blobs=True)
    t_mc = time.perf_counter() - t1
    d = res.flat_samples()
    print(f"\n{name}: {lik.n_obs} pointwise terms; MAP {t_map:.1f} s ({nfev} batched "
          f"likelihood calls), "
          f"emcee {n_walkers} walkers x {n_steps} steps {t_mc:.1f} s "
          f"(acceptance {np.mean(res.acceptance_fraction):.2f}); total "
          f"{t_map + t_mc:.1f} s")
    for j, n in enumerate(names):
        med, sd = np.median(d[:, j]), np.std(d[:, j])
        print(f"  {n:9s} truth {truth[j]:12.6g}  median {med:12.6g}  sd {sd:10.3g}  "
              f"(median - truth)/sd {(med - truth[j]) / sd:+6.2f}")
    return t_map + t_mc, lp.counts.n_evals


def _naive_vs_compiled(ds_short):
    """Per-set cost of one log-likelihood on one 2-s level: scalar scipy reference vs
    the compiled batch (16 sets per call)."""
    lik = TimeDomainLikelihood.from_dataset(ds_short, paper_model(), oversample=4,
                                            decimate=2, runs=[4])
    th = np.array([[*TRUTH.values(), NOISE / np.sqrt(2)]])
    lik.log_likelihood(th)  # compile
    t0 = time.perf_counter()
    lik.log_likelihood(np.repeat(th, 16, axis=0))
    t_fast = (time.perf_counter() - t0) / 16
    run = lik.runs[0]
    st = lik.sim.structure(th)
    u, n_pre = lik.sim._fine[0]
    t0 = time.perf_counter()
    for _ in range(2):  # naive: one set at a time, scipy solve_ivp
        s = simulate(st, paper_model(), th[0, :4], u, 4 * run.fs_hz, method="reference",
                     record=("a",))
        y = s.a[n_pre:, 0]
        r = run.responses["a1"] - y[::4][:run.n_samples]
        _ = -0.5 * np.sum(r**2) / th[0, 4] ** 2
    t_naive = (time.perf_counter() - t0) / 2
    return t_naive, t_fast


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--walkers", type=int, default=12)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ds = simulate_plan(_plan(32.0), Path(tmp) / "bench32")[0]
        ds2 = simulate_plan(_plan(2.0), Path(tmp) / "bench2")[0]
        print(f"virtual rig: 5 x 32 s + 5 x 2 s records in {time.perf_counter() - t0:.1f} s")
        spec = SpectralLikelihood.from_dataset(ds, paper_model(), frf_method="linearized")
        t_l, _ = _posterior("spectral, frf_method='linearized' (default; Student-t)", spec,
                            a.walkers, a.steps)
        spec = SpectralLikelihood.from_dataset(ds, paper_model(), frf_method="simulated")
        spec.log_likelihood(np.array([list(TRUTH.values())]))  # compile outside timing
        t_s, _ = _posterior("spectral, frf_method='simulated' (Student-t)", spec,
                            a.walkers, a.steps)
        # the default integration rate ("auto": Richardson-extrapolated, converged against the
        # noise) -- what a user gets; the plain 4x model is biased on converged data
        td = TimeDomainLikelihood.from_dataset(ds, paper_model(), decimate=2)
        print(f"time domain: oversample {td.sim.r} (extrapolated: {td.sim.extrapolate})")
        td.log_likelihood(np.array([[*TRUTH.values(), NOISE]]))  # compile outside timing
        t_t, n_t = _posterior("time domain (compiled batch simulation, 1024 Hz)", td,
                              a.walkers, a.steps)
        t_naive, t_fast = _naive_vs_compiled(ds2)
    scale = 32.0 / 2.0 * 5  # 5 levels of 32 s vs one 2-s level
    print(f"\nbaseline, one 2-s level per parameter set: naive scalar scipy reference "
          f"{t_naive * 1e3:.1f} ms, compiled batch {t_fast * 1e3:.2f} ms per set: "
          f"ratio {t_naive / t_fast:.0f}x")
    print(f"  extrapolated naive cost of the time-domain run ({n_t} sets): "
          f"{n_t * t_naive * scale / 60:.0f} min vs {t_t / 60:.1f} min measured")
    print(f"targets (<= 180 s): spectral {t_s:.0f} s (linearised {t_l:.0f} s), "
          f"time domain {t_t:.0f} s")


if __name__ == "__main__":
    main()
