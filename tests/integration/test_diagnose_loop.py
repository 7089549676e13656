"""The discrepancy loop end to end on virtual-rig data with a hidden effect (reduced
version of studies/hidden_effect_matrix.py, each effect of its table once): the hidden
effect ranks first and is selected, its parameter is recovered and the error falls to the
noise level; with no hidden effect nothing is selected; ``isocal diagnose`` writes
diagnosis.json/report.html. The s.d.o.f. default is the restoring-force likelihood; cubic
damping is also checked with the spectral one; asymmetric quadratic stiffness and Bouc-Wen
(nearly invisible in H1) are detected by the default; clamp compliance, a boundary effect
of the m.d.o.f. rig, by the spectral likelihood (that rig's default).
"""

import argparse
import dataclasses
import fcntl
import json
import os

import numpy as np
import pytest
from _virtual import loop_dataset as _dataset

from calib.cli import diagnose_cmd
from calib.discrepancy.loop import diagnose, strip_model_error
from calib.outputs import verify_set
from sim.errors import ParameterError

CANDS = ["cubic_damping", "maxwell"]
#: a cheap configuration: small draws, no SINDy; spectral: resonance band only,
#: independent bins
FAST = {"n_draws": 200, "n_proposal": 600, "n_starts": 3, "sindy": False}
FAST_LIK = {"restoring-force": {}, "spectral": {"band_hz": (20.0, 60.0), "bin_stride": 3}}


@pytest.mark.parametrize("likelihood", ["restoring-force", "spectral"])
def test_hidden_cubic_damping_detected(tmp_path, likelihood):
    ds, truth = _dataset(tmp_path, "cubic_damping", 11)
    d = diagnose(ds, "linear", candidates=CANDS, max_iterations=1, seed=0,
                 likelihood=likelihood, **FAST, **FAST_LIK[likelihood])
    assert d.settings["likelihood"] == likelihood
    first = d.candidates[0]
    assert first.effect == "cubic_damping"
    assert d.selected == ["cubic_damping"]
    assert first.delta_elpd > 3 * first.delta_elpd_se
    assert first.error_after <= 1.2 < first.error_before
    # recovered parameter: c3 within a factor 1.5 of the truth, c within 10 %
    assert truth["c3"] / 1.5 < first.params["c3"] < truth["c3"] * 1.5
    assert first.params["c"] == pytest.approx(truth["c"], rel=0.1)
    assert "damping (zeta) rises" in first.reading
    assert d.iterations[-1]["error"] < d.iterations[0]["error"]


def test_no_hidden_effect_selects_nothing(tmp_path):
    ds, truth = _dataset(tmp_path, "none", 12)
    d = diagnose(ds, "linear", candidates=CANDS, max_iterations=1, seed=0, **FAST)
    assert d.settings["likelihood"] == "restoring-force"  # the s.d.o.f. default
    # nothing silently dropped: each of the 3 runs is a level used or a run reported skipped
    assert len(d.settings["levels_rms_n"]) + len(d.settings["skipped_runs"]) == 3
    assert all("band" in why for why in d.settings["skipped_runs"].values())
    assert d.selected == []
    assert len(d.iterations) == 1
    assert d.iterations[0]["error"] <= 1.2
    kd = d.baseline_fit.theta_map["k_d"]
    assert kd == pytest.approx(truth["k_d"], rel=0.02)


@pytest.mark.parametrize("name, cands, key, rel", [
    # even (x^2) stiffness: H1 sees it only at O(k2^2), the restoring force at O(k2)
    ("polynomial_stiffness", ["polynomial_stiffness", "cubic_damping", "maxwell"], "k2", 0.2),
    # hysteresis, integrated along the measured motion (~minutes: slow); k_bw is
    # identifiable on its own
    pytest.param("bouc_wen", ["bouc_wen", "polynomial_stiffness", "maxwell"], "k_bw", 0.5,
                 marks=pytest.mark.slow),
])
def test_hidden_even_and_hysteretic_effects_detected(tmp_path, name, cands, key, rel):
    ds, truth = _dataset(tmp_path, name, 21, levels=(0.6, 2.0))
    d = diagnose(ds, "linear", candidates=cands, max_iterations=1, seed=0, **FAST)
    first = d.candidates[0]
    assert first.effect == name, [(c.effect, c.delta_elpd) for c in d.candidates]
    assert d.selected == [name]
    assert first.error_after <= 1.2 < first.error_before
    assert first.params[key] == pytest.approx(truth[key], rel=rel)


