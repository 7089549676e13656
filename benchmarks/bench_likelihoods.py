"""Benchmark: full posteriors with the spectral and time-domain likelihoods on 32-s records,
run to the sampler's stopping rule.

Problem: the virtual s.d.o.f. rig with the Eq. 8 isolator (k_d = 81 kN/m, c = 44.6 N s/m,
alpha = 2, gamma = 1.2e8 N/m^2: ~3 % f_n shift at the top level), five random runs at the
Table 2 levels, 32 s each at 256 Hz, accelerometer noise 2 mm/s^2.

For each likelihood (spectral linearised -- the default --, time domain at its default
integration rate, optionally spectral simulated): MAP + Laplace covariance
(``calib.laplace.laplace``: L-BFGS-B in log gamma + Newton polish, batched finite
differences over the pool, started at the truth x (1 + 1e-3): one start, not calibrate's
multi-start search), then ``calib.sampling.sample`` to its stopping rule (>= 50 tau past
a burn-in of >= 3 tau, tau stable to 5 %, R-hat < 1.01 across 2 ensembles) in the
sampling coordinates of ``calib.reparam`` (as ``calibrate``). Moves (``--moves``):
``laplace-t`` (default; as ``calibrate(moves="laplace-t")``) = ``calib.sampling.laplace_t``:
the Laplace fit of the density the walkers sample (sampling coordinates, Jacobian
included), ``IndependenceT`` at it (t, 5 dof, scale 1.25) fixed for the run, 0.8 +
stretch 0.2, walkers started from half its sd; ``t-mixture``: the proposal fitted to the
walkers (started from half the first Laplace Gaussian). Printed: steps, burn, tau_max,
N/tau, R-hat, bulk ESS, sets, wall time, and the serial cost of one set measured just
before (wall / (sets x that) = the parallel factor; the portable number under load).
Target: <= 3 min each on 2 cores.

Baselines in the same run: (1) the sampler -- the linearised row again with the stretch
move alone (2 n_free walkers), same rule; (2) the model -- the naive scalar
log-probability (one parameter set at a time, scipy reference integrator) against the
compiled batch on one 2-s level; the naive time-domain posterior is extrapolated as
(time-domain sets) x (stretch / mixture sets) x (naive cost per set).

Usage: python benchmarks/bench_likelihoods.py [--rows lin,td,sim] [--processes 2]
[--walkers W] [--moves laplace-t|t-mixture]

Measured 2026-12-13 13:23-13:31 UTC, the other study paused, ``--rows td,lin --processes 2
--walkers 4 --no-stretch-reference`` (default moves: ``laplace-t``):
- time domain: r = 16 (MAP check 16 -> 16, 0.034); MAP 32.3 s (the L-BFGS-B + Newton
  polish + Hessian in log gamma 24.1 s, the Laplace-t fit in the sampling coordinates
  8.2 s); converged at 300 steps (burn 16), tau_max 5.1, N/tau 55.7, R-hat 1.0057, ESS
  >= 659, acceptance 0.57, 2400 sets, 120.4 s; **total 152.7 s: target (<= 180 s) met**.
  Medians within 1.2 posterior sd of the truth. The same with ``--processes 1``: 155.8 s
  (the compiled batch already runs its sets on both cores in threads, so a 2-process pool
  buys nothing here: wall / (sets x in-process cost) = 1.08 with the pool).
  What changed (from 330 s / 7800 sets): the Laplace mode. L-BFGS-B stops on a relative
  reduction of -log f (~2e-9 of ~1e5 here) and left the mode 1.64 posterior sd (whitened)
  short along the alpha-gamma ridge; the proposal centred there accepted 0.27. Newton
  steps (``calib.laplace.laplace(polish=True)``) moved it back (+1.4 in log density);
  the covariance was already right (a quadratic fit of log p to 240 proposal draws gave
  precision eigenvalues 0.97-1.02 in the old Laplace's whitened coordinates).
- spectral linearised: 300 steps, tau_max 2.6, acceptance 0.61, 2400 sets, 11.8 s total.
- bench_calibrate.py --processes 2 (modal table), same session: 6.3 s (<= 10 s met).

Earlier (session 4, before the polish; default moves then: the Laplace Gaussian carried to
the sampling coordinates by the Jacobian, fixed):
Measured 2026-12-13 11:21-11:35 UTC, the other study paused (load 3-4 decaying),
``--rows td,lin --processes 2 --walkers 4 --no-stretch-reference`` (default moves), after
the time-domain default became one order-4 integration (stateless isolators) and the rate
is re-checked at the MAP:
- time domain: "auto" r = 16 at the defaults (changes r = 1..16: 647, 23.9, 1.27, 0.122,
  0.015), MAP check 16 -> 16 (0.034); MAP 17.8 s; converged at 975 steps (burn 55),
  tau_max 17.7, N/tau 52.1, R-hat 1.0057, ESS >= 423, acceptance 0.27, 7800 sets, 312 s;
  total 330 s at 59.5 ms per set serial (parallel factor 0.67) -- target NOT met. The
  order-3 Richardson pair would have needed r = 16 (+32) here too (0.23 at r = 8 at the
  truth), ~3x the cost per set. ``--no-reparam`` (theta sampled directly): 1375 steps,
  tau 25.7, acceptance 0.26, 514 s -- the pivot coordinates are not what limits the
  Laplace proposal. Its marginal sds match the posterior's to 2-7 %, but alpha and gamma
  are correlated to ~1 - 1e-4 (curvatures along the axes 1e4 x the marginal precision):
  the proposal's thin direction is what the acceptance is sensitive to.
- spectral linearised: 200 steps, tau_max 2.8, acceptance 0.58, 1600 sets, 7.2 s total.

Earlier (2 cores shared with ~5 agents' jobs, load 9-15 throughout):
08:20-08:46 UTC, ``--rows td,lin --processes 2 --walkers 4`` (default moves):
- spectral linearised: converged at 200 steps (burn 9), tau_max 2.8, N/tau 67.5, R-hat
  1.0045, bulk ESS >= 483, acceptance 0.58, 1600 sets, 14.5 s total (MAP 1.2 s) -- target
  met. Stretch-move reference, same rule, 2 x 8 walkers: 3075 steps, tau_max 57.7, ESS
  >= 801, 49200 sets, 317 s: x31 fewer sets (x19 per effective sample), x22 wall.
- time domain (auto: r = 8 + 16, extrapolated; step-halving changes 0.77 at r = 4, 0.088
  at r = 8 vs tol 0.1, so no lower pair passes): converged at 975 steps (burn 55), tau_max
  18.1, N/tau 50.9, R-hat 1.0083, ESS >= 417, acceptance 0.27 (the Laplace t fits this
  posterior worse in the sampling coordinates), 7800 sets, 1033 s + MAP 106 s = 1139 s
  at load 11.6 with a serial cost of 279 ms per set measured in the same run (84 ms at
  06:46, load ~3); wall / (sets x serial cost) = 0.47, i.e. the 2 processes did split
  the batches. Scaled to the 84 ms per set: ~340 s -- the 3-min target is NOT met.
  07:53 run, ``--moves t-mixture`` (q fitted to the walkers): 725 steps (burn 400),
  tau_max 3.3, N/tau 98, R-hat 1.0079, acceptance 0.46, 5800 sets, 1351 s at 191 ms per
  set (parallel factor 1.09: no gain from the pool at load 15).
- model baseline: naive scalar scipy 2278 ms vs compiled 0.34 ms per set on one 2-s level
  (x6674); naive time-domain posterior extrapolated ~12000 h.

Before (06:46 UTC, load ~3): 300 FIXED steps x 12 walkers, one ensemble, theta sampled
directly: spectral linearised 9.7 s, simulated 169 s, time domain 303 s -- not posteriors
by the rule (the stretch move's tau there is ~270: 07:10 UTC run of this script, 2 x 8
walkers, 5000 steps not converged).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from calib.diagnostics import ess, rhat_ensembles
from calib.laplace import laplace
from calib.likelihood.spectral import SpectralLikelihood
from calib.likelihood.timedomain import TimeDomainLikelihood
from calib.posterior import LogPosterior
from calib.reparam import TransformedPosterior
from calib.sampling import laplace_t, sample
from calib.space import ParameterSpace
from sim.effects import Prior, paper_model
from sim.integrate import simulate
from sim.virtual_rig import simulate_plan

TRUTH = {"k_d": 81e3, "c": 44.6, "alpha": 2.0, "gamma": 1.2e8}
LEVELS = [0.0128, 0.0862, 0.1577, 0.2937, 0.8842]
NOISE = 2e-3
M1 = 1.33
PRIORS = {"k_d": Prior("uniform", (5e4, 1.2e5)), "c": Prior("uniform", (10.0, 100.0)),
          "alpha": Prior("uniform", (1.5, 3.0)), "gamma": Prior("uniform", (0.0, 1e9)),
          "sigma_a1": Prior("halfnormal", (0.01,))}


def _plan(duration):
    return {"format": "isocal-rig-plan/1", "name": "bench", "seed": 11,
            "rig": {"kind": "sdof", "m1_kg": M1},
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


def _pivots(names, x):
    """calib.reparam's sampling coordinates (as ``calibrate`` uses them): equivalent
    stiffnesses at the r.m.s. deflections of the linear model (the MAP's k_d, c) at the
    lowest and highest force level (white force in the plan's band)."""
    from calib.likelihood.modal_predict import _sdof_variance
    from calib.reparam import PowerLawPivots

    k, c = x[names.index("k_d")], x[names.index("c")]
    lo, hi = 0.0, 100.0
    sig = [np.sqrt(_sdof_variance(k, c, M1, F**2 / (hi - lo), 2 * np.pi * lo,
                                  2 * np.pi * hi)) for F in (LEVELS[0], LEVELS[-1])]
    return PowerLawPivots(names.index("k_d"), names.index("alpha"), names.index("gamma"),
                          float(sig[0]), float(sig[1]), None)


def _half_laplace(z, cov, lg, n, rng, lp):
    """n walkers from the Laplace Gaussian at half its sd, correlations included (as
    ``calibrate`` starts from half the local Gaussian), in the MAP's coordinates (log
    gamma), redrawn where the log posterior is not finite."""
    L = np.linalg.cholesky(0.25 * cov)
    out = np.empty((n, z.size))
    todo = np.arange(n)
    for _ in range(100):
        t = z + rng.standard_normal((todo.size, z.size)) @ L.T
        t[:, lg] = np.exp(t[:, lg])
        ok = np.isfinite(lp.evaluate(t)[0])
        out[todo[ok]] = t[ok]
        todo = todo[~ok]
        if todo.size == 0:
            return out
    raise RuntimeError("no finite start positions from the Laplace Gaussian")


def _posterior(name, lik, a, moves="t-mixture", ex=None):
    """MAP + Laplace, then ``calib.sampling.sample`` to its stopping rule (>= 50 tau past a
    burn-in of >= 3 tau, tau stable, R-hat < 1.01 across ``a.ensembles`` ensembles),
    walkers started from half the Laplace sd. Returns (wall s, sets evaluated, result)."""
    names = lik.param_names
    truth = np.array([TRUTH.get(n, NOISE / np.sqrt(2)) for n in names])
    lg = np.array([n == "gamma" for n in names])  # MAP in log gamma: straight ridge

    def f(z):
        t = np.array(z, float)
        t[:, lg] = np.exp(t[:, lg])
        if ex is None or t.shape[0] < 2:
            return lik.log_likelihood(t)
        # the FD gradient / Hessian batches over the pool too (the sampler's batches do)
        return np.concatenate(ex.map(lik.log_likelihood,
                                     np.array_split(t, min(ex.n_workers, t.shape[0]))))

    z0 = np.where(lg, np.log(truth), truth * (1 + 1e-3))
    t0 = time.perf_counter()
    z, cov, nfev = _map(f, z0, np.where(lg, 0.1, truth * 1e-2))
    t_map = time.perf_counter() - t0
    x = z.copy()
    x[lg] = np.exp(z[lg])
    prep = lik.prepare_at(x)  # as calibrate: numerics re-checked at the MAP
    if prep:
        print(f"  {name}: integration rate re-checked at the MAP: "
              f"{prep['oversample_before']} -> {prep['oversample']} ({prep['reason']}; "
              f"step-halving changes {[[r, round(c, 3)] for r, c in prep['changes']]})")
    sd = np.sqrt(np.diag(cov)) * np.where(lg, x, 1.0)
    space = ParameterSpace([(n, PRIORS[n]) for n in names], order=names)
    lp = LogPosterior(space, lik)
    nw = a.walkers or 2 * len(names)
    if moves is None:  # the stretch move alone needs >= 2 n_free walkers (emcee's advice)
        nw = max(nw, 2 * len(names))
    init = np.stack([_half_laplace(z, cov, lg, nw, np.random.default_rng(a.seed + e), lp)
                     for e in range(a.ensembles)])
    tr = None if a.no_reparam else _pivots(names, x)
    label = moves or "stretch"
    t_lap = 0.0
    if moves == "laplace-t":  # as calibrate(moves="laplace-t"): the package's function
        t2 = time.perf_counter()
        lp_z = lp if tr is None else TransformedPosterior(lp, tr)
        zi = init if tr is None else tr.to_sampling(init)
        out = laplace_t(lp_z, x if tr is None else
                        tr.to_sampling(x), 2.0 * np.std(zi.reshape(-1, x.size), axis=0),
                        n_ensembles=a.ensembles, n_walkers=nw, rng=a.seed, executor=ex)
        moves, zs, _ = out
        init = zs if tr is None else tr.to_model(zs)[0]
        t_lap = time.perf_counter() - t2
        t_map += t_lap
    t_set = np.inf  # serial cost of one set at this moment's load (same-run reference)
    for _ in range(2):
        t1 = time.perf_counter()
        lp.evaluate(init[0])
        t_set = min(t_set, (time.perf_counter() - t1) / nw)
    t1 = time.perf_counter()
    res = sample(lp, space, n_walkers=nw, n_ensembles=a.ensembles, init=init,
                 seed=a.seed, store_blobs=True, moves=moves, check_every=a.check_every,
                 max_steps=a.max_steps, executor=ex, transform=tr)
    t_mc = time.perf_counter() - t1
    d = res.flat_samples()
    tmax = float(np.nanmax(res.tau))
    ch = res.get_chain()
    rh = np.max(rhat_ensembles(ch))
    es = np.min(ess(ch))
    print(f"\n{name} [moves={label}]: {lik.n_obs} pointwise terms; MAP "
          f"{t_map:.1f} s ({nfev} batched likelihood calls; Laplace-t fit in the sampling "
          f"coordinates {t_lap:.1f} s); emcee {a.ensembles} x {nw} "
          f"walkers: converged={res.converged} at {res.n_steps} steps (burn {res.burn}), "
          f"tau_max {tmax:.1f}, N/tau {(res.n_steps - res.burn) / tmax:.1f}, R-hat max "
          f"{rh:.4f}, bulk ESS min {es:.0f}, acceptance "
          f"{np.mean(res.acceptance_fraction):.2f}, {lp.counts.n_evals} sets, "
          f"{t_mc:.1f} s; total {t_map + t_mc:.1f} s\n  serial cost per set now "
          f"{t_set * 1e3:.1f} ms: sets x that = {lp.counts.n_evals * t_set:.1f} s, wall / "
          f"that = {t_mc / (lp.counts.n_evals * t_set):.2f}; load average "
          f"{os.getloadavg()[0]:.1f}")
    for j, n in enumerate(names):
        med, sd_ = np.median(d[:, j]), np.std(d[:, j])
        print(f"  {n:9s} truth {truth[j]:12.6g}  median {med:12.6g}  sd {sd_:10.3g}  "
              f"(median - truth)/sd {(med - truth[j]) / sd_:+6.2f}  Laplace sd "
              f"{sd[j]:10.3g}")
    return t_map + t_mc, lp.counts.n_evals, res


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
    ap.add_argument("--walkers", type=int, default=0, help="per ensemble (0: 2 n_free)")
    ap.add_argument("--ensembles", type=int, default=2)
    ap.add_argument("--check-every", type=int, default=25)
    ap.add_argument("--max-steps", type=int, default=5000)
    ap.add_argument("--processes", type=int, default=2,
                    help="worker processes for the walker batches (1: serial)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--moves", default="laplace-t", choices=["laplace-t", "t-mixture"],
                    help="laplace-t: calib.sampling.laplace_t (IndependenceT fixed at the "
                         "Laplace fit in the sampling coordinates) + stretch 0.2; "
                         "t-mixture: fitted to the walkers")
    ap.add_argument("--rows", default="lin,td,sim",
                    help="comma list of lin (spectral linearised), td, sim (spectral "
                         "simulated)")
    ap.add_argument("--no-reparam", action="store_true",
                    help="sample theta itself, not calib.reparam's pivot coordinates")
    ap.add_argument("--no-stretch-reference", action="store_true",
                    help="skip the stretch-move run of the linearised row")
    a = ap.parse_args(argv)
    rows = set(a.rows.split(","))
    ex = None
    if a.processes > 1:
        from calib.executors import PoolExecutor
        ex = PoolExecutor(processes=a.processes)
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load average "
          f"{os.getloadavg()[0]:.1f}, {a.processes} processes")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ds = simulate_plan(_plan(32.0), Path(tmp) / "bench32")[0]
        ds2 = simulate_plan(_plan(2.0), Path(tmp) / "bench2")[0]
        print(f"virtual rig: 5 x 32 s + 5 x 2 s records in {time.perf_counter() - t0:.1f} s")
        if "td" in rows:
            # the default integration rate ("auto": Richardson-extrapolated, converged
            # against the noise) -- what a user gets; the plain 4x is biased on such data
            td = TimeDomainLikelihood.from_dataset(ds, paper_model(), decimate=2)
            print(f"time domain: oversample {td.sim.r} (extrapolated: "
                  f"{td.sim.extrapolate}; step-halving changes "
                  f"{td.sim.oversample_check.get('changes')})")
            td.log_likelihood(np.array([[*TRUTH.values(), NOISE]]))  # compile
            out["td"] = _posterior("time domain (compiled batch simulation)", td, a,
                                   moves=a.moves, ex=ex)
        if "lin" in rows:
            spec = SpectralLikelihood.from_dataset(ds, paper_model(),
                                                   frf_method="linearized")
            out["lin"] = _posterior("spectral, frf_method='linearized' (default)", spec,
                                    a, moves=a.moves, ex=ex)
            if not a.no_stretch_reference:
                out["lin_stretch"] = _posterior("spectral, frf_method='linearized'", spec,
                                                a, moves=None, ex=ex)
        if "sim" in rows:
            spec = SpectralLikelihood.from_dataset(ds, paper_model(),
                                                   frf_method="simulated")
            spec.log_likelihood(np.array([list(TRUTH.values())]))  # compile
            out["sim"] = _posterior("spectral, frf_method='simulated'", spec, a,
                                    moves=a.moves, ex=ex)
        t_naive, t_fast = _naive_vs_compiled(ds2)
    if ex is not None:
        ex.close()
    scale = 32.0 / 2.0 * 5  # 5 levels of 32 s vs one 2-s level
    print(f"\nbaseline, one 2-s level per parameter set: naive scalar scipy reference "
          f"{t_naive * 1e3:.1f} ms, compiled batch {t_fast * 1e3:.2f} ms per set: "
          f"ratio {t_naive / t_fast:.0f}x")
    if "lin" in out and "lin_stretch" in out:
        (tm, nm, rm), (ts, ns, rs) = out["lin"], out["lin_stretch"]
        print(f"sampler (same posterior, same rule): stretch {rs.n_steps} steps / {ns} sets"
              f" / {ts:.1f} s vs t-mixture {rm.n_steps} steps / {nm} sets / {tm:.1f} s: "
              f"x{ns / nm:.1f} fewer sets, x{ts / tm:.1f} wall")
    if "td" in out:
        t_t, n_t, _ = out["td"]
        ratio = out["lin_stretch"][1] / out["lin"][1] if "lin_stretch" in out else 1.0
        print(f"naive time-domain posterior (scalar scipy, stretch move; extrapolated: "
              f"{n_t} sets x {ratio:.1f} (stretch / mixture sets, linearised row) x "
              f"{t_naive * scale:.2f} s): {n_t * ratio * t_naive * scale / 3600:.0f} h vs "
              f"{t_t:.0f} s measured: x{n_t * ratio * t_naive * scale / t_t:.0f}")
    print("targets (<= 180 s, to the stopping rule): "
          + ", ".join(f"{k} {v[0]:.0f} s (converged={v[2].converged})"
                      for k, v in out.items()))


if __name__ == "__main__":
    main()
