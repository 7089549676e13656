"""``isocal modes``: natural frequencies and mode shapes of a data set's quasi-linear model.

``isocal modes DATASET [--set NAME=VALUE ...] [--json] [--n-modes N]``

* kind "sdof": m1 on the isolator over a rigid base, f = sqrt(k_d / m1) / (2 pi) (§4).
* kind "mdof": the exact continuous model of Eq. 1-2 with 5-6 (``sim.beam.continuous``);
  mode shapes are given as the m1 amplitude and the beam displacement at the isolator and
  at every beam sensor of dataset.toml, normalised to unit modal mass (kg^-1/2).

The rig comes from ``sim.dataset.rig_from_dataset(ds, **overrides)``; ``--set`` overrides
or completes its flat SI parameters (e.g. ``--set k_d=81e3``, ``--set I2=0``,
``--set k_r0=2e4``). DATASET is a data-set directory, its dataset.toml, or the name of a
bundled data set (e.g. ``mdof-isolator-1``, see ``calib.paper``).

``--json`` prints exactly ``{"frequencies_hz": [...], "model": "...", "parameters": {...}}``
(parameters: the flat SI parameters used; an infinite support stiffness is the string
"inf").
"""

from __future__ import annotations

import json
import math

import numpy as np

from calib._names import unknown_name
from calib.paper import resolve_dataset
from sim.errors import ParameterError, quote_user_text
from sim.rigs import MdofRig, SdofRig

__all__ = ["register", "parse_overrides", "valid_rig_names", "compute_modes"]

_MODELS = {
    "sdof": "sdof: rigid base, f = sqrt(k_d/m1)/(2 pi)",
    "mdof": "mdof: continuous quasi-linear beam model (sim.beam.continuous, Eq. 1-2, 5-6)",
}


def register(sub) -> None:
    p = sub.add_parser(
        "modes", help="natural frequencies and mode shapes of the rig's quasi-linear model",
        description="Natural frequencies (Hz) and mode shapes of DATASET's quasi-linear "
        "model: sdof sqrt(k_d/m1); mdof the continuous beam model (paper Eq. 1-2, 5-6).")
    p.add_argument("dataset", help="data-set directory, its dataset.toml, or a bundled "
                   "data-set name (e.g. sdof-isolator-1)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="NAME=VALUE", help="override a flat SI rig parameter, e.g. "
                   "k_d=81e3 (N/m), m1=1.33 (kg), I2=0 (kg m^2); repeatable")
    p.add_argument("--json", action="store_true", help="print JSON: frequencies_hz, model, "
                   "parameters")
    p.add_argument("--n-modes", type=int, default=3, metavar="N",
                   help="number of modes (mdof; default 3; an sdof rig has one)")
    p.set_defaults(func=_run)


def parse_overrides(items, valid: tuple[str, ...]) -> dict:
    """``["k_d=81e3", ...]`` -> ``{"k_d": 81000.0}``; names must be in ``valid``.

    Raises:
        ParameterError: malformed item (no '=', empty name or value, non-numeric value)
            or an unknown name (the message lists the valid names).
    """
    out: dict = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise ParameterError("--set", "NAME=VALUE with a parameter name and a value, "
                                 "e.g. --set k_d=81e3", item)
        if name not in valid:
            raise unknown_name(name, name, valid, "a parameter of this rig:")
        if name == "boundary":
            out[name] = value
            continue
        try:
            out[name] = float(value)
        except ValueError:
            raise ParameterError(name, "a number in SI units (e.g. 81e3)", value) from None
    return out


def valid_rig_names(kind: str) -> tuple[str, ...]:
    """The ``--set`` names of a data set's rig kind ("sdof", "mdof"; others: none)."""
    return _valid_names(kind) if kind in _MODELS else ()


def _valid_names(kind: str) -> tuple[str, ...]:
    if kind == "sdof":
        return SdofRig.parameter_names()
    return MdofRig.parameter_names() + ("boundary",)


def _jsonable(v):
    v = float(v)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return v


def compute_modes(ds, overrides: dict, n_modes: int = 3) -> dict:
    """Modes of the data set's quasi-linear model.

    Returns:
        {"model": str, "frequencies_hz": (n,), "parameters": {name: SI value},
        "m1": (n,) m1 amplitudes, "beam": {label: (n,)} beam displacements (kg^-1/2)}.
    """
    from sim.dataset import rig_from_dataset

    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1:
        raise ParameterError("--n-modes", "a positive integer", n_modes)
    kind = ds.rig.kind
    if kind not in _MODELS:
        raise ParameterError("rig.kind", "an sdof or mdof data set (a component test has "
                             "no rig model)", kind)
    rig = rig_from_dataset(ds, **overrides)
    if kind == "sdof":
        from sim.sdof import natural_frequency_hz

        f = np.atleast_1d(float(natural_frequency_hz(rig)))
        return {"model": _MODELS[kind], "frequencies_hz": f, "parameters": rig.parameters(),
                "m1": np.array([1.0 / math.sqrt(float(rig.m1))]), "beam": {}}
    from sim.beam.continuous import mode_shapes, natural_frequencies

    points = {"isolator (y = a)": float(rig.a)}
    for s in ds.sensors:
        if s.at == "beam" and getattr(s, "location_m", None) is not None:
            points[f"sensor {s.name} (y = {s.location_m:g} m)"] = float(s.location_m)
    f = natural_frequencies(rig, n_modes)
    shapes = mode_shapes(rig, n_modes, y=list(points.values()))
    beam = {lab: shapes.beam[:, j] for j, lab in enumerate(points)}
    return {"model": _MODELS[kind], "frequencies_hz": f, "parameters": rig.parameters(),
            "m1": shapes.m1, "beam": beam}


def _run(args) -> int:
    from sim.dataset import read_dataset

    ds = read_dataset(resolve_dataset(args.dataset))
    overrides = parse_overrides(args.overrides, _valid_names(ds.rig.kind))
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        res = compute_modes(ds, overrides, args.n_modes)  # extreme forced values: checked
    if not np.all(np.isfinite(res["frequencies_hz"])):
        raise ParameterError("rig", "parameters giving finite natural frequencies (check "
                             "m1_kg and the overrides)",
                             [float(v) for v in res["frequencies_hz"]])
    if args.json:
        print(json.dumps({
            "frequencies_hz": [float(v) for v in res["frequencies_hz"]],
            "model": res["model"],
            "parameters": {k: _jsonable(v) for k, v in res["parameters"].items()},
        }, allow_nan=False))
        return 0
    print(f"{quote_user_text(ds.name, 200)}: {res['model']}")
    if ds.rig.kind == "sdof" and args.n_modes > 1:
        print("(an sdof rig has one mode)")
    labels = list(res["beam"])
    head = f"{'mode':>4}  {'f (Hz)':>10}  {'m1':>10}" + "".join(f"  {lab}" for lab in labels)
    print(head)
    for n, fr in enumerate(res["frequencies_hz"]):
        row = f"{n + 1:>4}  {fr:10.3f}  {res['m1'][n]:10.4f}"
        for lab in labels:
            row += f"  {res['beam'][lab][n]:>{len(lab)}.4f}"
        print(row)
    print("mode shapes: unit modal mass (kg^-1/2); m1 amplitude >= 0")
    print("parameters (SI): " + ", ".join(f"{k}={_jsonable(v)!s}" for k, v in
                                          res["parameters"].items()))
    return 0
