"""Simulation-based calibration (Talts et al. 2018) of the modal-table likelihood + sampler.

For r = 1..R: draw theta_r from the prior, simulate a modal table y_r from the likelihood's
sampling distribution (the model's f_n, zeta at the design's levels + Gaussian noise of the
table sd), sample the posterior p(theta | y_r) with the ensemble sampler, and record the
rank of theta_r among L thinned posterior draws. If likelihood, priors and sampler are
consistent, each rank is uniform on {0..L} and every central q-interval covers theta_r
with probability q. Deviations diagnose: a U-shaped histogram -- posteriors too narrow
(over-confident); a hump -- too wide; a slope -- biased.

Design (default): the s.d.o.f. rig of sdof-isolator-1 (m1 = 1.330 kg) at Table 2's five
levels, the linear isolator (k_d, c), priors log-uniform k_d in [5e4, 1.2e5] N/m and c in
[20, 80] N s/m (every draw an underdamped, valid model), no model-error scale (the data
are generated without one). Walkers start from a moment estimate of the simulated data
(k = m1 (2 pi mean f)^2, c = 2 mean(zeta) sqrt(k m1)): a function of y only, never of
theta_r.

Replicates are independent and mapped over ``calib.executors`` (serial, process pool or a
Dask client), so the study scales out: ``python studies/sbc_modal.py --reps 200
--processes 2 --out out/sbc``; it prints the 50 % / 90 % coverage per parameter with its
binomial 99 % band and writes ``rank_histograms.png``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from calib.executors import as_executor
from calib.models import parse_model_spec
from calib.paper import load_bundled
from calib.problem import CalibrationProblem
from calib.sampling import initial_ball, sample

__all__ = ["SbcResult", "default_problem", "run_sbc", "coverage_band", "main"]

SPEC = {"model": {"builtin": "linear"},
        "free": {"k_d": {"prior": "log-uniform", "args": [5e4, 1.2e5]},
                 "c": {"prior": "log-uniform", "args": [20.0, 80.0]}},
        "model_error": {"enabled": False}}


def default_problem() -> CalibrationProblem:
    """The default SBC design (module docstring)."""
    return CalibrationProblem(load_bundled("sdof-isolator-1"), parse_model_spec(SPEC))


def moment_start(problem, y) -> np.ndarray:
    """Linear s.d.o.f. moment estimate (k_d, c) from simulated data y (no theta used)."""
    m = float(problem.rig.m1)
    k = m * (2 * np.pi * np.mean(y["f"])) ** 2
    c = 2 * np.mean(y["zeta"]) * np.sqrt(k * m)
    return np.array([k, c])


@dataclass
class _Replicate:
    """One SBC replicate (picklable): prior draw, simulation, MCMC, ranks."""

    problem: CalibrationProblem
    n_draws: int
    n_walkers: int
    n_steps: int
    burn: int

    def __call__(self, seed):
        rng = np.random.default_rng(seed)
        pb = self.problem
        theta = pb.space.sample_prior(1, rng)[0]
        y = pb.simulate(theta, rng)
        rp = pb.with_observed(y)
        start = moment_start(pb, y)
        start = np.clip(start, *pb.space.bounds.T)
        scale = 1e-3 * np.abs(start)
        init = initial_ball(start, scale, self.n_walkers, rng, pb.space, rp.log_post)[None]
        res = sample(rp.log_post, n_walkers=self.n_walkers, n_ensembles=1,
                     n_steps=self.n_steps, burn=self.burn, init=init, seed=rng,
                     store_blobs=False)
        draws = res.get_chain(discard=self.burn)[0]  # (D, W, P)
        flat = draws.reshape(-1, draws.shape[-1])
        pick = np.linspace(0, flat.shape[0] - 1, self.n_draws).round().astype(int)
        d = flat[pick]
        ranks = np.sum(d < theta, axis=0)
        q = np.quantile(flat, [0.05, 0.25, 0.75, 0.95], axis=0)
        in50 = (q[1] <= theta) & (theta <= q[2])
        in90 = (q[0] <= theta) & (theta <= q[3])
        return theta, ranks, in50, in90


@dataclass
class SbcResult:
    """Per replicate r and parameter j: theta (R, P), ranks (R, P) in 0..L, in50/in90
    (R, P) bool; names; n_draws L."""

    names: tuple[str, ...]
    theta: np.ndarray
    ranks: np.ndarray
    in50: np.ndarray
    in90: np.ndarray
    n_draws: int

    def coverage(self, q: float) -> np.ndarray:
        return (self.in50 if q == 0.5 else self.in90).mean(axis=0)

    def rank_pvalues(self, n_bins: int = 10) -> np.ndarray:
        """chi-square p-value of uniform ranks (n_bins bins) per parameter."""
        edges = np.linspace(0, self.n_draws + 1, n_bins + 1)
        out = []
        for j in range(self.ranks.shape[1]):
            h, _ = np.histogram(self.ranks[:, j], bins=edges)
            out.append(stats.chisquare(h).pvalue)
        return np.array(out)


def run_sbc(problem=None, n_reps: int = 200, *, n_draws: int = 99, n_walkers: int = 10,
            n_steps: int = 600, burn: int = 200, seed: int = 0, executor=None) -> SbcResult:
    """Run ``n_reps`` SBC replicates (independent seeds from ``seed``) over ``executor``."""
    problem = problem or default_problem()
    seeds = np.random.SeedSequence(seed).spawn(int(n_reps))
    fn = _Replicate(problem, int(n_draws), int(n_walkers), int(n_steps), int(burn))
    out = as_executor(executor).map(fn, seeds)
    th, rk, i50, i90 = (np.array(x) for x in zip(*out, strict=True))
    return SbcResult(names=problem.space.names, theta=th, ranks=rk, in50=i50, in90=i90,
                     n_draws=int(n_draws))


def coverage_band(n: int, q: float, level: float = 0.99) -> tuple[float, float]:
    """Binomial ``level`` band of the empirical coverage of n replicates at nominal q."""
    a = (1 - level) / 2
    return stats.binom.ppf(a, n, q) / n, stats.binom.ppf(1 - a, n, q) / n


def _plot(res: SbcResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    P = len(res.names)
    fig, ax = plt.subplots(1, P, figsize=(4.5 * P, 3.2), squeeze=False)
    R = res.ranks.shape[0]
    nb = 20
    lo, hi = stats.binom.ppf([0.005, 0.995], R, 1 / nb)
    for j, n in enumerate(res.names):
        a = ax[0, j]
        a.hist(res.ranks[:, j], bins=np.linspace(0, res.n_draws + 1, nb + 1), color="C0")
        a.axhspan(lo, hi, color="0.85", zorder=0)
        a.set_title(f"{n}: SBC ranks (R = {R}, L = {res.n_draws})")
        a.set_xlabel("rank of the prior draw among posterior draws")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--draws", type=int, default=99)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--processes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/sbc")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ex = None
    if a.processes > 1:
        from calib.executors import PoolExecutor
        ex = PoolExecutor(processes=a.processes)
    try:
        res = run_sbc(n_reps=a.reps, n_draws=a.draws, n_steps=a.steps, seed=a.seed,
                      executor=ex)
    finally:
        if ex is not None:
            ex.close()
    _plot(res, out / "rank_histograms.png")
    b50, b90 = coverage_band(a.reps, 0.5), coverage_band(a.reps, 0.9)
    pv = res.rank_pvalues()
    print(f"SBC of the modal-table likelihood: R = {a.reps} replicates, L = {a.draws}")
    print(f"{'parameter':<10}{'cov50':>8}{'band99':>16}{'cov90':>8}{'band99':>16}"
          f"{'rank chi2 p':>13}")
    for j, n in enumerate(res.names):
        print(f"{n:<10}{res.coverage(0.5)[j]:>8.3f}  [{b50[0]:.3f}, {b50[1]:.3f}]"
              f"{res.coverage(0.9)[j]:>8.3f}  [{b90[0]:.3f}, {b90[1]:.3f}]{pv[j]:>13.3g}")
    print(f"rank histograms: {out / 'rank_histograms.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
