"""``isocal rig``: the virtual test rig.

``isocal rig simulate PLAN.toml --out DATASET [--overwrite] [--truth PATH]``

Simulates every run of the plan (docs/rig-plan.md; ``sim.virtual_rig``) and writes a
complete isolator-dataset/1 data set to DATASET plus the ground truth to
``DATASET.truth.json`` beside it (or ``--truth PATH``). Exit status 0 on success; 1 with
the message (file, field, what was expected -- or the failing run and its integration
status) on a bad plan or a failed simulation, in which case nothing is written.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("rig", help="virtual test rig: simulate a test plan into a data set",
                       description="The virtual test rig (sim.virtual_rig).")
    rs = p.add_subparsers(dest="rig_command", metavar="SUBCOMMAND")
    rs.required = True
    s = rs.add_parser(
        "simulate", help="simulate PLAN.toml into an isolator-dataset/1 data set",
        description="Simulate every run of PLAN.toml (docs/rig-plan.md) and write the data "
        "set DATASET and its ground truth DATASET.truth.json (beside it).")
    s.add_argument("plan", help="the plan TOML file")
    s.add_argument("--out", required=True, metavar="DATASET",
                   help="data-set directory to write")
    s.add_argument("--overwrite", action="store_true",
                   help="replace an existing data set in DATASET")
    s.add_argument("--truth", metavar="PATH", default=None,
                   help="where to write the truth JSON (default: DATASET.truth.json)")
    s.set_defaults(func=_simulate)


def _simulate(args) -> int:
    from sim.virtual_rig import simulate_plan, truth_path_for

    ds, truth = simulate_plan(args.plan, args.out, overwrite=args.overwrite,
                              truth_path=args.truth)
    tp = truth_path_for(args.out) if args.truth is None else Path(args.truth)
    print(f"wrote data set {ds.path} ({ds.rig.kind}, {len(ds.runs)} runs, "
          f"{len(ds.sensors)} sensors)")
    for info in truth["runs"]:
        print(f"  {info['file']}: {info['excitation']}, level {info['level']:g} "
              f"{info['level_unit']}, {info['duration_s']:g} s at {info['sample_rate_hz']:g} "
              f"Hz, rms dx {info['dx_rms_m']:.3g} m, {info['status']}")
    lin = truth.get("linear")
    if lin:
        fr = ", ".join(f"{f:.3f}" for f in lin["natural_frequencies_hz"][:4])
        print(f"  linear-part natural frequencies (Hz): {fr}")
    print(f"wrote truth {tp}")
    return 0
