"""Hidden-effect detection matrix of the discrepancy loop (acceptance study).

For each hidden effect (studies/plans/hidden_<effect>.toml: friction, cubic damping,
Maxwell, asymmetric quadratic stiffness, Bouc-Wen, clamp compliance on the m.d.o.f. rig,
and the null plan without hidden effect) and each of ``--seeds`` seeds, the virtual rig
simulates the plan with that seed, ``calib.discrepancy.loop.diagnose`` runs from the
``linear`` baseline, and the table reports in how many seeds

* the true effect ranks first,
* it is selected (significant) first,
* the error after adding it is <= 1.2 (1.0 = measurement noise),

and, for the null plan, in how many seeds nothing is selected; with ``--max-iterations``
>= 2 also in how many seeds the true effect is the *only* one selected ("only"). The loop
runs with its default likelihood for the data set
(``calib.discrepancy.builder.default_likelihood``: restoring-force on the s.d.o.f. plans,
spectral on the m.d.o.f. clamp plan; ``--likelihood`` overrides), and ``--fast`` uses
the cheap options of whichever likelihood that is. Jobs (effect, seed) are
mapped over ``calib.executors`` (``--workers N``: a process pool), so the study scales
out (a Dask client works the same way through ``as_executor``). Each cell prints a
one-line summary as it finishes (cells done / total, elapsed time, ETA) and is saved to
``--json`` at once, so a killed run keeps its finished cells; ``--resume`` runs only the
cells not yet in that file (it refuses a file computed with other options;
``--retry-failed`` also re-runs its failed cells).

    python studies/hidden_effect_matrix.py --seeds 10 --workers 2 [--effects maxwell none]
        [--fast] [--max-iterations 1] [--likelihood spectral] [--json rows.json [--resume]]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calib.executors import PoolExecutor, SerialExecutor  # noqa: E402

PLANS = ROOT / "studies" / "plans"
#: plan slug -> (candidate name of the true effect or None for the null plan, options)
CASES = {
    "coulomb_friction": ("coulomb_friction", {}),
    "cubic_damping": ("cubic_damping", {}),
    "maxwell": ("maxwell", {}),
    "polynomial_stiffness": ("polynomial_stiffness", {}),
    "bouc_wen": ("bouc_wen", {}),
    # the bare beam's damping ratio is a known input of the m.d.o.f. rig (the plan's 0.02):
    # without it the model's undamped beam modes dominate the misfit
    "clamp_compliance": ("clamp_compliance", {"band_hz": (5.0, 380.0),
                                              "rig_overrides": {"zeta_beam": 0.02}}),
    "none": (None, {}),
}


#: cheap options per likelihood kind (``--fast``): every third FRF bin for spectral (the
#: Hann-window bins 3 apart are independent); the restoring-force blocks are already
#: independent; fewer importance draws and no SINDy for every kind
FAST = {"spectral": {"bin_stride": 3}, "restoring-force": {}, "modal-table": {}}
FAST_COMMON = {"n_proposal": 800, "sindy": False}


class Job:
    """Picklable: one (effect, seed) cell of the matrix."""

    def __init__(self, max_iterations=2, n_draws=300, fast=False, likelihood=None,
                 oversample=16, screen=True):
        self.max_iterations, self.n_draws = max_iterations, n_draws
        self.fast, self.likelihood = bool(fast), likelihood
        self.oversample, self.screen = oversample, bool(screen)

    def __call__(self, item):
        slug, seed = item
        from calib.discrepancy.builder import default_likelihood
        from calib.discrepancy.loop import diagnose, strip_model_error
        from sim.virtual_rig import simulate_plan
        from sim.virtual_rig.plan import Plan

        true, opts = CASES[slug]
        doc = tomllib.loads((PLANS / f"hidden_{slug}.toml").read_text())
        doc["seed"] = int(seed)
        if self.oversample:
            doc.setdefault("simulation", {})["oversample"] = int(self.oversample)
        t0 = time.time()
        kind = self.likelihood
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "ds"
            try:
                simulate_plan(Plan.from_dict(doc), out)
                kind = kind or default_likelihood(out)
                opts = dict(opts)
                model = strip_model_error("linear")
                if "rig_overrides" in opts:
                    model = dataclasses.replace(model, rig_overrides=opts.pop("rig_overrides"))
                if kind == "restoring-force":
                    opts.pop("band_hz", None)  # the FRF band of the spectral case
                extra = {**FAST[kind], **FAST_COMMON} if self.fast else {}
                d = diagnose(out, model, max_iterations=self.max_iterations, seed=seed,
                             n_draws=self.n_draws, likelihood=kind,
                             screen=getattr(self, "screen", True), **{**opts, **extra})
            except Exception as e:  # noqa: BLE001 - a failed cell is a result of the study
                return {"effect": slug, "seed": seed, "likelihood": kind,
                        "failed": f"{type(e).__name__}: {e}"}
        ranked = [c.effect for c in d.candidates if c.evaluable]
        first = d.candidates[0] if d.candidates else None
        err_after = None
        if true is not None:
            hit = next((c for c in d.candidates if c.effect == true), None)
            err_after = hit.error_after if hit is not None and hit.evaluable else None
        return {"effect": slug, "seed": seed, "true": true, "likelihood": d.settings["likelihood"],
                "ranked_first": bool(first is not None and first.effect == true),
                "rank": ranked.index(true) + 1 if true in ranked else None,
                "selected": list(d.selected),
                "selected_first": bool(d.selected[:1] == [true]) if true else None,
                "only_true": (d.selected == [true]) if true else None,
                "error_before": d.iterations[0]["error"], "error_after": err_after,
                "null_ok": (not d.selected) if true is None else None,
                "evaluable": bool(true is None or true in ranked),
                "not_evaluable_reason": next((c.reason for c in d.candidates
                                              if c.effect == true and not c.evaluable), ""),
                "rounds": [[{"effect": c.effect, "delta_elpd": c.delta_elpd,
                             "se": c.delta_elpd_se, "error_after": c.error_after,
                             "significant": c.significant} for c in r if c.evaluable]
                           for r in d.rounds],
                "seconds": time.time() - t0}


def table(rows, multi=False) -> str:
    """The matrix table; ``multi``: also the "only" column (true effect alone selected)."""
    out = [f"{'hidden effect':22s} {'lik':>5s} {'n':>3s} {'first':>6s} {'select':>6s} "
           f"{'err<=1.2':>8s} {'null ok':>7s}" + (f" {'only':>6s}" if multi else "")
           + "  note"]
    for slug in CASES:
        rs = [r for r in rows if r["effect"] == slug]
        if not rs:
            continue
        ok = [r for r in rs if "failed" not in r]
        lk = "/".join(sorted({str(r.get("likelihood"))[:4] for r in rs}))
        note = ""
        if len(ok) < len(rs):
            note = "failed: " + rs[[("failed" in r) for r in rs].index(True)]["failed"][:60]
        elif ok and not all(r["evaluable"] for r in ok):
            bad = next(r for r in ok if not r["evaluable"])
            note = "not evaluable: " + (bad.get("not_evaluable_reason") or "")[:60]
        if CASES[slug][0] is None:
            out.append(f"{slug:22s} {lk:>5s} {len(rs):3d} {'':>6s} {'':>6s} {'':>8s} "
                       f"{sum(r['null_ok'] for r in ok):4d}/{len(rs):<2d}"
                       + (f" {'':>6s}" if multi else "") + f"  {note}")
            continue
        n1 = sum(r["ranked_first"] for r in ok)
        ns = sum(bool(r["selected_first"]) for r in ok)
        ne = sum(r["error_after"] is not None and r["error_after"] <= 1.2 for r in ok)
        no = sum(bool(r.get("only_true")) for r in ok)
        out.append(f"{slug:22s} {lk:>5s} {len(rs):3d} {n1:3d}/{len(rs):<2d} "
                   f"{ns:3d}/{len(rs):<2d} {ne:5d}/{len(rs):<2d} {'':>7s}"
                   + (f" {no:3d}/{len(rs):<2d}" if multi else "") + f"  {note}")
    return "\n".join(out)


def ranked_lines(rows) -> str:
    """Per cell and round: the ranked candidates with delta ELPD +- se (for diagnosis)."""
    out = []
    for r in rows:
        if "failed" in r:
            out.append(f"{r['effect']} seed {r['seed']}: failed {r['failed']}")
            continue
        for i, rd in enumerate(r["rounds"]):
            items = ", ".join(f"{c['effect']} {c['delta_elpd']:.1f}+-{c['se']:.1f}"
                              f"{'*' if c['significant'] else ''}" for c in rd[:4])
            out.append(f"{r['effect']} seed {r['seed']} round {i + 1}: {items}")
    return "\n".join(out)


def _settings(a) -> dict:
    """The options that change a cell's result (a resumed file must share them)."""
    st = {"max_iterations": a.max_iterations, "fast": bool(a.fast),
          "likelihood": a.likelihood, "oversample": a.oversample}
    if not a.no_screen:  # the two-stage loop; rows without the key are single-stage
        st["screen"] = True
    return st


