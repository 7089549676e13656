"""Default priors centred on the data: a model spec's library-default priors replaced by
the effects' data-scaled ones (``Effect.scaled_prior``, rules in ``sim.effects.scaling``)
at the data set's linear scales (``sim.measure.linear_scales.data_scales``).

Only a parameter whose prior is still the library's default is rescaled (the effect's
``Param.prior``, or Eq. 8's raw-gamma prior of the built-in ``paper`` spec); a prior the
user wrote in a model spec (``ModelSpec.prior_notes`` names it) is kept. Every rescaled prior is
stated (``ModelSpec.prior_notes`` -> summary.json ``problem.model.free[*].prior_source``,
``data_scales``). The built-in ``paper`` spec's eps_gamma reference deflection becomes
the data's largest r.m.s. deflection (eps_gamma ~ normal(0, 0.5) is then a power-law
term of up to ~0.5 k_d at the largest measured deflection, whatever the units).
An s.d.o.f. data set without ``rig.m1_kg`` gets m1 as a free rig parameter centred on
the fit's mass line (unless the spec fixes or frees m1 itself).
A spec already scaled (``data_scales`` set) is returned unchanged.
"""

from __future__ import annotations

import dataclasses
import math

from sim.effects import Param, Prior
from sim.measure.linear_scales import DataScales, data_scales

from ..models import FreeParam, ModelSpec, param_owners

__all__ = ["scale_to_data", "widen_priors", "DataScales", "data_scales",
           "GAMMA_DEFAULT_PRIORS", "WIDEN_FACTOR"]

#: raw Eq. 8 gamma priors the built-in specs use (treated as library defaults)
GAMMA_DEFAULT_PRIORS = (Prior("normal", (0.0, 1e10)),)
#: geometric sd of an undeclared m1's prior around the mass-line estimate (a factor 10:
#: the fit is typically within a few %, the prior only has to contain it)
M1_GSD = 10.0
#: a prior bound a posterior piles against is moved by this factor (once)
WIDEN_FACTOR = 100.0


def scale_to_data(spec: ModelSpec, dataset, scales: DataScales | None = None, *,
                  free_m1: bool = True) -> ModelSpec:
    """``spec`` with its default isolator priors centred on ``dataset`` (module doc).

    Args:
        spec: a :class:`ModelSpec`; dataset: a :class:`sim.dataset.Dataset`.
        scales: precomputed :class:`DataScales` (default: computed from ``dataset``).
        free_m1: free an undeclared m1 (False for a likelihood without rig parameters,
            the restoring force, which takes m1 as an option instead).

    Returns the spec unchanged when it is already scaled or the data set gives no
    scales (m.d.o.f. rig, no force/motion pair; then every prior_source says so).
    """
    if spec.data_scales is not None:
        return spec
    s = scales if scales is not None else data_scales(dataset)
    if s is None:
        why = ("library default: the data set gives no linear scales ("
               + ("m.d.o.f. rig" if dataset.rig.kind == "mdof" else
                  "no force and motion records at m1 and no modal table with m1") + ")")
        notes = {f.param.name: why for f in spec.free if f.role == "isolator"}
        return dataclasses.replace(spec, prior_notes={**notes, **spec.prior_notes},
                                   data_scales={"method": why})
    own = param_owners(spec.isolator)
    free, notes = [], dict(spec.prior_notes)
    for f in spec.free:
        p = f.param
        if f.role != "isolator" or p.name not in own:
            free.append(f)
            continue
        e, p0 = own[p.name]
        default = p.name not in spec.prior_notes and (
            p.prior == p0.prior or (p0.name == "gamma" and p.prior in GAMMA_DEFAULT_PRIORS))
        new = e.scaled_prior(p0.name, s) if default else None
        if new is None:
            notes.setdefault(p.name, "library default (dimensionless or not data-scaled)"
                             if default else "user-given prior (kept)")
            free.append(f)
            continue
        free.append(FreeParam(Param(p.name, p.unit, p.doc, p.default, p.bounds, new,
                                    p.strict, p.allow_inf), f.role))
        notes[p.name] = (f"{new}: data-scaled ({e.name}.{p0.name}, rules in "
                         "sim.effects.scaling) from k_d, c, x_rms, v_rms, F_rms, band of "
                         "data_scales")
    named = set(spec.rig_overrides) | {f.param.name for f in spec.free if f.role == "rig"}
    if (free_m1 and dataset.rig.kind == "sdof" and dataset.rig.m1_kg is None
            and s.m1_fitted
            and "m1" not in named):
        # an undeclared m1: free, centred on the accelerance mass line of the fit
        pr = Prior("lognormal", (s.m1, M1_GSD, s.m1 / 1e3, s.m1 * 1e3))
        err = [f for f in free if f.role == "error"]
        free = [f for f in free if f.role != "error"] + [FreeParam(Param(
            "m1", "kg", "isolated mass (not declared by the data set)", s.m1,
            (0.0, math.inf), pr, (True, False)), "rig")] + err
        notes["m1"] = (f"{pr}: rig.m1_kg not declared; free, centred on the mass line "
                       f"m = {s.m1:.4g} kg of the dynamic-stiffness fit (data_scales)")
    ref = spec.gamma_ref_m
    if ref is not None and spec.source.startswith("builtin:"):
        ref = s.x_rms
        for f in free:
            if f.param.name.startswith("eps_gamma"):
                notes[f.param.name] = (f"{f.param.prior}: relative power-law stiffness at "
                                       f"x_ref = {ref:.4g} m, the data's largest r.m.s. "
                                       "deflection")
    return dataclasses.replace(spec, free=tuple(free), prior_notes=notes,
                               data_scales=s.to_dict(), gamma_ref_m=ref)


