"""Where the likelihood evaluations of the discrepancy loop go (issue 5).

Counts the parameter sets every ``LogPosterior.evaluate`` call receives during
``diagnose(..., max_iterations=1)`` on a hidden-effect plan, attributed to the phase that
asked for them (baseline / candidate / held-out; inside a fit: warm-start screen, MAP
L-BFGS-B, Nelder-Mead, Hessian, importance proposal, guard restarts), and prints the
candidate table, so that two versions of the fitting code can be compared in sets (which
do not depend on the machine's load) as well as in seconds.

Two-stage loop (screen on cut records, :mod:`calib.discrepancy.screen`): the screen's
fits are the phase ``stage1`` (their sets are on records ``screen_duration_s`` long, so
they are also reported as full-record equivalents, sets x cut / full length).
``--compare`` runs the loop with and without the screen in the same process on the same
data set and prints the set and wall-time ratios (both measured in this run) and
whether the first-ranked candidate and the selection agree.

    python benchmarks/bench_loop_fit_counts.py polynomial_stiffness --seed 1 [--json out.json]
        [--n-proposal 800] [--levels 0.1 0.3 0.6 1.0 2.0] [--duration 32]
        [--no-screen | --compare] [--screen-duration 8]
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
from calib.discrepancy import screen as _screen  # noqa: E402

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
    _wrap(_screen, "fit_model", "stage1")  # the screen's fits (cut records)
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


def _run(out, a, screen):
    """One diagnose call; (diagnosis, seconds, counts) with the counters reset first."""
    COUNTS.clear()
    CALLS.clear()
    t0 = time.perf_counter()
    d = _loop.diagnose(out, "linear", max_iterations=a.max_iterations, seed=a.seed,
                       candidates=a.candidates or None,
                       likelihood="restoring-force", n_draws=a.n_draws,
                       n_proposal=a.n_proposal, sindy=False, screen=screen,
                       screen_duration_s=a.screen_duration,
                       progress=lambda s: print(s, flush=True))
    return d, time.perf_counter() - t0, collections.Counter(COUNTS), collections.Counter(CALLS)


def _print(d, sec, counts, calls, frac):
    tot = sum(counts.values())
    s1 = sum(v for k, v in counts.items() if "stage1" in k.split("/"))
    equiv = tot - s1 + s1 * frac
    print(f"total sets {tot} in {sec:.0f} s (stage1 {s1} sets on cut records: "
          f"{equiv:.0f} full-record equivalents)")
    by_top = collections.Counter()
    by_kind = collections.Counter()
    for k, v in sorted(counts.items()):
        parts = k.split("/")
        by_top[parts[0] if not parts[0].startswith("cand:") else "candidates"] += v
        by_kind["/".join(p for p in parts if not p.startswith("cand:"))] += v
    for k, v in by_top.most_common():
        print(f"  {k:40s} {v:8d}")
    for k, v in by_kind.most_common():
        print(f"    {k:60s} {v:8d}  ({calls.get(k, 0)} calls)")
    rows = [{"effect": c.effect, "delta_elpd": c.delta_elpd, "se": c.delta_elpd_se,
             "error_after": c.error_after, "significant": c.significant,
             "screened": c.screened, "screen_delta_elpd": c.screen_delta_elpd,
             "heldout_after": c.heldout_after, "pareto_k": (c.fit.is_pareto_k if c.fit else None)}
            for c in d.candidates if c.evaluable]
    for r in rows:
        print(f"  {r['effect']:24s} {r['delta_elpd']:10.1f} +- {r['se']:7.1f}  err "
              f"{r['error_after']:.3f}  heldout {r['heldout_after']}  k {r['pareto_k']}"
              f"{'  *' if r['significant'] else ''}{'  (screened out)' if r['screened'] else ''}")
    return {"total": tot, "stage1": s1, "full_equivalent": equiv, "seconds": sec,
            "counts": dict(counts), "rows": rows, "baseline_elpd": d.baseline_fit.elpd,
            "selected": list(d.selected),
            "first": d.candidates[0].effect if d.candidates else None}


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
    ap.add_argument("--max-iterations", type=int, default=1)
    ap.add_argument("--screen-duration", type=float, default=8.0)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--no-screen", action="store_true", help="the single-stage loop")
    g.add_argument("--compare", action="store_true",
                   help="screen and no screen in this run: set and time ratios")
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
        from calib.discrepancy.builder import LikelihoodBuilder
        b = LikelihoodBuilder(out, "restoring-force")
        sh = b.shortened(a.screen_duration)
        frac = 1.0 if sh is None else sum(sh.record_seconds()) / sum(b.record_seconds())
        modes = [True, False] if a.compare else [not a.no_screen]
        res = {}
        for m in modes:
            print(f"=== {'two-stage (screen)' if m else 'single-stage (no screen)'}",
                  flush=True)
            res["screen" if m else "no_screen"] = _print(*_run(out, a, m), frac)
    if a.compare:
        s, n = res["screen"], res["no_screen"]
        print(f"no screen / screen: sets {n['total'] / s['total']:.2f}x, full-record "
              f"equivalents {n['full_equivalent'] / s['full_equivalent']:.2f}x, wall time "
              f"{n['seconds'] / s['seconds']:.2f}x (same run); first-ranked "
              f"{s['first']} / {n['first']} ({'same' if s['first'] == n['first'] else 'DIFFER'}),"
              f" selected {s['selected']} / {n['selected']} "
              f"({'same' if s['selected'] == n['selected'] else 'DIFFER'})")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1, default=float))


if __name__ == "__main__":
    main()
