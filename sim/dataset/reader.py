"""Read an isolator-dataset/1 directory: ``read_dataset(path) -> Dataset``.

Everything is read eagerly and validated (spec "Reading rules"); files are opened
read-only and never modified. Errors are :class:`sim.errors.DatasetFormatError` naming
the file (full path), the field and what was expected.

CSV dialect (run files, static.csv, modal.csv): comma separated, UTF-8 (a BOM is
accepted), header row first; cells are stripped of surrounding blanks; header cells may be
quoted ("a1"); blank lines and lines whose first non-blank character is ``#`` are
comments, anywhere; every row must have as many cells as the header. In run files and
static.csv an empty or non-numeric cell is an error; in modal.csv an empty cell is a
missing value (NaN) and the text ``nan`` is an error.
"""

from __future__ import annotations

import csv
import os
import tomllib
import zipfile
from pathlib import Path

import numpy as np

from ..errors import DatasetFormatError
from . import _checks as ck
from .records import MODAL_OPTIONAL, MODAL_REQUIRED, ModalTable, Run, StaticTest
from .schema import Dataset, Rig, Sensor, run_table_split

__all__ = ["read_dataset", "read_csv_table", "dataset_root"]

STATIC_COLUMNS = ("displacement_m", "force_n")


def dataset_root(path) -> Path:
    """The data-set directory of ``path`` (a directory or its dataset.toml)."""
    p = Path(path)
    if p.is_file() and p.name == ck.TOML:
        return p.parent
    if not p.is_dir():
        raise DatasetFormatError(str(p), None, "a data-set directory containing dataset.toml",
                                 "no such directory")
    return p


def read_dataset(path) -> Dataset:
    """Read and validate the data set at ``path`` (its directory or its dataset.toml).

    Returns:
        :class:`~sim.dataset.schema.Dataset` with every run's data loaded
        (``run.data[name]``: read-only float64 arrays of shape (n,)).

    Raises:
        DatasetFormatError: anything that does not follow isolator-dataset/1.
    """
    root = dataset_root(path)
    try:
        return _read(root)
    except DatasetFormatError as e:
        if os.path.isabs(e.file):
            raise
        raise DatasetFormatError(str(root / e.file), e.field, e.expected, e.got) from None


