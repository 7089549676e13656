"""The virtual-rig test plan (``plan.toml``): schema and validation, :class:`Plan`.

A plan describes a complete virtual test campaign: the rig exactly as in dataset.toml
(``[rig]``, isolator-dataset/1), the model options of the m.d.o.f. FE beam (``[model]``),
the true isolator -- a composition of ``sim.effects`` with its true parameter values
(``[isolator]``) --, the sensors with their known noise (``[[sensors]]``), the excitation
runs (``[[runs]]``), a seed and optionally the measurement chain's imperfections
(``[chain]``, :mod:`sim.virtual_rig._chain`). The user documentation, with an example, is
docs/rig-plan.md; :mod:`sim.virtual_rig.runner` turns a plan into a data set.

Every error is a :class:`sim.errors.DatasetFormatError` whose ``file`` is the plan file
(``"plan.toml"`` for a plan given as a dict) and whose ``field`` is the TOML path of the
offending key, e.g. ``isolator.params.alpha`` or ``runs[2].sample_rate_hz`` (runs and
sensors by their 1-based position in the plan).
"""

from __future__ import annotations

import posixpath
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..dataset.schema import Rig, Sensor
from ..effects import EFFECTS, Isolator, RigEffect, get_effect
from ..errors import DatasetFormatError, ParameterError
from ..limits import current_limits, override_hint
from ..toml_input import read_toml
from ._chain import ChainPlan, parse_chain
from ._checks import _err, _int, _need, _num, _only, _refile, _table
from .runs import EXCITATION_TYPES, PASSBAND_FRACTION, RunPlan, parse_runs

__all__ = [
    "PLAN_FORMAT",
    "PLAN_FILE",
    "EXCITATION_TYPES",
    "PASSBAND_FRACTION",
    "ModelOptions",
    "SimulationOptions",
    "RunPlan",
    "Plan",
    "load_plan",
]

PLAN_FORMAT = "isocal-rig-plan/1"
#: the file name used in errors for a plan given as a dict
PLAN_FILE = "plan.toml"
_TOP = ("format", "name", "description", "seed", "rig", "model", "isolator", "simulation",
        "sensors", "runs", "chain")
_MODEL = ("n_elements", "reduction", "mass", "zeta_beam", "damping")
_SIM = ("oversample", "substeps", "preroll_s", "max_abs_dx_m", "max_abs_x_m", "run_format")


@dataclass(frozen=True)
class ModelOptions:
    """``[model]`` (mdof): FE beam model of ``sim.beam.fe.mdof_structure`` (paper §7).

    Attributes:
        n_elements: number of beam elements N_be (the paper: N_be = 4), >= 1.
        reduction: None, "rotations" (the paper's co-ordinate reduction M_L^cr) or "guyan".
        mass: None (mdof_structure's default), "consistent" or "lumped".
        zeta_beam: modal damping ratio of the bare beam (1), >= 0.
        damping: "rayleigh" or "modal" proportional beam damping.
    """

    n_elements: int
    zeta_beam: float
    reduction: str | None = None
    mass: str | None = None
    damping: str = "rayleigh"


@dataclass(frozen=True)
class SimulationOptions:
    """``[simulation]``: integration and acquisition settings (all optional).

    Attributes:
        oversample: integration rate / sample rate r (integer >= 1) or "auto" (the
            default): the excitation is band-limited-interpolated to r * fs, integrated
            there and anti-aliased back to fs; "auto" doubles r from 4 per run until the
            records are converged against the sensor noise (:mod:`sim.virtual_rig._motion`;
            component rigs: 4).
        substeps: integrator steps per oversampled sample (default 1).
        preroll_s: settling time simulated before random and sine records (s); None:
            automatic (runner docs).
        max_abs_dx_m: |dx| beyond which a run is MULTIVALUED (m), None: no bound.
        max_abs_x_m: |x| beyond which a run is DIVERGED (m), default 1 m.
        run_format: "npz" (default) or "csv" run files.
    """

    oversample: int | str = "auto"
    substeps: int = 1
    preroll_s: float | None = None
    max_abs_dx_m: float | None = None
    max_abs_x_m: float = 1.0
    run_format: str = "npz"


