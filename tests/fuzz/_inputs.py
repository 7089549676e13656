"""Builders of valid inputs (a small s.d.o.f. data set, a rig plan, a model spec) and of
TOML text with one value replaced by a raw literal, for the malformed-input tests."""

from __future__ import annotations

import copy

import numpy as np
import tomli_w

FS = 1024.0
N = 64
SENTINEL = "__FUZZ_SENTINEL__"
DEEP = "[" * 50_000 + "]" * 50_000
BIG_INT = "9" * 400


def dataset_doc() -> dict:
    return {
        "format": "isolator-dataset/1",
        "name": "fuzz-sdof",
        "description": "malformed-input base",
        "rig": {"kind": "sdof", "m1_kg": 1.33},
        "sensors": [
            {"name": "f1", "quantity": "force", "at": "m1"},
            {"name": "a1", "quantity": "acceleration", "at": "m1", "noise_rms": 1e-3},
        ],
        "runs": [{"file": "run.csv", "excitation": "random", "sample_rate_hz": FS,
                  "band_hz": [0.0, 400.0]}],
    }


def run_columns() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    return {"t": np.arange(N) / FS, "f1": 0.01 * rng.standard_normal(N),
            "a1": rng.standard_normal(N)}


def csv_text(cols: dict[str, np.ndarray] | None = None) -> str:
    cols = run_columns() if cols is None else cols
    names = list(cols)
    n = len(next(iter(cols.values())))
    rows = [",".join(repr(float(cols[k][i])) for k in names) for i in range(n)]
    return ",".join(names) + "\n" + "\n".join(rows) + "\n"


def set_path(doc: dict, path: tuple, value) -> dict:
    """A deep copy of ``doc`` with ``doc[path...] = value`` (value ``...``: key deleted)."""
    out = copy.deepcopy(doc)
    d = out
    for k in path[:-1]:
        d = d[k]
    if value is ...:
        del d[path[-1]]
    else:
        d[path[-1]] = value
    return out


def toml_with(doc: dict, path: tuple | None = None, literal: str | None = None) -> str:
    """TOML text of ``doc`` with the value at ``path`` replaced by the raw TOML
    ``literal`` (so that 400-digit integers, nan or 50,000-deep arrays can be written)."""
    if path is None:
        return tomli_w.dumps(doc)
    text = tomli_w.dumps(set_path(doc, path, SENTINEL))
    assert text.count(f'"{SENTINEL}"') == 1
    return text.replace(f'"{SENTINEL}"', literal)


def write_dataset_dir(root, toml_text: str | bytes | None = None, run_text=None,
                      run_name: str = "run.csv"):
    root.mkdir(parents=True, exist_ok=True)
    t = tomli_w.dumps(dataset_doc()) if toml_text is None else toml_text
    if isinstance(t, bytes):
        (root / "dataset.toml").write_bytes(t)
    else:
        (root / "dataset.toml").write_text(t, encoding="utf-8")
    r = csv_text() if run_text is None else run_text
    if isinstance(r, bytes):
        (root / run_name).write_bytes(r)
    else:
        (root / run_name).write_text(r, encoding="utf-8")
    return root


PLAN = """\
name = "fuzz-plan"
seed = 4

[rig]
kind = "sdof"
m1_kg = 1.33

[isolator]
effects = ["linear_spring", "viscous_damper"]
[isolator.params]
k_d = 81e3
c = 44.6

[simulation]
oversample = 4

[[sensors]]
name = "f1"
quantity = "force"
at = "m1"
noise_rms = 1e-4

[[sensors]]
name = "a1"
quantity = "acceleration"
at = "m1"
noise_rms = 1e-3

[[runs]]
type = "random"
level = 0.05
duration_s = 2.0
sample_rate_hz = 1024.0
band_hz = [0.0, 400.0]
"""

SPEC = """\
[model]
name = "fuzz-spec"
effects = ["linear_spring", "viscous_damper"]

[free.k_d]
prior = "log-uniform"
args = [5e4, 2e5]

[free.c]

[model_error]
enabled = true
"""
