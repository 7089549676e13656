"""The isolator-dataset/1 data model: frozen dataclasses mirroring ``dataset.toml``.

Spec: /work/shared/spec/dataset-format.md; decisions it leaves open:
docs/dataset-decisions.md. Rig geometry follows the paper's Fig. 1(b) (m.d.o.f.: m1 under
a beam at y = a, rigid m2 at y = a2; Eq. 1-2) and Fig. 2(c) (s.d.o.f.: m1 on the isolator
over a rigid base).

Each class validates in ``__post_init__`` and raises
:class:`sim.errors.DatasetFormatError` (file, field, expected, got). ``from_table`` parses
a TOML table, keeping unknown keys in ``meta``; ``to_table`` is its inverse (the writer).
Fields in error messages are TOML paths, with sensors and runs named by their key:
``sensors["a2"].location_m``, ``runs["random_013mN.csv"].sample_rate_hz``.
"""

from __future__ import annotations

import posixpath
from dataclasses import dataclass, field, fields

from ..errors import DatasetFormatError
from ..limits import MASS_RANGE_KG
from . import _checks as ck
from . import _periodic
from .records import Run

__all__ = [
    "FORMAT",
    "KINDS",
    "QUANTITIES",
    "LOCATIONS",
    "DIRECTIONS",
    "BOUNDARIES",
    "UNITS",
    "Beam",
    "Mass",
    "Isolator",
    "Rig",
    "Sensor",
    "Dataset",
]

FORMAT = "isolator-dataset/1"
KINDS = ("sdof", "mdof", "component")
QUANTITIES = ("force", "acceleration", "velocity", "displacement")
LOCATIONS = ("m1", "base", "beam")
DIRECTIONS = ("+x", "-x")
BOUNDARIES = ("clamped-clamped", "pinned-pinned", "clamped-free")
#: SI unit of each sensor quantity.
UNITS = {"force": "N", "acceleration": "m/s^2", "velocity": "m/s", "displacement": "m"}

T = ck.TOML


def _split(d: dict, known: tuple[str, ...]) -> tuple[dict, dict]:
    return {k: d[k] for k in known if k in d}, {k: v for k, v in d.items() if k not in known}


def _put(out: dict, obj, keys: tuple[str, ...]) -> dict:
    for k in keys:
        v = getattr(obj, k)
        if v is not None:
            out[k] = list(v) if isinstance(v, tuple) else v
    out.update(obj.meta)
    return out


@dataclass(frozen=True)
class Beam:
    """``[rig.beam]`` (mdof): uniform Euler-Bernoulli beam of Eq. 1; all SI, > 0.

    ``boundary``: "clamped-clamped", "pinned-pinned" or "clamped-free" (clamped at y = 0).
    """

    length_m: float
    width_m: float
    thickness_m: float
    youngs_modulus_pa: float
    density_kg_m3: float
    boundary: str
    meta: dict = field(default_factory=dict)

    KEYS = ("length_m", "width_m", "thickness_m", "youngs_modulus_pa", "density_kg_m3",
            "boundary")

    def __post_init__(self):
        for k, u in zip(self.KEYS[:5], ("m", "m", "m", "Pa", "kg/m^3"), strict=True):
            object.__setattr__(self, k, ck.number(T, "rig.beam." + k, getattr(self, k), unit=u))
        ck.choice(T, "rig.beam.boundary", self.boundary, BOUNDARIES)

    @classmethod
    def from_table(cls, d: dict) -> Beam:
        ck.table(T, "rig.beam", d)
        for k in cls.KEYS:
            ck.required(T, d, k, "rig.beam.")
        known, meta = _split(d, cls.KEYS)
        return cls(**known, meta=meta)

    def to_table(self) -> dict:
        return _put({}, self, self.KEYS)


