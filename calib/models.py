"""Model specifications: which isolator, which rig values, which parameters are free.

A :class:`ModelSpec` (frozen) is what ``isocal calibrate --model`` takes: either a
built-in name or a TOML file (format in docs/model-spec.md).

Built-in models (:data:`BUILTIN_MODELS`):

* ``linear`` -- the quasi-linear isolator of §4-6: LinearSpring + ViscousDamper, free
  (k_d N/m, c N s/m) with the effects library's default priors;
* ``paper`` -- Eq. 8 with viscous damping (§7): k_d x - gamma x|x|^(alpha-1) + c x'. Sampled
  as (k_d, c, alpha, eps_gamma) with eps_gamma = gamma x_ref^(alpha-1) / k_d at the
  reference deflection x_ref = ``gamma_ref_m`` = 10 um (prior normal(0, 0.5); alpha
  uniform(1.2, 3.5)); gamma (N/m^alpha) is reported as a derived posterior variable. Why:
  gamma's unit changes with alpha, and at the micrometre r.m.s. deflections of the paper's
  levels the data see gamma sigma^(alpha-1), so (alpha, gamma) lie on a ridge curved like
  sigma^-(alpha-1) ~ e^(11.5 (alpha-1)) on which the MAP search and the ensemble sampler
  fail; (alpha, eps_gamma) is nearly orthogonal. ``gamma_ref_m=None`` samples gamma itself
  (prior normal(0, 1e10) N/m^alpha).

Both include the free model-error scales ``sigma_f_model`` ~ halfnormal(1 Hz) and
``sigma_zeta_model`` ~ halfnormal(0.01) (``model_error=False`` drops them; see
:mod:`calib.likelihood.modal_table` for why they are on by default).

Parameter names: the isolator's flat parameter names (``Isolator.param_names``), the rig's
flat names (``sim.rigs.PARAMETER_UNITS``, minus the isolator's k_d, c, eta) plus the alias
``k_r`` (N m/rad: k_r0 = k_rL, the clamp stiffness of §6), and the two error scales.
Every isolator parameter must be free or fixed; rig parameters not named come from the data
set (``sim.dataset.rig_from_dataset``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from sim.effects import EFFECTS, Element, Isolator, Param, Prior, linear_model, paper_model
from sim.errors import DatasetFormatError, ParameterError
from sim.rigs import PARAMETER_UNITS
from sim.toml_input import read_toml

from ._names import unknown_name
from .likelihood.modal_table import ERROR_PARAMS, RIG_ALIASES, power_law_names
from .priors import PRIOR_KINDS, make_prior
from .space import ParameterSpace

__all__ = ["ModelSpec", "FreeParam", "BUILTIN_MODELS", "builtin_spec", "load_model_spec",
           "with_prior_overrides", "parse_prior_option", "param_owners",
           "parse_model_spec", "resolve_model", "RIG_PARAMETERS", "DEFAULT_ERROR_PRIORS",
           "EPS_PRIOR", "isolator_params"]

#: rig parameters a spec may fix or free (name -> unit); the isolator owns k_d, c, eta
RIG_PARAMETERS: dict[str, str] = {
    **{k: u for k, u in PARAMETER_UNITS.items() if k not in ("k_d", "c", "eta")},
    "k_r": "N m/rad",
}
#: prior of eps_gamma (relative Eq. 8 stiffness change at x_ref; |eps| ~ 1 is strong)
EPS_PRIOR = Prior("normal", (0.0, 0.5))
DEFAULT_ERROR_PRIORS = {"f": Prior("halfnormal", (1.0,)), "zeta": Prior("halfnormal", (0.01,))}
BUILTIN_MODELS = {
    "linear": "LinearSpring + ViscousDamper (quasi-linear, §4-6): free k_d, c",
    "paper": "Eq. 8 + viscous damping (§7): free k_d, c, alpha, gamma",
}
_LIK_KEYS = {"modes": list, "n_elements": int, "band_hz": list, "use_damping": bool,
             "resolution_hz": float, "resolution_zeta": float,
             # spectral / time-domain options (checked by calib.problem)
             "frf_method": str, "bin_stride": int, "nperseg": int, "noise": str,
             "min_rel_sd": float, "oversample": int, "decimate": int, "block_s": float,
             "skip_s": float, "channels": list, "spectral": dict, "time-domain": dict}


@dataclass(frozen=True)
class FreeParam:
    """A free parameter: its ``Param`` (bounds already intersected with the user's) and
    prior. ``role`` is "isolator", "rig" or "error"."""

    param: Param
    role: str


@dataclass(frozen=True)
class ModelSpec:
    """A parsed model specification (immutable).

    Attributes:
        name: model name; source: the TOML path or "builtin:<name>".
        isolator: the isolator composition (``sim.effects.Isolator``).
        free: tuple of :class:`FreeParam` (isolator, rig and error parameters).
        fixed_isolator: ``{name: value}`` fixed isolator parameters (SI).
        rig_overrides: ``{name: value}`` fixed rig parameters (SI), applied to the data
            set's rig (``k_r`` sets k_r0 and k_rL).
        model_error: whether the error scales are in the model.
        likelihood: options of the likelihood (modes, n_elements, band_hz, ...).
        prior_notes: ``{name: how its prior was derived}`` once the default priors were
            centred on a data set (:func:`calib.likelihood.data_priors.scale_to_data`).
        data_scales: that data set's scales (``DataScales.to_dict()``), or None.
        prior_overrides: ``{"name" or "effect.name": Prior}`` the user's priors (model
            spec ``[priors]``, CLI ``--prior``), applied to the model's parameters and to
            every candidate effect the loop adds (:func:`with_prior_overrides`).
    """

    name: str
    isolator: Isolator
    free: tuple[FreeParam, ...]
    fixed_isolator: Mapping[str, float] = field(default_factory=dict)
    rig_overrides: Mapping[str, float] = field(default_factory=dict)
    model_error: bool = True
    likelihood: Mapping[str, object] = field(default_factory=dict)
    source: str = ""
    gamma_ref_m: float | None = None
    prior_notes: Mapping[str, str] = field(default_factory=dict)
    data_scales: Mapping[str, object] | None = None
    prior_overrides: Mapping[str, Prior] = field(default_factory=dict)

    def __post_init__(self):
        for n in ("fixed_isolator", "rig_overrides", "likelihood", "prior_notes",
                  "prior_overrides"):
            object.__setattr__(self, n, MappingProxyType(dict(getattr(self, n))))
        object.__setattr__(self, "free", tuple(self.free))
        names = [f.param.name for f in self.free]
        for n in self.isolator_names:
            if n not in names and n not in self.fixed_isolator:
                raise ParameterError(n, f"isolator parameter '{n}' of model '{self.name}' "
                                     "free or fixed")

    def __reduce__(self):  # mapping proxies do not pickle (process pools, Dask)
        return (type(self), (self.name, self.isolator, self.free, dict(self.fixed_isolator),
                             dict(self.rig_overrides), self.model_error, dict(self.likelihood),
                             self.source, self.gamma_ref_m, dict(self.prior_notes),
                             None if self.data_scales is None else dict(self.data_scales),
                             dict(self.prior_overrides)))

    @property
    def isolator_names(self) -> tuple[str, ...]:
        """The isolator's parameter names as sampled (``eps_gamma`` for a power-law gamma
        when ``gamma_ref_m`` is set)."""
        return tuple(p.name for p in isolator_params(self.isolator, self.gamma_ref_m))

    @property
    def free_names(self) -> tuple[str, ...]:
        return tuple(f.param.name for f in self.free)

    @property
    def rig_free(self) -> tuple[str, ...]:
        """Free rig parameter names, in spec order."""
        return tuple(f.param.name for f in self.free if f.role == "rig")

    def param_order(self) -> tuple[str, ...]:
        """The model's parameter order: isolator parameters, free rig parameters, error
        scales (the ``ModalTableLikelihood.param_names``)."""
        err = tuple(f.param.name for f in self.free if f.role == "error")
        return self.isolator_names + self.rig_free + err

    def space(self, error_names=None) -> ParameterSpace:
        """The :class:`ParameterSpace`; ``error_names`` restricts the error scales to
        those the likelihood uses (e.g. no ``sigma_zeta_model`` without damping data)."""
        free = [f.param for f in self.free
                if f.role != "error" or error_names is None or f.param.name in error_names]
        po = self.param_order()
        free.sort(key=lambda p: po.index(p.name))
        order = [n for n in self.param_order() if n in {p.name for p in free}
                 or n in self.fixed_isolator]
        return ParameterSpace(free, fixed=dict(self.fixed_isolator), order=order)

    def describe(self) -> dict:
        """JSON-able description (for summary.json)."""
        return {"name": self.name, "source": self.source, "isolator": repr(self.isolator),
                "equation": self.isolator.equation,
                "free": {f.param.name: {"role": f.role, "unit": f.param.unit,
                                        "prior": str(f.param.prior),
                                        "bounds": [str(b) for b in f.param.bounds],
                                        "prior_source": self.prior_notes.get(
                                            f.param.name, "library default (not scaled "
                                            "to the data)")}
                         for f in self.free},
                "data_scales": None if self.data_scales is None else dict(self.data_scales),
                "fixed_isolator": dict(self.fixed_isolator),
                "rig_overrides": dict(self.rig_overrides), "model_error": self.model_error,
                "gamma_ref_m": self.gamma_ref_m,
                "likelihood": {k: v for k, v in self.likelihood.items()}}


def _error_params(priors=None) -> list[FreeParam]:
    out = []
    for k, (name, unit) in ERROR_PARAMS.items():
        pr = (priors or {}).get(k, DEFAULT_ERROR_PRIORS[k])
        doc = "model-error sd added in quadrature to the measurement sd"
        out.append(FreeParam(Param(name, unit, doc, pr.args[0], (0.0, math.inf), pr),
                             "error"))
    return out


def isolator_params(iso: Isolator, gamma_ref_m=None) -> tuple[Param, ...]:
    """The isolator's ``Param`` s as sampled: with ``gamma_ref_m`` each PowerLawStiffness
    gamma becomes ``eps_gamma`` = gamma x_ref^(alpha-1) / k_d (1), prior normal(0, 0.5)."""
    names, cols = power_law_names(iso, gamma_ref_m)
    out = list(iso.params)
    for _, jg in cols:
        out[jg] = Param(names[jg], "1", f"gamma x_ref^(alpha-1) / k_d at x_ref = "
                        f"{gamma_ref_m:g} m (relative Eq. 8 stiffness change)", 0.0,
                        (-math.inf, math.inf), EPS_PRIOR)
    return tuple(out)


def builtin_spec(name: str, *, model_error: bool = True, gamma_ref_m: float | None = 1e-5,
                 **likelihood) -> ModelSpec:
    """The built-in :class:`ModelSpec` ``"linear"`` or ``"paper"`` (module docstring).

    ``gamma_ref_m`` (paper only): sample eps_gamma at this reference deflection (default
    10 um) instead of gamma (``None``: gamma itself, prior normal(0, 1e10) N/m^alpha).
    """
    ref = None
    if name == "linear":
        iso = linear_model()
        free = [FreeParam(p, "isolator") for p in iso.params]
    elif name == "paper":
        iso = paper_model()
        ref = gamma_ref_m
        free = []
        for p in isolator_params(iso, ref):
            if p.name == "gamma":
                p = Param(p.name, p.unit, p.doc, p.default, p.bounds,
                          Prior("normal", (0.0, 1e10)), p.strict, p.allow_inf)
            free.append(FreeParam(p, "isolator"))
    else:
        raise ParameterError("--model", "a built-in model (" + ", ".join(BUILTIN_MODELS)
                             + ") or a TOML model-spec file", name)
    if model_error:
        free += _error_params()
    return ModelSpec(name=name, isolator=iso, free=tuple(free), model_error=model_error,
                     likelihood=likelihood, source=f"builtin:{name}", gamma_ref_m=ref)


# TOML -------------------------------------------------------------------------------------
def load_model_spec(path) -> ModelSpec:
    """Read and parse a model-spec TOML file (errors name the file and key)."""
    path = Path(path)
    if not path.exists():
        raise unknown_name("--model", str(path), BUILTIN_MODELS,
                           "an existing TOML model-spec file or a built-in model:")
    try:
        doc = read_toml(path)
    except DatasetFormatError as e:  # a folder, not UTF-8, not TOML, a 400-digit integer
        where = str(path) if e.field is None else _key(str(path), e.field)
        raise ParameterError(where, e.expected, e.got) from None
    return parse_model_spec(doc, source=str(path))


def resolve_model(spec) -> ModelSpec:
    """A ModelSpec, a built-in name, or a path to a TOML file -> :class:`ModelSpec`."""
    if isinstance(spec, ModelSpec):
        return spec
    s = str(spec)
    if s in BUILTIN_MODELS:
        return builtin_spec(s)
    return load_model_spec(s)


def _key(src, k):
    return f"{src}: [{k}]" if src else k


def _prior(src, where, d) -> Prior:
    if not isinstance(d, Mapping) or "prior" not in d:
        raise ParameterError(_key(src, where), "a table with 'prior' (kind) and 'args'", d)
    args = d.get("args", [])
    if not isinstance(args, list) or not all(isinstance(a, int | float) for a in args):
        raise ParameterError(_key(src, where) + ".args", "a list of numbers", args)
    kind = PRIOR_KINDS.get(str(d["prior"]).lower())
    if kind is None:
        raise ParameterError(_key(src, where) + ".prior", "one of "
                             + ", ".join(sorted(set(PRIOR_KINDS))), d["prior"])
    try:
        pr = Prior(kind, tuple(_float(src, where + ".args", a) for a in args))
        make_prior(where, pr)
    except ParameterError as e:
        raise ParameterError(_key(src, where), e.expected, e.got) from None
    return pr


def _float(src, where, v) -> float:
    """A TOML number (not a bool, not a string) as a float; a finite one unless "inf"."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ParameterError(_key(src, where), "numbers", v)
    try:
        return float(v)
    except OverflowError:  # an integer beyond the float range
        raise ParameterError(_key(src, where), "numbers within the float range",
                             v) from None


