"""Issue 20 (items 1, 4, 5): every case the issue lists, reproduced: a data set is a closed
folder (symlinks resolved inside it, content never echoed), limits with overrides, clean
one-line errors instead of tracebacks, TOML booleans, run files compared after path
normalisation, physical-sense bounds, escaped and truncated user text."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
import tracemalloc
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

import calib.cli as cli
from calib.cli import main
from sim.dataset import read_dataset
from sim.errors import DatasetFormatError, quote_user_text, show_value
from sim.limits import current_limits, use_limits

REPO = Path(__file__).resolve().parents[2]
SECRET = "SECRET-LINE-1 password=hunter2\nSECRET-LINE-2 token=abc\n"


def run_cli(capsys, argv):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_clean(rc, err, *names):
    assert rc == 1
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and ": error: " in lines[0], err
    for n in names:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture
def secret(tmp_path):
    p = tmp_path / "outside" / "secret.csv"
    p.parent.mkdir()
    p.write_text(SECRET)
    return p


# 1. a data set is a closed folder ---------------------------------------------------------
def test_valid_base_reads(tmp_path, capsys):
    root = write_dataset_dir(tmp_path / "ds")
    rc, out, _ = run_cli(capsys, ["data", "check", root])
    assert rc == 0 and "valid: isolator-dataset/1" in out


@pytest.mark.parametrize("target", ["run.csv", "dataset.toml", "static.csv", "modal.csv"])
def test_symlinked_file_outside_is_refused_without_echo(tmp_path, secret, capsys, target):
    root = write_dataset_dir(tmp_path / "ds")
    (root / target).unlink(missing_ok=True)
    os.symlink(secret, root / target)
    rc, _, err = run_cli(capsys, ["data", "check", root])
    line = assert_clean(rc, err, target, "resolves outside")
    assert "SECRET" not in line and "hunter2" not in line
    assert str(secret) not in line  # where it points is not shown either


def test_symlinked_subfolder_outside_is_refused(tmp_path, secret, capsys):
    doc = dataset_doc()
    doc["runs"][0]["file"] = "sub/secret.csv"
    root = write_dataset_dir(tmp_path / "ds", tomli_w.dumps(doc))
    os.symlink(secret.parent, root / "sub")
    rc, _, err = run_cli(capsys, ["data", "check", root])
    line = assert_clean(rc, err, "sub/secret.csv", "resolves outside")
    assert "SECRET" not in line


def test_link_to_proc_version_does_not_print_the_kernel(tmp_path, capsys):
    root = write_dataset_dir(tmp_path / "ds")
    (root / "run.csv").unlink()
    os.symlink("/proc/version", root / "run.csv")
    rc, _, err = run_cli(capsys, ["data", "check", root])
    line = assert_clean(rc, err, "run.csv")
    assert "Linux" not in line and "gcc" not in line


def test_symlink_inside_the_data_set_is_followed(tmp_path):
    root = tmp_path / "ds"
    (root / "data").mkdir(parents=True)
    write_dataset_dir(root, run_name="data/real.csv")
    os.symlink("data/real.csv", root / "run.csv")
    ds = read_dataset(root)
    np.testing.assert_array_equal(ds.runs[0].data["a1"], run_columns()["a1"])


def test_rig_simulate_never_writes_through_a_linked_run_file(tmp_path, capsys):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.replace('level = 0.05', 'level = 0.05\nfile = "r1.npz"'))
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.npz"
    victim.write_bytes(b"precious")
    os.symlink(victim, out / "r1.npz")
    (out / "dataset.toml").write_text("old")
    rc, _, err = run_cli(capsys, ["rig", "simulate", plan, "--out", out, "--overwrite"])
    assert_clean(rc, err, "r1.npz", "symlink")
    assert victim.read_bytes() == b"precious"


def test_rig_simulate_never_writes_through_a_linked_truth_file(tmp_path, capsys):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    victim = tmp_path / "victim.json"
    victim.write_text("precious")
    os.symlink(victim, tmp_path / "out.truth.json")
    rc, _, err = run_cli(capsys, ["rig", "simulate", plan, "--out", tmp_path / "out"])
    assert_clean(rc, err, "truth.json", "symlink")
    assert victim.read_text() == "precious"
    assert not (tmp_path / "out").exists()  # refused before any work


# 4. limits, each with an override -----------------------------------------------------------
def _npz_member(name: str, header: dict, data: bytes = b"", compress=zipfile.ZIP_STORED):
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    return name, buf.getvalue() + data, compress


def _write_zip(path, members):
    with zipfile.ZipFile(path, "w") as z:
        for name, blob, comp in members:
            z.writestr(zipfile.ZipInfo(name), blob, compress_type=comp)


def _npz_dataset(tmp_path, members):
    doc = dataset_doc()
    doc["runs"][0]["file"] = "run.npz"
    root = write_dataset_dir(tmp_path / "ds", tomli_w.dumps(doc))
    (root / "run.csv").unlink()
    _write_zip(root / "run.npz", members)
    return root


def test_npz_header_declaring_1e12_samples_is_refused_without_allocating(tmp_path):
    hdr = {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
    root = _npz_dataset(tmp_path, [_npz_member("f1.npy", hdr)])
    tracemalloc.start()
    with pytest.raises(DatasetFormatError, match="max_run_samples") as e:
        read_dataset(root)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert "f1" in str(e.value) and "ISOCAL_MAX_RUN_SAMPLES" in str(e.value)
    assert peak < 20e6


def test_deflate_bomb_is_refused_from_its_header(tmp_path):
    n = 1_500_000  # 12 MB of zeros deflate to ~12 kB; the limit is set to 10^6 samples
    hdr = {"descr": "<f8", "fortran_order": False, "shape": (n,)}
    members = [_npz_member(k + ".npy", hdr, bytes(8 * n), zipfile.ZIP_DEFLATED)
               for k in ("f1", "a1", "x")]
    root = _npz_dataset(tmp_path, members)
    assert (root / "run.npz").stat().st_size < 1e6
    tracemalloc.start()
    with use_limits(max_run_samples=10**6), pytest.raises(DatasetFormatError,
                                                          match="at most 1000000 samples"):
        read_dataset(root)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 3e6  # nothing near the 12 MB a member would decompress to
    with use_limits(max_run_bytes=10**6), pytest.raises(DatasetFormatError,
                                                        match="max_run_bytes"):
        read_dataset(root)
    ds = read_dataset(root)  # within the default limits the same file is data
    assert ds.runs[0].n_samples == n and not ds.runs[0].data["a1"].any()


def test_npz_member_larger_than_its_header_is_refused(tmp_path):
    hdr = {"descr": "<f8", "fortran_order": False, "shape": (4,)}
    root = _npz_dataset(tmp_path, [_npz_member("f1.npy", hdr, bytes(8 * 200_000))])
    with pytest.raises(DatasetFormatError, match="no larger than its .npy header"):
        read_dataset(root)


def test_npz_member_without_npy_magic(tmp_path, capsys):
    root = _npz_dataset(tmp_path, [("f1.npy", b"PK not an array at all", 0)])
    rc, _, err = run_cli(capsys, ["data", "check", root])
    assert_clean(rc, err, "run.npz", "f1", "magic")


def test_samples_limit_override_by_flag_and_environment(tmp_path, capsys, monkeypatch):
    root = write_dataset_dir(tmp_path / "ds")
    rc, _, err = run_cli(capsys, ["--max-run-samples", "50", "data", "check", root])
    assert_clean(rc, err, "run.csv", "at most 50 data rows", "--max-run-samples")
    monkeypatch.setenv("ISOCAL_MAX_RUN_SAMPLES", "50")
    assert current_limits().max_run_samples == 50
    rc, _, err = run_cli(capsys, ["data", "check", root])
    assert_clean(rc, err, "ISOCAL_MAX_RUN_SAMPLES")
    rc, _, _ = run_cli(capsys, ["--max-run-samples", "64", "data", "check", root])
    assert rc == 0  # the flag wins over the environment; 64 rows pass a limit of 64


def test_plan_with_1e9_samples_and_huge_oversample_refused(tmp_path, capsys):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.replace("duration_s = 2.0", "duration_s = 1e6"))
    tracemalloc.start()
    rc, _, err = run_cli(capsys, ["rig", "simulate", plan, "--out", tmp_path / "o"])
    assert tracemalloc.get_traced_memory()[1] < 50e6
    tracemalloc.stop()
    assert_clean(rc, err, "runs[1].duration_s", "max_run_samples")
    plan.write_text(PLAN.replace("oversample = 4", "oversample = 100000"))
    rc, _, err = run_cli(capsys, ["rig", "simulate", plan, "--out", tmp_path / "o"])
    assert_clean(rc, err, "simulation.oversample", "--max-oversample")
    sweep = PLAN.split("[[runs]]")[0] + (
        '[[runs]]\ntype = "sweep-up"\nlevel = 0.1\nsample_rate_hz = 1024.0\n'
        "start_hz = 5.0\nstop_hz = 400.0\nrate_hz_per_s = 1e-6\n")
    plan.write_text(sweep)
    rc, _, err = run_cli(capsys, ["rig", "simulate", plan, "--out", tmp_path / "o"])
    assert_clean(rc, err, "rate_hz_per_s", "max_run_samples")
    assert not (tmp_path / "o").exists()


def test_description_escaped_and_truncated_when_printed(tmp_path, capsys):
    doc = dataset_doc()
    doc["description"] = "\x1b[2J\x1b]0;pwned\x07" + "x" * 1_000_000
    root = write_dataset_dir(tmp_path / "ds", tomli_w.dumps(doc))
    rc, out, _ = run_cli(capsys, ["data", "check", root])
    assert rc == 0
    assert "\x1b" not in out and "\x07" not in out
    assert "\\x1b[2J" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("description:"))
    assert len(line) < 2500 and "more characters" in line and "--max-text-chars" in line
    rc, out, _ = run_cli(capsys, ["--max-text-chars", "100", "data", "check", root])
    line = next(ln for ln in out.splitlines() if ln.startswith("description:"))
    assert len(line) < 250


# 5. tracebacks -> errors -------------------------------------------------------------------
def test_400_digit_integers(tmp_path, capsys):
    root = write_dataset_dir(tmp_path / "ds", toml_with(dataset_doc(), ("rig", "m1_kg"),
                                                         BIG_INT))
    rc, _, err = run_cli(capsys, ["data", "check", root])
    assert_clean(rc, err, "dataset.toml", "rig.m1_kg", "64-bit")
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace("args = [5e4, 2e5]", f"args = [5e4, {BIG_INT}]"))
    rc, _, err = run_cli(capsys, ["calibrate", "sdof-isolator-1", "--model", spec,
                                  "--out", tmp_path / "o"])
    assert_clean(rc, err, "spec.toml", "free.k_d.args[2]")
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.replace("seed = 4", f"seed = {BIG_INT}"))
    rc, _, err = run_cli(capsys, ["rig", "simulate", plan, "--out", tmp_path / "o"])
    assert_clean(rc, err, "plan.toml", "seed")


def test_50000_deep_arrays(tmp_path, capsys):
    root = write_dataset_dir(tmp_path / "ds", toml_with(dataset_doc(), ("rig", "m1_kg"),
                                                         DEEP))
    rc, _, err = run_cli(capsys, ["data", "check", root])
    assert_clean(rc, err, "dataset.toml", "nested", "line ")
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC + f"\n[likelihood]\nmodes = {DEEP}\n")
    rc, _, err = run_cli(capsys, ["calibrate", "sdof-isolator-1", "--model", spec,
                                  "--out", tmp_path / "o"])
    assert_clean(rc, err, "spec.toml", "nested")
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.replace("level = 0.05", f"level = {DEEP}"))
    rc, _, err = run_cli(capsys, ["rig", "simulate", plan, "--out", tmp_path / "o"])
    assert_clean(rc, err, "plan.toml", "nested")


@pytest.mark.parametrize("m1", ["5e-324", "1e-9", "1e308", "1e6"])
def test_m1_outside_physical_sense_refused_unless_forced(tmp_path, capsys, m1):
    root = write_dataset_dir(tmp_path / "ds", toml_with(dataset_doc(), ("rig", "m1_kg"), m1))
    rc, _, err = run_cli(capsys, ["modes", root, "--json"])
    assert_clean(rc, err, "rig.m1_kg", "physical sense", "--allow-unphysical")
    rc, out, err = run_cli(capsys, ["--allow-unphysical", "modes", root, "--json",
                                    "--set", "k_d=81e3"])
    if rc == 1:  # forced, but no finite frequency: still a clean error, never a traceback
        assert_clean(rc, err, "finite natural frequencies")
    else:
        f = float(out.split("[")[1].split("]")[0])
        m = float(m1)
        assert f == pytest.approx(np.sqrt(81e3 / m) / (2 * np.pi), rel=1e-9)


def test_m1_inside_bounds_accepted_and_rate_bound(tmp_path, capsys):
    root = write_dataset_dir(tmp_path / "ds", toml_with(dataset_doc(), ("rig", "m1_kg"),
                                                         "2e-9"))
    assert read_dataset(root).rig.m1_kg == 2e-9
    doc = dataset_doc()
    doc["runs"][0]["sample_rate_hz"] = 1e7
    root = write_dataset_dir(tmp_path / "ds2", tomli_w.dumps(doc))
    rc, _, err = run_cli(capsys, ["data", "check", root])
    assert_clean(rc, err, 'runs["run.csv"].sample_rate_hz', "physical sense")
    with use_limits(allow_unphysical=True), pytest.raises(DatasetFormatError, match="t"):
        read_dataset(root)  # forced: now the t column's spacing (1/1024 s) is the error


def test_model_error_enabled_must_be_a_boolean(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace("enabled = true", 'enabled = "false"'))
    rc, _, err = run_cli(capsys, ["calibrate", "sdof-isolator-1", "--model", spec,
                                  "--out", tmp_path / "o"])
    assert_clean(rc, err, "model_error", "enabled", "boolean")


def test_spec_invalid_utf8_and_folder(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_bytes(SPEC.encode() + b"\n# \xff\xfe\n")
    rc, _, err = run_cli(capsys, ["calibrate", "sdof-isolator-1", "--model", spec,
                                  "--out", tmp_path / "o"])
    assert_clean(rc, err, "spec.toml", "UTF-8")
    (tmp_path / "specdir").mkdir()
    rc, _, err = run_cli(capsys, ["calibrate", "sdof-isolator-1", "--model",
                                  tmp_path / "specdir", "--out", tmp_path / "o"])
    assert_clean(rc, err, "specdir", "a directory")


def test_out_under_a_file_or_an_existing_file_before_any_work(tmp_path, capsys, monkeypatch):
    import calib.problem

    def no_work(*a, **k):
        raise AssertionError("work started before --out was checked")

    monkeypatch.setattr(calib.problem, "load_dataset", no_work)
    f = tmp_path / "file"
    f.write_text("x")
    for out in (f / "sub", f):
        rc, _, err = run_cli(capsys, ["calibrate", "sdof-isolator-1", "--model", "linear",
                                      "--out", out])
        assert_clean(rc, err, "--out", str(f))
        rc, _, err = run_cli(capsys, ["diagnose", "sdof-isolator-1", "--model", "linear",
                                      "--out", out])
        assert_clean(rc, err, "--out")


def _effects_raising(monkeypatch, exc):
    def failing(args):
        raise exc

    real = cli.build_parser

    def patched():
        p = real()
        p._subparsers._group_actions[0].choices["effects"].set_defaults(func=failing)
        return p

    monkeypatch.setattr(cli, "build_parser", patched)


def test_keyboard_interrupt_in_process(monkeypatch, capsys):
    _effects_raising(monkeypatch, KeyboardInterrupt())
    rc, _, err = run_cli(capsys, ["effects"])
    assert rc == 130 and err.strip() == "isocal effects: interrupted"


def test_os_error_is_one_line(monkeypatch, capsys):
    _effects_raising(monkeypatch, OSError(28, "No space left on device", "/out/x.nc"))
    rc, _, err = run_cli(capsys, ["effects"])
    assert rc == 1
    assert err.strip() == "isocal effects: error: No space left on device (/out/x.nc)"


def test_sigint_on_the_command_line_exits_130_with_one_line(tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.replace("duration_s = 2.0", "duration_s = 600.0")
                    .replace("oversample = 4", "oversample = 64"))
    code = ("import sys; import calib.cli as c; print('ready', flush=True); "
            "sys.exit(c.main(sys.argv[1:]))")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.Popen([sys.executable, "-c", code, "rig", "simulate", str(plan), "--out",
                          str(tmp_path / "o")], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(3.0)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
        p.wait()
    assert p.returncode == 130, err
    assert "Traceback" not in err
    # "isocal rig: ..." once the command line is parsed (before: "isocal: interrupted")
    assert err.strip() in ("isocal rig: interrupted", "isocal: interrupted"), err


def test_run_files_compared_after_normalisation(tmp_path, capsys):
    doc = dataset_doc()
    doc["runs"].append(dict(doc["runs"][0], file="./run.csv"))
    root = write_dataset_dir(tmp_path / "ds", tomli_w.dumps(doc))
    rc, _, err = run_cli(capsys, ["data", "check", root])
    assert_clean(rc, err, './run.csv', "one run only")
    doc["runs"][1]["file"] = "alias.csv"  # a link inside to the same file
    root = write_dataset_dir(tmp_path / "ds2", tomli_w.dumps(doc))
    os.symlink("run.csv", root / "alias.csv")
    rc, _, err = run_cli(capsys, ["data", "check", root])
    assert_clean(rc, err, "alias.csv", 'runs["run.csv"]')


@pytest.mark.parametrize("what", ["run.csv", "static.csv", "modal.csv", "dataset.toml"])
def test_directory_where_a_file_should_be(tmp_path, capsys, what):
    root = write_dataset_dir(tmp_path / "ds")
    p = root / what
    p.unlink(missing_ok=True)
    p.mkdir()
    rc, _, err = run_cli(capsys, ["data", "check", root])
    line = assert_clean(rc, err, what)
    assert "a directory" in line and "no such file" not in line


def test_error_values_are_bounded_and_escaped():
    e = DatasetFormatError("f.csv", "col\x1b[31m", "a number", "y" * 10_000)
    msg = str(e)
    assert "\x1b" not in msg and "\\x1b[31m" in msg
    assert len(msg) < 300 and "9920 more characters" in msg
    assert quote_user_text("a\nb" * 100, 10) == "a\\nba\\nba\\nba... (290 more characters)"
    nested: list = []
    cur = nested
    for _ in range(50_000):
        cur.append([])
        cur = cur[0]
    assert len(show_value(nested)) < 100 and len(show_value(10**400)) < 100


def test_csv_secret_header_not_dumped_in_bulk(tmp_path, capsys):
    """A non-symlinked but wrong file: the error quotes at most 80 characters of a cell."""
    root = write_dataset_dir(tmp_path / "ds", run_text="t,f1,a1\n0," + "Z" * 100_000 + ",1\n")
    rc, _, err = run_cli(capsys, ["data", "check", root])
    line = assert_clean(rc, err, "run.csv", "f1")
    assert len(line) < 500


def test_csv_base_text_is_valid():
    assert csv_text().count("\n") == 65


def test_as_param_refuses_an_integer_beyond_float_range():
    from sim._validate import as_param
    from sim.errors import ParameterError

    with pytest.raises(ParameterError, match="k_d.*a finite number") as e:
        as_param("k_d", 10**400, unit="N/m")
    assert len(str(e.value)) < 200
    assert as_param("k_d", 2**62) == float(2**62)


def test_names_printed_escaped(tmp_path, capsys):
    doc = dataset_doc()
    doc["name"] = "set\x1b[31m-red"
    root = write_dataset_dir(tmp_path / "ds", tomli_w.dumps(doc))
    for argv in (["data", "check", root], ["modes", root, "--set", "k_d=81e3"]):
        rc, out, _ = run_cli(capsys, argv)
        assert rc == 0 and "\x1b" not in out and "set\\x1b[31m-red" in out


def test_limit_settings_are_validated(monkeypatch, capsys, tmp_path):
    from sim.errors import ParameterError

    monkeypatch.setenv("ISOCAL_MAX_RUN_SAMPLES", "lots")
    root = write_dataset_dir(tmp_path / "ds")
    rc, _, err = run_cli(capsys, ["data", "check", root])
    assert_clean(rc, err, "ISOCAL_MAX_RUN_SAMPLES", "a positive integer")
    monkeypatch.setenv("ISOCAL_MAX_RUN_SAMPLES", "2e3")
    monkeypatch.setenv("ISOCAL_ALLOW_UNPHYSICAL", "yes")
    lim = current_limits()
    assert lim.max_run_samples == 2000 and lim.allow_unphysical
    with use_limits(max_run_samples=7) as inner:
        assert inner.max_run_samples == 7 and current_limits().max_run_samples == 7
    assert current_limits().max_run_samples == 2000
    with pytest.raises(ParameterError, match="--max-oversample"), use_limits(max_oversample=0):
        pass
    with pytest.raises(SystemExit):
        main(["--max-run-samples", "-5", "data", "check", str(root)])
    assert "expected a positive integer" in capsys.readouterr().err
