"""Importers: UFF 58 files written with pyuff and .mat files written with scipy.io.savemat
are converted to data sets that recover the samples, rate, quantities and directions."""

from __future__ import annotations

import numpy as np
import pytest
import pyuff
import scipy.io

from sim.dataset import read_dataset
from sim.dataset.importers import (
    import_mat,
    import_uff,
    load_rig_toml,
    parse_node_spec,
    parse_sensor_spec,
    uff_sample_rate,
)
from sim.errors import DatasetFormatError, ParameterError

FS = 2048.0
N = 1500
RIG_MDOF = """name = "mdof-from-daq"
[rig]
kind = "mdof"
m1_kg = 1.331
[rig.beam]
length_m = 0.670
width_m = 0.100
thickness_m = 0.00956
youngs_modulus_pa = 70e9
density_kg_m3 = 2700.0
boundary = "clamped-clamped"
[rig.isolator]
location_m = 0.335
"""


@pytest.fixture
def rig_toml(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text(RIG_MDOF)
    return p


def _signals(seed=5):
    rng = np.random.default_rng(seed)
    return {"f": 0.013 * rng.standard_normal(N), "a1": 2.0 * rng.standard_normal(N),
            "a2": 0.3 * rng.standard_normal(N)}


def _rec(node, direction, data, spec, unit, fs=FS, func_type=1, t0=0.0):
    return pyuff.prepare_58(
        binary=0, func_type=func_type, rsp_node=node, rsp_dir=direction, ref_node=1,
        ref_dir=3, data=data, x=t0 + np.arange(data.size) / fs, abscissa_spacing=1,
        abscissa_spec_data_type=17, ordinate_spec_data_type=spec,
        ordinate_axis_units_lab=unit, orddenom_spec_data_type=0, z_axis_spec_data_type=0,
        id1=f"node {node}")


def _write_uff(path, records):
    pyuff.UFF(str(path)).write_sets(records, mode="overwrite")
    return path


def test_uff_import_recovers_samples_rate_and_channels(tmp_path, rig_toml):
    s = _signals()
    uff = _write_uff(tmp_path / "random_013mN.uff", [
        _rec(1, 3, s["f"], 13, "N"), _rec(1, -3, s["a1"], 12, "m/s^2"),
        _rec(2, 3, s["a2"], 12, "NONE")])
    ds = import_uff([uff], rig_toml, ["1=m1", "2=beam@0.335"],
                    excitation={"excitation": "random", "band_hz": [0.0, 1024.0]},
                    out=tmp_path / "ds")
    back = read_dataset(tmp_path / "ds")
    assert back == ds and back.name == "mdof-from-daq"
    run = back.runs[0]
    assert run.sample_rate_hz == FS                     # exact, despite the E13.5 increment
    assert run.file == "random_013mN.npz" and run.meta["source_file"] == "random_013mN.uff"
    sens = {x.name: x for x in back.sensors}
    assert (sens["f1"].quantity, sens["f1"].at, sens["f1"].direction) == ("force", "m1", "+x")
    assert (sens["a1"].quantity, sens["a1"].direction) == ("acceleration", "-x")
    assert (sens["a2"].at, sens["a2"].location_m) == ("beam", 0.335)
    # ASCII UFF stores 12 significant digits
    for name, key in (("f1", "f"), ("a1", "a1"), ("a2", "a2")):
        assert np.allclose(run.data[name], s[key], rtol=1e-10, atol=0)
    assert run.level_rms_n == pytest.approx(np.sqrt(np.mean(s["f"] ** 2)), rel=1e-10)
    assert run.n_samples == N and run.t_column is None


def test_uff_non_time_records_are_listed_and_t0_kept(tmp_path, rig_toml):
    s = _signals(6)
    frf = pyuff.prepare_58(binary=0, func_type=4, rsp_node=1, rsp_dir=3, ref_node=1,
                           ref_dir=3, data=np.ones(10, complex), x=np.arange(10.0),
                           abscissa_spacing=1, ordinate_spec_data_type=12,
                           orddenom_spec_data_type=13, z_axis_spec_data_type=0)
    uff = _write_uff(tmp_path / "a.uff", [_rec(1, 3, s["f"], 13, "N", t0=2.0),
                                          _rec(1, 3, s["a1"], 12, "m/s2", t0=2.0), frf])
    ds = import_uff(uff, rig_toml, {1: ("m1", None)}, excitation={"excitation": "random"},
                    run_format="csv", out=tmp_path / "ds")
    run = read_dataset(tmp_path / "ds").runs[0]
    assert run == ds.runs[0]
    assert run.t[0] == 2.0 and run.t[-1] == pytest.approx(2.0 + (N - 1) / FS, rel=1e-12)
    assert len(run.meta["uff_ignored_records"]) == 1 and "function 4" in \
        run.meta["uff_ignored_records"][0]


def test_uff_refuses_non_si_units_unknown_nodes_and_mixed_axes(tmp_path, rig_toml):
    s = _signals(7)
    g = _write_uff(tmp_path / "g.uff", [_rec(1, 3, s["f"], 13, "N"),
                                        _rec(1, 3, s["a1"], 12, "g")])
    with pytest.raises(DatasetFormatError) as info:
        import_uff(g, rig_toml, ["1=m1"], excitation={"excitation": "random"})
    assert info.value.file.endswith("g.uff") and "record 2" in info.value.field
    assert "SI" in info.value.expected
    ok = _write_uff(tmp_path / "ok.uff", [_rec(1, 3, s["f"], 13, "N"),
                                          _rec(4, 3, s["a1"], 12, "m/s^2")])
    with pytest.raises(ParameterError) as info:
        import_uff(ok, rig_toml, ["1=m1"], excitation={"excitation": "random"})
    assert "node 4" in str(info.value) and "--node 4=" in str(info.value)
    mixed = _write_uff(tmp_path / "mixed.uff", [_rec(1, 3, s["f"], 13, "N"),
                                                _rec(1, 1, s["a1"], 12, "m/s^2")])
    with pytest.raises(DatasetFormatError) as info:
        import_uff(mixed, rig_toml, ["1=m1"], excitation={"excitation": "random"})
    assert info.value.field == "rsp_dir"


def test_uff_sample_rate_from_six_digit_increment():
    for fs in (2048.0, 2560.0, 51200.0, 1000.0, 44100.0):
        assert uff_sample_rate(float(f"{1 / fs:13.5E}")) == fs
    inc = float(f"{3 / 1000:13.5E}")                    # 333.33... Hz is not an integer rate
    assert uff_sample_rate(inc) == pytest.approx(1000 / 3, rel=1e-12)


def test_mat_import_with_cli_style_sensor_map(tmp_path, rig_toml):
    s = _signals(8)
    mat = tmp_path / "sine40.mat"
    scipy.io.savemat(mat, {"f1": s["f"][:, None], "a1": s["a1"][None, :], "a2": s["a2"],
                           "temp_c": np.full(N, 22.5), "notes": "run 3", "fs": FS})
    ds = import_mat([mat], rig_toml, sensors=["f1=force:m1", "a1=acceleration:m1:-x",
                                              "a2=acceleration:beam@0.335"],
                    excitation={"excitation": "sine", "frequency_hz": 40.0},
                    out=tmp_path / "ds", run_format="csv")
    back = read_dataset(tmp_path / "ds")
    assert back == ds
    run = back.runs[0]
    for name, key in (("f1", "f"), ("a1", "a1"), ("a2", "a2")):
        assert np.array_equal(run.data[name], s[key])    # doubles: bit-exact through csv
    assert run.sample_rate_hz == FS and run.frequency_hz == 40.0
    assert np.array_equal(run.extra["temp_c"], np.full(N, 22.5))
    assert run.meta["mat_not_imported"] == ["notes"]
    assert back.sensor("a1").direction == "-x"


def test_mat_import_with_map_and_rate_in_the_file(tmp_path, rig_toml):
    s = _signals(9)
    mat = tmp_path / "r.mat"
    scipy.io.savemat(mat, {"f1": s["f"], "acc": s["a1"], "sample_rate_hz": 1024.0,
                           "t": np.arange(N) / 1024.0,
                           "isocal_sensors": np.array(["f1=force:m1", "acc=acceleration:m1"],
                                                      dtype=object)})
    ds = import_mat(mat, rig_toml, excitation={"excitation": "random"}, out=tmp_path / "ds")
    run = read_dataset(tmp_path / "ds").runs[0]
    assert run == ds.runs[0] and run.sample_rate_hz == 1024.0
    assert np.array_equal(run.data["acc"], s["a1"]) and run.t_column is not None


def test_mat_import_errors(tmp_path, rig_toml):
    s = _signals(10)
    mat = tmp_path / "r.mat"
    scipy.io.savemat(mat, {"f1": s["f"], "a1": s["a1"], "fs": FS})
    with pytest.raises(DatasetFormatError) as info:
        import_mat(mat, rig_toml, sensors=["f1=force:m1", "a9=acceleration:m1"],
                   excitation={"excitation": "random"})
    assert info.value.field == "a9" and info.value.file.endswith("r.mat")
    with pytest.raises(DatasetFormatError) as info:
        import_mat(mat, rig_toml, sensors=["f1=force:m1"], fs=1000.0,
                   excitation={"excitation": "random"})
    assert info.value.field == "fs"
    scipy.io.savemat(tmp_path / "nofs.mat", {"f1": s["f"]})
    with pytest.raises(ParameterError) as info:
        import_mat(tmp_path / "nofs.mat", rig_toml, sensors=["f1=force:m1"],
                   excitation={"excitation": "random"})
    assert info.value.name == "--fs"
    scipy.io.savemat(tmp_path / "m2d.mat", {"f1": np.ones((N, 2)), "fs": FS})
    with pytest.raises(DatasetFormatError) as info:
        import_mat(tmp_path / "m2d.mat", rig_toml, sensors=["f1=force:m1"],
                   excitation={"excitation": "random"})
    assert info.value.field == "f1" and "vector" in info.value.expected


def test_spec_strings():
    s = parse_sensor_spec("a2=acceleration:beam@0.335:-x")
    assert (s.name, s.quantity, s.at, s.location_m, s.sign) == ("a2", "acceleration", "beam",
                                                                0.335, -1.0)
    assert parse_node_spec("3=base") == (3, ("base", None))
    for bad in ("a2=strain:m1", "a2", "a2=force:moon", "a2=force:m1:+z", "a2=force:beam"):
        with pytest.raises(ParameterError) as info:
            parse_sensor_spec(bad)
        assert info.value.name == "--sensor"
    with pytest.raises(ParameterError):
        parse_node_spec("x=m1")


def test_rig_toml_errors_name_the_rig_file(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text('[rig]\nkind = "mdof"\nm1_kg = -1.0\n')
    with pytest.raises(DatasetFormatError) as info:
        load_rig_toml(p)
    assert info.value.file == str(p) and info.value.field == "rig.m1_kg"


def test_excitation_option_errors_use_the_cli_name(tmp_path, rig_toml):
    scipy.io.savemat(tmp_path / "r.mat", {"f1": np.ones(64), "fs": 64.0})
    with pytest.raises(ParameterError) as info:
        import_mat(tmp_path / "r.mat", rig_toml, sensors=["f1=force:m1"],
                   excitation={"excitation": "random", "frequency_hz": 10.0})
    assert info.value.name == "--frequency-hz"
    with pytest.raises(ParameterError) as info:
        import_mat(tmp_path / "r.mat", rig_toml, sensors=["f1=force:m1"],
                   excitation={"excitation": "sine", "frequency_hz": 40.0})
    assert info.value.name == "--frequency-hz" and "32" in info.value.expected  # Nyquist