def _bounds(src, where, d, default):
    b = d.get("bounds") if isinstance(d, Mapping) else None
    if b is None:
        return default
    if not (isinstance(b, list) and len(b) == 2):
        raise ParameterError(_key(src, where) + ".bounds", "[lo, hi]", b)
    lo, hi = (_float(src, where + ".bounds", x) for x in b)
    lo, hi = max(lo, default[0]), min(hi, default[1])
    if not lo < hi:
        raise ParameterError(_key(src, where) + ".bounds", f"an interval overlapping the "
                             f"admissible bounds {default}", b)
    return (lo, hi)


def _effects(src, doc) -> Isolator:
    items = doc.get("effects")
    if not isinstance(items, list) or not items:
        raise ParameterError(_key(src, "model") + ".effects", "a non-empty list of effect "
                             "names (" + ", ".join(EFFECTS) + ") or tables {name=..., ...}",
                             items)
    elems = []
    for i, it in enumerate(items):
        if isinstance(it, str):
            name, cfg = it, {}
        elif isinstance(it, Mapping) and "name" in it:
            cfg = {k: v for k, v in it.items() if k != "name"}
            name = it["name"]
        else:
            raise ParameterError(f"{_key(src, 'model')}.effects[{i}]", "an effect name or "
                                 "{name = ..., <options>}", it)
        cls = EFFECTS.get(name) if isinstance(name, str) else None
        if cls is None:
            raise ParameterError(f"{_key(src, 'model')}.effects[{i}]",
                                 "one of " + ", ".join(EFFECTS), name)
        try:
            e = cls(**cfg)
        except (TypeError, ValueError) as err:
            raise ParameterError(f"{_key(src, 'model')}.effects[{i}] ({name})",
                                 f"valid options ({err})", cfg) from None
        if not isinstance(e, Element):
            raise ParameterError(f"{_key(src, 'model')}.effects[{i}]", "an isolator force "
                                 "element; rig effects (clamp compliance) are rig "
                                 "parameters here, e.g. [free.k_r]", name)
        elems.append(e)
    return Isolator(*elems)


