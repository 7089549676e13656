"""``isocal rig simulate``: writes a readable data set + truth (exit 0); a bad plan or a
failing run exits 1 with the message and writes nothing; the example plans validate."""

import json
import math
from pathlib import Path

import pytest

import calib.cli as cli
from sim.dataset import read_dataset
from sim.virtual_rig import Plan, load_plan

PLANS = Path(__file__).resolve().parents[2] / "studies" / "plans"

PLAN = """\
name = "cli-sdof"
seed = 4

[rig]
kind = "sdof"
m1_kg = 1.33

[isolator]
effects = ["linear_spring", "viscous_damper"]
[isolator.params]
k_d = 81e3
c = 44.6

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
levels = [0.05, 0.2]
duration_s = 2.0
sample_rate_hz = 1024.0
band_hz = [0.0, 400.0]
"""


@pytest.fixture(autouse=True)
def rig_command(monkeypatch):
    """Register rig_cmd if calib.cli._COMMANDS does not list it yet."""
    if "rig_cmd" not in cli._COMMANDS:
        monkeypatch.setattr(cli, "_COMMANDS", cli._COMMANDS + ("rig_cmd",))


def test_simulate_writes_data_set_and_truth(tmp_path, capsys):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    out = tmp_path / "ds"
    assert cli.main(["rig", "simulate", str(plan), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert str(out) in text and "truth" in text
    ds = read_dataset(out)
    assert [r.level_rms_n for r in ds.runs] == [0.05, 0.2]
    truth = json.loads((tmp_path / "ds.truth.json").read_text())
    f_n = math.sqrt(81e3 / 1.33) / (2 * math.pi)
    assert truth["linear"]["natural_frequencies_hz"][0] == pytest.approx(f_n, rel=1e-12)
    assert f"{f_n:.3f}" in text
    # the data set does not change when simulated again with --overwrite
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert cli.main(["rig", "simulate", str(plan), "--out", str(out)]) == 1
    assert "overwrite" in capsys.readouterr().err
    assert cli.main(["rig", "simulate", str(plan), "--out", str(out), "--overwrite",
                     "--truth", str(tmp_path / "t.json")]) == 0
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert json.loads((tmp_path / "t.json").read_text())["runs"] == truth["runs"]


@pytest.mark.parametrize("edit,field", [
    (('k_d = 81e3', 'k_d = -81e3'), "isolator.params.k_d"),
    (('"viscous_damper"]', '"viscous_damper", "cubic_spring"]'), "isolator.effects[3]"),
    (('sample_rate_hz = 1024.0', 'sample_rate_hz = 600.0'), "runs[1].sample_rate_hz"),
    (('noise_rms = 1e-3\n', '\n'), "sensors[2].noise_rms"),
])
def test_bad_plan_exits_1_naming_file_and_field(tmp_path, capsys, edit, field):
    plan = tmp_path / "bad.toml"
    plan.write_text(PLAN.replace(*edit))
    out = tmp_path / "ds"
    assert cli.main(["rig", "simulate", str(plan), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert str(plan) in err and f"'{field}'" in err
    assert not out.exists()


def test_failing_run_exits_1_naming_the_run(tmp_path, capsys):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.replace("[[runs]]", "[simulation]\nmax_abs_x_m = 1e-9\n\n[[runs]]"))
    assert cli.main(["rig", "simulate", str(plan), "--out", str(tmp_path / "ds")]) == 1
    err = capsys.readouterr().err
    assert "01_random_50mN.npz" in err and "DIVERGED" in err
    assert not (tmp_path / "ds").exists()


@pytest.mark.parametrize("name", ["sdof-isolator-1-eq8.toml", "mdof-isolator-1-nbe4.toml",
                                  "component-isolator-1.toml"])
def test_example_plans_validate(name):
    p = load_plan(PLANS / name)
    assert isinstance(p, Plan) and p.runs and p.sensors
    assert {s.noise_rms is not None for s in p.sensors} == {True}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sdof-isolator-1-eq8.toml", "mdof-isolator-1-nbe4.toml",
                                  "component-isolator-1.toml"])
def test_example_plans_simulate(tmp_path, name):
    out = tmp_path / "ds"
    assert cli.main(["rig", "simulate", str(PLANS / name), "--out", str(out)]) == 0
    assert len(read_dataset(out).runs) == len(load_plan(PLANS / name).runs)
