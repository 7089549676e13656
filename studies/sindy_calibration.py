"""Calibration study of the SINDy term search (calib.discrepancy.term_search, stability).

For each hidden-effect plan (studies/plans/hidden_<effect>.toml, the null plan included)
and each seed, the virtual rig simulates the plan with that seed and ``--duration`` s
records; the restoring forces are reconstructed (declared noise, auto band) and the term
search runs against the least-squares linear baseline (the loop's ``linear`` baseline:
dx, dv are free in the search). A cell passes when the true effect's family has
inclusion probability >= ``--p-true`` (0.8) and every other family <= ``--p-absent``
(0.3); on the null every family <= 0.3. Families that share the true effect
(``FAMILY_EFFECTS``) count as true. ``--undeclared`` strips the sensors' noise r.m.s.
from the data set (the runs then keep the default band and are not screened for noise).
The table prints pass counts per effect, the null's
largest probabilities (the calibration of the selection threshold: it must sit above
them) and the seconds per cell.

    python studies/sindy_calibration.py --seeds 5 [--effects maxwell none] [--duration 8]
        [--json rows.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calib.discrepancy.term_search import FAMILY_EFFECTS  # noqa: E402

PLANS = ROOT / "studies" / "plans"
#: plan slug -> true registry effect (None: the null plan); the s.d.o.f. plans only
EFFECTS = {"none": None, "coulomb_friction": "coulomb_friction",
           "cubic_damping": "cubic_damping", "maxwell": "maxwell",
           "polynomial_stiffness": "polynomial_stiffness", "bouc_wen": "bouc_wen"}
#: two hidden effects at once (plan a + plan b's effect)
PAIRS = ("coulomb_friction+cubic_damping", "maxwell+polynomial_stiffness")


def _plan(slug: str) -> dict:
    """The plan of ``slug``; "a+b": plan a with plan b's hidden effect added."""
    parts = slug.split("+")
    doc = tomllib.loads((PLANS / f"hidden_{parts[0]}.toml").read_text())
    for other in parts[1:]:
        o = tomllib.loads((PLANS / f"hidden_{other}.toml").read_text())
        doc["isolator"]["effects"] += [e for e in o["isolator"]["effects"]
                                       if e not in doc["isolator"]["effects"]]
        doc["isolator"]["params"].update(o["isolator"]["params"])
        doc["name"] += "+" + other
    return doc


def cell(slug: str, seed: int, duration_s: float, undeclared: bool = False,
         min_gain: float = 0.1) -> dict:
    """Simulate one plan at one seed and run the term search: the families' P."""
    from calib.discrepancy.builder import rf_runs
    from calib.discrepancy.term_search import term_search
    from sim.dataset import read_dataset
    from sim.measure.restoring_force import restoring_force_from_run
    from sim.virtual_rig import Plan, simulate_plan

    doc = _plan(slug)
    doc["seed"] = int(seed)
    for r in doc["runs"]:
        r["duration_s"] = float(duration_s)
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ds"
        simulate_plan(Plan.from_dict(doc), out)
        ds = read_dataset(out)
        if undeclared:  # the noise is simulated, but the data set does not declare it
            ds = dataclasses.replace(ds, sensors=tuple(
                dataclasses.replace(x, noise_rms=None) for x in ds.sensors))
        rf = [restoring_force_from_run(ds, r) for r in rf_runs(ds)]
    t1 = time.time()
    ts = term_search(rf, rng=seed, min_gain=min_gain)
    true = [e for e in slug.split("+") if EFFECTS[e] is not None]
    fams = {f: float(p) for f, p in ts.families.items()}
    truef = [f for f in fams if any(e in FAMILY_EFFECTS[f] for e in true)]
    return {"effect": slug, "seed": int(seed), "families": fams, "true_families": truef,
            "best": ts.best.term.name if ts.best else None, "excluded": list(ts.excluded),
            "simulate_s": t1 - t0, "search_s": time.time() - t1}


def passes(row: dict, p_true: float, p_absent: float) -> bool:
    fams, truef = row["families"], row["true_families"]
    ok_true = not truef or _p_true(row) >= p_true  # every true effect
    ok_abs = all(p <= p_absent for f, p in fams.items() if f not in truef)
    return ok_true and ok_abs


def _p_true(row: dict) -> float:
    """The weakest true effect's P (its best family)."""
    eff = [e for e in row["effect"].split("+") if EFFECTS[e] is not None]
    return min(max(row["families"][f] for f in row["true_families"] if e in FAMILY_EFFECTS[f])
               for e in eff)


def table(rows: list, p_true: float, p_absent: float) -> str:
    out = [f"{'effect':30s} {'pass':>6s}  true P (weakest, per seed)      largest absent P"]
    for slug in (*EFFECTS, *PAIRS):
        rs = [r for r in rows if r["effect"] == slug]
        if not rs:
            continue
        n = sum(passes(r, p_true, p_absent) for r in rs)
        tp = " ".join(f"{_p_true(r):.2f}" if r["true_families"] else "  - " for r in rs)
        ab = " ".join(f"{max(p for f, p in r['families'].items() if f not in tf):.2f}"
                      for r in rs for tf in [r["true_families"]])
        out.append(f"{slug:30s} {n:2d}/{len(rs):<3d}  {tp:30s}  {ab}")
    tot = sum(passes(r, p_true, p_absent) for r in rows)
    out.append(f"cells passing (true >= {p_true}, absent <= {p_absent}): {tot}/{len(rows)}")
    null = [max(r["families"].values()) for r in rows if r["effect"] == "none"]
    absent = [p for r in rows for f, p in r["families"].items() if f not in r["true_families"]]
    if null:
        out.append(f"null: largest family P per seed {', '.join(f'{p:.2f}' for p in null)}")
    if absent:
        out.append(f"absent families over all cells: 95th percentile P = "
                   f"{np.quantile(absent, 0.95):.2f}, max {max(absent):.2f}")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--effects", nargs="*", default=[*EFFECTS, *PAIRS],
                    choices=[*EFFECTS, *PAIRS])
    ap.add_argument("--duration", type=float, default=8.0, help="record length (s)")
    ap.add_argument("--p-true", type=float, default=0.8)
    ap.add_argument("--p-absent", type=float, default=0.3)
    ap.add_argument("--undeclared", action="store_true",
                    help="the data set does not declare the sensors' noise")
    ap.add_argument("--min-gain", type=float, default=0.1,
                    help="term_search's materiality share (its default 0.1)")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    rows = []
    t0 = time.time()
    jobs = [(e, s) for s in range(a.first_seed, a.first_seed + a.seeds) for e in a.effects]
    for i, (e, s) in enumerate(jobs):
        r = cell(e, s, a.duration, a.undeclared, a.min_gain)
        rows.append(r)
        fam = " ".join(f"{f[:6]} {p:.2f}" for f, p in r["families"].items() if p > 0)
        print(f"[{i + 1}/{len(jobs)} {time.time() - t0:.0f}s] {e} seed {s}: "
              f"{'pass' if passes(r, a.p_true, a.p_absent) else 'FAIL'}  {fam or '-'}",
              flush=True)
        if a.json is not None:
            a.json.write_text(json.dumps({"options": vars(a) | {"json": str(a.json)},
                                          "rows": rows}, indent=1))
    print(table(rows, a.p_true, a.p_absent))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
