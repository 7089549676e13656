"""Generated malformed inputs (issue 20 item 6): dataset.toml, run files (CSV and NPZ),
paths, model specs and rig plans, each broken in one place from a valid base.

Every case goes through the command line in-process (``calib.cli.main``) and must exit 1
with one ``isocal CMD: error:`` line that names the file and the field (or the limit),
shows no traceback and stays short (no file content in bulk). Cases are enumerated from
value classes per field kind plus seeded random byte garbage, so the list is the same on
every run. Bounded memory: a few heavy cases run in a subprocess under RLIMIT_AS.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from _inputs import (
    BIG_INT,
    DEEP,
    PLAN,
    SPEC,
    csv_text,
    dataset_doc,
    run_columns,
    toml_with,
    write_dataset_dir,
)

from calib.cli import main

REPO = Path(__file__).resolve().parents[2]

# value classes, as raw TOML literals -----------------------------------------------------
NUM_BAD = {"string": '"1.3"', "bool": "true", "negative": "-1.0", "zero": "0.0",
           "bigint": BIG_INT, "nan": "nan", "inf": "inf", "array": "[]", "table": "{a = 1}",
           "deep": DEEP, "huge": "1e308", "tiny": "5e-324"}
CHOICE_BAD = {"unknown": '"bogus\\u001b[31m"', "number": "1", "bool": "false",
              "array": '["m1"]', "bigint": BIG_INT, "deep": DEEP, "long": '"' + "q" * 5000 + '"'}
TEXT_BAD = {"number": "7", "bool": "true", "array": "[]", "table": "{}", "bigint": BIG_INT,
            "deep": DEEP}


def _case(cases, cid, build, *names):
    cases.append(pytest.param(build, names, id=cid))


def _ds_toml(text, run_text=None):
    def build(tmp):
        return ["data", "check", write_dataset_dir(tmp / "ds", text, run_text)]
    return build


def dataset_cases():
    doc, cases = dataset_doc(), []
    num_paths = {("rig", "m1_kg"): "rig.m1_kg",
                 ("runs", 0, "sample_rate_hz"): "sample_rate_hz",
                 ("sensors", 1, "noise_rms"): "noise_rms"}
    for path, field in num_paths.items():
        for k, lit in NUM_BAD.items():
            if field == "noise_rms" and k in ("zero", "huge", "tiny"):
                continue  # a zero or any finite non-negative noise r.m.s. is valid
            if field == "sample_rate_hz" and k == "tiny":
                lit = "1.5"  # 5e-324 Hz: caught by the band check anyway; use a low rate
            name = "line " if k == "deep" else field
            _case(cases, f"toml-{field}-{k}", _ds_toml(toml_with(doc, path, lit)), name)
    band = {"short": "[0.0]", "reversed": "[400.0, 0.0]", "above-nyquist": "[0.0, 9999.0]",
            "text": '[0.0, "x"]', "bigint": f"[0.0, {BIG_INT}]", "nan": "[nan, 1.0]",
            "deep": DEEP, "string": '"0-400"'}
    for k, lit in band.items():
        name = "line " if k == "deep" else "band_hz"
        _case(cases, f"toml-band-{k}", _ds_toml(toml_with(doc, ("runs", 0, "band_hz"), lit)),
              name)
    choices = {("rig", "kind"): "rig.kind", ("sensors", 0, "quantity"): "quantity",
               ("sensors", 0, "at"): ".at", ("sensors", 1, "direction"): "direction",
               ("runs", 0, "excitation"): "excitation"}
    for path, field in choices.items():
        for k, lit in CHOICE_BAD.items():
            name = "line " if k == "deep" else field
            _case(cases, f"toml-{field.strip('.')}-{k}", _ds_toml(toml_with(doc, path, lit)),
                  name)
    texts = {("name",): "name", ("description",): "description",
             ("sensors", 0, "name"): "name", ("runs", 0, "file"): "file"}
    for path, field in texts.items():
        for k, lit in TEXT_BAD.items():
            name = "line " if k == "deep" else field
            _case(cases, f"toml-{'.'.join(map(str, path))}-{k}",
                  _ds_toml(toml_with(doc, path, lit)), name)
    required = [("format",), ("name",), ("rig",), ("sensors",), ("runs",), ("rig", "kind"),
                ("sensors", 0, "quantity"), ("sensors", 0, "at"), ("runs", 0, "file"),
                ("runs", 0, "excitation"), ("runs", 0, "sample_rate_hz")]
    for path in required:
        text = tomli_w.dumps(_without(doc, path))
        _case(cases, f"toml-missing-{'.'.join(map(str, path))}", _ds_toml(text), path[-1])
    good = tomli_w.dumps(doc)
    whole = {"invalid-utf8": good.encode() + b'\nx = "\xff\xfe"\n', "empty": "",
             "truncated": good[: len(good) // 2 - 7], "duplicate-key": 'name = "b"\n' + good,
             "format": good.replace("isolator-dataset/1", "isolator-dataset/2"),
             "nul": good.encode() + b"\x00\x00"}
    rng = np.random.default_rng(20)
    for i in range(4):
        whole[f"garbage-{i}"] = rng.integers(0, 256, 2000, dtype=np.uint8).tobytes()
    for k, text in whole.items():
        _case(cases, f"toml-file-{k}", _ds_toml(text), "dataset.toml")
    return cases


def _without(doc, path):
    import copy
    out = copy.deepcopy(doc)
    d = out
    for k in path[:-1]:
        d = d[k]
    del d[path[-1]]
    return out


def csv_cases():
    cols = run_columns()
    good = csv_text()
    lines = good.splitlines()
    bad = {
        "empty": ("", "run.csv"),
        "header-only": ("t,f1,a1\n", "f1"),
        "trailing-comma": (good.replace("t,f1,a1", "t,f1,a1,", 1), "column 4"),
        "text-cell": ("\n".join(lines[:5] + [lines[5].replace(",", ",abc,", 1)[:-0 or None]]
                                + lines[6:]), "line"),
        "word": (good.replace(lines[3].split(",")[1], "hello", 1), "f1"),
        "nan": (good.replace(lines[3].split(",")[2], "nan", 1), "a1"),
        "inf": (good.replace(lines[3].split(",")[2], "-inf", 1), "a1"),
        "empty-cell": (good.replace(lines[4].split(",")[1], "", 1), "f1"),
        "underscore": (good.replace(lines[4].split(",")[1], "1_000", 1), "f1"),
        "missing-column": (csv_text({k: cols[k] for k in ("t", "f1")}), "a1"),
        "duplicate-column": (good.replace("t,f1,a1", "t,f1,f1", 1), "f1"),
        "t-not-first": (csv_text({"f1": cols["f1"], "t": cols["t"], "a1": cols["a1"]}), "t"),
        "t-wrong-rate": (csv_text(dict(cols, t=cols["t"] * 2)), "t"),
        "t-jitter": (csv_text(dict(cols, t=cols["t"] + np.r_[0, 0, 3e-4, np.zeros(61)])), "t"),
        "short-row": (good + "0.1,0.2\n", "line 66"),
        "long-cell": ("t,f1,a1\n0," + "7" * 3000 + "x,1\n", "f1"),
        "invalid-utf8": (good.encode() + b"\xff\xfe\n", "UTF-8"),
        "escape-header": (good.replace("t,f1,a1", "t,f1,a\x1b[2J", 1), "\\x1b[2J"),
        "nul-bytes": (good.encode() + b"\x00\x00\x00\n", "run.csv"),
        "one-sample": ("t,f1,a1\n0.0,0.1,0.2\n", "run.csv"),
    }
    bad["one-sample"] = ("f1,a1\n", "f1")
    rng = np.random.default_rng(21)
    for i in range(3):
        bad[f"garbage-{i}"] = (rng.integers(0, 256, 3000, dtype=np.uint8).tobytes(), "run.csv")
    cases = []
    for k, (text, name) in bad.items():
        _case(cases, f"csv-{k}", _ds_toml(None, text), "run.csv", name)
    return cases


def _npz_bytes(members: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, blob in members.items():
            z.writestr(name, blob)
    return buf.getvalue()


def _npy(arr=None, header=None, data=b""):
    buf = io.BytesIO()
    if header is not None:
        np.lib.format.write_array_header_1_0(buf, header)
        buf.write(data)
    else:
        np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=True)
    return buf.getvalue()


def _npz_build(blob):
    def build(tmp):
        doc = dataset_doc()
        doc["runs"][0]["file"] = "run.npz"
        root = write_dataset_dir(tmp / "ds", tomli_w.dumps(doc))
        (root / "run.csv").unlink()
        (root / "run.npz").write_bytes(blob)
        return ["data", "check", root]
    return build


def npz_cases():
    c = run_columns()
    ok = {k + ".npy": _npy(v) for k, v in c.items()}
    f8 = {"descr": "<f8", "fortran_order": False}
    bad = {
        "not-zip": (b"PK\x03\x04 not really", "run.npz"),
        "truncated": (_npz_bytes(ok)[:300], "run.npz"),
        "no-magic": (_npz_bytes(dict(ok, **{"a1.npy": b"plain bytes"})), "a1"),
        "not-npy-member": (_npz_bytes(dict(ok, **{"notes.txt": b"hello"})), "notes.txt"),
        "object": (_npz_bytes(dict(ok, **{"a1.npy": _npy(np.array([1, "x"], dtype=object))})),
                   "a1"),
        "2d": (_npz_bytes(dict(ok, **{"a1.npy": _npy(np.zeros((8, 8)))})), "a1"),
        "complex": (_npz_bytes(dict(ok, **{"a1.npy": _npy(np.zeros(64, complex))})), "a1"),
        "strings": (_npz_bytes(dict(ok, **{"a1.npy": _npy(np.array(["a"] * 64))})), "a1"),
        "header-1e12": (_npz_bytes(dict(ok, **{"a1.npy": _npy(header=dict(f8, shape=(10**12,)))})),
                        "max_run_samples"),
        "short-data": (_npz_bytes(dict(ok, **{"a1.npy": _npy(header=dict(f8, shape=(64,)),
                                                              data=bytes(80))})), "run.npz"),
        "size-lie": (_npz_bytes(dict(ok, **{"a1.npy": _npy(header=dict(f8, shape=(2,)),
                                                            data=bytes(800_000))})), "a1"),
        "bad-header": (_npz_bytes(dict(ok, **{"a1.npy": b"\x93NUMPY\x01\x00\x10\x00{'x': 1}  "
                                                        b"      \n"})), "a1"),
        "missing-sensor": (_npz_bytes({k: v for k, v in ok.items() if k != "a1.npy"}), "a1"),
        "length-mismatch": (_npz_bytes(dict(ok, **{"a1.npy": _npy(np.zeros(63))})), "a1"),
        "nan": (_npz_bytes(dict(ok, **{"a1.npy": _npy(np.r_[np.nan, np.zeros(63)])})), "a1"),
    }
    cases = []
    for k, (blob, name) in bad.items():
        _case(cases, f"npz-{k}", _npz_build(blob), "run.npz", name)
    return cases


def _path_case(mutate):
    def build(tmp):
        root = write_dataset_dir(tmp / "ds")
        return ["data", "check", mutate(tmp, root)]
    return build


def _run_file(name):
    def mutate(tmp, root):
        doc = dataset_doc()
        doc["runs"][0]["file"] = name
        (root / "dataset.toml").write_text(tomli_w.dumps(doc))
        return root
    return mutate


def _link(rel, target):
    def mutate(tmp, root):
        outside = tmp / "outside"
        outside.mkdir(exist_ok=True)
        t = outside / "secret.csv"
        t.write_text("SECRET,LINE\n1,2\n")
        p = root / rel
        if p.exists() or p.is_symlink():
            p.unlink()
        os.symlink(t if target == "file" else "/proc/self/environ", p)
        return root
    return mutate


def path_cases():
    def fifo(tmp, root):
        (root / "run.csv").unlink()
        os.mkfifo(root / "run.csv")
        return root

    def rundir(tmp, root):
        (root / "run.csv").unlink()
        (root / "run.csv").mkdir()
        return root

    muts = {
        "dotdot": (_run_file("../run.csv"), "runs"),
        "absolute": (_run_file("/etc/passwd.csv"), "runs"),
        "missing": (_run_file("nope.csv"), "no such file"),
        "suffix": (_run_file("run.txt"), "run.txt"),
        "empty-name": (_run_file(""), "file"),
        "escape-name": (_run_file("r\x1b[2J.csv"), "\\x1b[2J"),
        "link-run": (_link("run.csv", "file"), "resolves outside"),
        "link-toml": (_link("dataset.toml", "file"), "resolves outside"),
        "link-static": (_link("static.csv", "file"), "resolves outside"),
        "link-modal": (_link("modal.csv", "proc"), "resolves outside"),
        "fifo": (fifo, "special file"),
        "run-dir": (rundir, "a directory"),
        "no-dataset": (lambda tmp, root: tmp / "nowhere", "no such directory"),
        "dataset-is-file": (lambda tmp, root: root / "run.csv", "not a directory"),
        "toml-missing": (lambda tmp, root: (root / "dataset.toml").unlink() or root,
                         "dataset.toml"),
    }
    cases = []
    for k, (m, name) in muts.items():
        _case(cases, f"path-{k}", _path_case(m), name)
    return cases


def _spec_build(text):
    def build(tmp):
        p = tmp / "spec.toml"
        if isinstance(text, bytes):
            p.write_bytes(text)
        else:
            p.write_text(text)
        return ["calibrate", "sdof-isolator-1", "--model", p, "--out", tmp / "out"]
    return build


def spec_cases():
    s = SPEC
    bad = {
        "unknown-table": (s + "\n[extra]\nx = 1\n", "extra"),
        "effects-string": (s.replace('effects = ["linear_spring", "viscous_damper"]',
                                     'effects = "linear_spring"'), "effects"),
        "effects-unknown": (s.replace('"viscous_damper"', '"flux_capacitor"'), "effects"),
        "effects-name-list": (s.replace('"viscous_damper"', '{name = ["viscous_damper"]}'),
                              "effects[1]"),
        "effects-bad-option": (s.replace('"viscous_damper"', '{name = "viscous_damper", '
                                         'zz = 1}'), "effects"),
        "prior-unknown": (s.replace('"log-uniform"', '"lognormalish"'), "prior"),
        "prior-args-text": (s.replace("args = [5e4, 2e5]", 'args = ["a", 2e5]'), "args"),
        "prior-args-bigint": (s.replace("args = [5e4, 2e5]", f"args = [5e4, {BIG_INT}]"),
                              "args"),
        "prior-args-deep": (s.replace("args = [5e4, 2e5]", f"args = {DEEP}"), "nested"),
        "bounds-text": (s.replace("args = [5e4, 2e5]", 'args = [5e4, 2e5]\nbounds = ["a", 1]'),
                        "bounds"),
        "bounds-short": (s.replace("args = [5e4, 2e5]", "args = [5e4, 2e5]\nbounds = [1]"),
                         "bounds"),
        "bounds-bigint": (s.replace("args = [5e4, 2e5]",
                                    f"args = [5e4, 2e5]\nbounds = [1, {BIG_INT}]"), "bounds"),
        "enabled-string": (s.replace("enabled = true", 'enabled = "false"'), "enabled"),
        "enabled-int": (s.replace("enabled = true", "enabled = 0"), "enabled"),
        "model-error-not-table": (s.replace("[model_error]\nenabled = true", "model_error = 1"),
                                  "model_error"),
        "fixed-text": (s.replace("[free.c]", '[fixed]\nc = "44"'), "fixed.c"),
        "fixed-bigint": (s.replace("[free.c]", f"[fixed]\nc = {BIG_INT}"), "fixed.c"),
        "free-unknown": (s + "\n[free.zorg]\n", "zorg"),
        "missing-param": (s.replace("[free.c]", ""), "c"),
        "likelihood-not-table": ("likelihood = 3\n" + s, "likelihood"),
        "model-error-unknown": (s + "likelihood = 3\n", "model_error.likelihood"),
        "likelihood-key": (s + "\n[likelihood]\nfoo = 1\n", "likelihood.foo"),
        "likelihood-type": (s + '\n[likelihood]\nn_elements = "4"\n', "n_elements"),
        "gamma-ref": (s.replace('[model]', '[model]\ngamma_ref_m = -1'), "gamma_ref_m"),
        "invalid-utf8": (s.encode() + b"\n# \xff\n", "UTF-8"),
        "not-toml": ("[model\nname = ", "spec.toml"),
        "garbage": (np.random.default_rng(22).integers(0, 256, 1500, dtype=np.uint8).tobytes(),
                    "spec.toml"),
    }
    cases = []
    for k, (text, name) in bad.items():
        _case(cases, f"spec-{k}", _spec_build(text), name)

    def folder(tmp):
        (tmp / "specdir").mkdir()
        return ["calibrate", "sdof-isolator-1", "--model", tmp / "specdir", "--out", tmp / "o"]

    def missing(tmp):
        return ["calibrate", "sdof-isolator-1", "--model", tmp / "nope.toml", "--out",
                tmp / "o"]

    _case(cases, "spec-folder", folder, "specdir", "directory")
    _case(cases, "spec-missing", missing, "nope.toml")
    return cases


def _plan_build(text):
    def build(tmp):
        p = tmp / "plan.toml"
        p.write_text(text)
        return ["rig", "simulate", p, "--out", tmp / "out"]
    return build


def plan_cases():
    p = PLAN
    subs = {
        "seed-bigint": ("seed = 4", f"seed = {BIG_INT}", "seed"),
        "seed-negative": ("seed = 4", "seed = -1", "seed"),
        "seed-float": ("seed = 4", "seed = 4.5", "seed"),
        "m1-bigint": ("m1_kg = 1.33", f"m1_kg = {BIG_INT}", "m1_kg"),
        "m1-huge": ("m1_kg = 1.33", "m1_kg = 1e308", "m1_kg"),
        "m1-tiny": ("m1_kg = 1.33", "m1_kg = 5e-324", "m1_kg"),
        "kd-text": ("k_d = 81e3", 'k_d = "81e3"', "k_d"),
        "kd-bigint": ("k_d = 81e3", f"k_d = {BIG_INT}", "k_d"),
        "kd-deep": ("k_d = 81e3", f"k_d = {DEEP}", "nested"),
        "effect-unknown": ('"viscous_damper"]', '"warp_drive"]', "effects"),
        "effect-list": ('"viscous_damper"]', '[["viscous_damper"]]]', "effects[2]"),
        "param-missing": ("c = 44.6", "", "isolator.params.c"),
        "param-extra": ("c = 44.6", "c = 44.6\nzeta = 1.0", "zeta"),
        "oversample-huge": ("oversample = 4", "oversample = 100000", "oversample"),
        "oversample-zero": ("oversample = 4", "oversample = 0", "oversample"),
        "oversample-bigint": ("oversample = 4", f"oversample = {BIG_INT}", "oversample"),
        "substeps-huge": ("oversample = 4", "substeps = 1000000", "substeps"),
        "sim-unknown": ("oversample = 4", "warp = 9", "simulation.warp"),
        "duration-1e9-samples": ("duration_s = 2.0", "duration_s = 1e6", "duration_s"),
        "duration-bigint": ("duration_s = 2.0", f"duration_s = {BIG_INT}", "duration_s"),
        "duration-nan": ("duration_s = 2.0", "duration_s = nan", "duration_s"),
        "preroll-huge": ("duration_s = 2.0", "duration_s = 2.0\npreroll_s = 1e12", "preroll_s"),
        "rate-1e7": ("sample_rate_hz = 1024.0", "sample_rate_hz = 1e7", "sample_rate_hz"),
        "rate-text": ("sample_rate_hz = 1024.0", 'sample_rate_hz = "fast"', "sample_rate_hz"),
        "level-deep": ("level = 0.05", f"level = {DEEP}", "nested"),
        "level-negative": ("level = 0.05", "level = -0.05", "level"),
        "type-unknown": ('type = "random"', 'type = "chaos"', "type"),
        "band-above": ("band_hz = [0.0, 400.0]", "band_hz = [0.0, 4000.0]", "sample_rate_hz"),
        "sensor-noise-missing": ("noise_rms = 1e-4", "", "noise_rms"),
        "sensor-at": ('at = "m1"\nnoise_rms = 1e-4', 'at = "beam"\nnoise_rms = 1e-4', "at"),
        "file-dotdot": ("level = 0.05", 'level = 0.05\nfile = "../x.npz"', "runs[1].file"),
        "file-absolute": ("level = 0.05", 'level = 0.05\nfile = "/tmp/x.npz"', "runs[1].file"),
        "file-suffix": ("level = 0.05", 'level = 0.05\nfile = "x.txt"', "runs[1].file"),
        "unknown-top": ('name = "fuzz-plan"', 'name = "fuzz-plan"\nflavour = "x"', "flavour"),
    }
    cases = []
    for k, (a, b, name) in subs.items():
        assert a in p, a
        _case(cases, f"plan-{k}", _plan_build(p.replace(a, b, 1)), "plan.toml", name)
    two = p.replace("level = 0.05", 'level = 0.05\nfile = "r1.npz"') + p.split(
        "[[runs]]")[1].replace("level = 0.05", 'level = 0.1\nfile = "./r1.npz"').join(
        ["\n[[runs]]", ""])
    _case(cases, "plan-file-twice", _plan_build(two), "plan.toml", "runs[2].file", "once")
    _case(cases, "plan-invalid-utf8", _plan_build(p + "# \udcff\n") if False else
          _plan_bytes(p.encode() + b"# \xff\n"), "plan.toml", "UTF-8")
    _case(cases, "plan-folder", lambda tmp: (tmp / "pd").mkdir() or
          ["rig", "simulate", tmp / "pd", "--out", tmp / "o"], "pd", "directory")
    return cases


def _plan_bytes(blob):
    def build(tmp):
        p = tmp / "plan.toml"
        p.write_bytes(blob)
        return ["rig", "simulate", p, "--out", tmp / "out"]
    return build


@pytest.fixture(autouse=True)
def no_real_work(monkeypatch):
    """A case that passed validation by mistake fails at once instead of calibrating or
    simulating for minutes."""
    import calib.problem
    import sim.virtual_rig.runner

    def passed(*a, **k):
        raise AssertionError("the malformed input passed validation")

    monkeypatch.setattr(calib.problem, "calibrate", passed)
    monkeypatch.setattr(sim.virtual_rig.runner, "build_model", passed)


CASES = dataset_cases() + csv_cases() + npz_cases() + path_cases() + spec_cases() + plan_cases()


def test_at_least_150_distinct_cases():
    ids = [c.id for c in CASES]
    assert len(ids) >= 150 and len(set(ids)) == len(ids)


@pytest.mark.parametrize(("build", "names"), CASES)
def test_malformed_input_exits_1_with_one_clean_line(tmp_path, capsys, build, names):
    argv = [str(a) for a in build(tmp_path)]
    rc = main(argv)
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert rc == 1, (argv, cap.err)
    assert "Traceback" not in cap.err
    assert len(err) == 1 and err[0].startswith(f"isocal {argv[0]}: error: "), cap.err
    for n in names:
        assert n in err[0], (n, err[0])
    assert len(err[0]) < 1500  # no file content in bulk
    assert "SECRET" not in err[0] and "\x1b" not in err[0]
    assert not (tmp_path / "out").exists()  # nothing written


def test_valid_bases_succeed(tmp_path, capsys):
    """The bases the cases break are valid: each failure above is the one change."""
    assert main(["data", "check", str(write_dataset_dir(tmp_path / "ds"))]) == 0
    doc = dataset_doc()
    doc["runs"][0]["file"] = "run.npz"
    root = write_dataset_dir(tmp_path / "dz", tomli_w.dumps(doc))
    np.savez(root / "run.npz", **run_columns())
    assert main(["data", "check", str(root)]) == 0
    from calib.models import load_model_spec
    from sim.virtual_rig import load_plan
    (tmp_path / "spec.toml").write_text(SPEC)
    assert load_model_spec(tmp_path / "spec.toml").free_names[:2] == ("k_d", "c")
    (tmp_path / "plan.toml").write_text(PLAN)
    assert load_plan(tmp_path / "plan.toml").runs[0].duration_s == 2.0
    capsys.readouterr()


HEAVY = r"""
import json, resource, sys
import calib.cli as cli
vm = [int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith("VmSize")][0]
resource.setrlimit(resource.RLIMIT_AS, (vm + 400 * 2**20, resource.RLIM_INFINITY))
for i, argv in enumerate(json.loads(sys.argv[1])):
    print(f"@@case {i}", file=sys.stderr, flush=True)
    print(f"@@rc {cli.main(argv)}", file=sys.stderr, flush=True)