@dataclass(frozen=True, eq=False)
class Plan:
    """A validated virtual-rig plan (build with :meth:`from_dict` / :func:`load_plan`).

    Attributes:
        name, description: the data set's name and description.
        seed: master seed (int >= 0); per-run seeds derive from it (runner docs).
        rig: :class:`sim.dataset.schema.Rig`, written unchanged as dataset.toml's [rig].
        model: :class:`ModelOptions` (mdof) or None.
        isolator: the true force composition (``sim.effects.Isolator``).
        theta: its true parameters, shape (n_params,), order ``isolator.param_names``.
        rig_effects: tuple of (RigEffect, theta (n,)) acting on the structure (mdof).
        sensors: tuple of :class:`sim.dataset.schema.Sensor` (``noise_rms`` set).
        runs: tuple of :class:`RunPlan`.
        simulation: :class:`SimulationOptions`.
        chain: the measurement chain's imperfections (``[chain]``,
            :class:`sim.virtual_rig._chain.ChainPlan`) or None (an ideal chain).
        source: the plan document as given (echoed into truth.json).
        file: the plan file name used in errors.
    """

    name: str
    seed: int
    rig: Rig
    isolator: Isolator
    theta: np.ndarray
    sensors: tuple
    runs: tuple
    description: str | None = None
    model: ModelOptions | None = None
    rig_effects: tuple = ()
    simulation: SimulationOptions = field(default_factory=SimulationOptions)
    chain: ChainPlan | None = None
    source: dict = field(default_factory=dict, repr=False)
    file: str = PLAN_FILE

    def __post_init__(self):
        f = self.file
        kind = self.rig.kind
        if kind in ("sdof", "mdof") and self.rig.m1_kg is None:
            raise _err(f, "rig.m1_kg", f"the true isolated mass (kg) for a virtual {kind} rig")
        if kind == "mdof" and self.model is None:
            raise _err(f, "model", "a [model] table (n_elements, zeta_beam) for kind mdof")
        if self.rig_effects and kind != "mdof":
            raise _err(f, "isolator.effects", "rig effects (e.g. clamp_compliance) only for "
                       "kind mdof", [e.name for e, _ in self.rig_effects])
        theta = np.array(self.theta, dtype=float).reshape(-1)
        theta.setflags(write=False)
        object.__setattr__(self, "theta", theta)
        self._check_sensors()
        files = set()
        for r in self.runs:
            norm = posixpath.normpath(r.file.replace("\\", "/"))  # r1.npz is ./r1.npz
            if norm in files:
                raise _err(f, r.where + "file", "a run file name used once (compared after "
                           "path normalisation)", r.file)
            files.add(norm)
        if not self.runs:
            raise _err(f, "runs", "at least one [[runs]] entry", [])

    def _check_sensors(self):
        f, kind = self.file, self.rig.kind
        if not self.sensors:
            raise _err(f, "sensors", "at least one [[sensors]] entry", [])
        seen = set()
        for i, s in enumerate(self.sensors, start=1):
            w = f"sensors[{i}]."
            if s.name in seen:
                raise _err(f, w + "name", "unique sensor names", s.name)
            seen.add(s.name)
            if s.noise_rms is None:
                raise _err(f, w + "noise_rms", "the known sensor noise r.m.s. (>= 0, in "
                           f"{s.unit})")
            if s.quantity == "force" and s.at != "m1":
                raise _err(f, w + "at", '"m1" for a force sensor (the excitation f1, or the '
                           'blocked force cell of a component test)', s.at)
            if s.at == "beam":
                if kind != "mdof":
                    raise _err(f, w + "at", '"m1" (no beam in a ' + kind + " rig)", s.at)
                self.rig.check_on_beam(f, w + "location_m", s.location_m)
            if s.at == "base" and kind != "component":
                raise _err(f, w + "at", '"m1"' + (' or "beam"' if kind == "mdof" else "")
                           + f" (the {kind} virtual rig has a rigid base: its motion is 0)",
                           s.at)
            if kind == "component" and s.at == "m1" and s.quantity != "force":
                raise _err(f, w + "quantity", '"force" at "m1" for a component test (the '
                           'force-cell side is blocked; motion sensors go at "base")',
                           s.quantity)
        have = {(s.quantity, s.at) for s in self.sensors}
        if kind == "component":
            for q, a in (("displacement", "base"), ("force", "m1")):
                if (q, a) not in have:
                    raise _err(f, "sensors", f'a {q} sensor at "{a}" for kind component')
        elif ("force", "m1") not in have:
            raise _err(f, "sensors", f'a force sensor at "m1" for kind {kind} (the '
                       "excitation f1 of Eq. 1)")

    # construction ----------------------------------------------------------------------
    @classmethod
    def from_dict(cls, doc: dict, file: str = PLAN_FILE) -> Plan:
        """Validate a plan document (as parsed from TOML) and build the :class:`Plan`."""
        f = str(file)
        _table(f, None, doc)
        _only(f, "", doc, _TOP)
        if "format" in doc and doc["format"] != PLAN_FORMAT:
            raise _err(f, "format", f'"{PLAN_FORMAT}" (or no format key)', doc["format"])
        name = _need(f, "", doc, "name")
        if not isinstance(name, str) or not name.strip():
            raise _err(f, "name", "a non-empty string", name)
        desc = doc.get("description")
        if desc is not None and not isinstance(desc, str):
            raise _err(f, "description", "a string", desc)
        seed = _int(f, "seed", _need(f, "", doc, "seed"), 0)
        try:
            rig = Rig.from_table(_table(f, "rig", _need(f, "", doc, "rig")))
        except DatasetFormatError as e:
            raise _refile(e, f) from None
        model = _model(f, doc.get("model"), rig.kind)
        iso, theta, rig_eff = _isolator(f, _table(f, "isolator", _need(f, "", doc,
                                                                     "isolator")))
        sim = _simulation(f, doc.get("simulation", {}))
        sensors = _sensors(f, _need(f, "", doc, "sensors"))
        runs = parse_runs(f, _need(f, "", doc, "runs"), rig.kind, sim.run_format)
        chain = parse_chain(f, doc.get("chain"), sensors)
        lim = current_limits().max_run_samples
        for r in runs:
            if sim.preroll_s is not None and not sim.preroll_s * r.sample_rate_hz <= lim:
                raise _err(f, "simulation.preroll_s", f"a settling time of at most {lim} "
                           f"samples at {r.where}sample_rate_hz = {r.sample_rate_hz:g} Hz"
                           + override_hint("max_run_samples"), sim.preroll_s)
        return cls(name=name, seed=seed, rig=rig, isolator=iso, theta=theta,
                   sensors=sensors, runs=runs, description=desc, model=model,
                   rig_effects=rig_eff, simulation=sim, chain=chain, source=doc, file=f)

    @property
    def params(self) -> dict[str, float]:
        """True parameters {flat name: value (SI)}: isolator elements, then rig effects."""
        out = dict(zip(self.isolator.param_names, self.theta.tolist(), strict=True))
        for e, t in self.rig_effects:
            out.update(zip(e.param_names, np.asarray(t, float).tolist(), strict=True))
        return out