def _read(root: Path) -> Dataset:
    toml_path = root / ck.TOML
    if not toml_path.is_file():
        raise DatasetFormatError(str(toml_path), None, "the file dataset.toml", "missing")
    try:
        with open(toml_path, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise DatasetFormatError(ck.TOML, None, "valid TOML", str(e)) from None
    except UnicodeDecodeError as e:
        raise DatasetFormatError(ck.TOML, None, "UTF-8 text", str(e)) from None
    for k in ("format", "name", "rig", "sensors", "runs"):
        ck.required(ck.TOML, doc, k, "")
    if doc["format"] != "isolator-dataset/1":
        raise DatasetFormatError(ck.TOML, "format", '"isolator-dataset/1"', doc["format"])
    rig = Rig.from_table(doc["rig"])
    sensors_doc, runs_doc = doc["sensors"], doc["runs"]
    for k, v in (("sensors", sensors_doc), ("runs", runs_doc)):
        if not isinstance(v, list):
            raise DatasetFormatError(ck.TOML, k, "an array of tables ([[" + k + "]]) or []", v)
    sensors = tuple(Sensor.from_table(d, i + 1) for i, d in enumerate(sensors_doc))
    names = [s.name for s in sensors]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise DatasetFormatError(ck.TOML, f'sensors["{dup}"].name', "unique sensor names", dup)
    runs = tuple(_read_run(root, d, i + 1, names) for i, d in enumerate(runs_doc))
    static = _read_static(root) if (root / "static.csv").exists() else None
    modal = _read_modal(root) if (root / "modal.csv").exists() else None
    meta = {k: v for k, v in doc.items() if k not in Dataset.TOP_KEYS}
    return Dataset(name=doc["name"], rig=rig, sensors=sensors, runs=runs,
                   description=doc.get("description"), static=static, modal=modal, meta=meta,
                   path=root, format=doc["format"])


def _run_path(root: Path, name, where: str) -> Path:
    ck.text(ck.TOML, where + "file", name)
    rel = Path(name)
    if rel.suffix.lower() not in (".csv", ".npz"):
        raise DatasetFormatError(ck.TOML, where + "file", "a .csv or .npz run file", name)
    if rel.is_absolute() or ".." in rel.parts:
        raise DatasetFormatError(ck.TOML, where + "file", "a path relative to the data-set "
                                 "directory, inside it", name)
    p = root / rel
    if not p.is_file():
        raise DatasetFormatError(ck.TOML, where + "file", f"an existing run file ({p})",
                                 "no such file")
    return p


def _read_run(root: Path, d: dict, index: int, names: list[str]) -> Run:
    kw, meta = run_table_split(d, index)
    where = f'runs["{kw["file"]}"].'
    p = _run_path(root, kw["file"], where)
    if p.suffix.lower() == ".csv":
        cols = _read_run_csv(p, kw["file"])
    else:
        cols = _read_npz(p, kw["file"])
    t = cols.pop("t", None)
    for n in names:
        if n not in cols:
            raise DatasetFormatError(kw["file"], n, f"a column/array for sensor '{n}' declared "
                                     "in dataset.toml", "absent (columns: "
                                     + ", ".join(["t"] * (t is not None) + list(cols)) + ")")
    data = {n: cols[n] for n in names}
    extra = {n: a for n, a in cols.items() if n not in data}
    return Run(data=data, extra=extra, t_column=t, meta=meta, **kw)


def _csv_lines(path: Path, file: str) -> tuple[list[str], list[str], list[int]]:
    """(header cells, data lines, their 1-based line numbers); comments/blank lines out."""
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            lines = fh.read().splitlines()
    except UnicodeDecodeError as e:
        raise DatasetFormatError(file, None, "UTF-8 text", str(e)) from None
    keep = [(i + 1, ln) for i, ln in enumerate(lines)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not keep:
        raise DatasetFormatError(file, None, "a header row of column names", "an empty file")
    header = [c.strip() for c in next(csv.reader([keep[0][1]], skipinitialspace=True))]
    for j, h in enumerate(header):
        if not h:
            raise DatasetFormatError(file, f"column {j + 1}", "a column name in the header "
                                     "(check for a trailing comma)", "")
        if header.count(h) > 1:
            raise DatasetFormatError(file, h, "unique column names", "a repeated column")
    return header, [ln for _, ln in keep[1:]], [n for n, _ in keep[1:]]


def read_csv_table(path: Path, file: str) -> tuple[list[str], list[list[str]], list[int]]:
    """Parse a CSV file: (header, columns of stripped cell strings, line number of each row)."""
    header, lines, linenos = _csv_lines(path, file)
    return header, _cells(file, header, lines, linenos), linenos


def _cells(file, header, lines, linenos) -> list[list[str]]:
    ncol = len(header)
    body = list(csv.reader(lines, skipinitialspace=True))
    for r, ln in zip(body, linenos, strict=True):
        if len(r) != ncol:
            raise DatasetFormatError(file, f"line {ln}", f"{ncol} comma-separated cells like "
                                     "the header", len(r))
    return [[r[j].strip() for r in body] for j in range(ncol)]


def _fast_numeric(lines: list[str], ncol: int) -> np.ndarray | None:
    """All-numeric, all-finite body parsed by numpy's C reader, else None (then the slow
    cell-by-cell path finds and reports the first bad cell with its line number)."""
    if not lines:
        return None
    try:
        m = np.loadtxt(lines, delimiter=",", ndmin=2, dtype=float, comments=None,
                       quotechar='"')
    except ValueError:
        return None
    if m.shape != (len(lines), ncol) or not np.isfinite(m).all():
        return None
    return m


def _numeric_columns(p: Path, file: str):
    header, lines, linenos = _csv_lines(p, file)
    m = _fast_numeric(lines, len(header))
    if m is not None:
        return header, {h: m[:, j].copy() for j, h in enumerate(header)}, linenos
    cols = _cells(file, header, lines, linenos)
    return header, {h: _to_float(file, h, c, linenos) for h, c in zip(header, cols,
                                                                        strict=True)}, linenos


def _to_float(file, name, cells: list[str], linenos: list[int], *, empty_ok=False):
    """Cell strings to floats; empty -> NaN only if empty_ok; NaN/inf text is an error."""
    a = np.empty(len(cells))
    for i, c in enumerate(cells):
        if c == "" and empty_ok:
            a[i] = np.nan
            continue
        try:
            if "_" in c:
                raise ValueError(c)
            a[i] = float(c)
        except ValueError:
            what = "a number (empty cells are not allowed here)" if c == "" else "a number"
            raise DatasetFormatError(file, name, what, f"{c!r} at line {linenos[i]}") from None
        if not np.isfinite(a[i]):
            what = ("a finite number or an empty cell for a missing value" if empty_ok else
                    "finite samples (no NaN or infinite values)")
            raise DatasetFormatError(file, name, what, f"{c!r} at line {linenos[i]}")
    return a


def _read_run_csv(p: Path, file: str) -> dict[str, np.ndarray]:
    header, cols, _ = _numeric_columns(p, file)
    if "t" in header and header.index("t") != 0:
        raise DatasetFormatError(file, "t", "the time column t as the first column",
                                 f"column {header.index('t') + 1}")
    return cols


def _read_npz(p: Path, file: str) -> dict[str, np.ndarray]:
    try:
        with np.load(p, allow_pickle=False) as z:
            out = {}
            for k in z.files:
                a = z[k]
                if a.ndim != 1:
                    raise DatasetFormatError(file, k, "a 1-D array of samples",
                                             f"shape {a.shape}")
                if a.dtype.kind not in "iuf":
                    raise DatasetFormatError(file, k, "a real numeric array", f"dtype {a.dtype}")
                out[k] = np.asarray(a, dtype=float)
            return out
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        if isinstance(e, DatasetFormatError):
            raise
        raise DatasetFormatError(file, None, "a NumPy .npz archive of 1-D arrays (no pickled "
                                 "objects)", str(e)) from None


def _table_columns(file, header, required, optional=()):
    missing = [c for c in required if c not in header]
    unknown = [c for c in header if c not in required + optional]
    if missing or unknown:
        exp = "columns " + ",".join(required)
        if optional:
            exp += " and optionally " + ",".join(optional)
        field = (missing or unknown)[0]
        got = "; ".join(([f"missing {', '.join(missing)}"] if missing else [])
                        + ([f"unknown {', '.join(unknown)}"] if unknown else []))
        raise DatasetFormatError(file, field, exp, got)


def _read_static(root: Path) -> StaticTest:
    file = "static.csv"
    header, _, _ = _csv_lines(root / file, file)
    _table_columns(file, header, STATIC_COLUMNS)
    _, c, _ = _numeric_columns(root / file, file)
    x, f = c["displacement_m"], c["force_n"]
    if x.size == 0:
        raise DatasetFormatError(file, None, "at least one row after the header", 0)
    return StaticTest(displacement_m=x, force_n=f, file=file)


def _read_modal(root: Path) -> ModalTable:
    file = "modal.csv"
    header, cols, linenos = read_csv_table(root / file, file)
    _table_columns(file, header, MODAL_REQUIRED, MODAL_OPTIONAL)
    c = dict(zip(header, cols, strict=True))
    if not linenos:
        raise DatasetFormatError(file, None, "at least one row after the header", 0)
    arrays = {h: _to_float(file, h, v, linenos, empty_ok=True) for h, v in c.items()}
    return ModalTable(**arrays, file=file)