def _order(row):
    slugs = list(CASES)
    return (slugs.index(row["effect"]) if row["effect"] in slugs else len(slugs),
            row["seed"])


def load_rows(path: Path, settings: dict) -> list:
    """Rows of an earlier run in ``path`` (for ``--resume``); a row computed with other
    ``settings`` is an error naming the file, the cell and the option."""
    try:
        rows = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise SystemExit(f"--resume: {path} is not valid JSON ({e})") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) and "effect" in r
                                             and "seed" in r for r in rows):
        raise SystemExit(f"--resume: {path} must hold a list of rows with 'effect' and "
                         "'seed' (the --json output of this study)")
    for r in rows:
        for k, v in (r.get("settings") or {}).items():
            if k in settings and v != settings[k]:
                raise SystemExit(f"--resume: {path} cell {r['effect']} seed {r['seed']} was "
                                 f"run with {k}={v!r}, this run has {k}={settings[k]!r}")
    return rows


def _write_rows(path: Path, rows) -> None:
    # write-then-rename: a run killed while writing leaves the previous complete file
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(sorted(rows, key=_order), indent=1))
    os.replace(tmp, path)


def summary_line(row) -> str:
    """One line per finished cell: what the loop found there."""
    head = f"{row['effect']} seed {row['seed']} ({str(row.get('likelihood'))[:4]})"
    if "failed" in row:
        return f"{head}: FAILED {row['failed'][:100]}"
    sel = ",".join(row["selected"]) or "-"
    after = "" if row.get("error_after") is None else f" -> {row['error_after']:.2f}"
    if row["true"] is None:
        verdict = "null ok" if row["null_ok"] else "null FAILED"
    else:
        verdict = f"rank {row['rank'] or '-'}, first {'yes' if row['ranked_first'] else 'no'}"
    return (f"{head}: {verdict}, selected [{sel}], error {row['error_before']:.2f}{after}, "
            f"{row['seconds']:.0f} s")