@dataclass(frozen=True)
class Mass:
    """``[rig.m2]`` (mdof): rigid mass m2 (kg) fixed to the beam at y = location_m (m).

    Rotary inertia I2 (kg m^2, paper §6): ``rotary_inertia_kg_m2`` if given (isocal
    extension key), else the solid cylinder ``radius_m``/``height_m`` standing on the beam
    (:func:`sim.rigs.cylinder_rotary_inertia`), else unknown (None).
    """

    mass_kg: float
    location_m: float
    radius_m: float | None = None
    height_m: float | None = None
    rotary_inertia_kg_m2: float | None = None
    meta: dict = field(default_factory=dict)

    KEYS = ("mass_kg", "location_m", "radius_m", "height_m", "rotary_inertia_kg_m2")

    def __post_init__(self):
        s = object.__setattr__
        s(self, "mass_kg", ck.plausible(T, "rig.m2.mass_kg", ck.number(
            T, "rig.m2.mass_kg", self.mass_kg, unit="kg"), lo=MASS_RANGE_KG[0],
            hi=MASS_RANGE_KG[1], unit="kg"))
        s(self, "location_m", ck.number(T, "rig.m2.location_m", self.location_m, unit="m",
                                        allow_zero=True))
        for k, u in (("radius_m", "m"), ("height_m", "m"), ("rotary_inertia_kg_m2", "kg m^2")):
            s(self, k, ck.opt_number(T, "rig.m2." + k, getattr(self, k), unit=u))

    @property
    def rotary_inertia(self) -> float | None:
        """I2 (kg m^2) about the beam's neutral axis, or None when unknown."""
        if self.rotary_inertia_kg_m2 is not None:
            return self.rotary_inertia_kg_m2
        if self.radius_m is not None and self.height_m is not None:
            from ..rigs import cylinder_rotary_inertia

            return cylinder_rotary_inertia(self.mass_kg, self.radius_m, self.height_m)
        return None

    @classmethod
    def from_table(cls, d: dict) -> Mass:
        ck.table(T, "rig.m2", d)
        for k in ("mass_kg", "location_m"):
            ck.required(T, d, k, "rig.m2.")
        known, meta = _split(d, cls.KEYS)
        return cls(**known, meta=meta)

    def to_table(self) -> dict:
        return _put({}, self, self.KEYS)


@dataclass(frozen=True)
class Isolator:
    """``[rig.isolator]``: the specimen. ``location_m`` (m, mdof: y = a on the beam).

    ``stiffness_n_per_m``: nominal effective dynamic stiffness k_d (N/m, isocal extension
    key, optional). ``durometer_shore_a`` and ``material`` are free metadata.
    """

    name: str | None = None
    location_m: float | None = None
    durometer_shore_a: object = None
    material: object = None
    stiffness_n_per_m: float | None = None
    meta: dict = field(default_factory=dict)

    KEYS = ("name", "location_m", "durometer_shore_a", "material", "stiffness_n_per_m")

    def __post_init__(self):
        if self.name is not None:
            ck.text(T, "rig.isolator.name", self.name)
        object.__setattr__(self, "location_m", ck.opt_number(
            T, "rig.isolator.location_m", self.location_m, unit="m", allow_zero=True))
        object.__setattr__(self, "stiffness_n_per_m", ck.opt_number(
            T, "rig.isolator.stiffness_n_per_m", self.stiffness_n_per_m, unit="N/m"))

    @classmethod
    def from_table(cls, d: dict) -> Isolator:
        ck.table(T, "rig.isolator", d)
        known, meta = _split(d, cls.KEYS)
        return cls(**known, meta=meta)

    def to_table(self) -> dict:
        return _put({}, self, self.KEYS)


