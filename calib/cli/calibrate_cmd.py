"""``isocal calibrate``: posterior of a model's free parameters from a data set.

``isocal calibrate DATASET --model SPEC --out DIR [--likelihood {modal-table,spectral,
time-domain,restoring-force}] [--frf-method {linearized,simulated}] [--band-hz LO HI]
[--bin-stride N] [--oversample N] [--decimate N] [--block-s S] [--map-starts N] [--seed N]
[--walkers N] [--ensembles N] [--max-steps N] [--steps N] [--workers N] [--resume]
[--keep-all] [--prior NAME=KIND:ARGS ...] [--no-report] [--quiet]``

* --likelihood: default as ``isocal diagnose`` (:func:`calib.likelihood.factory.
  default_kind`): ``restoring-force`` when the isolator force of the runs can be
  reconstructed (s.d.o.f./component data with force and motion sensors of declared
  noise), else ``spectral`` when the data set has time-series (random) runs, else
  ``modal-table`` (table-only data; spectral and time-domain then exit 1 naming the data
  set). ``time-domain`` adds the noise sds
  ``sigma_<channel>`` as free parameters. The
  likelihood flags override the spec's ``[likelihood]`` table (docs/model-spec.md).

* DATASET: a data-set directory, its dataset.toml, or a bundled name (sdof-isolator-1...).
* SPEC: a built-in model (``linear``, ``paper``) or a model-spec TOML file
  (docs/model-spec.md).
* Writes DIR/posterior.nc (arviz InferenceData, netCDF), DIR/summary.json and
  DIR/report.html; prints the summary table. Progress: one line per convergence check on
  stderr (step, tau, N/tau, acceptance). Failed diagnostics and identifiability findings
  are printed as warnings and stored in summary.json; the exit status is 0 unless an
  error occurs (a failed diagnostic is a finding, not an error).
* The three files are one output set (calib.outputs, docs/outputs.md): written aside,
  committed atomically with DIR/manifest.json last; DIR is locked (a second run on it
  exits 1). The chain is written as it goes to DIR/chain.h5; after a kill or Ctrl-C
  (one line, exit 130, the checkpoint kept) ``--resume`` with the same arguments
  continues it to the chain of an uninterrupted run, bit for bit.
* posterior.nc is lean (<= 20 MB: float32 combined log-likelihood ``all_obs``, thinned
  replicates) unless ``--keep-all``.
"""

from __future__ import annotations

import os
import shlex
import sys
import warnings

