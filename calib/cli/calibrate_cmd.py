"""``isocal calibrate``: posterior of a model's free parameters from a data set.

``isocal calibrate DATASET --model SPEC --out DIR [--likelihood modal-table] [--seed N]
[--walkers N] [--ensembles N] [--max-steps N] [--steps N] [--no-report] [--quiet]``

* DATASET: a data-set directory, its dataset.toml, or a bundled name (sdof-isolator-1...).
* SPEC: a built-in model (``linear``, ``paper``) or a model-spec TOML file
  (docs/model-spec.md).
* Writes DIR/posterior.nc (arviz InferenceData, netCDF), DIR/summary.json and
  DIR/report.html; prints the summary table. Progress: one line per convergence check on
  stderr (step, tau, N/tau, acceptance). Failed diagnostics and identifiability findings
  are printed as warnings and stored in summary.json; the exit status is 0 unless an
  error occurs (a failed diagnostic is a finding, not an error).
"""

from __future__ import annotations

import sys
import warnings

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "calibrate", help="posterior of a model's free parameters from a data set",
        description="Bayesian calibration (emcee ensembles) of an isolator model on a data "
        "set: writes posterior.nc, summary.json and report.html to --out.")
    p.add_argument("dataset", help="data-set directory, its dataset.toml, or a bundled "
                   "data-set name (e.g. sdof-isolator-1)")
    p.add_argument("--model", required=True, metavar="SPEC",
                   help="built-in model (linear, paper) or model-spec TOML file")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--likelihood", default="modal-table", choices=["modal-table"],
                   help="likelihood (default modal-table: f_n, zeta per level)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--walkers", type=int, default=None, metavar="N",
                   help="walkers per ensemble (default max(32, 4 n_free))")
    p.add_argument("--ensembles", type=int, default=4, metavar="N",
                   help="independent ensembles (default 4; R-hat is across them)")
    p.add_argument("--max-steps", type=int, default=20000, metavar="N",
                   help="maximum steps per walker (adaptive stop: 50 tau, R-hat < 1.01)")
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help="fixed number of steps (disables the adaptive stop)")
    p.add_argument("--no-report", action="store_true", help="skip report.html")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from calib.problem import CalibrationProblem, calibrate

    pb = CalibrationProblem(args.dataset, args.model, likelihood=args.likelihood)
    print(f"isocal calibrate: {pb.dataset.name} ({pb.dataset.rig.kind}), model "
          f"{pb.spec.name}: free {', '.join(pb.space.names)}; {pb.likelihood.n_obs} "
          f"observations; {pb.predictor.method}", file=sys.stderr)
    with warnings.catch_warnings(record=True) as wl:
        warnings.simplefilter("always")
        res = calibrate(pb, args.out, seed=args.seed, n_walkers=args.walkers,
                        n_ensembles=args.ensembles, max_steps=args.max_steps,
                        n_steps=args.steps, progress=not args.quiet,
                        report=not args.no_report)
    for w in wl:
        print(f"warning: {w.message}", file=sys.stderr)
    print(f"{'parameter':<18}{'unit':<10}{'median':>12}{'5 %':>12}{'95 %':>12}"
          f"{'R-hat':>8}{'ESS':>8}")
    for n, p in res.summary["parameters"].items():
        print(f"{n:<18}{p['unit']:<10}{p['median']:>12.5g}{p['q05']:>12.5g}"
              f"{p['q95']:>12.5g}{p['r_hat']:>8.4f}{p['ess_bulk']:>8.0f}")
    for k, v in res.paths.items():
        print(f"{k}: {v}")
    return 0