"""

HEAVY_CASES = ["npz-header-1e12", "npz-size-lie", "plan-duration-1e9-samples",
               "plan-oversample-huge", "plan-preroll-huge"]


def _limited(argvs) -> list[tuple[int, str]]:
    """(exit code, stderr) of each command line, run in one subprocess under RLIMIT_AS."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    r = subprocess.run([sys.executable, "-c", HEAVY, json.dumps(argvs)], capture_output=True,
                       text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    out = []
    for block in r.stderr.split("@@case ")[1:]:
        body, rc = block.rsplit("@@rc ", 1)
        out.append((int(rc), body.split("\n", 1)[1]))
    assert len(out) == len(argvs), r.stderr
    return out


def test_heavy_cases_stay_within_400_mb(tmp_path):
    """Under RLIMIT_AS = (address space after imports) + 400 MB the heavy inputs still end
    in their own error (a MemoryError would say "out of memory" instead)."""
    cases = [next(c.values for c in CASES if c.id == cid) for cid in HEAVY_CASES]
    dirs = [tmp_path / str(i) for i in range(len(cases))]
    for d in dirs:
        d.mkdir()
    argvs = [[str(a) for a in build(d)] for d, (build, _) in zip(dirs, cases, strict=True)]
    for (rc, err), (_, names), cid in zip(_limited(argvs), cases, HEAVY_CASES, strict=True):
        assert rc == 1, (cid, err)
        assert "Traceback" not in err and "out of memory" not in err, (cid, err)
        for n in names:
            assert n in err, (cid, n, err)


def test_csv_rows_beyond_the_limit_stop_reading_early(tmp_path):
    """A 10^6-row CSV against a limit of 1000 rows under RLIMIT_AS: refused at row 1001."""
    rows = "\n".join(f"{i / 1024!r},0.1,0.2" for i in range(10**6))
    root = write_dataset_dir(tmp_path / "ds", None, "t,f1,a1\n" + rows + "\n")
    [(rc, err)] = _limited([["--max-run-samples", "1000", "data", "check", str(root)]])
    assert rc == 1 and "at most 1000 data rows" in err
    assert "line 1002" in err  # header on line 1: row 1001 is line 1002