@dataclass(frozen=True)
class Rig:
    """``[rig]``: kind, isolated mass m1_kg (kg, None = unknown), beam, m2, isolator.

    ``beam`` and ``isolator.location_m`` are required for ``kind = "mdof"``; ``m2`` is
    optional (None: no rigid mass on the beam). Locations must lie on the beam, 0..L.
    """

    kind: str
    m1_kg: float | None = None
    beam: Beam | None = None
    m2: Mass | None = None
    isolator: Isolator = field(default_factory=Isolator)
    meta: dict = field(default_factory=dict)

    KEYS = ("kind", "m1_kg", "beam", "m2", "isolator")

    def __post_init__(self):
        ck.choice(T, "rig.kind", self.kind, KINDS)
        m1 = ck.opt_number(T, "rig.m1_kg", self.m1_kg, unit="kg")
        object.__setattr__(self, "m1_kg", ck.plausible(T, "rig.m1_kg", m1, lo=MASS_RANGE_KG[0],
                                                       hi=MASS_RANGE_KG[1], unit="kg"))
        if self.kind == "mdof":
            if self.beam is None:
                raise DatasetFormatError(T, "rig.beam", 'a [rig.beam] table for kind "mdof"')
            if self.isolator.location_m is None:
                raise DatasetFormatError(T, "rig.isolator.location_m",
                                         'the isolator location on the beam for kind "mdof"')
        if self.beam is not None:
            for name, loc in (("rig.isolator.location_m", self.isolator.location_m),
                              ("rig.m2.location_m", None if self.m2 is None else
                               self.m2.location_m)):
                self.check_on_beam(T, name, loc)

    def check_on_beam(self, file, name, loc) -> None:
        """A location (m) must satisfy 0 <= loc <= L of the beam."""
        if loc is None or self.beam is None:
            return
        L = self.beam.length_m
        if not 0.0 <= loc <= L:
            raise DatasetFormatError(file, name, f"a location on the beam, 0 <= y <= "
                                     f"rig.beam.length_m = {L} m", loc)

    @classmethod
    def from_table(cls, d: dict) -> Rig:
        ck.table(T, "rig", d)
        ck.required(T, d, "kind", "rig.")
        known, meta = _split(d, cls.KEYS)
        for k, sub in (("beam", Beam), ("m2", Mass), ("isolator", Isolator)):
            if k in known:
                known[k] = sub.from_table(known[k])
        return cls(**known, meta=meta)

    def to_table(self) -> dict:
        out = {"kind": self.kind}
        if self.m1_kg is not None:
            out["m1_kg"] = self.m1_kg
        out.update(self.meta)
        for k in ("beam", "m2", "isolator"):
            sub = getattr(self, k)
            tab = None if sub is None else sub.to_table()
            if tab:
                out[k] = tab
        return out


@dataclass(frozen=True)
class Sensor:
    """``[[sensors]]``: one measured channel.

    Attributes:
        name: the column (csv) / array (npz) name in every run file (not "t").
        quantity: "force" (N) | "acceleration" (m/s^2) | "velocity" (m/s) |
            "displacement" (m).
        at: "m1", "base" (sdof/component base motion) or "beam" (needs ``location_m``).
        direction: "+x" (default: positive along the positive force on m1) or "-x".
        location_m: position y (m) on the beam, only for ``at = "beam"``.
        noise_rms: known noise r.m.s. in the sensor's unit (>= 0), optional.
    """

    name: str
    quantity: str
    at: str
    direction: str = "+x"
    location_m: float | None = None
    noise_rms: float | None = None
    meta: dict = field(default_factory=dict)

    KEYS = ("name", "quantity", "at", "direction", "location_m", "noise_rms")

    def __post_init__(self):
        ck.text(T, "sensors.name", self.name)
        w = f'sensors["{self.name}"].'
        if self.name != self.name.strip() or self.name == "t":
            raise DatasetFormatError(T, w + "name", 'a name without surrounding blanks, not '
                                     '"t" (reserved for the time column)', self.name)
        ck.choice(T, w + "quantity", self.quantity, QUANTITIES)
        ck.choice(T, w + "at", self.at, LOCATIONS)
        ck.choice(T, w + "direction", self.direction, DIRECTIONS)
        loc = ck.opt_number(T, w + "location_m", self.location_m, unit="m", allow_zero=True)
        if self.at == "beam" and loc is None:
            raise DatasetFormatError(T, w + "location_m", 'the position on the beam (m) for '
                                     'a sensor at "beam"')
        if self.at != "beam" and loc is not None:
            raise DatasetFormatError(T, w + "location_m", f'no location_m for a sensor at '
                                     f'"{self.at}" (only at "beam")', loc)
        object.__setattr__(self, "location_m", loc)
        object.__setattr__(self, "noise_rms", ck.opt_number(
            T, w + "noise_rms", self.noise_rms, unit=UNITS[self.quantity], allow_zero=True))

    @property
    def sign(self) -> float:
        """+1.0 for "+x", -1.0 for "-x": multiply raw data by it to get the +x convention."""
        return 1.0 if self.direction == "+x" else -1.0

    @property
    def unit(self) -> str:
        return UNITS[self.quantity]

    @classmethod
    def from_table(cls, d: dict, index: int) -> Sensor:
        ck.table(T, f"sensors[{index}]", d)
        for k in ("name", "quantity", "at"):
            if k not in d:
                who = f'sensors["{d["name"]}"].' if isinstance(d.get("name"), str) else \
                    f"sensors[{index}]."
                raise DatasetFormatError(T, who + k, "this required key")
        known, meta = _split(d, cls.KEYS)
        return cls(**known, meta=meta)

    def to_table(self) -> dict:
        return _put({}, self, self.KEYS)


