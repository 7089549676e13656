"""``isocal data check | show | import``: exit codes, summary values against numpy on the
written files, PNG output, importer round trips through the command line."""

from __future__ import annotations

import re

import numpy as np
import pytest
import pyuff
import scipy.io

from calib.cli import main
from sim.dataset import (
    Beam,
    Dataset,
    Isolator,
    Mass,
    ModalTable,
    Rig,
    Run,
    Sensor,
    StaticTest,
    read_dataset,
    write_dataset,
)

FS = 2048.0


@pytest.fixture
def mdof_dir(tmp_path):
    rng = np.random.default_rng(42)
    n = 4096
    sensors = (Sensor("f1", "force", "m1"), Sensor("a1", "acceleration", "m1"),
               Sensor("a2", "acceleration", "beam", location_m=0.335, direction="-x"))
    runs = (
        Run("random_013mN.csv", "random", FS, {"f1": 0.0134 * rng.standard_normal(n),
                                               "a1": 0.8 * rng.standard_normal(n),
                                               "a2": 0.05 * rng.standard_normal(n) + 0.01},
            band_hz=(0.0, 1024.0)),
        Run("sine40.npz", "sine", FS, {"f1": 0.1 * np.sin(2 * np.pi * 40 * np.arange(n) / FS),
                                       "a1": rng.standard_normal(n),
                                       "a2": rng.standard_normal(n)},
            frequency_hz=40.0, level_rms_n_declared=0.0707),
    )
    rig = Rig("mdof", m1_kg=1.331,
              beam=Beam(0.670, 0.100, 0.00956, 70e9, 2700.0, "clamped-clamped"),
              m2=Mass(6.7, 0.335, radius_m=0.05, height_m=0.109),
              isolator=Isolator(name="Isolator 1", location_m=0.335))
    static = StaticTest(np.array([0.0, -1e-3, -2e-3, -1e-3, 0.0, 1e-3, 2e-3, 1e-3, 0.0]),
                        np.array([0.0, -52.0, -103.0, -49.0, 2.0, 50.0, 98.0, 53.0, 1.5]))
    modal = ModalTable([0.0134, 0.1611, 0.0134, 0.1611, np.nan], [1, 1, 2, 2, 3],
                       [26.0, 25.7, 45.3, 44.4, 63.0], [0.023, 0.025, 0.055, 0.059, np.nan])
    ds = Dataset("mdof-isolator-1", rig, sensors, runs, static=static, modal=modal)
    return write_dataset(ds, tmp_path / "ds")


def _rms_lines(out: str) -> dict[tuple[str, str], float]:
    """{(run file, sensor): r.m.s.} parsed from the check summary."""
    res, run = {}, None
    for line in out.splitlines():
        m = re.match(r"^  (\S+\.(?:csv|npz)): ", line)
        if m:
            run = m.group(1)
        m = re.match(r"^\s+rms (\S+) = (\S+)", line)
        if m:
            res[(run, m.group(1))] = float(m.group(2))
    return res


def test_check_valid_prints_summary_with_numpy_rms(mdof_dir, capsys):
    assert main(["data", "check", str(mdof_dir)]) == 0
    out = capsys.readouterr().out
    rms = _rms_lines(out)
    raw = np.loadtxt(mdof_dir / "random_013mN.csv", delimiter=",", skiprows=1)
    for j, name in enumerate(["f1", "a1", "a2"]):
        assert rms[("random_013mN.csv", name)] == pytest.approx(
            np.sqrt(np.mean(raw[:, j] ** 2)), rel=1e-9)
    with np.load(mdof_dir / "sine40.npz") as z:
        assert rms[("sine40.npz", "f1")] == pytest.approx(np.sqrt(np.mean(z["f1"] ** 2)),
                                                          rel=1e-9)
        # a sine of amplitude 0.1 N over whole periods has r.m.s. 0.1/sqrt(2)
        assert rms[("sine40.npz", "f1")] == pytest.approx(0.1 / np.sqrt(2), rel=1e-3)
    assert "4096 samples at 2048 Hz = 2 s" in out
    assert "level 0.0707 N r.m.s. (declared)" in out
    # the declared level is compared with the measured force: 0.1/sqrt(2) vs 0.0707
    m = re.search(r"measured f1 r\.m\.s\. (\S+) N \(([-+]\S+) % from declared\)", out)
    assert m and float(m.group(2)) == pytest.approx(
        100 * (float(m.group(1)) / 0.0707 - 1), abs=0.051)
    assert abs(float(m.group(2))) < 0.5
    assert "(f1)" in out                                   # computed level names its sensor
    assert "static.csv: 9 points" in out and "modal.csv: 5 rows, modes 1, 2, 3" in out
    assert "kind mdof" in out and "mdof-isolator-1" in out


