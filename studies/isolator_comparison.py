"""Posteriors of the three isolators side by side: forest plots and posterior overlap.

For each isolator i = 1, 2, 3 the s.d.o.f. data set (Table 2) is calibrated with one model
(default ``linear``; ``--model paper`` for Eq. 8) by :func:`calib.problem.calibrate`, on

* the bundled data (``sdof-isolator-i``), and
* synthetic data: the same design (levels, sds) simulated from the model at the bundled
  posterior's medians with seeded noise -- a control where the truth is known, so the
  forest plot shows whether the intervals cover it and how much the isolators' posteriors
  overlap when the model is right.

Overlap of parameter x between isolators a and b: the overlap coefficient
OVL = int min(p_a(x), p_b(x)) dx of the marginal posteriors (histograms on a common grid;
1 identical, 0 disjoint) and P(x_a > x_b) from independent draws.

Run: ``python studies/isolator_comparison.py [--model linear|paper] [--out DIR] [--quick]``;
writes DIR/forest_{bundled,synthetic}.png, DIR/overlap.json and per-run calibrate outputs.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from calib.problem import CalibrationProblem, calibrate

__all__ = ["overlap", "run", "forest", "main"]


def overlap(x, y, bins: int = 200) -> tuple[float, float]:
    """(OVL, P(x > y)) of two 1-D samples (module docstring)."""
    x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    lo, hi = min(x.min(), y.min()), max(x.max(), y.max())
    if hi <= lo:
        return 1.0, 0.5
    e = np.linspace(lo, hi, bins + 1)
    px, _ = np.histogram(x, e, density=True)
    py, _ = np.histogram(y, e, density=True)
    ovl = float(np.sum(np.minimum(px, py)) * (e[1] - e[0]))
    rng = np.random.default_rng(0)
    n = min(x.size, y.size, 20000)
    p = float(np.mean(rng.choice(x, n) > rng.choice(y, n)))
    return ovl, p


def run(model="linear", out=Path("out/isolator_comparison"), seed=0, max_steps=6000):
    """Calibrate bundled and synthetic data of the three isolators; returns
    {kind: {i: (posterior draws {name: array}, truth or None)}}."""
    res = {"bundled": {}, "synthetic": {}}
    for i in (1, 2, 3):
        pb = CalibrationProblem(f"sdof-isolator-{i}", model)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = calibrate(pb, out / f"bundled_{i}", seed=seed, max_steps=max_steps,
                          report=False)
        post = {n: r.idata.posterior[n].values.ravel() for n in r.idata.posterior.data_vars}
        res["bundled"][i] = (post, None)
        truth = np.array([np.median(post[n]) for n in pb.space.names])
        syn = pb.with_observed(pb.simulate(truth, rng=seed + i))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r2 = calibrate(syn, out / f"synthetic_{i}", seed=seed, max_steps=max_steps,
                           report=False)
        post2 = {n: r2.idata.posterior[n].values.ravel() for n in r2.idata.posterior.data_vars}
        res["synthetic"][i] = (post2, dict(zip(pb.space.names, truth, strict=True)))
    return res


def forest(results: dict, path: Path, title: str) -> None:
    """Forest plot: per parameter, median with 50 % and 90 % intervals per isolator."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(next(iter(results.values()))[0])
    fig, ax = plt.subplots(1, len(names), figsize=(3.6 * len(names), 2.6), squeeze=False)
    for j, n in enumerate(names):
        a = ax[0, j]
        for i, (post, truth) in results.items():
            x = post[n]
            q = np.quantile(x, [0.05, 0.25, 0.5, 0.75, 0.95])
            a.plot([q[0], q[4]], [i, i], "-", color=f"C{i}", lw=1)
            a.plot([q[1], q[3]], [i, i], "-", color=f"C{i}", lw=4)
            a.plot(q[2], i, "o", color="k", ms=3)
            if truth is not None and n in truth:
                a.plot(truth[n], i, "x", color="r", ms=7)
        a.set_yticks([1, 2, 3])
        a.set_yticklabels(["isolator 1", "isolator 2", "isolator 3"])
        a.set_ylim(3.5, 0.5)
        a.set_title(n, fontsize=9)
        if n in ("k_d", "c"):
            a.set_xscale("log")
    fig.suptitle(title + " (bars: 50 % / 90 %; x: truth)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="linear")
    ap.add_argument("--out", default="out/isolator_comparison")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res = run(a.model, out, a.seed, max_steps=1500 if a.quick else 8000)
    table = {}
    for kind, r in res.items():
        forest(r, out / f"forest_{kind}.png", f"{kind} data, model {a.model}")
        names = list(r[1][0])
        for n in names:
            for x, y in ((1, 2), (1, 3), (2, 3)):
                ovl, p = overlap(r[x][0][n], r[y][0][n])
                table.setdefault(kind, {}).setdefault(n, {})[f"{x}-{y}"] = \
                    {"ovl": ovl, "p_greater": p}
        if kind == "synthetic":
            cov = {i: {n: bool(np.quantile(post[n], 0.05) <= t[n] <= np.quantile(post[n], 0.95))
                       for n in t} for i, (post, t) in r.items()}
            table["synthetic_coverage_90"] = cov
    (out / "overlap.json").write_text(json.dumps(table, indent=1))
    for kind in ("bundled", "synthetic"):
        print(f"{kind}: posterior overlap OVL (P(a > b))")
        for n, d in table[kind].items():
            print(f"  {n:<18}" + "  ".join(f"{k}: {v['ovl']:.3f} ({v['p_greater']:.2f})"
                                          for k, v in d.items()))
    print("synthetic 90 % intervals contain the truth:", table["synthetic_coverage_90"])
    print(f"forest plots: {out}/forest_bundled.png, {out}/forest_synthetic.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
