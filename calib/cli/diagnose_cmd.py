"""``isocal diagnose DATASET --model SPEC --out DIR``: the discrepancy loop.

Fits the baseline model, tries every candidate effect of the library (each added to the
model and re-calibrated, warm-started), ranks them by PSIS-LOO ELPD and held-out error,
adopts the best while it is significant, and writes ``DIR/diagnosis.json`` (stable
interface, :mod:`calib.discrepancy.report`) and the self-contained ``DIR/report.html``.
"""

from __future__ import annotations

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "diagnose", help="find the physical effect a model is missing (discrepancy loop)",
        description="Compare the model with the data, add each candidate effect, "
        "re-calibrate, rank by out-of-sample fit (PSIS-LOO ELPD) and held-out error, and "
        "repeat with the best while it is significant. Writes diagnosis.json and "
        "report.html in --out.")
    p.add_argument("dataset", help="data-set directory, its dataset.toml, or a bundled name")
    p.add_argument("--model", default="linear",
                   help="baseline: built-in 'linear' or 'paper', or a TOML model spec")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--likelihood", choices=("restoring-force", "spectral", "modal-table"),
                   default=None,
                   help="default: restoring-force for s.d.o.f./component random runs (a "
                   "component test without any: its sine and sweep runs) with force and "
                   "motion sensors of declared noise, spectral for other random runs "
                   "(m.d.o.f.), modal-table for data with a modal table only")
    p.add_argument("--candidates", nargs="+", default=None, metavar="EFFECT",
                   help="effect names to try (default: the library)")
    p.add_argument("--k-se", type=float, default=None,
                   help="significance: delta ELPD > K x se (default 3)")
    p.add_argument("--max-iterations", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-screen", action="store_true",
                   help="fit every candidate on the full records (default: a screen on "
                        "records cut to --screen-s, then full fits of the promising ones)")
    p.add_argument("--screen-s", type=float, default=8.0, metavar="S",
                   help="screen record length in s (default 8)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import sys

    from calib.discrepancy import ranking
    from calib.discrepancy.loop import diagnose
    from calib.discrepancy.report import verdict, write_report

    d = diagnose(args.dataset, args.model, candidates=args.candidates,
                 likelihood=args.likelihood,
                 k_se=ranking.K_SE if args.k_se is None else args.k_se,
                 max_iterations=args.max_iterations, seed=args.seed,
                 screen=not args.no_screen, screen_duration_s=args.screen_s,
                 progress=None if args.quiet else (lambda s: print(s, file=sys.stderr)))
    js, page = write_report(d, args.out)
    print(f"selected: {verdict(d)}")
    for n in d.notes:
        print(f"note: {n}")
    for t in d.ties:
        print(f"tie (round {t['round']}): {' and '.join(t['models'])} explain the same "
              f"signature ({t['gap']:.1f} +- {t['se']:.1f} apart); separate by "
              f"{t['separate_by']}")
        for o in t.get("by_observable") or []:
            if abs(o["gap"]) > 2 * o["se"]:
                lead = t["models"][0] if o["gap"] > 0 else t["models"][1]
                print(f"  {o['observable']}: {lead} fits better "
                      f"({abs(o['gap']):.1f} +- {o['se']:.1f})")
    print(f"wrote {js} and {page}")
    return 0
