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
import zipfile
from pathlib import Path

import numpy as np

from ..errors import DatasetFormatError, quote_user_text
from ..limits import current_limits, override_hint
from ..toml_input import check_regular_file, read_toml
from . import _checks as ck
from .records import MODAL_OPTIONAL, MODAL_REQUIRED, ModalTable, Run, StaticTest
from .schema import Dataset, Rig, Sensor, run_table_split

__all__ = ["read_dataset", "read_csv_table", "dataset_root", "inside"]

STATIC_COLUMNS = ("displacement_m", "force_n")


def dataset_root(path) -> Path:
    """The data-set directory of ``path`` (a directory or its dataset.toml)."""
    p = Path(path)
    if p.is_file() and p.name == ck.TOML:
        return p.parent
    if not p.is_dir():
        got = "a file, not a directory" if p.exists() else "no such directory"
        raise DatasetFormatError(str(p), None, "a data-set directory containing dataset.toml",
                                 got)
    return p


def inside(root: Path, rel, field: str | None = None) -> Path:
    """``root / rel`` if it resolves (symlinks followed) inside the data-set directory.

    A data set is a closed folder: a run file, static.csv, modal.csv or dataset.toml that
    is a symlink (or lies in a symlinked sub-folder) pointing outside ``root`` is refused;
    the error names the file and never shows what it points to or contains.
    """
    p = root / rel
    real_root = os.path.realpath(root)
    real = os.path.realpath(p)
    if os.path.commonpath([real_root, real]) != real_root:
        name = str(rel)
        raise DatasetFormatError(ck.TOML if field else name, field,
                                 "a file inside the data-set directory (symlinks are "
                                 "followed and must stay inside it)",
                                 f"'{quote_user_text(name)}' resolves outside it")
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
    if not toml_path.exists() and not toml_path.is_symlink():
        raise DatasetFormatError(str(toml_path), None, "the file dataset.toml", "missing")
    doc = read_toml(inside(root, ck.TOML), ck.TOML)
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
    _check_distinct_files(root, runs)
    static = _read_static(root) if _present(root / "static.csv") else None
    modal = _read_modal(root) if _present(root / "modal.csv") else None
    meta = {k: v for k, v in doc.items() if k not in Dataset.TOP_KEYS}
    return Dataset(name=doc["name"], rig=rig, sensors=sensors, runs=runs,
                   description=doc.get("description"), static=static, modal=modal, meta=meta,
                   path=root, format=doc["format"])


def _present(p: Path) -> bool:
    return p.exists() or p.is_symlink()


def _check_distinct_files(root: Path, runs) -> None:
    """Two [[runs]] naming one file (``r1.csv`` and ``./r1.csv``, or a link to it)."""
    seen: dict[str, str] = {}
    for r in runs:
        real = os.path.realpath(root / r.file)
        if real in seen:
            raise DatasetFormatError(ck.TOML, f'runs["{r.file}"].file', "each run file used "
                                     f'by one run only (it is the file of runs["{seen[real]}"])',
                                     r.file)
        seen[real] = r.file


def _run_path(root: Path, name, where: str) -> Path:
    ck.text(ck.TOML, where + "file", name)
    rel = Path(name)
    if rel.suffix.lower() not in (".csv", ".npz"):
        raise DatasetFormatError(ck.TOML, where + "file", "a .csv or .npz run file", name)
    if rel.is_absolute() or ".." in rel.parts:
        raise DatasetFormatError(ck.TOML, where + "file", "a path relative to the data-set "
                                 "directory, inside it", name)
    p = inside(root, rel, where + "file")
    try:
        check_regular_file(p, ck.TOML, f"an existing run file ({p})")
    except DatasetFormatError as e:
        raise DatasetFormatError(ck.TOML, where + "file", e.expected, e.got) from None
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
    keep = _csv_keep(path, file)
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


def _csv_keep(path: Path, file: str) -> list[tuple[int, str]]:
    """(line number, line) of the non-comment lines, read line by line up to the limit of
    rows (a header + max_run_samples), so an oversized file stops early."""
    check_regular_file(path, file, "a CSV file")
    cap = current_limits().max_run_samples + 1
    keep = []
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for i, ln in enumerate(_lines(fh)):
                if ln.strip() and not ln.lstrip().startswith("#"):
                    if len(keep) >= cap:
                        raise DatasetFormatError(file, None, f"at most {cap - 1} data rows"
                                                 + override_hint("max_run_samples"),
                                                 f"more, at line {i + 1}")
                    keep.append((i + 1, ln))
    except UnicodeDecodeError as e:
        raise DatasetFormatError(file, None, "UTF-8 text",
                                 f"an invalid byte ({e.reason})") from None
    except OSError as e:
        raise DatasetFormatError(file, None, "a readable CSV file",
                                 e.strerror or type(e).__name__) from None
    return keep


