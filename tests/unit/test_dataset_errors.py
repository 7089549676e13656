"""Every reading rule of isolator-dataset/1: a malformed data set per rule, each must raise
DatasetFormatError whose message names the file and the field; the reader never modifies
the files it reads (also when it fails)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import tomli_w

from sim.dataset import read_dataset
from sim.errors import DatasetFormatError

FS = 2048.0
N = 64


def base_doc() -> dict:
    return {
        "format": "isolator-dataset/1",
        "name": "mdof-isolator-1",
        "description": "malformed-data tests",
        "rig": {
            "kind": "mdof",
            "m1_kg": 1.331,
            "beam": {"length_m": 0.670, "width_m": 0.100, "thickness_m": 0.00956,
                     "youngs_modulus_pa": 70e9, "density_kg_m3": 2700.0,
                     "boundary": "clamped-clamped"},
            "m2": {"mass_kg": 6.7, "location_m": 0.335, "radius_m": 0.05, "height_m": 0.109},
            "isolator": {"name": "Isolator 1", "location_m": 0.335},
        },
        "sensors": [
            {"name": "f1", "quantity": "force", "at": "m1", "direction": "+x"},
            {"name": "a1", "quantity": "acceleration", "at": "m1"},
            {"name": "a2", "quantity": "acceleration", "at": "beam", "location_m": 0.335},
        ],
        "runs": [{"file": "run.csv", "excitation": "random", "sample_rate_hz": FS,
                  "band_hz": [0.0, 1024.0]}],
    }


def base_columns() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    return {"t": np.arange(N) / FS, "f1": 0.01 * rng.standard_normal(N),
            "a1": rng.standard_normal(N), "a2": 0.1 * rng.standard_normal(N)}


def csv_text(cols: dict[str, np.ndarray]) -> str:
    names = list(cols)
    rows = [",".join(repr(float(cols[n][i])) for n in names) for i in range(N)]
    return ",".join(names) + "\n" + "\n".join(rows) + "\n"


def write(root, doc=None, cols=None, run_text=None):
    root.mkdir(parents=True, exist_ok=True)
    doc = base_doc() if doc is None else doc
    (root / "dataset.toml").write_text(tomli_w.dumps(doc))
    if run_text is None:
        run_text = csv_text(base_columns() if cols is None else cols)
    (root / "run.csv").write_text(run_text)
    return root


# --- mutations: each returns (file the error must name, field it must name) -------------
def doc_edit(fn):
    def mutate(root):
        d = base_doc()
        fn(d)
        write(root, d)
    return mutate


def csv_edit(fn):
    def mutate(root):
        cols = base_columns()
        text = fn(cols)
        write(root, cols=cols, run_text=text if isinstance(text, str) else None)
    return mutate


def _del(path):
    def f(d):
        *parents, last = path
        for p in parents:
            d = d[p]
        del d[last]
    return f


def _set(path, value):
    def f(d):
        *parents, last = path
        for p in parents:
            d = d[p]
        d[last] = value
    return f


def _cell(col, row, text):
    def f(cols):
        lines = csv_text(cols).splitlines()
        names = lines[0].split(",")
        cells = lines[row + 1].split(",")
        cells[names.index(col)] = text
        lines[row + 1] = ",".join(cells)
        return "\n".join(lines) + "\n"
    return f


def _npz_run(arrays_fn):
    def mutate(root):
        d = base_doc()
        d["runs"][0]["file"] = "run.npz"
        write(root, d)
        cols = base_columns()
        arrays_fn(cols)
        np.savez(root / "run.npz", **cols)
    return mutate


def _with_table(name, text):
    def mutate(root):
        write(root)
        (root / name).write_text(text)
    return mutate


def _table_only(doc_fn=None):
    def mutate(root):
        d = base_doc()
        d["sensors"], d["runs"] = [], []
        if doc_fn:
            doc_fn(d)
        root.mkdir(parents=True, exist_ok=True)
        (root / "dataset.toml").write_text(tomli_w.dumps(d))
    return mutate


def _shift_t(cols):
    cols["t"][20] += 0.3 / FS          # one sample 0.3 intervals late: jitter
    return None


def _half_rate(d):
    d["runs"][0]["sample_rate_hz"] = FS / 2   # file's t is at 2048 Hz
    del d["runs"][0]["band_hz"]


CASES = [
    # missing required keys
    ("missing format", doc_edit(_del(["format"])), "dataset.toml", "format"),
    ("missing name", doc_edit(_del(["name"])), "dataset.toml", "name"),
    ("missing rig", doc_edit(_del(["rig"])), "dataset.toml", "rig"),
    ("missing sensors", doc_edit(_del(["sensors"])), "dataset.toml", "sensors"),
    ("missing runs", doc_edit(_del(["runs"])), "dataset.toml", "runs"),
    ("missing kind", doc_edit(_del(["rig", "kind"])), "dataset.toml", "rig.kind"),
    ("missing beam length", doc_edit(_del(["rig", "beam", "length_m"])), "dataset.toml",
     "rig.beam.length_m"),
    ("missing boundary", doc_edit(_del(["rig", "beam", "boundary"])), "dataset.toml",
     "rig.beam.boundary"),
    ("missing m2 mass", doc_edit(_del(["rig", "m2", "mass_kg"])), "dataset.toml",
     "rig.m2.mass_kg"),
    ("mdof without beam", doc_edit(_del(["rig", "beam"])), "dataset.toml", "rig.beam"),
    ("mdof isolator location", doc_edit(_del(["rig", "isolator", "location_m"])),
     "dataset.toml", "rig.isolator.location_m"),
    ("missing sensor quantity", doc_edit(_del(["sensors", 1, "quantity"])), "dataset.toml",
     'sensors["a1"].quantity'),
    ("missing sensor name", doc_edit(_del(["sensors", 1, "name"])), "dataset.toml",
     "sensors[2].name"),
    ("missing run rate", doc_edit(_del(["runs", 0, "sample_rate_hz"])), "dataset.toml",
     'runs["run.csv"].sample_rate_hz'),
    ("missing run excitation", doc_edit(_del(["runs", 0, "excitation"])), "dataset.toml",
     'runs["run.csv"].excitation'),
    ("missing run file key", doc_edit(_del(["runs", 0, "file"])), "dataset.toml",
     "runs[1].file"),
    # sensor named in dataset.toml but absent from the run file
    ("sensor absent from csv", doc_edit(lambda d: d["sensors"].append(
        {"name": "a3", "quantity": "acceleration", "at": "m1"})), "run.csv", "a3"),
    ("sensor absent from npz", _npz_run(lambda c: c.pop("a2")), "run.npz", "a2"),
    # unequal lengths
    ("npz unequal lengths", _npz_run(lambda c: c.__setitem__("a1", c["a1"][:-3])),
     "run.npz", "a1"),
    ("csv short row", csv_edit(lambda c: csv_text(c) + "1.0,2.0\n"), "run.csv", "line 66"),
    ("npz t length", _npz_run(lambda c: c.__setitem__("t", c["t"][:-1])), "run.npz", "t"),
    # time column
    ("non-uniform t", csv_edit(_shift_t), "run.csv", "t"),
    ("t not at sample_rate_hz", doc_edit(_half_rate), "run.csv", "t"),
    ("t not first column", csv_edit(lambda c: csv_text(
        {"f1": c["f1"], "t": c["t"], "a1": c["a1"], "a2": c["a2"]})), "run.csv", "t"),
    # NaN / infinite / empty / non-numeric samples
    ("nan in csv", csv_edit(_cell("a1", 10, "nan")), "run.csv", "a1"),
    ("inf in csv", csv_edit(_cell("f1", 3, "-inf")), "run.csv", "f1"),
    ("empty cell in csv", csv_edit(_cell("a2", 5, "")), "run.csv", "a2"),
    ("text cell in csv", csv_edit(_cell("a2", 5, "1.0e-3x")), "run.csv", "a2"),
    ("nan in npz", _npz_run(lambda c: c["a1"].__setitem__(4, np.nan)), "run.npz", "a1"),
    ("inf in npz", _npz_run(lambda c: c["f1"].__setitem__(0, np.inf)), "run.npz", "f1"),
    ("2-D array in npz", _npz_run(lambda c: c.__setitem__("a1", np.ones((N, 2)))),
     "run.npz", "a1"),
    # non-positive mass / length / rate
    ("zero m1", doc_edit(_set(["rig", "m1_kg"], 0.0)), "dataset.toml", "rig.m1_kg"),
    ("negative m2", doc_edit(_set(["rig", "m2", "mass_kg"], -6.7)), "dataset.toml",
     "rig.m2.mass_kg"),
    ("zero beam length", doc_edit(_set(["rig", "beam", "length_m"], 0.0)), "dataset.toml",
     "rig.beam.length_m"),
    ("negative thickness", doc_edit(_set(["rig", "beam", "thickness_m"], -0.01)),
     "dataset.toml", "rig.beam.thickness_m"),
    ("zero radius", doc_edit(_set(["rig", "m2", "radius_m"], 0.0)), "dataset.toml",
     "rig.m2.radius_m"),
    ("zero rate", doc_edit(_set(["runs", 0, "sample_rate_hz"], 0.0)), "dataset.toml",
     'runs["run.csv"].sample_rate_hz'),
    ("negative sweep rate", doc_edit(_set(["runs", 0], {
        "file": "run.csv", "excitation": "sweep-up", "sample_rate_hz": FS, "start_hz": 5.0,
        "stop_hz": 105.0, "rate_hz_per_s": -1.0})), "dataset.toml",
     'runs["run.csv"].rate_hz_per_s'),
    ("string mass", doc_edit(_set(["rig", "m1_kg"], "1.3")), "dataset.toml", "rig.m1_kg"),
    ("bool length", doc_edit(_set(["rig", "beam", "width_m"], True)), "dataset.toml",
     "rig.beam.width_m"),
    # unknown enumerated values
    ("unknown kind", doc_edit(_set(["rig", "kind"], "2dof")), "dataset.toml", "rig.kind"),
    ("unknown quantity", doc_edit(_set(["sensors", 1, "quantity"], "strain")),
     "dataset.toml", 'sensors["a1"].quantity'),
    ("unknown excitation", doc_edit(_set(["runs", 0, "excitation"], "impact")),
     "dataset.toml", 'runs["run.csv"].excitation'),
    ("unknown boundary", doc_edit(_set(["rig", "beam", "boundary"], "clamped-sliding")),
     "dataset.toml", "rig.beam.boundary"),
    ("unknown at", doc_edit(_set(["sensors", 1, "at"], "m3")), "dataset.toml",
     'sensors["a1"].at'),
    ("unknown direction", doc_edit(_set(["sensors", 0, "direction"], "+z")), "dataset.toml",
     'sensors["f1"].direction'),
    ("wrong format", doc_edit(_set(["format"], "isolator-dataset/2")), "dataset.toml",
     "format"),
    # beam sensors and locations
    ("beam sensor without location", doc_edit(_del(["sensors", 2, "location_m"])),
     "dataset.toml", 'sensors["a2"].location_m'),
    ("sensor beyond the beam", doc_edit(_set(["sensors", 2, "location_m"], 0.8)),
     "dataset.toml", 'sensors["a2"].location_m'),
    ("isolator beyond the beam", doc_edit(_set(["rig", "isolator", "location_m"], 0.671)),
     "dataset.toml", "rig.isolator.location_m"),
    ("m2 before the beam", doc_edit(_set(["rig", "m2", "location_m"], -0.01)),
     "dataset.toml", "rig.m2.location_m"),
    ("location on an m1 sensor", doc_edit(_set(["sensors", 1, "location_m"], 0.3)),
     "dataset.toml", 'sensors["a1"].location_m'),
    ("base sensor on mdof", doc_edit(_set(["sensors", 1, "at"], "base")), "dataset.toml",
     'sensors["a1"].at'),
    # duplicate names, missing file
    ("duplicate sensor", doc_edit(lambda d: d["sensors"].append(
        {"name": "a1", "quantity": "velocity", "at": "m1"})), "dataset.toml",
     'sensors["a1"].name'),
    ("run file does not exist", doc_edit(_set(["runs", 0, "file"], "nope.csv")),
     "dataset.toml", 'runs["nope.csv"].file'),
    ("run file escapes the data set", doc_edit(_set(["runs", 0, "file"], "../run.csv")),
     "dataset.toml", 'runs["../run.csv"].file'),
    ("run file extension", doc_edit(_set(["runs", 0, "file"], "run.txt")), "dataset.toml",
     'runs["run.txt"].file'),
    ("same file in two runs", doc_edit(lambda d: d["runs"].append(dict(d["runs"][0]))),
     "dataset.toml", 'runs["run.csv"].file'),
    # excitation metadata
    ("sine without frequency", doc_edit(lambda d: d["runs"][0].update(excitation="sine")),
     "dataset.toml", 'runs["run.csv"].frequency_hz'),
    ("frequency on random", doc_edit(_set(["runs", 0, "frequency_hz"], 40.0)),
     "dataset.toml", 'runs["run.csv"].frequency_hz'),
    ("sweep without rate", doc_edit(lambda d: d["runs"][0].update(
        excitation="sweep-down", start_hz=105.0, stop_hz=5.0)), "dataset.toml",
     'runs["run.csv"].rate_hz_per_s'),
    ("sweep-up going down", doc_edit(lambda d: d["runs"][0].update(
        excitation="sweep-up", start_hz=105.0, stop_hz=5.0, step_hz=1.0, dwell_s=2.0)),
     "dataset.toml", 'runs["run.csv"].stop_hz'),
    ("step without dwell", doc_edit(lambda d: d["runs"][0].update(
        excitation="sweep-up", start_hz=5.0, stop_hz=105.0, step_hz=1.0)), "dataset.toml",
     'runs["run.csv"].dwell_s'),
    ("band above Nyquist", doc_edit(_set(["runs", 0, "band_hz"], [0.0, 2000.0])),
     "dataset.toml", 'runs["run.csv"].band_hz'),
    ("zero level", doc_edit(_set(["runs", 0, "level_rms_n"], 0.0)), "dataset.toml",
     'runs["run.csv"].level_rms_n'),
    # kinds and required channels
    ("sdof without force at m1", doc_edit(lambda d: (
        d["rig"].update(kind="sdof"), d["rig"].pop("beam"), d["rig"].pop("m2"),
        d["sensors"].pop(2), d["sensors"][0].update(at="base"))), "dataset.toml", "sensors"),
    ("component without base displacement", doc_edit(lambda d: (
        d["rig"].update(kind="component"), d["sensors"].pop(2))), "dataset.toml", "sensors"),
    ("noise_rms negative", doc_edit(_set(["sensors", 1, "noise_rms"], -0.1)),
     "dataset.toml", 'sensors["a1"].noise_rms'),
    ("sensor named t", doc_edit(_set(["sensors", 1, "name"], "t")), "dataset.toml",
     'sensors["t"].name'),
    # table-only data sets
    ("table-only without tables", _table_only(), "dataset.toml", "runs"),
    ("runs without sensors", doc_edit(_set(["sensors"], [])), "dataset.toml", "sensors"),
    # static.csv and modal.csv
    ("static wrong columns", _with_table("static.csv", "x_m,force_n\n0.001,50\n"),
     "static.csv", "displacement_m"),
    ("static extra column", _with_table(
        "static.csv", "displacement_m,force_n,time_s\n0.001,50,10\n"), "static.csv", "time_s"),
    ("static empty cell", _with_table("static.csv", "displacement_m,force_n\n0.001,\n"),
     "static.csv", "force_n"),
    ("static nan", _with_table("static.csv", "displacement_m,force_n\nnan,1.0\n"),
     "static.csv", "displacement_m"),
    ("modal wrong columns", _with_table(
        "modal.csv", "level_rms_n,mode,frequency_hz,zeta\n0.0128,1,39.3,0.068\n"),
     "modal.csv", "damping_ratio"),
    ("modal mode zero", _with_table(
        "modal.csv", "level_rms_n,mode,frequency_hz,damping_ratio\n0.0128,0,39.3,0.068\n"),
     "modal.csv", "mode"),
    ("modal damping in percent", _with_table(
        "modal.csv", "level_rms_n,mode,frequency_hz,damping_ratio\n0.0128,1,39.3,6.8\n"),
     "modal.csv", "damping_ratio"),
    ("modal literal nan", _with_table(
        "modal.csv", "level_rms_n,mode,frequency_hz,damping_ratio\n0.0128,1,nan,0.068\n"),
     "modal.csv", "frequency_hz"),
    ("modal negative frequency", _with_table(
        "modal.csv", "level_rms_n,mode,frequency_hz,damping_ratio\n0.0128,1,-39.3,0.068\n"),
     "modal.csv", "frequency_hz"),
    ("modal row without observation", _with_table(
        "modal.csv", "level_rms_n,mode,frequency_hz,damping_ratio\n0.0128,1,,\n"),
     "modal.csv", "frequency_hz"),
    # file-level problems
    ("invalid TOML", lambda root: (write(root), (root / "dataset.toml").write_text(
        'format = "isolator-dataset/1"\nname = \n')), "dataset.toml", None),
    ("trailing comma header", csv_edit(lambda c: csv_text(c).replace("a2\n", "a2,\n", 1)),
     "run.csv", "column 5"),
]


@pytest.mark.parametrize("mutate, file, field", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_malformed_dataset_names_file_and_field(tmp_path, mutate, file, field):
    root = tmp_path / "ds"
    mutate(root)
    with pytest.raises(DatasetFormatError) as info:
        read_dataset(root)
    err = info.value
    assert os.path.basename(err.file) == file
    assert err.file.startswith(str(root))            # the full path of the file
    assert file in str(err)
    if field is None:
        assert err.field is None
    else:
        assert err.field is not None and field in err.field
        assert field in str(err)
    assert "expected" in str(err)


def test_base_dataset_is_valid(tmp_path):
    """The unmutated data set of the cases above reads (so each case fails for its rule)."""
    ds = read_dataset(write(tmp_path / "ds"))
    assert [s.name for s in ds.sensors] == ["f1", "a1", "a2"]
    assert ds.runs[0].n_samples == N


def _snapshot(root):
    return {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("case", [c for c in CASES if c[0] in (
    "missing format", "sensor absent from npz", "nan in csv", "modal damping in percent",
    "non-uniform t")], ids=lambda c: c[0])
def test_reader_does_not_modify_files_on_failure(tmp_path, case):
    root = tmp_path / "ds"
    case[1](root)
    before = _snapshot(root)
    with pytest.raises(DatasetFormatError):
        read_dataset(root)
    assert _snapshot(root) == before


def test_reader_does_not_modify_files(tmp_path):
    root = write(tmp_path / "ds")
    (root / "static.csv").write_text("displacement_m,force_n\n-0.001,-51.0\n0.001,50.0\n")
    (root / "modal.csv").write_text("level_rms_n,mode,frequency_hz,damping_ratio\n"
                                    "0.0128,1,39.3,0.068\n")
    before = _snapshot(root)
    names_before = sorted(os.listdir(root))
    ds = read_dataset(root)
    assert ds.static is not None and ds.modal is not None
    assert _snapshot(root) == before
    assert sorted(os.listdir(root)) == names_before


def test_time_tolerance_accepts_printed_t_and_rejects_one_percent_drift(tmp_path):
    """t printed with 9 significant digits is accepted; a rate 1 % off is not (the
    tolerance is 1 % of a sample interval, relative to 1/sample_rate_hz)."""
    cols = base_columns()
    text = csv_text(cols)
    lines = text.splitlines()
    lines[1:] = [f"{float(cols['t'][i]):.9g}," + ln.split(",", 1)[1]
                 for i, ln in enumerate(lines[1:])]
    read_dataset(write(tmp_path / "ok", run_text="\n".join(lines) + "\n"))
    cols["t"] = np.arange(N) / (FS * 1.01)
    with pytest.raises(DatasetFormatError) as info:
        read_dataset(write(tmp_path / "bad", cols=cols))
    assert info.value.field == "t" and "sample_rate_hz" in str(info.value)

