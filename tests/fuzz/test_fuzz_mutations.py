"""Seeded random mutations of valid inputs (issue 20 item 6, property style): whatever a
byte-level mutation of dataset.toml / a CSV or NPZ run file / a plan / a model spec, or a
value of another type at any key, does, the readers either accept the input or raise an
``IsocalError`` with a short printable message -- never another exception."""

from __future__ import annotations

import copy
import io
import tomllib

import numpy as np
import pytest
import tomli_w
from _inputs import PLAN, SPEC, csv_text, dataset_doc, run_columns, write_dataset_dir

from calib.models import load_model_spec, parse_model_spec
from sim.dataset import read_dataset
from sim.errors import IsocalError
from sim.virtual_rig import Plan, load_plan


def _mutate(rng, b: bytes) -> bytes:
    b = bytearray(b)
    for _ in range(int(rng.integers(1, 4))):
        op, i = int(rng.integers(0, 3)), int(rng.integers(0, len(b)))
        if op == 0:
            b[i] = int(rng.integers(0, 256))
        elif op == 1:
            del b[i:i + int(rng.integers(1, 20))]
        else:
            b[i:i] = rng.integers(0, 256, int(rng.integers(1, 10)), dtype=np.uint8).tobytes()
    return bytes(b)


def _outcome(f, *args) -> str:
    """"ok" or "error" (an IsocalError with a bounded, printable message); anything else
    fails the test with the exception."""
    try:
        f(*args)
    except IsocalError as e:
        msg = str(e)
        assert len(msg) < 2000 and "\x1b" not in msg and "\x00" not in msg, msg[:300]
        return "error"
    return "ok"


@pytest.mark.parametrize("target", ["dataset.toml", "run.csv", "run.npz"])
def test_byte_mutations_of_a_data_set(tmp_path, target):
    rng = np.random.default_rng({"dataset.toml": 1, "run.csv": 2, "run.npz": 3}[target])
    doc = dataset_doc()
    if target == "run.npz":
        doc["runs"][0]["file"] = "run.npz"
    buf = io.BytesIO()
    np.savez(buf, **run_columns())
    good = {"dataset.toml": tomli_w.dumps(doc).encode(), "run.csv": csv_text().encode(),
            "run.npz": buf.getvalue()}
    seen = set()
    for k in range(200):
        root = write_dataset_dir(tmp_path / f"d{k}", good["dataset.toml"], good["run.csv"])
        if target == "run.npz":
            (root / "run.csv").unlink()
        (root / target).write_bytes(_mutate(rng, good[target]))
        seen.add(_outcome(read_dataset, root))
    assert "error" in seen  # the mutations do break things, and each break is clean


@pytest.mark.parametrize("which", ["plan", "spec"])
def test_byte_mutations_of_plans_and_specs(tmp_path, which):
    rng = np.random.default_rng({"plan": 4, "spec": 5}[which])
    text, load = (PLAN, load_plan) if which == "plan" else (SPEC, load_model_spec)
    seen = set()
    for k in range(300):
        p = tmp_path / f"{k}.toml"
        p.write_bytes(_mutate(rng, text.encode()))
        seen.add(_outcome(load, p))
    assert "error" in seen


VALUES = ["x", "", True, False, [], [1, 2], {}, {"a": 1}, -1, 0, 0.0, -1e-300, 1e308, 5e-324,
          2**62, "inf", [[[]]], ["m1"], 1.5]


def _leaves(d, path=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(d, list) and d and all(isinstance(x, dict | list) for x in d):
        for i, v in enumerate(d):
            yield from _leaves(v, path + (i,))
    else:
        yield path


def _set(doc, path, v):
    out = copy.deepcopy(doc)
    d = out
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = v
    return out


@pytest.mark.parametrize("which", ["plan", "spec", "dataset"])
def test_every_key_with_a_value_of_another_type(tmp_path, which):
    if which == "plan":
        doc, check = tomllib.loads(PLAN), Plan.from_dict
    elif which == "spec":
        doc, check = tomllib.loads(SPEC), parse_model_spec
    else:
        doc = dataset_doc()

        def check(d):
            root = write_dataset_dir(tmp_path / "d", tomli_w.dumps(d))
            read_dataset(root)
    n = 0
    for path in _leaves(doc):
        for v in VALUES:
            _outcome(check, _set(doc, path, v))
            n += 1
    assert n >= 5 * len(VALUES)
