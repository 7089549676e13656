"""``isocal effects``: list the physical-effects library (elements and rig effects).

``isocal effects [NAME ...] [--compose A+B+...] [--json]``

Without arguments, every registered effect (``sim.effects.EFFECTS``) is listed with its
kind (isolator force element or rig effect), law, internal states and parameters: name,
SI unit, meaning, default, admissible bounds and default prior. ``NAME ...`` restricts
the listing; ``--compose linear_spring+viscous_damper+maxwell+maxwell`` shows the flat
parameter names of that composition (collisions get ``_2``, ``_3`` ...).

``--json`` prints ``{"effects": [{"name", "class", "kind", "equation", "n_states",
"state_names", "dissipative", "linear", "has_events", "params": [{"name", "unit", "doc",
"default", "bounds": [lo, hi], "strict": [lo_open, hi_open], "allow_inf", "prior":
{"kind", "args"}}]}]}``
(plus ``"composition"`` with ``--compose``); infinite numbers are the strings "inf"/"-inf".
"""

from __future__ import annotations

import json
import math

from sim.effects import EFFECTS, Element, Isolator, get_effect
from sim.errors import ParameterError

__all__ = ["register", "describe_effect"]


def register(sub) -> None:
    p = sub.add_parser(
        "effects", help="list isolator effects (elements), their parameters and priors",
        description="List the physical-effects library: every element with its law, "
        "parameters (SI units), bounds and default priors.")
    p.add_argument("names", nargs="*", metavar="NAME",
                   help="effects to show (default: all); one of " + ", ".join(EFFECTS))
    p.add_argument("--compose", metavar="A+B+...", default=None,
                   help="show the flat parameter names of a composition, e.g. "
                   "linear_spring+viscous_damper+power_law_stiffness")
    p.add_argument("--json", action="store_true", help="print JSON (see module doc)")
    p.set_defaults(func=_run)


def _num(x: float):
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def describe_effect(effect) -> dict:
    """JSON-ready description of an effect instance (see the module docstring)."""
    is_el = isinstance(effect, Element)
    return {
        "name": effect.name,
        "class": type(effect).__name__,
        "kind": effect.kind,
        "equation": effect.equation,
        "n_states": int(effect.n_states) if is_el else 0,
        "state_names": list(effect.state_names) if is_el else [],
        "dissipative": bool(effect.dissipative) if is_el else False,
        "linear": bool(effect.linear) if is_el else False,
        "has_events": bool(effect.has_events) if is_el else False,
        "params": [
            {"name": p.name, "unit": p.unit, "doc": p.doc, "default": _num(p.default),
             "bounds": [_num(p.bounds[0]), _num(p.bounds[1])], "strict": list(p.strict),
             "allow_inf": p.allow_inf,
             "prior": {"kind": p.prior.kind, "args": [_num(a) for a in p.prior.args]}}
            for p in effect.params
        ],
    }


def _compose(spec: str) -> Isolator:
    parts = [s.strip() for s in spec.split("+")]
    if not all(parts):
        raise ParameterError("--compose", "effect names joined by '+', e.g. "
                             "linear_spring+viscous_damper", spec)
    elements = []
    for name in parts:
        e = get_effect(name)
        if not isinstance(e, Element):
            raise ParameterError("--compose", f"isolator force elements ({name} is a rig "
                                 "effect)", spec)
        elements.append(e)
    return Isolator(*elements)


def _run(args) -> int:
    names = args.names or list(EFFECTS)
    effects = [get_effect(n) for n in names]
    out = {"effects": [describe_effect(e) for e in effects]}
    iso = _compose(args.compose) if args.compose else None
    if iso is not None:
        out["composition"] = {"elements": [e.name for e in iso.elements],
                              "param_names": list(iso.param_names),
                              "n_states": iso.n_states}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for d in out["effects"]:
        kind = "rig effect" if d["kind"] == "rig" else "element"
        flags = [f for f, on in (("dissipative", d["dissipative"]), ("linear", d["linear"]),
                                 ("events", d["has_events"])) if on]
        print(f"{d['name']}  ({d['class']}, {kind}{', ' + ', '.join(flags) if flags else ''})")
        print(f"    {d['equation']}")
        if d["n_states"]:
            print(f"    states: {d['n_states']} ({', '.join(d['state_names'])})")
        for p, par in zip(d["params"], effects[out["effects"].index(d)].params, strict=True):
            print(f"    {p['name']:<10} {p['unit']:<11} default {par.default:<10.4g} "
                  f"bounds {par.bounds_text():<16} prior {par.prior}  -- {p['doc']}")
        print()
    if iso is not None:
        c = out["composition"]
        print(f"composition {' + '.join(c['elements'])}: theta = "
              f"({', '.join(c['param_names'])}); {c['n_states']} states")
    return 0
