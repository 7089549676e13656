"""The isolator-dataset/1 data format: schema, reader, writer, importers, rig builder.

Spec: /work/shared/spec/dataset-format.md (the contract with users' rigs); the decisions it
leaves open are in docs/dataset-decisions.md.

>>> ds = read_dataset("path/to/DATASET")          # doctest: +SKIP
>>> run = ds.runs[0]; run.data["f1"], run.t, run.level_rms_n   # doctest: +SKIP
>>> rig = rig_from_dataset(ds, k_d=81e3)           # doctest: +SKIP
"""

from .reader import read_dataset
from .records import EXCITATIONS, T_TOLERANCE, ModalTable, Run, StaticTest
from .rig import rig_from_dataset
from .schema import (
    BOUNDARIES,
    DIRECTIONS,
    FORMAT,
    KINDS,
    LOCATIONS,
    QUANTITIES,
    UNITS,
    Beam,
    Dataset,
    Isolator,
    Mass,
    Rig,
    Sensor,
)
from .writer import write_dataset

__all__ = [
    "read_dataset",
    "write_dataset",
    "rig_from_dataset",
    "Dataset",
    "Rig",
    "Beam",
    "Mass",
    "Isolator",
    "Sensor",
    "Run",
    "StaticTest",
    "ModalTable",
    "FORMAT",
    "KINDS",
    "QUANTITIES",
    "LOCATIONS",
    "DIRECTIONS",
    "BOUNDARIES",
    "EXCITATIONS",
    "UNITS",
    "T_TOLERANCE",
]