def parse_model_spec(doc: Mapping, source: str = "") -> ModelSpec:
    """Parse the TOML document of a model spec (see docs/model-spec.md)."""
    src = source
    known = {"model", "free", "fixed", "model_error", "likelihood", "priors"}
    for k in doc:
        if k not in known:
            raise ParameterError(_key(src, k), "one of the tables " + ", ".join(sorted(known)))
    model = doc.get("model", {})
    if not isinstance(model, Mapping):
        raise ParameterError(_key(src, "model"), "a table")
    ref = model.get("gamma_ref_m")
    if ref == "none":
        ref = None
    elif ref is not None and (isinstance(ref, bool) or not isinstance(ref, int | float)
                              or not ref > 0):
        raise ParameterError(_key(src, "model") + ".gamma_ref_m", "a reference deflection "
                             '> 0 in m or "none"', ref)
    if "builtin" in model:
        kw = {} if "gamma_ref_m" not in model else {"gamma_ref_m": ref}
        base = builtin_spec(str(model["builtin"]), model_error=False, **kw)
        iso = base.isolator
        ref = base.gamma_ref_m
        defaults = {f.param.name: f.param for f in base.free}
    else:
        iso = _effects(src, model)
        defaults = {}
    iso_params = {p.name: defaults.get(p.name, p) for p in isolator_params(iso, ref)}
    free_doc = doc.get("free", {})
    fixed_doc = doc.get("fixed", {})
    if not isinstance(free_doc, Mapping) or not isinstance(fixed_doc, Mapping):
        raise ParameterError(_key(src, "free/fixed"), "tables")
    free: list[FreeParam] = []
    notes: dict[str, str] = {}  # priors the user wrote: never rescaled to the data
    for n, d in free_doc.items():
        where = f"free.{n}"
        if n in fixed_doc:
            raise ParameterError(_key(src, where), "a parameter either free or fixed")
        if n in iso_params:
            p = iso_params[n]
            pr = _prior(src, where, d) if isinstance(d, Mapping) and d else p.prior
            if isinstance(d, Mapping) and "prior" in d:
                notes[n] = f"user-given prior ({_key(src, where)})"
            free.append(FreeParam(Param(n, p.unit, p.doc, p.default,
                                        _bounds(src, where, d, p.bounds), pr, p.strict,
                                        p.allow_inf), "isolator"))
        elif n in RIG_PARAMETERS:
            pr = _prior(src, where, d)
            b = _bounds(src, where, d, (0.0, math.inf))
            free.append(FreeParam(Param(n, RIG_PARAMETERS[n], f"rig parameter {n}",
                                        pr.args[0], b, pr, (True, False)), "rig"))
        else:
            raise ParameterError(_key(src, where), "an isolator parameter ("
                                 + ", ".join(iso_params) + ") or a rig parameter ("
                                 + ", ".join(RIG_PARAMETERS) + ")")
    fixed_iso, rig = {}, {}
    for n, v in fixed_doc.items():
        where = f"fixed.{n}"
        if isinstance(v, bool) or not isinstance(v, int | float) and v != "inf":
            raise ParameterError(_key(src, where), "a number (SI units) or \"inf\"", v)
        v = float(v) if v == "inf" else _float(src, where, v)
        if n in iso_params:
            if not iso_params[n].inside(v):
                raise ParameterError(_key(src, where), f"a value in {iso_params[n].bounds_text()}"
                                     f" {iso_params[n].unit}", v)
            fixed_iso[n] = v
        elif n in RIG_PARAMETERS:
            rig[n] = v
        else:
            raise ParameterError(_key(src, where), "an isolator parameter ("
                                 + ", ".join(iso_params) + ") or a rig parameter ("
                                 + ", ".join(RIG_PARAMETERS) + ")")
    missing = [n for n in iso_params if n not in fixed_iso
               and n not in {f.param.name for f in free}]
    if missing:
        if "builtin" in model:  # built-in defaults fill in
            free += [FreeParam(iso_params[n], "isolator") for n in missing]
        else:
            raise ParameterError(_key(src, "free/fixed"), "every isolator parameter free "
                                 "(with a prior, or {} for the default) or fixed; missing: "
                                 + ", ".join(missing))
    me = doc.get("model_error", {"enabled": True})
    if not isinstance(me, Mapping):
        raise ParameterError(_key(src, "model_error"), "a table {enabled, f_hz, zeta}", me)
    for k in me:
        if k not in ("enabled", "f_hz", "zeta"):
            raise ParameterError(_key(src, f"model_error.{k}"), "one of the keys enabled, "
                                 "f_hz, zeta")
    enabled = me.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ParameterError(_key(src, "model_error") + ".enabled", "a TOML boolean, true or "
                             "false (not a string)", enabled)
    if enabled:
        pri = {}
        for k, key in (("f", "f_hz"), ("zeta", "zeta")):
            if key in me:
                pri[k] = _prior(src, f"model_error.{key}", me[key])
        free += _error_params(pri)
    lik = doc.get("likelihood", {})
    if not isinstance(lik, Mapping):
        raise ParameterError(_key(src, "likelihood"), "a table", lik)
    lik = dict(lik)
    for k, v in lik.items():
        t = _LIK_KEYS.get(k)
        if t is None:
            raise ParameterError(_key(src, f"likelihood.{k}"), "one of "
                                 + ", ".join(_LIK_KEYS))
        if t is float and isinstance(v, int):
            v = float(v)
        if not isinstance(v, t) or isinstance(v, bool) and t is not bool:
            raise ParameterError(_key(src, f"likelihood.{k}"), f"a {t.__name__}", v)
    if "band_hz" in lik and len(lik["band_hz"]) != 2:
        raise ParameterError(_key(src, "likelihood.band_hz"), "[f_lo, f_hi] in Hz",
                             lik["band_hz"])
    for n in rig:
        if n in RIG_ALIASES and any(t in rig for t in RIG_ALIASES[n]):
            raise ParameterError(_key(src, f"fixed.{n}"), f"either {n} or "
                                 + "/".join(RIG_ALIASES[n]))
    name = str(model.get("name", Path(source).stem if source else "model"))
    spec = ModelSpec(name=name, isolator=iso, free=tuple(free), fixed_isolator=fixed_iso,
                     rig_overrides=rig, model_error=enabled, likelihood=lik,
                     source=source or "toml", gamma_ref_m=ref, prior_notes=notes)
    pri_doc = doc.get("priors", {})
    if not isinstance(pri_doc, Mapping):
        raise ParameterError(_key(src, "priors"), 'a table {"effect.parameter" = {prior = '
                             '"lognormal", args = [...]}}', pri_doc)
    if pri_doc:
        spec = with_prior_overrides(spec, {k: _prior(src, f"priors.{k}", v)
                                           for k, v in pri_doc.items()})
    try:
        spec.space()
    except ParameterError as e:  # prior vs bounds, say which file
        raise ParameterError(_key(src, f"free.{e.name}"), e.expected, e.got) from None
    return spec