def _lines(fh, limit: int = 64 << 20):
    """Lines without their end (universal newlines), each read with a length bound: a
    single line longer than ``limit`` characters is refused rather than held."""
    while True:
        ln = fh.readline(limit + 1)
        if not ln:
            return
        if len(ln) > limit:
            raise UnicodeDecodeError("utf-8", b"", 0, 1, f"a line longer than {limit} "
                                     "characters")
        yield ln.rstrip("\n")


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


_NPZ_EXPECTED = "a NumPy .npz archive of 1-D arrays (no pickled objects)"
_MAX_MEMBERS = 10_000


def _read_npz(p: Path, file: str) -> dict[str, np.ndarray]:
    """Arrays of an .npz run file; every member's .npy header (magic, dtype, shape) is
    checked against the limits before any data are decompressed (a deflate bomb or a
    header declaring 10^12 samples is refused without allocating)."""
    lim = current_limits()
    try:
        with zipfile.ZipFile(p) as z:
            infos = z.infolist()
            if len(infos) > _MAX_MEMBERS:
                raise DatasetFormatError(file, None, f"at most {_MAX_MEMBERS} arrays",
                                         len(infos))
            heads = [_npy_header(z, zi, file, lim) for zi in infos]
            total = sum(nbytes for _, _, _, nbytes in heads)
            if total > lim.max_run_bytes:
                raise DatasetFormatError(file, None, f"at most {lim.max_run_bytes} bytes of "
                                         "array data" + override_hint("max_run_bytes"),
                                         f"{total} bytes declared")
            out = {}
            for zi, (name, dtype, n, _) in zip(infos, heads, strict=True):
                with z.open(zi) as fh:
                    a = np.lib.format.read_array(fh, allow_pickle=False)
                if a.shape != (n,) or a.dtype != dtype:
                    raise DatasetFormatError(file, name, "the array its .npy header declares",
                                             f"shape {a.shape}")
                out[name] = np.asarray(a, dtype=float)
            return out
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError,
            NotImplementedError, RuntimeError) as e:
        if isinstance(e, DatasetFormatError):
            raise
        raise DatasetFormatError(file, None, _NPZ_EXPECTED,
                                 quote_user_text(str(e) or type(e).__name__)) from None


def _npy_header(z: zipfile.ZipFile, zi: zipfile.ZipInfo, file: str, lim):
    """(array name, dtype, n samples, data bytes) from one member's .npy header."""
    if not zi.filename.endswith(".npy"):
        raise DatasetFormatError(file, zi.filename, "a .npy array member (name.npy)",
                                 "another kind of member")
    name = zi.filename[:-4]
    fmt = np.lib.format
    with z.open(zi) as fh:
        try:
            version = fmt.read_magic(fh)
            reader = {(1, 0): fmt.read_array_header_1_0,
                      (2, 0): fmt.read_array_header_2_0}.get(version)
            if reader is None:
                raise ValueError(f"unsupported .npy version {version}")
            shape, _fortran, dtype = reader(fh, max_header_size=10_000)
        except (ValueError, EOFError, SyntaxError, TypeError) as e:
            raise DatasetFormatError(file, name, "a NumPy .npy array (magic and header)",
                                     quote_user_text(str(e) or type(e).__name__)) from None
    if dtype.hasobject or dtype.kind not in "iuf":
        raise DatasetFormatError(file, name, "a real numeric array", f"dtype {dtype}")
    if len(shape) != 1:
        raise DatasetFormatError(file, name, "a 1-D array of samples", f"shape {shape}")
    n = int(shape[0])
    if n > lim.max_run_samples:
        raise DatasetFormatError(file, name, f"at most {lim.max_run_samples} samples"
                                 + override_hint("max_run_samples"), f"{n} declared")
    nbytes = n * dtype.itemsize
    if zi.file_size > nbytes + 65536 + 16:
        raise DatasetFormatError(file, name, "a member no larger than its .npy header "
                                 "declares", f"{zi.file_size} bytes for {nbytes} of data")
    return name, dtype, n, nbytes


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
    path = inside(root, file)
    header, _, _ = _csv_lines(path, file)
    _table_columns(file, header, STATIC_COLUMNS)
    _, c, _ = _numeric_columns(path, file)
    x, f = c["displacement_m"], c["force_n"]
    if x.size == 0:
        raise DatasetFormatError(file, None, "at least one row after the header", 0)
    return StaticTest(displacement_m=x, force_n=f, file=file)


def _read_modal(root: Path) -> ModalTable:
    file = "modal.csv"
    header, cols, linenos = read_csv_table(inside(root, file), file)
    _table_columns(file, header, MODAL_REQUIRED, MODAL_OPTIONAL)
    c = dict(zip(header, cols, strict=True))
    if not linenos:
        raise DatasetFormatError(file, None, "at least one row after the header", 0)
    arrays = {h: _to_float(file, h, v, linenos, empty_ok=True) for h, v in c.items()}
    return ModalTable(**arrays, file=file)