_RUN_KEYS = ("file", "excitation", "sample_rate_hz", "level_rms_n", "band_hz", "frequency_hz",
             "start_hz", "stop_hz", "rate_hz_per_s", "step_hz", "dwell_s")


def run_table_split(d: dict, index: int) -> tuple[dict, dict]:
    """Split one ``[[runs]]`` table into Run keyword arguments (no data) and unknown keys."""
    ck.table(T, f"runs[{index}]", d)
    for k in ("file", "excitation", "sample_rate_hz"):
        if k not in d:
            who = f'runs["{d["file"]}"].' if isinstance(d.get("file"), str) else \
                f"runs[{index}]."
            raise DatasetFormatError(T, who + k, "this required key")
    keys = _RUN_KEYS + (_periodic.KEYS if d.get("excitation") == "multisine" else ())
    known, meta = _split(d, keys)
    if "excited_lines" in known:
        known["excited_lines"] = _periodic.parse_lines(f'runs["{d["file"]}"].',
                                                       known["excited_lines"])
    if "level_rms_n" in known:
        known["level_rms_n_declared"] = known.pop("level_rms_n")
    return known, meta


def run_to_table(run: Run) -> dict:
    out = {"file": run.file, "excitation": run.excitation, "sample_rate_hz": run.sample_rate_hz}
    if run.level_rms_n_declared is not None:
        out["level_rms_n"] = run.level_rms_n_declared
    for k in _RUN_KEYS[4:]:
        v = getattr(run, k)
        if v is not None:
            out[k] = list(v) if isinstance(v, tuple) else v
    for k in _periodic.KEYS:
        v = getattr(run, k)
        if v is not None:
            out[k] = _periodic.lines_to_toml(v) if k == "excited_lines" else v
    out.update(run.meta)
    return out


