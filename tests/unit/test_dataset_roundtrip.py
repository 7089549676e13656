"""write_dataset -> read_dataset round trips, Run access (t, level, +x convention) and the
CSV dialect of isolator-dataset/1."""

from __future__ import annotations

import numpy as np
import pytest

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
from sim.errors import DatasetFormatError

FS = 2048.0


def _signals(rng, names, n):
    return {k: rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 1) for k in names}


def sdof_dataset(fmt="csv", n=500, seed=1) -> Dataset:
    rng = np.random.default_rng(seed)
    sensors = (Sensor("f1", "force", "m1"), Sensor("a1", "acceleration", "m1", direction="-x",
                                                   noise_rms=0.002))
    runs = (
        Run(f"random_013mN.{fmt}", "random", FS, _signals(rng, ["f1", "a1"], n),
            band_hz=(0.0, 1024.0), level_rms_n_declared=0.0128,
            t_column=0.5 + np.arange(n) / FS),
        Run(f"sweeps/up.{fmt}", "sweep-up", FS, _signals(rng, ["f1", "a1"], n), start_hz=5.0,
            stop_hz=105.0, step_hz=1.0, dwell_s=2.0),
        Run(f"sine40.{fmt}", "sine", 1024.0, _signals(rng, ["f1", "a1"], n), frequency_hz=40.0,
            meta={"operator": "CMR", "amplifier_gain": 3}),
        Run(f"down.{fmt}", "sweep-down", FS, _signals(rng, ["f1", "a1"], n), start_hz=105.0,
            stop_hz=5.0, rate_hz_per_s=0.5),
    )
    rig = Rig("sdof", m1_kg=1.3, isolator=Isolator(name="Isolator 1", durometer_shore_a=45,
                                                   material="neoprene",
                                                   stiffness_n_per_m=81.0e3))
    return Dataset("sdof-isolator-1", rig, sensors, runs, description="s.d.o.f., Fig. 2(c)")


def mdof_dataset(fmt="npz", n=400, seed=2) -> Dataset:
    rng = np.random.default_rng(seed)
    sensors = (Sensor("f1", "force", "m1"), Sensor("a1", "acceleration", "m1"),
               Sensor("a2", "acceleration", "beam", location_m=0.335, direction="-x",
                      meta={"serial": "B1234"}))
    rig = Rig("mdof", m1_kg=1.331,
              beam=Beam(0.670, 0.100, 0.00956, 70e9, 2700.0, "clamped-clamped",
                        meta={"alloy": "6061-T6"}),
              m2=Mass(6.7, 0.335, radius_m=0.05, height_m=0.109),
              isolator=Isolator(name="Isolator 3", location_m=0.335),
              meta={"clamp_torque_n_m": 40.0})
    runs = (Run(f"random.{fmt}", "random", FS, _signals(rng, ["f1", "a1", "a2"], n),
                extra={"thermocouple_c": 21.0 + rng.standard_normal(n)}),)
    return Dataset("mdof-isolator-3", rig, sensors, runs, meta={"lab": "ADL", "year": 2001})


def component_dataset(fmt="csv", n=300, seed=3) -> Dataset:
    rng = np.random.default_rng(seed)
    sensors = (Sensor("x0", "displacement", "base"), Sensor("fb", "force", "m1"))
    runs = (Run(f"sine10.{fmt}", "sine", 512.0, _signals(rng, ["x0", "fb"], n),
                frequency_hz=10.0),)
    static = StaticTest(displacement_m=np.array([0.0, -0.5e-3, -1e-3, -0.4e-3, 0.0, 0.6e-3]),
                        force_n=np.array([0.0, -26.0, -52.1, -19.8, 1.1, 31.7]))
    return Dataset("component-1", Rig("component"), sensors, runs, static=static)


def paper_table2_dataset() -> Dataset:
    """Table-only data set (paper Table 2, Isolator 1, s.d.o.f.): no sensors, no runs."""
    lv = np.array([12.8, 86.2, 157.7, 293.7, 884.2]) * 1e-3
    modal = ModalTable(level_rms_n=np.r_[lv, np.nan], mode=np.ones(6, int),
                       frequency_hz=np.array([39.3, 38.0, 37.4, 36.6, 34.8, np.nan]),
                       damping_ratio=np.array([6.8, 7.2, 7.3, 7.3, 7.1, 7.0]) / 100,
                       damping_ratio_sd=np.array([np.nan, 0.002, 0.002, np.nan, 0.003, 0.01]))
    return Dataset("paper-table-2-isolator-1", Rig("sdof", m1_kg=1.3), modal=modal,
                   description="Richards & Singh, Table 2")


BUILDERS = {
    "sdof-csv": lambda: sdof_dataset("csv"),
    "sdof-npz": lambda: sdof_dataset("npz"),
    "mdof-npz": lambda: mdof_dataset("npz"),
    "mdof-csv": lambda: mdof_dataset("csv"),
    "component-csv-static": lambda: component_dataset("csv"),
    "table-only-modal": paper_table2_dataset,
}


