"""Convert measurements from other formats into isolator-dataset/1 directories.

* :func:`import_uff` -- Universal File Format data set 58 (function at nodal DOF) records of
  function type 1 (time response), read with pyuff. One UFF file is one run.
* :func:`import_mat` -- MATLAB .mat files (scipy.io.loadmat, v4-v7). One file is one run.

Both need the rig description: a :class:`~sim.dataset.schema.Rig` or a TOML file holding
a ``[rig]`` table exactly as in dataset.toml (optionally top-level ``name`` and
``description``). Excitation metadata (``excitation``, ``level_rms_n``, ``band_hz``, ...,
the ``[[runs]]`` keys) is given once and applies to every imported run. Units are never
converted: the sources must hold SI data (N, m, m/s, m/s^2, s).

Sensor specification strings (CLI ``--sensor``, the .mat variable ``isocal_sensors``)::

    NAME=QUANTITY:AT[:DIRECTION]     e.g.  f1=force:m1   a2=acceleration:beam@0.335:-x

AT is ``m1``, ``base`` or ``beam@LOCATION_M``; DIRECTION ``+x`` (default) or ``-x``.
UFF node mapping strings (CLI ``--node``): ``NODE=AT``, e.g. ``1=m1``, ``2=beam@0.335``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import DatasetFormatError, ParameterError
from ..toml_input import read_toml
from .records import Run
from .schema import QUANTITIES, UNITS, Dataset, Rig, Sensor, run_table_split
from .writer import write_dataset

__all__ = [
    "parse_sensor_spec",
    "parse_node_spec",
    "load_rig_toml",
    "import_uff",
    "import_mat",
    "uff_sample_rate",
]

#: UFF 58 record 9 "specific data type" -> quantity (8 displacement, 11 velocity,
#: 12 acceleration, 13 excitation force, 9 reaction force).
UFF_SPEC_TYPES = {8: "displacement", 11: "velocity", 12: "acceleration", 13: "force",
                  9: "force"}
#: Accepted SI ordinate unit labels (case-sensitive; "NONE"/blank: use the data type).
SI_LABELS = {
    "force": {"N"},
    "acceleration": {"m/s^2", "m/s2", "m/s**2", "m s^-2", "m/s/s"},
    "velocity": {"m/s", "m s^-1"},
    "displacement": {"m"},
}
_LETTER = {"force": "f", "acceleration": "a", "velocity": "v", "displacement": "d"}


# Specification strings -----------------------------------------------------------------
def _parse_at(at: str) -> tuple[str, float | None]:
    if at.startswith("beam@"):
        return "beam", float(at[5:])
    if at not in ("m1", "base"):
        raise ValueError(f"unknown location {at!r}")
    return at, None


def parse_sensor_spec(spec: str, *, source: str = "--sensor") -> Sensor:
    """``"a2=acceleration:beam@0.335:-x"`` -> Sensor (see module doc for the syntax)."""
    try:
        name, rest = spec.split("=", 1)
        parts = rest.split(":")
        if len(parts) not in (2, 3) or parts[0] not in QUANTITIES:
            raise ValueError(spec)
        at, loc = _parse_at(parts[1])
        direction = parts[2] if len(parts) == 3 else "+x"
    except ValueError:
        expected = ("NAME=QUANTITY:AT[:DIRECTION] with QUANTITY one of "
                    + ", ".join(QUANTITIES) + ", AT m1, base or beam@LOCATION_M, DIRECTION "
                    "+x or -x")
        if source == "--sensor":
            raise ParameterError(source, expected, spec) from None
        raise DatasetFormatError(source, "sensor", expected, spec) from None
    try:
        return Sensor(name=name.strip(), quantity=parts[0], at=at, direction=direction,
                      location_m=loc)
    except DatasetFormatError as e:
        if source == "--sensor":
            raise ParameterError(source, e.expected, spec) from None
        raise DatasetFormatError(source, e.field, e.expected, spec) from None


def parse_node_spec(spec: str) -> tuple[int, tuple[str, float | None]]:
    """``"2=beam@0.335"`` -> (2, ("beam", 0.335))."""
    try:
        node, at = spec.split("=", 1)
        return int(node), _parse_at(at.strip())
    except ValueError:
        raise ParameterError("--node", "NODE=AT with AT m1, base or beam@LOCATION_M, "
                             "e.g. 1=m1", spec) from None


def load_rig_toml(path) -> tuple[Rig, dict]:
    """Read a rig description file: ([rig] as Rig, {name, description} if present)."""
    p = Path(path)
    doc = read_toml(p)
    if "rig" not in doc:
        raise DatasetFormatError(str(p), "rig", "a [rig] table as in dataset.toml")
    try:
        rig = Rig.from_table(doc["rig"])
    except DatasetFormatError as e:
        raise DatasetFormatError(str(p), e.field, e.expected, e.got) from None
    return rig, {k: doc[k] for k in ("name", "description") if k in doc}


def _rig(rig) -> tuple[Rig, dict]:
    return (rig, {}) if isinstance(rig, Rig) else load_rig_toml(rig)


def _run_kwargs(excitation: dict, file: str, fs: float) -> tuple[dict, dict]:
    d = dict(excitation)
    d.setdefault("sample_rate_hz", fs)
    d["file"] = file
    return run_table_split(d, 1)


def _make_run(kw: dict) -> Run:
    """A Run; a bad excitation option is reported under its CLI name (--frequency-hz)."""
    try:
        return Run(**kw)
    except DatasetFormatError as e:
        if e.file != "dataset.toml" or not e.field:
            raise
        key = e.field.rsplit(".", 1)[-1]
        key = {"level_rms_n_declared": "level_rms_n"}.get(key, key)
        raise ParameterError("--" + key.replace("_", "-"), e.expected, e.got) from None


def _finish(rig_in, sensors, runs, *, name, description, out, overwrite, default_name):
    rig, extra = _rig(rig_in)
    ds = Dataset(name=name or extra.get("name") or default_name, rig=rig,
                 sensors=tuple(sensors), runs=tuple(runs),
                 description=description if description is not None else
                 extra.get("description"))
    if out is not None:
        write_dataset(ds, out, overwrite=overwrite)
    return ds


def _run_file(stem: str, run_format: str, used: set) -> str:
    if run_format not in ("csv", "npz"):
        raise ParameterError("run_format", '"csv" or "npz"', run_format)
    name, i = f"{stem}.{run_format}", 2
    while name in used:
        name, i = f"{stem}_{i}.{run_format}", i + 1
    used.add(name)
    return name


# UFF -----------------------------------------------------------------------------------
def uff_sample_rate(increment: float) -> float:
    """Sample rate (Hz) from a UFF abscissa increment (s), stored with 6 significant digits
    (E13.5): the nearest integer rate if its increment prints identically, else 1/increment.
    """
    fs = 1.0 / increment
    r = round(fs)
    if r > 0 and f"{1.0 / r:13.5E}" == f"{increment:13.5E}":
        return float(r)
    return fs


def _uff_records(path: Path) -> tuple[list[dict], list]:
    import pyuff

    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
        sets = uff.read_sets() if types else []
    except Exception as e:  # pyuff raises bare Exception on malformed files
        raise DatasetFormatError(str(path), None, "a readable UFF file", str(e)) from None
    if isinstance(sets, dict):
        sets = [sets]
    return sets, types


def _uff_quantity(path, i, rec) -> str:
    spec = int(rec.get("ordinate_spec_data_type", 0))
    label = str(rec.get("ordinate_axis_units_lab", "NONE")).strip()
    q_spec = UFF_SPEC_TYPES.get(spec)
    q_lab = next((q for q, labs in SI_LABELS.items() if label in labs), None)
    field = f"record {i + 1} (node {rec.get('rsp_node')})"
    if label not in ("", "NONE") and q_lab is None:
        raise DatasetFormatError(str(path), field, "SI ordinate units (N, m/s^2, m/s or m); "
                                 "isocal never converts units", label)
    if q_spec and q_lab and q_spec != q_lab:
        raise DatasetFormatError(str(path), field, f"units of {q_spec} ({UNITS[q_spec]})", label)
    q = q_spec or q_lab
    if q is None:
        raise DatasetFormatError(str(path), field, "an ordinate data type (8, 9, 11, 12, 13) "
                                 "or an SI unit label telling the quantity", spec)
    return q


def _read_uff_run(path: Path, nodes: dict, axis: int | None, fs_given: float | None):
    sets, types = _uff_records(path)
    for rec in sets:
        if rec.get("type") == 164 and int(rec.get("units_code", 1)) != 1:
            raise DatasetFormatError(str(path), "units (data set 164)", "SI units (code 1); "
                                     "isocal never converts units", rec.get("units_code"))
    chans = [(i, r) for i, r in enumerate(sets) if r.get("type") == 58
             and int(r.get("func_type", -1)) == 1]
    ignored = [(t, r.get("func_type")) for t, r in zip(types, sets, strict=False)
               if not (r.get("type") == 58 and int(r.get("func_type", -1)) == 1)]
    if not chans:
        raise DatasetFormatError(str(path), None, "data set 58 records of function type 1 "
                                 "(time response)", "none")
    dirs = {abs(int(r["rsp_dir"])) for _, r in chans}
    if axis is None:
        if len(dirs) != 1:
            raise DatasetFormatError(str(path), "rsp_dir", "all channels along one axis (or "
                                     "pass axis=1|2|3, --axis)", sorted(dirs))
        axis = dirs.pop()
    if axis not in (1, 2, 3):
        raise ParameterError("axis", "1, 2 or 3 (UFF +X, +Y, +Z translation)", axis)
    sensors, data, ref = [], {}, None
    for i, r in chans:
        field = f"record {i + 1} (node {r['rsp_node']})"
        d = int(r["rsp_dir"])
        if abs(d) != axis:
            raise DatasetFormatError(str(path), field, f"response direction +-{axis} (the "
                                     "isolator axis)", d)
        x = np.asarray(r["x"], dtype=float)
        y = np.asarray(r["data"])
        if np.iscomplexobj(y):
            raise DatasetFormatError(str(path), field, "real time-response samples", "complex")
        if x.size < 2:
            raise DatasetFormatError(str(path), field, "at least 2 samples", x.size)
        key = (x.size, float(r.get("abscissa_min", x[0])), float(x[1] - x[0]))
        if ref is None:
            ref = key
        elif key[0] != ref[0] or not np.isclose(key[2], ref[2], rtol=1e-9) or key[1] != ref[1]:
            raise DatasetFormatError(str(path), field, f"the same time axis as the first "
                                     f"channel (n, t0, dt) = {ref}", key)
        node = int(r["rsp_node"])
        if node not in nodes:
            raise ParameterError("--node", f"a location for UFF response node {node} "
                                 f"(e.g. --node {node}=m1)", sorted(nodes))
        at, loc = nodes[node]
        q = _uff_quantity(path, i, r)
        name = f"{_LETTER[q]}{node}"
        if name in data:
            raise DatasetFormatError(str(path), field, f"one {q} channel per node (sensor "
                                     f"'{name}' already read)")
        sensors.append(Sensor(name=name, quantity=q, at=at, location_m=loc,
                              direction="+x" if d > 0 else "-x",
                              meta={"uff_node": node, "uff_dir": d}))
        data[name] = y.astype(float)
    n, t0, dt = ref
    fs = uff_sample_rate(dt)
    if fs_given is not None:
        if abs(1.0 / fs_given - dt) > 5e-6 * dt:
            raise DatasetFormatError(str(path), "abscissa_inc", f"an increment 1/fs = "
                                     f"{1.0 / fs_given:.6g} s for the given fs", dt)
        fs = float(fs_given)
    t = None if t0 == 0.0 else t0 + np.arange(n) / fs
    return sensors, data, t, fs, ignored


def import_uff(paths, rig, nodes, *, excitation: dict, out=None, name=None, description=None,
               axis: int | None = None, fs: float | None = None, run_format: str = "npz",
               overwrite: bool = False) -> Dataset:
    """Import UFF 58 time responses (one file per run) as an isolator-dataset/1 data set.

    Channels become sensors: quantity from the ordinate data type (13/9 force, 12
    acceleration, 11 velocity, 8 displacement) or SI unit label; ``at`` from ``nodes``;
    direction from the sign of the response direction; name ``<f|a|v|d><node>``.

    Args:
        paths: UFF file(s); each becomes a run ``<stem>.<run_format>``.
        rig: a Rig or the path of a TOML file with a [rig] table.
        nodes: ``{node: (at, location_m)}`` or ``["1=m1", "2=beam@0.335"]``.
        excitation: [[runs]] keys for every run, e.g. ``{"excitation": "random"}``.
        out: directory to write (None: only return the Dataset).
        axis: UFF translation axis of the isolator (1, 2, 3); default: the only one used.
        fs: sample rate (Hz) to use instead of the one derived from the increment.
        run_format: "npz" (default, lossless binary) or "csv".

    Returns:
        The Dataset (records other than time responses are listed in each run's
        ``meta["uff_ignored_records"]``).
    """
    paths = [Path(p) for p in ([paths] if isinstance(paths, str | Path) else paths)]
    if not isinstance(nodes, dict):
        nodes = dict(parse_node_spec(s) for s in nodes)
    sensors, runs, used = None, [], set()
    for p in paths:
        sen, data, t, rate, ignored = _read_uff_run(p, nodes, axis, fs)
        if sensors is None:
            sensors = sen
        elif [s.to_table() for s in sen] != [s.to_table() for s in sensors]:
            raise DatasetFormatError(str(p), None, f"the same channels as {paths[0]}",
                                     [s.name for s in sen])
        kw, meta = _run_kwargs(excitation, _run_file(p.stem, run_format, used), rate)
        meta = {"source_file": p.name, **meta}
        if ignored:
            meta["uff_ignored_records"] = [f"type {a} function {b}" for a, b in ignored]
        runs.append(_make_run(dict(data=data, t_column=t, meta=meta, **kw)))
    return _finish(rig, sensors, runs, name=name, description=description, out=out,
                   overwrite=overwrite, default_name=paths[0].stem)


# MAT -----------------------------------------------------------------------------------
_MAT_RESERVED = ("fs", "sample_rate_hz", "t", "isocal_sensors")


def _mat_strings(v) -> list[str]:
    a = np.asarray(v)
    if a.dtype.kind == "U":
        return [str(s).strip() for s in a.ravel()]
    if a.dtype == object:
        return [s for x in a.ravel() for s in _mat_strings(x)]
    raise ValueError(a.dtype)


def _mat_vector(path, name, v) -> np.ndarray:
    a = np.asarray(v)
    if a.ndim > 2 or (a.ndim == 2 and min(a.shape) > 1) or a.dtype.kind not in "iuf":
        raise DatasetFormatError(str(path), name, "a real vector (1 x n or n x 1)",
                                 f"shape {a.shape}, dtype {a.dtype}")
    return a.astype(float).ravel()


def _read_mat(path: Path):
    from scipy.io import loadmat

    try:
        return {k: v for k, v in loadmat(str(path)).items() if not k.startswith("__")}
    except NotImplementedError:
        raise DatasetFormatError(str(path), None, "a MATLAB v4-v7 .mat file (v7.3 is HDF5: "
                                 "save with -v7)", "v7.3") from None
    except (ValueError, OSError, TypeError) as e:
        raise DatasetFormatError(str(path), None, "a readable .mat file", str(e)) from None


def import_mat(paths, rig, *, excitation: dict, sensors=None, fs: float | None = None,
               out=None, name=None, description=None, run_format: str = "npz",
               overwrite: bool = False) -> Dataset:
    """Import MATLAB .mat files (one per run) as an isolator-dataset/1 data set.

    Variables are vectors named as the sensors. The sensor map comes from ``sensors``
    (spec strings, see module doc) or, when None, from the file's char/cell variable
    ``isocal_sensors``; the rate from ``fs`` or the file's scalar ``fs`` /
    ``sample_rate_hz`` (both given must agree); an optional vector ``t`` (s) is the time
    column. Other vectors of the run's length are kept as undeclared columns
    (``Run.extra``); variables of another shape are listed in ``meta["mat_not_imported"]``.
    """
    paths = [Path(p) for p in ([paths] if isinstance(paths, str | Path) else paths)]
    sensor_list, runs, used = None, [], set()
    for p in paths:
        v = _read_mat(p)
        if sensors is not None:
            sen = [s if isinstance(s, Sensor) else parse_sensor_spec(s) for s in sensors]
        elif "isocal_sensors" in v:
            try:
                specs = _mat_strings(v["isocal_sensors"])
            except ValueError:
                raise DatasetFormatError(str(p), "isocal_sensors", "a char or cell array of "
                                         "NAME=QUANTITY:AT strings") from None
            sen = [parse_sensor_spec(s, source=f"{p}: isocal_sensors") for s in specs if s]
        else:
            raise ParameterError("--sensor", "the sensor map (e.g. --sensor f1=force:m1), or "
                                 f"a variable isocal_sensors in {p}")
        if sensor_list is None:
            sensor_list = sen
        elif [s.to_table() for s in sen] != [s.to_table() for s in sensor_list]:
            raise DatasetFormatError(str(p), "isocal_sensors", f"the sensors of {paths[0]}",
                                     [s.name for s in sen])
        rate = fs
        for k in ("fs", "sample_rate_hz"):
            if k in v:
                f_file = float(np.asarray(v[k], dtype=float).ravel()[0])
                if rate is not None and not np.isclose(rate, f_file, rtol=1e-12, atol=0):
                    raise DatasetFormatError(str(p), k, f"the sample rate given ({rate} Hz)",
                                             f_file)
                rate = f_file
        if rate is None:
            raise ParameterError("--fs", f"the sample rate in Hz (or a variable fs in {p})")
        data = {}
        for s in sen:
            if s.name not in v:
                raise DatasetFormatError(str(p), s.name, f"a variable for sensor '{s.name}'",
                                         "absent (variables: " + ", ".join(sorted(v)) + ")")
            data[s.name] = _mat_vector(p, s.name, v[s.name])
        n = next(iter(data.values())).size if data else 0
        t = _mat_vector(p, "t", v["t"]) if "t" in v else None
        extra, skipped = {}, []
        for k, val in v.items():
            if k in data or k in _MAT_RESERVED:
                continue
            a = np.asarray(val)
            if a.dtype.kind in "iuf" and a.size == n and (a.ndim < 2 or min(a.shape) == 1):
                extra[k] = a.astype(float).ravel()
            else:
                skipped.append(k)
        kw, meta = _run_kwargs(excitation, _run_file(p.stem, run_format, used), rate)
        meta = {"source_file": p.name, **meta}
        if skipped:
            meta["mat_not_imported"] = sorted(skipped)
        runs.append(_make_run(dict(data=data, extra=extra, t_column=t, meta=meta, **kw)))
    return _finish(rig, sensor_list, runs, name=name, description=description, out=out,
                   overwrite=overwrite, default_name=paths[0].stem)