def load_plan(plan) -> Plan:
    """A :class:`Plan` from a Plan, a dict, or the path of a TOML plan file."""
    if isinstance(plan, Plan):
        return plan
    if isinstance(plan, dict):
        return Plan.from_dict(plan)
    p = Path(plan)
    return Plan.from_dict(read_toml(p), file=str(p))


# ---------------------------------------------------------------------------------------
# sections

def _model(f, d, kind):
    if d is None:
        return None
    if kind != "mdof":
        raise _err(f, "model", "no [model] table for kind " + kind + " (FE beam options "
                   "are for mdof)")
    _table(f, "model", d)
    _only(f, "model.", d, _MODEL)
    n = _int(f, "model.n_elements", _need(f, "model.", d, "n_elements"), 1)
    z = _num(f, "model.zeta_beam", _need(f, "model.", d, "zeta_beam"), allow_zero=True)
    red = d.get("reduction")
    if red not in (None, "none", "rotations", "guyan"):
        raise _err(f, "model.reduction", '"none", "rotations" or "guyan"', red)
    mass = d.get("mass")
    if mass not in (None, "consistent", "lumped"):
        raise _err(f, "model.mass", '"consistent" or "lumped"', mass)
    damp = d.get("damping", "rayleigh")
    if damp not in ("rayleigh", "modal"):
        raise _err(f, "model.damping", '"rayleigh" or "modal"', damp)
    return ModelOptions(n_elements=n, zeta_beam=z, reduction=None if red == "none" else red,
                        mass=mass, damping=damp)