@pytest.mark.parametrize("name", list(BUILDERS))
def test_round_trip_is_exact(tmp_path, name):
    ds = BUILDERS[name]()
    write_dataset(ds, tmp_path / "ds")
    back = read_dataset(tmp_path / "ds")
    assert back == ds
    for a, b in zip(ds.runs, back.runs, strict=True):
        for k in a.data:                                  # bit-identical float64 samples
            assert np.array_equal(a.data[k], b.data[k])
        assert a.meta == b.meta and a.extra.keys() == b.extra.keys()
    write_dataset(back, tmp_path / "ds2")                 # and a second generation too
    assert read_dataset(tmp_path / "ds2") == ds


def test_round_trip_keeps_metadata_everywhere(tmp_path):
    ds = mdof_dataset()
    ds2 = Dataset(ds.name, ds.rig, (Sensor("f1", "force", "m1", meta={
        "calibration": {"sensitivity_mv_per_n": 22.48, "date": "2001-03-02"}}),) + ds.sensors[1:],
        ds.runs, meta=ds.meta)                           # a nested table in a sensor's meta
    write_dataset(ds2, tmp_path / "ds")
    back = read_dataset(tmp_path / "ds")
    assert back == ds2
    assert back.meta == {"lab": "ADL", "year": 2001}
    assert back.rig.meta == {"clamp_torque_n_m": 40.0}
    assert back.rig.beam.meta == {"alloy": "6061-T6"}
    assert back.sensor("a2").meta == {"serial": "B1234"}
    assert back.sensor("f1").meta["calibration"]["sensitivity_mv_per_n"] == 22.48
    assert np.array_equal(back.runs[0].extra["thermocouple_c"],
                          ds.runs[0].extra["thermocouple_c"])


def test_unknown_keys_in_handwritten_toml_are_kept(tmp_path):
    root = tmp_path / "ds"
    root.mkdir()
    (root / "dataset.toml").write_text(
        'format = "isolator-dataset/1"\nname = "n"\nwho = "me"\n'
        '[rig]\nkind = "sdof"\nfixture = "V-block"\n'
        '[rig.isolator]\nname = "I1"\nsupplier = "ACME"\n'
        '[[sensors]]\nname = "f1"\nquantity = "force"\nat = "m1"\nmodel = "208C01"\n'
        '[[runs]]\nfile = "r.csv"\nexcitation = "random"\nsample_rate_hz = 100.0\n'
        'temperature_c = 23.5\n')
    (root / "r.csv").write_text("f1\n1.0\n-1.0\n3.0\n")
    ds = read_dataset(root)
    assert ds.meta == {"who": "me"} and ds.rig.meta == {"fixture": "V-block"}
    assert ds.rig.isolator.meta == {"supplier": "ACME"}
    assert ds.sensors[0].meta == {"model": "208C01"}
    assert ds.runs[0].meta == {"temperature_c": 23.5}
    assert ds.rig.m1_kg is None                          # omitted: the model must infer it
    write_dataset(ds, tmp_path / "out")
    text = (tmp_path / "out" / "dataset.toml").read_text()
    for s in ('who = "me"', 'fixture = "V-block"', 'supplier = "ACME"', 'model = "208C01"',
              "temperature_c = 23.5", "[[sensors]]", "[[runs]]"):
        assert s in text
    assert read_dataset(tmp_path / "out") == ds


def test_run_access_t_level_and_sign(tmp_path):
    ds = sdof_dataset("csv")
    write_dataset(ds, tmp_path / "ds")
    back = read_dataset(tmp_path / "ds")
    raw = np.loadtxt(tmp_path / "ds" / "sine40.csv", delimiter=",", skiprows=1)
    run = back.runs[2]
    # t generated from sample_rate_hz when the file has none
    assert run.t_column is None
    assert np.allclose(np.diff(run.t), 1.0 / 1024.0, rtol=0, atol=1e-15) and run.t[0] == 0.0
    assert run.duration_s == pytest.approx(raw.shape[0] / 1024.0)
    # level: r.m.s. of "the force on m1" (f1) when level_rms_n is absent
    assert run.level_source == "f1"
    assert run.level_rms_n == pytest.approx(np.sqrt(np.mean(raw[:, 0] ** 2)), rel=1e-12)
    # declared level wins
    assert back.runs[0].level_rms_n == 0.0128 and back.runs[0].level_source == "declared"
    # t kept from the file (starts at 0.5 s)
    assert back.runs[0].t[0] == 0.5 and back.runs[0].t_column is not None
    # a "-x" sensor: raw data kept, plus_x flips it
    assert np.array_equal(run.data["a1"], raw[:, 1])
    assert np.array_equal(run.plus_x("a1"), -raw[:, 1])
    assert np.array_equal(run.plus_x("f1"), raw[:, 0])
    with pytest.raises(ValueError):
        run.data["a1"][0] = 0.0                          # read-only arrays
    # excitation metadata
    sw = back.runs[1]
    assert (sw.start_hz, sw.stop_hz, sw.step_hz, sw.dwell_s) == (5.0, 105.0, 1.0, 2.0)
    assert sw.rate_hz_per_s is None and back.runs[3].rate_hz_per_s == 0.5


