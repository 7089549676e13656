"""The bundled data sets of Richards & Singh (package data under ``calib/data/paper``).

Six isolator-dataset/1 sets, one per configuration (docs/paper-data.md):

* ``sdof-isolator-{1,2,3}``: Table 2 (f_n, zeta at 5 levels) in ``modal.csv``; every
  Table 2 column as printed in ``published_table2.csv``; this isolator's Table 1 static
  fits (SI) in ``published_static_fits.csv``.
* ``mdof-isolator-{1,2,3}``: Table 3 (f1, f2, zeta1, zeta2 at 4 levels) plus the
  level-independent f3 = 63.0 Hz in ``modal.csv``; the full Table 3 in
  ``published_table3.csv``.

Each set has a ``provenance.csv`` giving the status of every transcribed cell (printed,
assigned, derived, sign-restored, text, missing).

>>> ds = load_bundled("mdof-isolator-1")                      # doctest: +SKIP
>>> t3 = published_table("mdof-isolator-1", "table3")          # doctest: +SKIP
>>> t3["f2_hz"]                                                # doctest: +SKIP
"""

from __future__ import annotations

import csv
from importlib import resources
from pathlib import Path

import numpy as np

from sim.errors import DatasetFormatError, ParameterError

__all__ = [
    "PAPER_DATASETS",
    "PUBLISHED_TABLES",
    "bundled_dataset",
    "load_bundled",
    "load_dataset",
    "resolve_dataset",
    "published_table",
    "provenance",
]

PAPER_DATASETS: tuple[str, ...] = tuple(
    f"{kind}-isolator-{i}" for kind in ("sdof", "mdof") for i in (1, 2, 3))

#: table name -> (file, the kind of data set holding it)
PUBLISHED_TABLES: dict[str, tuple[str, str]] = {
    "table2": ("published_table2.csv", "sdof"),
    "static_fits": ("published_static_fits.csv", "sdof"),
    "table3": ("published_table3.csv", "mdof"),
}

_TEXT_COLUMNS = {"model"}


def bundled_dataset(name: str) -> Path:
    """Directory (a real filesystem path) of the bundled data set ``name``.

    Args:
        name: one of ``PAPER_DATASETS``, e.g. "sdof-isolator-1".

    Raises:
        ParameterError: unknown name (the message lists the valid ones).
    """
    if name not in PAPER_DATASETS:
        raise ParameterError("name", "a bundled data set: " + ", ".join(PAPER_DATASETS), name)
    root = resources.files("calib") / "data" / "paper" / name
    path = Path(str(root))
    if not (path / "dataset.toml").is_file():
        raise DatasetFormatError(str(path), None, "the bundled data set directory with "
                                 "dataset.toml (is the isocal installation complete?)")
    return path


def resolve_dataset(dataset: str | Path) -> Path:
    """The path a command-line DATASET argument means.

    An existing path (the data-set directory or its dataset.toml) is used as it is; else a
    bundled name: a paper data set (``PAPER_DATASETS``) or any data set shipped under
    ``calib/data/<group>/<name>`` (e.g. the hidden-effect walkthrough data). Anything else
    is returned unchanged, so that ``read_dataset`` reports the missing directory.
    """
    p = Path(dataset)
    if p.exists():
        return p
    name = str(dataset)
    if name in PAPER_DATASETS:
        return bundled_dataset(name)
    data = Path(str(resources.files("calib") / "data"))
    if "/" not in name and "\\" not in name and data.is_dir():
        for group in sorted(q for q in data.iterdir() if q.is_dir()):
            if (group / name / "dataset.toml").is_file():
                return group / name
    return p


def load_bundled(name: str):
    """The bundled data set ``name`` read by :func:`sim.dataset.read_dataset`."""
    from sim.dataset import read_dataset

    return read_dataset(bundled_dataset(name))


def load_dataset(dataset):
    """A :class:`Dataset`, a data-set path, or the name of a bundled set (paper or
    hidden-effect, :func:`calib.paper.resolve_dataset`) -> Dataset."""
    from sim.dataset import Dataset, read_dataset

    if isinstance(dataset, Dataset):
        return dataset
    p = resolve_dataset(str(dataset))  # paths, paper and other bundled names
    if not p.exists():
        try:
            return load_bundled(str(dataset))
        except Exception:  # noqa: BLE001 - report the user's argument, not the lookup
            raise ParameterError("dataset", "a data-set directory, its dataset.toml, or a "
                                 "bundled data-set name (e.g. sdof-isolator-1)",
                                 str(dataset)) from None
    return read_dataset(p)


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise DatasetFormatError(str(path), None, "a header row")
    return [h.strip() for h in rows[0]], rows[1:]


def published_table(name: str, table: str) -> dict[str, np.ndarray]:
    """A published table of the paper as transcribed, ``{column: array (n_rows,)}``.

    Args:
        name: a bundled data set (``PAPER_DATASETS``).
        table: "table2" or "static_fits" (sdof sets), "table3" (mdof sets).

    Returns:
        numeric columns as float arrays, NaN for missing (empty) cells; the ``model``
        column of the static fits as an array of str. All values SI / fractions; the one
        exception is Table 2's ``c_printed`` (as printed, = 2 zeta m_d f_n with f_n in Hz;
        the SI coefficient is 2 pi times it).
    """
    if table not in PUBLISHED_TABLES:
        raise ParameterError("table", "one of " + ", ".join(PUBLISHED_TABLES), table)
    file, kind = PUBLISHED_TABLES[table]
    if not name.startswith(kind + "-"):
        raise ParameterError("name", f"a bundled {kind} data set for {table}", name)
    path = bundled_dataset(name) / file
    header, rows = _read_csv(path)
    out: dict[str, np.ndarray] = {}
    for j, h in enumerate(header):
        cells = [r[j].strip() for r in rows]
        if h in _TEXT_COLUMNS:
            out[h] = np.array(cells, dtype=str)
            continue
        try:
            out[h] = np.array([float(c) if c else np.nan for c in cells])
        except ValueError:
            raise DatasetFormatError(str(path), h, "numbers or empty cells") from None
    return out


def provenance(name: str) -> list[dict[str, str]]:
    """Rows of ``provenance.csv``: table, row, column, value, status, note (all str)."""
    path = bundled_dataset(name) / "provenance.csv"
    header, rows = _read_csv(path)
    return [dict(zip(header, r, strict=True)) for r in rows]
