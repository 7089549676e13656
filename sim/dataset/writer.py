"""Write a :class:`~sim.dataset.schema.Dataset` as an isolator-dataset/1 directory.

``write_dataset(ds, path)`` writes dataset.toml (tomli_w), every run file under the name
``run.file`` (``.csv``: header + rows, numbers as shortest round-trip decimals so
that reading back gives the same float64 values; ``.npz``: one array per column), static.csv and
modal.csv (empty cell for a missing value). Unknown keys (``meta``) and undeclared run
columns (``Run.extra``) are written back, so ``read_dataset(write_dataset(ds))`` equals
``ds``.

Nothing is written through a symlink: a target file that is a symlink, or that lies in a
sub-folder resolving outside the data-set directory, is refused before anything is
written (:func:`output_target`).
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import numpy as np
import tomli_w

from ..errors import DatasetFormatError
from . import _checks as ck
from .records import MODAL_OPTIONAL, MODAL_REQUIRED, ModalTable, Run, StaticTest
from .schema import Dataset, run_to_table

__all__ = ["write_dataset", "dataset_to_toml", "output_target"]


def dataset_to_toml(ds: Dataset) -> dict:
    """The dataset.toml document of ``ds`` as a dict (known keys first, then ``meta``)."""
    doc: dict = {"format": ds.format, "name": ds.name}
    if ds.description is not None:
        doc["description"] = ds.description
    doc.update(ds.meta)
    doc["rig"] = ds.rig.to_table()
    doc["sensors"] = [s.to_table() for s in ds.sensors]
    doc["runs"] = [run_to_table(r) for r in ds.runs]
    return doc


def output_target(root, rel) -> Path:
    """``root / rel`` as a file to write, or DatasetFormatError if writing it would go
    through a symlink: the file itself is a link, or a folder on the way resolves outside
    ``root`` (``root`` itself may be a link: it is the folder the user named)."""
    root = Path(root)
    p = root / rel
    if p.is_symlink():
        raise DatasetFormatError(str(p), None, "a regular file or no file (outputs are never "
                                 "written through a symlink)", "a symlink")
    real_root = os.path.realpath(root)
    real_dir = os.path.realpath(p.parent)
    if os.path.commonpath([real_root, real_dir]) != real_root:
        raise DatasetFormatError(str(p), None, "a path inside the output directory (outputs "
                                 "are never written through a symlink)",
                                 "a folder on the way resolves outside it")
    if p.exists() and not p.is_file():
        raise DatasetFormatError(str(p), None, "a regular file or no file", "a directory or "
                                 "special file")
    return p


def write_dataset(ds: Dataset, path, *, overwrite: bool = False) -> Path:
    """Write ``ds`` to the directory ``path`` (created if needed); returns the directory.

    Args:
        ds: the data set.
        path: target directory.
        overwrite: replace an existing dataset.toml (and same-named files) in ``path``.

    Raises:
        DatasetFormatError: ``path`` already holds a data set and ``overwrite`` is False,
            or a metadata value cannot be written as TOML.
    """
    root = Path(path)
    toml_path = root / ck.TOML
    if toml_path.exists() and not overwrite:
        raise DatasetFormatError(str(toml_path), None, "no existing data set at the target "
                                 "(pass overwrite=True)", "dataset.toml exists")
    try:
        text = _toml_text(dataset_to_toml(ds))
    except TypeError as e:
        raise DatasetFormatError(str(toml_path), "meta", "values TOML can hold (str, number, "
                                 "bool, date, list, table)", str(e)) from None
    names = [r.file for r in ds.runs] + ["static.csv"] * (ds.static is not None) \
        + ["modal.csv"] * (ds.modal is not None) + [ck.TOML]
    if root.exists():
        for n in names:
            output_target(root, n)
    root.mkdir(parents=True, exist_ok=True)
    for run in ds.runs:
        _write_run(root, run)
    if ds.static is not None:
        _write_static(output_target(root, "static.csv"), ds.static)
    if ds.modal is not None:
        _write_modal(output_target(root, "modal.csv"), ds.modal)
    output_target(root, ck.TOML).write_text(text, encoding="utf-8")
    return root


def _flat(t: dict) -> bool:
    return not any(isinstance(v, dict) or (isinstance(v, list) and any(isinstance(x, dict)
                                                                      for x in v))
                   for v in t.values())


def _toml_text(doc: dict) -> str:
    """TOML text with ``[[sensors]]`` / ``[[runs]]`` blocks as in the spec (tomli_w alone
    would inline short tables); falls back to plain tomli_w for nested metadata tables."""
    aot = [k for k in ("sensors", "runs") if doc[k]]
    if not all(_flat(t) for k in aot for t in doc[k]):
        return tomli_w.dumps(doc)
    head = {k: v for k, v in doc.items() if k not in aot}
    parts = [tomli_w.dumps(head)]
    for k in aot:
        parts += [f"\n[[{k}]]\n" + tomli_w.dumps(t) for t in doc[k]]
    return "".join(parts)


def _columns(run: Run) -> dict[str, np.ndarray]:
    cols = {}
    if run.t_column is not None:
        cols["t"] = run.t_column
    cols.update(run.data)
    cols.update(run.extra)
    return cols


def _header(names) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow(list(names))
    return buf.getvalue()


def _write_run(root: Path, run: Run) -> None:
    output_target(root, run.file)
    (root / run.file).parent.mkdir(parents=True, exist_ok=True)
    p = output_target(root, run.file)
    cols = _columns(run)
    if p.suffix.lower() == ".npz":
        with open(p, "wb") as fh:
            np.savez(fh, **cols)
        return
    _write_csv(p, _header(cols), list(cols.values()))


def _write_csv(p: Path, header: str, columns: list[np.ndarray]) -> None:
    """Rows of shortest round-trip decimal numbers (``repr``): read back bit-exactly."""
    rows = np.column_stack(columns).tolist()
    with open(p, "w", encoding="utf-8", newline="") as fh:
        fh.write(header + "\n")
        fh.writelines(",".join(map(repr, r)) + "\n" for r in rows)


def _write_static(p: Path, st: StaticTest) -> None:
    _write_csv(p, "displacement_m,force_n", [st.displacement_m, st.force_n])


def _cell(v: float, integer: bool = False) -> str:
    if np.isnan(v):
        return ""
    return str(int(v)) if integer else repr(float(v))


def _write_modal(p: Path, mt: ModalTable) -> None:
    names = [n for n in MODAL_REQUIRED + MODAL_OPTIONAL if getattr(mt, n) is not None]
    with open(p, "w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(names) + "\n")
        for i in range(mt.n_rows):
            fh.write(",".join(_cell(float(getattr(mt, n)[i]), n == "mode") for n in names)
                     + "\n")