def test_check_invalid_exits_1_naming_file_and_field(mdof_dir, capsys):
    text = (mdof_dir / "random_013mN.csv").read_text().splitlines()
    cells = text[10].split(",")
    cells[1] = ""
    text[10] = ",".join(cells)
    (mdof_dir / "random_013mN.csv").write_text("\n".join(text) + "\n")
    assert main(["data", "check", str(mdof_dir)]) == 1
    err = capsys.readouterr().err
    assert "random_013mN.csv" in err and "'a1'" in err and "line 11" in err


def test_check_missing_directory_exits_1(tmp_path, capsys):
    assert main(["data", "check", str(tmp_path / "nothing")]) == 1
    assert "nothing" in capsys.readouterr().err


def test_show_writes_pngs(mdof_dir, tmp_path, capsys):
    out = tmp_path / "png"
    assert main(["data", "show", str(mdof_dir), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == ["modal.png", "random_013mN.png", "sine40.png", "static.png"]
    for p in out.glob("*.png"):
        head = p.read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    assert capsys.readouterr().out.count("wrote") == 4


@pytest.mark.parametrize("argv", [["data"], ["data", "check"], ["data", "show"],
                                  ["data", "import"], ["data", "import", "uff"],
                                  ["data", "import", "mat"]])
def test_help_on_every_subcommand(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main([*argv, "--help"])
    assert info.value.code == 0
    assert "usage: isocal data" in capsys.readouterr().out


def test_import_mat_then_check(tmp_path, capsys):
    rng = np.random.default_rng(3)
    f, a = 0.2 * rng.standard_normal(3000), 5 * rng.standard_normal(3000)
    scipy.io.savemat(tmp_path / "run1.mat", {"f1": f, "a1": a})
    (tmp_path / "rig.toml").write_text('[rig]\nkind = "sdof"\nm1_kg = 1.3\n')
    rc = main(["data", "import", "mat", str(tmp_path / "run1.mat"), "--rig",
               str(tmp_path / "rig.toml"), "--sensor", "f1=force:m1", "--sensor",
               "a1=acceleration:m1", "--fs", "2048", "--excitation", "random",
               "--band-hz", "0", "1024", "--out", str(tmp_path / "ds")])
    assert rc == 0
    ds = read_dataset(tmp_path / "ds")
    assert np.array_equal(ds.runs[0].data["f1"], f) and ds.runs[0].band_hz == (0.0, 1024.0)
    capsys.readouterr()
    assert main(["data", "check", str(tmp_path / "ds")]) == 0
    rms = _rms_lines(capsys.readouterr().out)
    assert rms[("run1.npz", "a1")] == pytest.approx(np.sqrt(np.mean(a**2)), rel=1e-9)


def test_import_uff_then_check(tmp_path, capsys):
    rng = np.random.default_rng(4)
    f = 0.05 * rng.standard_normal(2000)
    recs = [pyuff.prepare_58(binary=0, func_type=1, rsp_node=1, rsp_dir=d, ref_node=1,
                             ref_dir=3, data=y, x=np.arange(2000) / FS, abscissa_spacing=1,
                             abscissa_spec_data_type=17, ordinate_spec_data_type=spec,
                             ordinate_axis_units_lab=u, orddenom_spec_data_type=0,
                             z_axis_spec_data_type=0)
            for d, y, spec, u in ((3, f, 13, "N"), (3, 2 * f, 12, "m/s^2"))]
    pyuff.UFF(str(tmp_path / "r.uff")).write_sets(recs, mode="overwrite")
    (tmp_path / "rig.toml").write_text('[rig]\nkind = "sdof"\n')
    argv = ["data", "import", "uff", str(tmp_path / "r.uff"), "--rig",
            str(tmp_path / "rig.toml"), "--node", "1=m1", "--excitation", "random",
            "--out", str(tmp_path / "ds"), "--run-format", "csv"]
    assert main(argv) == 0
    run = read_dataset(tmp_path / "ds").runs[0]
    assert run.sample_rate_hz == FS and np.allclose(run.data["f1"], f, rtol=1e-10, atol=0)
    assert main(argv) == 1                                 # exists: refuses to overwrite
    assert "dataset.toml" in capsys.readouterr().err
    assert main([*argv, "--overwrite"]) == 0


def test_import_error_exits_1(tmp_path, capsys):
    (tmp_path / "rig.toml").write_text('[rig]\nkind = "sdof"\n')
    scipy.io.savemat(tmp_path / "r.mat", {"f1": np.ones(10)})
    rc = main(["data", "import", "mat", str(tmp_path / "r.mat"), "--rig",
               str(tmp_path / "rig.toml"), "--sensor", "f1=force:m1", "--excitation",
               "random", "--out", str(tmp_path / "ds")])
    assert rc == 1 and "--fs" in capsys.readouterr().err