def _clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m // 60:d}:{m % 60:02d}:{s:02d}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--effects", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--max-iterations", type=int, default=2)
    ap.add_argument("--json", default=None,
                    help="write the rows to this file, rewritten as each cell finishes")
    ap.add_argument("--resume", action="store_true",
                    help="keep the rows already in --json and run only the missing cells")
    ap.add_argument("--retry-failed", action="store_true",
                    help="with --resume: run the cells that failed in the file again")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--fast", action="store_true",
                    help="cheap options of the likelihood used (spectral: every third FRF "
                    "bin), 800 importance draws, no SINDy (~3x cheaper)")
    ap.add_argument("--likelihood", default=None,
                    choices=("restoring-force", "spectral", "modal-table"),
                    help="override the loop's default likelihood for every data set")
    ap.add_argument("--oversample", type=int, default=16,
                    help="virtual-rig integration rate / sample rate (default 16: the "
                    "plans' 4 leaves a first-order-hold error that biases c by ~0.1 %%, "
                    "~9 sd of the restoring-force likelihood on 32-s records; 0: the plan's)")
    ap.add_argument("--no-screen", action="store_true",
                    help="single-stage loop (every candidate fitted on the full records; "
                    "the rows of files written before the screen existed)")
    ap.add_argument("--ranked", action="store_true",
                    help="also print the ranked candidates (delta ELPD +- se) of each cell")
    a = ap.parse_args(argv)
    if a.resume and not a.json:
        ap.error("--resume needs --json FILE (the rows of the earlier run)")
    settings = _settings(a)
    path = Path(a.json) if a.json else None
    # seed-major: a run stopped part-way has early seeds of every effect, not all seeds
    # of the first few (a failing effect shows up in the first pass, not hours later)
    items = [(e, s) for s in range(a.first_seed, a.first_seed + a.seeds)
             for e in a.effects]
    kept = []
    if a.resume and path.exists():
        kept = load_rows(path, settings)
        if a.retry_failed:
            kept = [r for r in kept if "failed" not in r]
    elif path is not None and path.exists():
        print(f"note: {path} is replaced (use --resume to keep its rows)", flush=True)
    done = {(r["effect"], r["seed"]) for r in kept}
    todo = [it for it in items if it not in done]
    n_total = len(items)
    n_done = n_total - len(todo)
    if kept:
        print(f"resume: {n_done} of {n_total} cells already in {path}, {len(todo)} to run",
              flush=True)
    ex = PoolExecutor(processes=a.workers) if a.workers > 1 else SerialExecutor()
    job = Job(a.max_iterations, fast=a.fast, likelihood=a.likelihood,
              oversample=a.oversample, screen=not a.no_screen)
    t0 = time.time()
    new = []
    try:
        for _, row in ex.imap_unordered(job, todo):
            row["settings"] = settings
            new.append(row)
            if path is not None:
                _write_rows(path, kept + new)
            elapsed = time.time() - t0
            eta = elapsed / len(new) * (len(todo) - len(new))
            print(f"[{n_done + len(new):{len(str(n_total))}d}/{n_total} "
                  f"{100 * (n_done + len(new)) / n_total:3.0f}%] {summary_line(row)} "
                  f"| elapsed {_clock(elapsed)}, ETA {_clock(eta)}", flush=True)
    except KeyboardInterrupt:
        # stop the running cells at once (closing a pool would wait for them)
        if isinstance(ex, PoolExecutor):
            ex.pool.terminate()
        print(f"interrupted: {n_done + len(new)} of {n_total} cells done"
              + (f", saved in {path} (--resume continues)" if path else ""), flush=True)
        raise
    finally:
        ex.close()
    want = set(items)
    rows = sorted((r for r in kept + new if (r["effect"], r["seed"]) in want), key=_order)
    if a.ranked:
        print(ranked_lines(rows))
    print(table(rows, multi=a.max_iterations > 1))
    print(f"{len(new)} cells run in {time.time() - t0:.0f} s wall"
          + (f", {n_done} resumed from {path}" if n_done else ""))
    return rows


if __name__ == "__main__":
    main()