# user prior overrides -------------------------------------------------------------------
def param_owners(iso: Isolator) -> dict:
    """{flat parameter name: (element, the element's own Param)} of an isolator."""
    out = {}
    for e, sl in zip(iso.elements, iso.param_slices, strict=True):
        for p0, p in zip(e.params, iso.params[sl], strict=True):
            out[p.name] = (e, p0)
    return out


def parse_prior_option(text: str, where: str = "--prior") -> tuple[str, Prior]:
    """``"NAME=KIND:A,B[,LO,HI]"`` (NAME a parameter, or ``effect.parameter`` for a
    candidate, e.g. ``coulomb_friction.F_c=lognormal:50,2``) -> (NAME, Prior)."""
    t = str(text)
    name, eq, rest = t.partition("=")
    kind, colon, args = rest.partition(":")
    if not (eq and colon and name.strip() and kind.strip()):
        raise ParameterError(where, "NAME=KIND:ARGS, e.g. coulomb_friction.F_c="
                             "lognormal:50,2 (kinds: " + ", ".join(sorted(set(PRIOR_KINDS)))
                             + ")", t)
    try:
        vals = [float(a) for a in args.split(",") if a.strip()]
    except ValueError:
        raise ParameterError(where, "comma-separated numbers after KIND:", t) from None
    k = PRIOR_KINDS.get(kind.strip().lower())
    if k is None:
        raise ParameterError(where, "a prior kind: " + ", ".join(sorted(set(PRIOR_KINDS))),
                             kind)
    pr = Prior(k, tuple(vals))
    try:
        make_prior(name.strip(), pr)
    except ParameterError as e:
        raise ParameterError(f"{where} {name.strip()}", e.expected, e.got) from None
    return name.strip(), pr