@dataclass(frozen=True, eq=False)
class Dataset:
    """A whole isolator-dataset/1 data set.

    Attributes:
        name, description: from dataset.toml.
        rig: :class:`Rig`.
        sensors: tuple of :class:`Sensor` (unique names; may be empty for a table-only set).
        runs: tuple of :class:`Run` (may be empty only with ``static`` or ``modal``).
        static: :class:`StaticTest` or None; modal: :class:`ModalTable` or None.
        meta: unknown top-level keys of dataset.toml (kept, written back).
        path: the directory it was read from (None if built in memory).
        format: always "isolator-dataset/1".
    """

    name: str
    rig: Rig
    sensors: tuple = ()
    runs: tuple = ()
    description: str | None = None
    static: object = None
    modal: object = None
    meta: dict = field(default_factory=dict)
    path: object = None
    format: str = FORMAT

    TOP_KEYS = ("format", "name", "description", "rig", "sensors", "runs")

    def __post_init__(self):
        if self.format != FORMAT:
            raise DatasetFormatError(T, "format", f'"{FORMAT}"', self.format)
        ck.text(T, "name", self.name)
        if self.description is not None:
            ck.text(T, "description", self.description, nonempty=False)
        object.__setattr__(self, "sensors", tuple(self.sensors))
        object.__setattr__(self, "runs", tuple(self.runs))
        self._check_sensors()
        self._check_runs()

    def _check_sensors(self):
        seen = set()
        rig = self.rig
        for s in self.sensors:
            w = f'sensors["{s.name}"].'
            if s.name in seen:
                raise DatasetFormatError(T, w + "name", "unique sensor names", s.name)
            seen.add(s.name)
            if s.at == "beam":
                if rig.beam is None:
                    raise DatasetFormatError(T, w + "at", 'a [rig.beam] table for a sensor at '
                                             '"beam"', s.at)
                rig.check_on_beam(T, w + "location_m", s.location_m)
            if s.at == "base" and rig.kind == "mdof":
                raise DatasetFormatError(T, w + "at", '"m1" or "beam" for kind "mdof" (no '
                                         'driven base)', s.at)

    def _check_runs(self):
        if not self.runs and self.static is None and self.modal is None:
            raise DatasetFormatError(T, "runs", "at least one [[runs]] entry (a table-only "
                                     "data set, runs = [], needs static.csv or modal.csv)", [])
        if self.runs and not self.sensors:
            raise DatasetFormatError(T, "sensors", "at least one [[sensors]] entry for a data "
                                     "set with runs", [])
        if self.runs:
            self._check_kind_sensors()
        names = [s.name for s in self.sensors]
        files = set()
        for run in self.runs:
            norm = posixpath.normpath(run.file.replace("\\", "/"))  # r1.csv == ./r1.csv
            if norm in files:
                raise DatasetFormatError(T, f'runs["{run.file}"].file', "each run file used "
                                         "by one run only (names compared after path "
                                         "normalisation: r1.csv is ./r1.csv)", run.file)
            files.add(norm)
            for n in names:
                if n not in run.data:
                    raise DatasetFormatError(run.file, n, f"a column/array for sensor '{n}' "
                                             "declared in dataset.toml", "absent")
            for n in run.data:
                if n not in names:
                    raise DatasetFormatError(run.file, n, "only declared sensors in Run.data "
                                             "(other columns go to Run.extra)")
            object.__setattr__(run, "sensors", self.sensors)

    def _check_kind_sensors(self):
        have = {(s.quantity, s.at) for s in self.sensors}
        kind = self.rig.kind
        if kind == "component":
            if ("displacement", "base") not in have:
                raise DatasetFormatError(T, "sensors", 'a displacement sensor at "base" for '
                                         'kind "component" (displacement in)')
            if not any(q == "force" for q, _ in have):
                raise DatasetFormatError(T, "sensors", 'a force sensor for kind "component" '
                                         '(force out)')
        elif ("force", "m1") not in have:
            raise DatasetFormatError(T, "sensors", f'a force sensor at "m1" for kind "{kind}" '
                                     '(the excitation force f1 of Eq. 1)')

    # Access ---------------------------------------------------------------------------
    def sensor(self, name: str) -> Sensor:
        for s in self.sensors:
            if s.name == name:
                return s
        raise DatasetFormatError(T, "sensors", f"a sensor named '{name}'")

    @property
    def force_sensor(self) -> Sensor | None:
        """"The force on m1": the first sensor with quantity force at m1, or None."""
        return next((s for s in self.sensors if s.quantity == "force" and s.at == "m1"), None)

    def __eq__(self, other):
        if not isinstance(other, Dataset):
            return NotImplemented
        return all(getattr(self, f.name) == getattr(other, f.name)
                   for f in fields(self) if f.name != "path")

    __hash__ = None