def _isolator(f, d):
    _only(f, "isolator.", d, ("effects", "params"))
    effs = _need(f, "isolator.", d, "effects")
    if not isinstance(effs, list) or not effs:
        raise _err(f, "isolator.effects", "a non-empty list of effect names (one of "
                   + ", ".join(EFFECTS) + ")", effs)
    elements, rig_effects = [], []
    for i, item in enumerate(effs, start=1):
        w = f"isolator.effects[{i}]"
        cfg = {}
        if isinstance(item, dict):
            cfg = dict(item)
            name = cfg.pop("name", None)
        else:
            name = item
        if not isinstance(name, str) or name not in EFFECTS:
            raise _err(f, w, "an effect name, one of " + ", ".join(EFFECTS), name)
        try:
            e = get_effect(name, **cfg)
        except (ParameterError, TypeError) as exc:
            raise _err(f, w, f"valid options for effect {name}", str(exc)) from None
        (rig_effects if isinstance(e, RigEffect) else elements).append(e)
    if not elements:
        raise _err(f, "isolator.effects", "at least one isolator force element (e.g. "
                   "linear_spring)", effs)
    iso = Isolator(*elements)
    params = _table(f, "isolator.params", _need(f, "isolator.", d, "params"))
    names = list(iso.param_names)
    rig_names = [p for e in rig_effects for p in e.param_names]
    valid = names + rig_names
    for k in params:
        if k not in valid:
            raise _err(f, "isolator.params." + k, "a parameter of the effects: one of "
                       + ", ".join(valid), k)
    for k in valid:
        if k not in params:
            raise _err(f, "isolator.params." + k, "the true value of this parameter "
                       "(parameters of the effects: " + ", ".join(valid) + ")")
        _num(f, "isolator.params." + k, params[k], positive=False)
    try:
        theta = iso.theta_from({k: float(params[k]) for k in names})
        rig_eff = []
        for e in rig_effects:
            t = e.theta_from({k: float(params[k]) for k in e.param_names})
            rig_eff.append((e, t))
    except ParameterError as exc:
        raise _err(f, "isolator.params." + str(exc.name), exc.expected,
                   params.get(exc.name, exc.got)) from None
    return iso, theta, tuple(rig_eff)


def _simulation(f, d):
    _table(f, "simulation", d)
    _only(f, "simulation.", d, _SIM)
    kw = {}
    if "oversample" in d and d["oversample"] != "auto":
        v = d["oversample"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise _err(f, "simulation.oversample", '"auto" or an integer >= 1', v)
        kw["oversample"] = _at_most(f, "simulation.oversample", int(v))
    if "substeps" in d:
        kw["substeps"] = _at_most(f, "simulation.substeps",
                                  _int(f, "simulation.substeps", d["substeps"], 1))
    if "preroll_s" in d:
        kw["preroll_s"] = _num(f, "simulation.preroll_s", d["preroll_s"], unit="s",
                               allow_zero=True)
    for k in ("max_abs_dx_m", "max_abs_x_m"):
        if k in d:
            kw[k] = _num(f, "simulation." + k, d[k], unit="m")
    if "run_format" in d:
        if d["run_format"] not in ("npz", "csv"):
            raise _err(f, "simulation.run_format", '"npz" or "csv"', d["run_format"])
        kw["run_format"] = d["run_format"]
    return SimulationOptions(**kw)


def _at_most(f, where, v: int) -> int:
    lim = current_limits().max_oversample
    if v > lim:
        raise _err(f, where, f"an integer <= {lim}" + override_hint("max_oversample"), v)
    return v


def _sensors(f, lst):
    if not isinstance(lst, list):
        raise _err(f, "sensors", "an array of tables [[sensors]]", lst)
    out = []
    for i, d in enumerate(lst, start=1):
        _table(f, f"sensors[{i}]", d)
        _only(f, f"sensors[{i}].", d, Sensor.KEYS)
        try:
            s = Sensor.from_table(d, i)
        except DatasetFormatError as e:
            fld = e.field or ""
            if fld.startswith("sensors["):
                fld = f"sensors[{i}]." + fld.split("].", 1)[-1]
            raise DatasetFormatError(f, fld, e.expected, e.got) from None
        out.append(s)
    return tuple(out)


