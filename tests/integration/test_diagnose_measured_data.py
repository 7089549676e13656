"""``isocal diagnose`` on data as it comes (issue 17): an s.d.o.f. virtual-rig data set of
two multisine levels, its motion measured as displacement only, no noise declared. The
loop must choose the restoring-force likelihood, say why, report the between-period noise
(within 10 % of the truth) and, the isolator being linear, end at the noise level."""

from __future__ import annotations

import json

from calib.cli import main
from sim.virtual_rig import simulate_plan

NOISE = {"f1": 1e-2, "x1": 2e-7}


def test_diagnose_displacement_multisine_undeclared_noise(tmp_path, capsys):
    plan = {"name": "wire", "seed": 21, "rig": {"kind": "sdof", "m1_kg": 1.33},
            "isolator": {"effects": ["linear_spring", "viscous_damper"],
                         "params": {"k_d": 81.0e3, "c": 44.6}},
            "sensors": [{"name": "f1", "quantity": "force", "at": "m1",
                         "noise_rms": NOISE["f1"]},
                        {"name": "x1", "quantity": "displacement", "at": "m1",
                         "noise_rms": NOISE["x1"]}],
            "chain": {"declare_noise": False},
            "runs": [{"type": "multisine", "levels": [0.5, 2.0], "periods": 8,
                      "samples_per_period": 2048, "sample_rate_hz": 1024.0,
                      "band_hz": [2.0, 200.0], "transient_periods": 1}]}
    simulate_plan(plan, tmp_path / "ds")
    out = tmp_path / "out"
    rc = main(["diagnose", str(tmp_path / "ds"), "--out", str(out), "--candidates",
               "polynomial_stiffness", "--max-iterations", "1", "--no-screen"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "likelihood: restoring-force" in printed
    d = json.loads((out / "diagnosis.json").read_text())
    assert d["likelihood_choice"]["kind"] == d["settings"]["likelihood"] == "restoring-force"
    for name, true in NOISE.items():
        n = d["noise"][name]
        assert n["method"] == "between-period" and abs(n["rms"] / true - 1) < 0.1
    assert d["selected"] == []
    assert 0.9 < d["iterations"][0]["error"] < 1.1  # at the noise level, noise estimated
    assert "id='noise'" in (out / "report.html").read_text()