def test_level_computed_from_first_force_at_m1_only(tmp_path):
    rng = np.random.default_rng(11)
    f_base, f1 = rng.standard_normal(200) * 5, rng.standard_normal(200) * 0.02
    ds = Dataset("x", Rig("sdof"), (Sensor("fb", "force", "base"), Sensor("f1", "force", "m1"),
                                    Sensor("a1", "acceleration", "m1")),
                 (Run("r.npz", "random", 1000.0, {"fb": f_base, "f1": f1,
                                                  "a1": rng.standard_normal(200)}),))
    write_dataset(ds, tmp_path / "d")
    run = read_dataset(tmp_path / "d").runs[0]
    assert run.level_source == "f1"
    assert run.level_rms_n == pytest.approx(np.sqrt(np.mean(f1**2)), rel=1e-12)


def test_csv_dialect_comments_blanks_quotes_bom_crlf(tmp_path):
    root = tmp_path / "ds"
    root.mkdir()
    (root / "dataset.toml").write_text(
        'format = "isolator-dataset/1"\nname = "n"\n[rig]\nkind = "sdof"\n'
        '[[sensors]]\nname = "f 1"\nquantity = "force"\nat = "m1"\n'
        '[[sensors]]\nname = "a1"\nquantity = "acceleration"\nat = "m1"\n'
        '[[runs]]\nfile = "r.csv"\nexcitation = "random"\nsample_rate_hz = 4.0\n')
    text = ('\ufeff# exported by a DAQ\r\n  "t" , "f 1",a1 \r\n0.0, 1.5 ,-2\r\n\r\n'
            '# pause\r\n0.25,2.5e-1,  3.0E+0\r\n0.5,-1,4\r\n')
    (root / "r.csv").write_bytes(text.encode("utf-8"))
    run = read_dataset(root).runs[0]
    assert np.array_equal(run.data["f 1"], [1.5, 0.25, -1.0])
    assert np.array_equal(run.data["a1"], [-2.0, 3.0, 4.0])
    assert np.array_equal(run.t, [0.0, 0.25, 0.5])


def test_table_only_dataset_semantics(tmp_path):
    ds = paper_table2_dataset()
    write_dataset(ds, tmp_path / "t")
    text = (tmp_path / "t" / "modal.csv").read_text().splitlines()
    assert text[0] == "level_rms_n,mode,frequency_hz,damping_ratio,damping_ratio_sd"
    assert text[-1].startswith(",1,,")                   # missing values are empty cells
    back = read_dataset(tmp_path / "t")
    mt = back.modal
    assert back.sensors == () and back.runs == ()
    assert np.isnan(mt.level_rms_n[-1]) and np.isnan(mt.frequency_hz[-1])
    assert mt.frequency_sd_hz is None
    assert mt.modes == (1,)
    assert mt.damping_ratio[0] == pytest.approx(0.068)
    assert mt.mode.dtype.kind == "i"


def test_writer_refuses_to_overwrite_unless_asked(tmp_path):
    ds = component_dataset()
    write_dataset(ds, tmp_path / "c")
    with pytest.raises(DatasetFormatError) as info:
        write_dataset(ds, tmp_path / "c")
    assert "dataset.toml" in info.value.file
    write_dataset(ds, tmp_path / "c", overwrite=True)
    assert read_dataset(tmp_path / "c") == ds


def test_cylinder_rotary_inertia_and_explicit_value():
    """I2 of a solid cylinder about its base: m r^2/4 + m h^2/12 + m (h/2)^2 (parallel
    axis), paper §6; an explicit rotary_inertia_kg_m2 wins; neither -> unknown."""
    m, r, h = 6.7, 0.05, 0.109
    assert Mass(m, 0.335, radius_m=r, height_m=h).rotary_inertia == pytest.approx(
        m * r**2 / 4 + m * h**2 / 12 + m * (h / 2) ** 2, rel=1e-12)
    assert Mass(m, 0.335, radius_m=r, height_m=h, rotary_inertia_kg_m2=0.02).rotary_inertia \
        == 0.02
    assert Mass(m, 0.335, radius_m=r).rotary_inertia is None


def test_programmatic_construction_validates():
    with pytest.raises(DatasetFormatError) as info:
        Run("r.csv", "random", 100.0, {"f1": [1.0, np.nan]})
    assert info.value.file == "r.csv" and info.value.field == "f1"
    with pytest.raises(DatasetFormatError) as info:
        Run("r.csv", "random", 100.0, {"f1": [1.0, 2.0], "a1": [1.0]})
    assert info.value.field == "a1"
    with pytest.raises(DatasetFormatError) as info:
        Run("../outside.csv", "random", 100.0, {"f1": [1.0, 2.0]})
    assert info.value.field == 'runs["../outside.csv"].file'