from calib.likelihood.factory import KINDS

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
    p.add_argument("--likelihood", default=None, choices=list(KINDS),
                   help="likelihood: modal-table (f_n, zeta per level), spectral (H1 FRFs "
                   "of the random runs), time-domain (response records) or "
                   "restoring-force (the isolator force along the measured motion: "
                   "s.d.o.f. random runs, component tests); default (as isocal diagnose): "
                   "restoring-force when the isolator force can be reconstructed (force "
                   "and motion sensors of declared noise), else spectral when the data "
                   "set has random runs, else modal-table")
    p.add_argument("--frf-method", choices=["linearized", "simulated"], default=None,
                   help="spectral, non-linear isolator: model FRF by equivalent "
                   "linearisation (default) or by time simulation with the measured force")
    p.add_argument("--band-hz", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="spectral: analysis band in Hz (default 5 100); restoring-force: "
                   "the band of every run (default automatic)")
    p.add_argument("--bin-stride", type=int, default=None, metavar="N",
                   help="spectral: keep every N-th FRF bin (default 2)")
    p.add_argument("--oversample", type=int, default=None, metavar="N",
                   help="time simulation: integration rate / sample rate (default 4)")
    p.add_argument("--decimate", type=int, default=None, metavar="N",
                   help="time-domain: compare records at fs / N (default 1)")
    p.add_argument("--block-s", type=float, default=None, metavar="S",
                   help="time-domain: length of a pointwise log-likelihood block (default 1)")
    p.add_argument("--map-starts", type=int, default=8, metavar="N",
                   help="MAP optimiser starts (default 8)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--walkers", type=int, default=None, metavar="N",
                   help="walkers per ensemble (default max(32, 4 n_free); with t-mixture "
                        "or laplace-t max(8, 2 n_free))")
    p.add_argument("--ensembles", type=int, default=4, metavar="N",
                   help="independent ensembles (default 4; R-hat is across them)")
    p.add_argument("--max-steps", type=int, default=20000, metavar="N",
                   help="maximum steps per walker (adaptive stop: 50 tau, R-hat < 1.01)")
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help="fixed number of steps (disables the adaptive stop)")
    p.add_argument("--moves", choices=["auto", "stretch", "t-mixture", "laplace-t"],
                   default="auto",
                   help="MCMC moves: auto (default: laplace-t with the time-domain "
                        "likelihood, stretch otherwise), emcee's stretch move, t-mixture (0.8 "
                        "independence-t Metropolis with a proposal fitted to the walkers "
                        "+ 0.2 stretch) or laplace-t (the same with the proposal fixed at "
                        "the Laplace fit at the MAP: the shortest runs on near-Gaussian "
                        "posteriors, e.g. time-domain)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes for the MAP starts and walker batches (default: "
                   "the cores, os.cpu_count(); used only where a batch is slow enough to "
                   "pay for shipping it; 1: in this process)")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted run checkpointed in DIR/chain.h5 (same "
                   "arguments and seed: the same chain as an uninterrupted run)")
    p.add_argument("--keep-all", action="store_true",
                   help="posterior.nc with everything: float64, every draw's pointwise "
                   "log-likelihood per observable (default: lean, <= 20 MB)")
    p.add_argument("--prior", action="append", default=[], metavar="NAME=KIND:ARGS",
                   help="a prior replacing the default (repeatable): NAME=KIND:ARGS, NAME a "
                   "parameter or effect.parameter of a candidate, KIND uniform, "
                   "log-uniform, normal, truncnormal, halfnormal or lognormal (median, gsd"
                   "[, lo, hi]), e.g. --prior coulomb_friction.F_c=lognormal:50,2 "
                   "(docs/model-spec.md)")
    p.add_argument("--no-report", action="store_true", help="skip report.html")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from calib.executors import LazyPoolExecutor, worker_count
    from calib.likelihood.factory import default_kind
    from calib.problem import CalibrationProblem, calibrate, load_dataset

    workers = worker_count(args.workers, "--workers")
    ds = load_dataset(args.dataset)
    lik = args.likelihood or default_kind(ds)
    flags = {"frf_method": args.frf_method, "band_hz": args.band_hz,
             "bin_stride": args.bin_stride, "oversample": args.oversample,
             "decimate": args.decimate, "block_s": args.block_s}
    opts = {}
    if lik != "modal-table":
        from calib._series import OPTION_KEYS
        for k, v in flags.items():
            if v is None:
                continue
            if k not in OPTION_KEYS[lik]:
                from sim.errors import ParameterError
                raise ParameterError("--" + k.replace("_", "-"), f"an option of the {lik} "
                                     "likelihood", v)
            opts[k] = v
    elif any(v is not None for v in flags.values()):
        from sim.errors import ParameterError
        used = [k for k, v in flags.items() if v is not None]
        raise ParameterError("--" + used[0].replace("_", "-"), "--likelihood spectral or "
                             "time-domain (not an option of modal-table)")
    model = args.model
    if args.prior:
        from calib.models import parse_prior_option, resolve_model, with_prior_overrides
        model = with_prior_overrides(resolve_model(model),
                                     dict(parse_prior_option(t) for t in args.prior))
    pb = CalibrationProblem(ds, model, likelihood=lik, **opts)
    print(f"isocal calibrate: {pb.dataset.name} ({pb.dataset.rig.kind}), model "
          f"{pb.spec.name}: free {', '.join(pb.space.names)}; {pb.likelihood.n_obs} "
          f"observations; likelihood {lik}; {pb.predictor.method}", file=sys.stderr)
    with warnings.catch_warnings(record=True) as wl, LazyPoolExecutor(workers) as ex:
        warnings.simplefilter("always")
        try:
            res = calibrate(pb, args.out, seed=args.seed, n_walkers=args.walkers,
                            n_ensembles=args.ensembles, max_steps=args.max_steps,
                            n_steps=args.steps, progress=not args.quiet,
                            report=not args.no_report, n_starts=args.map_starts,
                            moves=args.moves, checkpoint=True, resume=args.resume,
                            keep_all=args.keep_all, executor=ex, command=shlex.join(
                                ["isocal", *sys.argv[1:]]))
        except KeyboardInterrupt:
            ck = os.path.join(args.out, "chain.h5")
            raise KeyboardInterrupt(
                f"checkpoint kept in {ck}; continue with --resume" if os.path.isfile(ck)
                else "nothing written") from None
    for w in wl:  # a posterior against a prior bound is a finding said out loud
        loud = getattr(w.category, "__name__", "") == "IsocalBoundWarning"
        print(f"{'WARNING' if loud else 'warning'}: {w.message}", file=sys.stderr)
    print(f"{'parameter':<18}{'unit':<10}{'median':>12}{'5 %':>12}{'95 %':>12}"
          f"{'R-hat':>8}{'ESS':>8}")
    for n, p in res.summary["parameters"].items():
        print(f"{n:<18}{p['unit']:<10}{p['median']:>12.5g}{p['q05']:>12.5g}"
              f"{p['q95']:>12.5g}{p['r_hat']:>8.4f}{p['ess_bulk']:>8.0f}")
    for k, v in res.paths.items():
        print(f"{k}: {v}")
    return 0