def widen_priors(spec: ModelSpec, hits, factor: float = WIDEN_FACTOR):
    """``spec`` with each prior bound in ``hits`` (``calib.diagnostics.bound_hits``)
    moved ``factor`` x outwards: a positive end multiplied / divided (log-uniform,
    truncated lognormal, positive uniform ends), a signed uniform / truncnormal end
    moved by (factor - 1) x the support width.

    Returns:
        (spec, widened {name: [old prior, new prior]}, cannot {name: why}): an end that
        is the parameter's admissible bound (``Param.bounds``: physics, e.g. alpha > 1,
        c >= 0) or of a prior without a bound argument (normal, halfnormal) cannot move.
    """
    by = {h["name"]: h for h in hits}
    free, widened, cannot, notes = [], {}, {}, dict(spec.prior_notes)
    for f in spec.free:
        p, h = f.param, by.get(f.param.name)
        if h is None:
            free.append(f)
            continue
        pr, b, up = p.prior, h["bound"], h["end"] == "upper"
        adm = p.bounds[1] if up else p.bounds[0]
        args = list(pr.args)
        idx = {"lognormal": (2, 3), "log-uniform": (0, 1), "uniform": (0, 1),
               "truncnormal": (2, 3)}.get(pr.kind)
        if b == adm or idx is None or len(args) <= idx[1]:
            cannot[p.name] = ("its admissible bound (the parameter's physics)" if b == adm
                              else f"a {pr.kind} prior has no bound to move") + f" {b:.4g}"
            free.append(f)
            continue
        i = idx[1] if up else idx[0]
        lo, hi = args[idx[0]], args[idx[1]]
        if pr.kind in ("lognormal", "log-uniform") or (lo > 0 and hi > 0):
            args[i] = args[i] * factor if up else args[i] / factor
        else:
            args[i] = args[i] + (factor - 1) * (hi - lo) * (1 if up else -1)
        if not up and p.bounds[0] > -math.inf:
            args[i] = max(args[i], p.bounds[0])
        new = Prior(pr.kind, tuple(args))
        widened[p.name] = [str(pr), str(new)]
        notes[p.name] = f"{new}: widened x{factor:g} at the {h['end']} bound (was {pr})"
        free.append(FreeParam(Param(p.name, p.unit, p.doc, p.default, p.bounds, new,
                                    p.strict, p.allow_inf), f.role))
    return (dataclasses.replace(spec, free=tuple(free), prior_notes=notes), widened,
            cannot)
