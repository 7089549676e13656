"""Where the likelihood evaluations of the discrepancy loop go (issue 5).

Counts the parameter sets every ``LogPosterior.evaluate`` call receives during
``diagnose(..., max_iterations=1)`` on a hidden-effect plan, attributed to the phase that
asked for them (baseline / candidate / held-out; inside a fit: warm-start screen, MAP
L-BFGS-B, Nelder-Mead, Hessian, importance proposal, guard restarts), and prints the
candidate table, so that two versions of the fitting code can be compared in sets (which
do not depend on the machine's load) as well as in seconds.

    python benchmarks/bench_loop_fit_counts.py polynomial_stiffness --seed 1 [--json out.json]
        [--n-proposal 800] [--levels 0.1 0.3 0.6 1.0 2.0] [--duration 32]
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calib import laplace as _lap  # noqa: E402
from calib import posterior as _post  # noqa: E402
from calib.discrepancy import fitting as _fit  # noqa: E402
from calib.discrepancy import loop as _loop  # noqa: E402

COUNTS: collections.Counter = collections.Counter()
CALLS: collections.Counter = collections.Counter()
_STACK: list = []


@contextlib.contextmanager
def phase(name):
    _STACK.append(name)
    try:
        yield
    finally:
        _STACK.pop()


def _wrap(mod, attr, name):
    f = getattr(mod, attr)

    def g(*a, **k):
        with phase(name):
            return f(*a, **k)
    setattr(mod, attr, g)


def install():
    ev = _post.LogPosterior.evaluate

    def evaluate(self, theta):
        key = "/".join(_STACK) or "other"
        COUNTS[key] += int(getattr(theta, "shape", (len(theta),))[0])
        CALLS[key] += 1
        return ev(self, theta)
    _post.LogPosterior.evaluate = evaluate
    # fitting's own phases (names bound in calib.discrepancy.fitting)
    for attr, name in (("find_map", "multistart"), ("_warm_starts", "screen"),
                       ("optimise", "map"), ("newton", "newton"), ("hessian", "hessian")):
        if hasattr(_fit, attr):
            _wrap(_fit, attr, name)
    for attr in ("adaptive_proposal", "_proposal"):
        if hasattr(_fit, attr):
            _wrap(_fit, attr, "proposal")
    _wrap(_lap, "optimise", "lbfgs")  # the fallback inside newton
    _wrap(_loop, "fit_model", "fit")
    _wrap(_loop, "heldout_error", "heldout")
    _wrap(_loop, "sindy_probabilities", "sindy")
    mini = _lap.optimize.minimize

    class _Opt:
        def __getattr__(self, k):
            return getattr(_lap.optimize_real, k)

        @staticmethod
        def minimize(*a, **k):
            with phase(k.get("method", "?")):
                return mini(*a, **k)
    _lap.optimize_real = _lap.optimize
    _lap.optimize = _Opt()
    ev_c = _loop.evaluate_candidate

    def evaluate_candidate(builder, current, cand, **k):
        name = _loop.as_candidate(cand).name
        t0, n0 = time.perf_counter(), sum(COUNTS.values())
        with phase("cand:" + name):
            r = ev_c(builder, current, cand, **k)
        by = collections.Counter()
        for key, v in COUNTS.items():
            if key.startswith("cand:" + name + "/"):
                by[key.split("/", 1)[1]] += v
        print(f"  [{name}: {sum(COUNTS.values()) - n0} sets, "
              f"{time.perf_counter() - t0:.0f} s: {dict(by)}]", flush=True)
        return r
    _loop.evaluate_candidate = evaluate_candidate


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("effect")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--n-proposal", type=int, default=800)
    ap.add_argument("--n-draws", type=int, default=300)
    ap.add_argument("--levels", type=float, nargs="*")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--json")
    ap.add_argument("--candidates", nargs="*", help="default: the library")
    ap.add_argument("--dataset", help="reuse a simulated data set directory")
    a = ap.parse_args(argv)
    install()
    from sim.virtual_rig import simulate_plan
    from sim.virtual_rig.plan import Plan
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.dataset) if a.dataset else Path(tmp) / "ds"
        if not (out.exists() and any(out.iterdir())):
            doc = tomllib.loads((ROOT / "studies" / "plans"
                                 / f"hidden_{a.effect}.toml").read_text())
            doc["seed"] = a.seed
            doc.setdefault("simulation", {})["oversample"] = 16
            if a.levels:
                doc["runs"][0]["levels"] = list(a.levels)
            if a.duration:
                doc["runs"][0]["duration_s"] = a.duration
            simulate_plan(Plan.from_dict(doc), out)
        t0 = time.perf_counter()
        d = _loop.diagnose(out, "linear", max_iterations=1, seed=a.seed,
                           candidates=a.candidates or None,
                           likelihood="restoring-force", n_draws=a.n_draws,
                           n_proposal=a.n_proposal, sindy=False,
                           progress=lambda s: print(s, flush=True))
        sec = time.perf_counter() - t0
    tot = sum(COUNTS.values())
    print(f"total sets {tot} in {sec:.0f} s")
    by_top = collections.Counter()
    by_kind = collections.Counter()
    for k, v in sorted(COUNTS.items()):
        parts = k.split("/")
        by_top[parts[0] if not parts[0].startswith("cand:") else "candidates"] += v
        by_kind["/".join(p for p in parts if not p.startswith("cand:"))] += v
    for k, v in by_top.most_common():
        print(f"  {k:40s} {v:8d}")
    for k, v in by_kind.most_common():
        print(f"    {k:60s} {v:8d}  ({CALLS.get(k, 0)} calls)")
    rows = [{"effect": c.effect, "delta_elpd": c.delta_elpd, "se": c.delta_elpd_se,
             "error_after": c.error_after, "significant": c.significant,
             "heldout_after": c.heldout_after, "pareto_k": (c.fit.is_pareto_k if c.fit else None)}
            for c in d.candidates if c.evaluable]
    for r in rows:
        print(f"  {r['effect']:24s} {r['delta_elpd']:10.1f} +- {r['se']:7.1f}  err "
              f"{r['error_after']:.3f}  heldout {r['heldout_after']}  k {r['pareto_k']}"
              f"{'  *' if r['significant'] else ''}")
    if a.json:
        Path(a.json).write_text(json.dumps({"total": tot, "seconds": sec,
                                            "counts": dict(COUNTS), "rows": rows,
                                            "baseline_elpd": d.baseline_fit.elpd}, indent=1))


if __name__ == "__main__":
    main()