def test_cli_writes_stable_json_and_html(tmp_path):
    ds, _ = _dataset(tmp_path, "none", 13, levels=(0.3, 2.0), duration=8.0)
    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    diagnose_cmd.register(sub)
    out = tmp_path / "diag"
    args = p.parse_args(["diagnose", str(ds), "--model", "linear", "--out", str(out),
                         "--candidates", "cubic_damping", "--no-screen", "--quiet"])
    assert args.func(args) == 0
    doc = json.loads((out / "diagnosis.json").read_text())
    assert doc["baseline"] == "linear"
    assert doc["selected"] == []
    assert doc["settings"]["screen"] is None  # --no-screen: every candidate on full records
    c = doc["candidates"][0]
    for k in ("effect", "delta_elpd", "delta_elpd_se", "error_before", "error_after",
              "params"):
        assert k in c
    assert c["effect"] == "cubic_damping" and "c3" in c["params"]
    assert [it["model"] for it in doc["iterations"]] == ["linear"]
    assert np.isfinite(doc["iterations"][0]["error"])
    page = (out / "report.html").read_text()
    # figures embedded as PNG ("http" alone may occur in base64 text, "http:" cannot)
    assert '<img src="data:image/png;base64,' in page
    assert "http:" not in page and "https:" not in page
    # one committed output set: its manifest lists both files with their hashes
    man = verify_set(out, names=("diagnosis.json", "report.html"))
    assert man["seed"] == 0 and man["command"].startswith("isocal")
    # a second writer on the same --out is refused before any fit, the set unchanged
    fd = os.open(out / ".lock", os.O_RDWR)  # as another isocal process holds it
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        with pytest.raises(ParameterError, match="--out"):
            args.func(args)
    finally:
        os.close(fd)
    assert verify_set(out)["files"] == man["files"]


@pytest.mark.parametrize("name, cands, key, rel", [
    # dry friction: the equivalent damping falls with amplitude (zeta 5.6 % -> 3.2 %)
    ("coulomb_friction", ["coulomb_friction", "cubic_damping", "maxwell"], "F_c", 0.3),
    # frequency-dependent stiffness: k_m is identified only through its corner, loosely
    ("maxwell", ["maxwell", "coulomb_friction", "cubic_damping"], "k_m", 0.5),
])
def test_hidden_friction_and_maxwell_detected(tmp_path, name, cands, key, rel):
    # the plans' five levels (friction's evidence sits at the low ones)
    ds, truth = _dataset(tmp_path, name, 31, levels=(0.1, 0.3, 0.6, 1.0, 2.0))
    d = diagnose(ds, "linear", candidates=cands, max_iterations=1, seed=0, **FAST)
    first = d.candidates[0]
    assert first.effect == name, [(c.effect, c.delta_elpd) for c in d.candidates]
    assert d.selected == [name]
    # the Maxwell branch is sized to move f_n by 0.5 %: the baseline's error over all
    # bins is near the noise level already (~1.1), so only its fall is asserted
    assert first.error_after <= 1.2 and first.error_after < first.error_before
    assert first.params[key] == pytest.approx(truth[key], rel=rel)


def test_hidden_clamp_compliance_detected_on_the_mdof_rig(tmp_path):
    # a boundary effect: the m.d.o.f. default is the spectral likelihood, where the
    # clamps' rotational springs move the beam modes, not the isolator force; the bare
    # beam's damping ratio is a known input of the rig (the plan's 0.02), and the levels
    # are the plan's (up to 0.8 N)
    ds, truth = _dataset(tmp_path, "clamp_compliance", 31, levels=(0.1, 0.3, 0.8))
    model = dataclasses.replace(strip_model_error("linear"),
                                rig_overrides={"zeta_beam": 0.02})
    d = diagnose(ds, model, candidates=["clamp_compliance", "cubic_damping", "maxwell"],
                 max_iterations=1, seed=0, band_hz=(5.0, 380.0), **FAST)
    assert d.settings["likelihood"] == "spectral"
    first = d.candidates[0]
    assert first.effect == "clamp_compliance", [(c.effect, c.delta_elpd)
                                                for c in d.candidates]
    assert d.selected == ["clamp_compliance"]
    assert first.error_after <= 1.2 < first.error_before
    # k_r (N m/rad) within a factor 2: it shifts the beam modes by a few percent only
    assert truth["k_r"] / 2 < first.params["k_r"] < truth["k_r"] * 2
