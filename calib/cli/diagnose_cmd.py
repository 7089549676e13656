"""``isocal diagnose DATASET --model SPEC --out DIR``: the discrepancy loop.

Fits the baseline model, tries every candidate effect of the library (each added to the
model and re-calibrated, warm-started), ranks them by PSIS-LOO ELPD and held-out error,
adopts the best while it is significant, and writes ``DIR/diagnosis.json`` (stable
interface, :mod:`calib.discrepancy.report`) and the self-contained ``DIR/report.html``
-- after every fit, marked ``"complete": false`` until the end, the fits themselves in
``DIR/diagnose-state/`` (:mod:`calib.discrepancy.checkpoint`), so ``--resume`` continues
an interrupted run without refitting. Every option and name is checked before the first
fit. Ctrl-C: one line, the partial results kept, exit status 130. One progress line per
fitted candidate (elapsed, ETA of the stage) on stderr; ``--quiet``: errors only.
``--workers N`` processes fit the candidates of a stage in parallel (default: the cores).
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
    p.add_argument("--prior", action="append", default=[], metavar="NAME=KIND:ARGS",
                   help="a prior replacing the default (repeatable): NAME=KIND:ARGS, NAME a "
                   "parameter or effect.parameter of a candidate, KIND uniform, "
                   "log-uniform, normal, truncnormal, halfnormal or lognormal (median, gsd"
                   "[, lo, hi]), e.g. --prior coulomb_friction.F_c=lognormal:50,2 "
                   "(docs/model-spec.md)")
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
    p.add_argument("--no-sindy", action="store_true",
                   help="skip the SINDy term search on the baseline (advisory)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="NAME=VALUE", help="fix a rig parameter (SI), e.g. m1=1.33 "
                   "(kg; the restoring-force likelihood uses m1 only); repeatable")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes fitting candidates in parallel (default: the cores, "
                   "os.cpu_count(); 1: in this process)")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted diagnosis in --out (its fits are reused, "
                   "not refitted; the same options are required)")
    p.add_argument("--quiet", action="store_true", help="print errors only")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import os
    import shlex
    import sys

    from calib.cli.modes_cmd import parse_overrides, valid_rig_names
    from calib.executors import worker_count
    from calib.outputs import OutputSet
    from calib.paper import resolve_dataset
    from calib.problem import load_dataset

    workers = worker_count(args.workers, "--workers")
    ds = load_dataset(resolve_dataset(args.dataset))
    rig = parse_overrides(args.overrides, valid_rig_names(ds.rig.kind))
    say = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        with OutputSet(args.out, seed=args.seed,
                       command=shlex.join(["isocal", *sys.argv[1:]])) as final:
            return _diagnose(args, ds, rig, say, workers, final)
    except KeyboardInterrupt as e:  # the set is not committed: the partial results stay
        print(f"isocal diagnose: interrupted; {e} {os.fspath(args.out)} (diagnosis.json "
              "\"complete\": false); continue with --resume", file=sys.stderr, flush=True)
        return 130


def _diagnose(args, ds, rig, say, workers, final) -> int:
    import sys

    from calib.discrepancy import ranking
    from calib.discrepancy.checkpoint import Checkpoint
    from calib.discrepancy.loop import diagnose
    from calib.discrepancy.report import verdict
    from calib.executors import LazyPoolExecutor

    model = args.model
    if args.prior:  # checked here, before any fit
        from calib.discrepancy.builder import as_spec
        from calib.models import parse_prior_option, with_prior_overrides
        model = with_prior_overrides(as_spec(model),
                                     dict(parse_prior_option(t) for t in args.prior))
    ck = Checkpoint(args.out, resume=args.resume, final=final)
    ex = LazyPoolExecutor(workers)
    try:
        d = diagnose(ds, model, candidates=args.candidates,
                     likelihood=args.likelihood,
                     k_se=ranking.K_SE if args.k_se is None else args.k_se,
                     max_iterations=args.max_iterations, seed=args.seed,
                     screen=not args.no_screen, screen_duration_s=args.screen_s,
                     sindy=False if args.no_sindy else None, rig_overrides=rig,
                     executor=ex, checkpoint=ck, progress=say)
    except KeyboardInterrupt:
        ex.terminate()
        raise KeyboardInterrupt("partial results kept in" if ck.started
                                else "nothing fitted yet in") from None
    finally:
        ex.close()
    js, page = ck.out / "diagnosis.json", ck.out / "report.html"
    for label, fit in (("baseline", d.baseline_fit), ("final", d.final_fit)):
        b = fit.info.get("bounds") or {}  # a fit against a prior bound is said out loud
        for k, v in b.get("widened", {}).items():
            print(f"WARNING: {label} fit: {k} was against a prior bound; refitted with "
                  f"{v[1]} (was {v[0]})", file=sys.stderr)
        for k, v in b.get("cannot_widen", {}).items():
            print(f"WARNING: {label} fit: {k} is against {v}; not widened", file=sys.stderr)
        for m in b.get("remaining", []):
            print(f"WARNING: {label} fit: {m}", file=sys.stderr)
    if not args.quiet:
        print(f"selected: {verdict(d)}")
        ch = d.likelihood_choice
        if ch:
            print(f"likelihood: {ch['kind']} ({ch['reason']})" + "".join(
                f"; {k} not available: {v}" for k, v in ch["unavailable"].items()))
        for n in d.notes:
            print(f"note: {n}")
        for line in tie_lines(d.ties):
            print(line)
        if ck.reused:
            print(f"resumed: {len(ck.reused)} stored results reused")
        print(f"wrote {js} and {page}")
    return 0


def tie_lines(ties) -> list[str]:
    """The lines ``isocal diagnose`` prints for the tied candidates of a diagnosis
    (``Diagnosis.ties``): the pair, their gap, what would separate them, and the runs
    whose paired gap exceeds 2 se (where the data already favour one)."""
    out = []
    for t in ties:
        out.append(f"tie (round {t['round']}): {' and '.join(t['models'])} explain the same "
                   f"signature ({t['gap']:.1f} +- {t['se']:.1f} apart); separate by "
                   f"{t['separate_by']}")
        for o in t.get("by_observable") or []:
            if abs(o["gap"]) > 2 * o["se"]:
                lead = t["models"][0] if o["gap"] > 0 else t["models"][1]
                out.append(f"  {o['observable']}: {lead} fits better "
                           f"({abs(o['gap']):.1f} +- {o['se']:.1f})")
    return out