def with_prior_overrides(spec: ModelSpec, overrides=None) -> ModelSpec:
    """``spec`` with user priors: ``overrides`` ``{"name" | "effect.name": Prior}``
    (added to ``spec.prior_overrides``) applied to every free parameter they name; a
    key naming an effect not in the model is kept for the loop's candidates. Applied
    priors are marked user-given (never rescaled to the data).

    Raises:
        ParameterError: a key that names neither a free parameter of the model nor
            ``effect.parameter`` of a registered effect; a prior without mass inside the
            parameter's bounds.
    """
    over = {**dict(spec.prior_overrides), **dict(overrides or {})}
    if not over:
        return spec
    own = param_owners(spec.isolator)
    names = {f.param.name for f in spec.free}
    for key in over:
        eff, dot, pn = key.rpartition(".")
        ok = key in names if not dot else (
            eff in EFFECTS and pn in {p.name for p in EFFECTS[eff]().params})
        if not ok:
            raise ParameterError(f"--prior {key}", "a free parameter of the model ("
                                 + ", ".join(sorted(names)) + ") or effect.parameter of an "
                                 "effect (" + ", ".join(EFFECTS) + ")", key)
    free, notes = [], dict(spec.prior_notes)
    for f in spec.free:
        p = f.param
        e = own.get(p.name)
        key = p.name if p.name in over else (f"{e[0].name}.{e[1].name}" if e else None)
        if key not in over:
            free.append(f)
            continue
        pr = over[key]
        try:
            make_prior(p.name, pr, p.bounds, p.strict)
        except ParameterError as err:
            raise ParameterError(f"--prior {key}", err.expected, err.got) from None
        free.append(FreeParam(Param(p.name, p.unit, p.doc, p.default, p.bounds, pr,
                                    p.strict, p.allow_inf), f.role))
        notes[p.name] = f"user-given prior ({key} = {pr})"
    return dataclasses.replace(spec, free=tuple(free), prior_notes=notes,
                               prior_overrides=over)
