"""calib.discrepancy.builder: which likelihood the loop uses on which data, and the
restoring-force builder's run bookkeeping (noise-dominated runs left out, level split)."""

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest

from calib.discrepancy.builder import (
    LikelihoodBuilder,
    as_spec,
    default_likelihood,
    reconstructable,
)
from calib.discrepancy.candidates import add_effect
from calib.discrepancy.loop import strip_model_error
from calib.likelihood.factory import prepared
from sim.errors import DatasetFormatError, ParameterError
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

PLANS = Path(__file__).resolve().parents[2] / "studies" / "plans"


def _plan(name, *, levels, duration, **edit):
    doc = tomllib.loads((PLANS / f"hidden_{name}.toml").read_text())
    doc["runs"][0]["levels"] = list(levels)
    doc["runs"][0]["duration_s"] = duration
    for k, v in edit.items():
        doc[k] = v
    return doc


@pytest.fixture(scope="module")
def sdof(tmp_path_factory):
    out = tmp_path_factory.mktemp("b") / "sdof"
    simulate_plan(Plan.from_dict(_plan("none", levels=(0.02, 0.6, 2.0), duration=8.0)), out)
    return out


def test_default_likelihood_follows_the_data():
    # bundled data: paper tables only -> modal-table; the hidden-maxwell s.d.o.f. random
    # runs with declared force and accelerometer noise -> restoring-force
    assert default_likelihood("sdof-isolator-1") == "modal-table"
    assert default_likelihood("mdof-isolator-2") == "modal-table"
    root = Path(__file__).resolve().parents[2]
    assert default_likelihood(root / "calib/data/hidden/hidden-maxwell") == "restoring-force"


def test_mdof_and_undeclared_noise_fall_back_to_spectral(tmp_path):
    doc = _plan("clamp_compliance", levels=(1.0,), duration=2.0)
    simulate_plan(Plan.from_dict(doc), tmp_path / "mdof")
    assert default_likelihood(tmp_path / "mdof") == "spectral"
    ok, why = reconstructable(tmp_path / "mdof")
    assert not ok and "m.d.o.f." in why
    with pytest.raises(ParameterError, match="spectral"):
        LikelihoodBuilder(tmp_path / "mdof", "restoring-force")
    doc = _plan("none", levels=(1.0,), duration=2.0)
    ds, _ = simulate_plan(Plan.from_dict(doc), tmp_path / "sdof")
    # the accelerometer's noise not declared (a data set from another source)
    sensors = tuple(dataclasses.replace(x, noise_rms=None) if x.name == "a1" else x
                    for x in ds.sensors)
    ds2 = dataclasses.replace(ds, sensors=sensors)
    # estimated from the data (issue 17): restoring-force stays available, and the
    # estimate is the true (formerly declared) noise within 10 %
    ok, why = reconstructable(ds2)
    assert ok, why
    assert default_likelihood(ds2) == "restoring-force"
    est = {s.name: s for s in prepared(ds2).sensors}["a1"]
    true = {s.name: s for s in ds.sensors}["a1"].noise_rms
    assert est.meta["noise_method"] != "declared"
    assert abs(est.noise_rms / true - 1) < 0.1


def test_restoring_force_builder_leaves_out_noise_dominated_runs(sdof):
    # 0.02 N r.m.s. white force: the response is below 30 x the accelerometer noise PSD
    # everywhere, so the run has no usable band; the levels (and the held-out split) are
    # the two others
    b = LikelihoodBuilder(sdof)
    assert b.kind == "restoring-force"
    np.testing.assert_allclose(b.levels, [0.6, 2.0])
    assert len(b.skipped) == 1 and "band" in next(iter(b.skipped.values()))
    train, test = b.level_split()
    lik, space = b(strip_model_error("linear"), levels=train)
    assert len(lik.runs) == 1 and lik.runs[0].rf.level_rms_n == pytest.approx(0.6)
    # clamp compliance frees a rig parameter: refused by name, pointing to spectral
    spec = add_effect(strip_model_error("linear"), "clamp_compliance")
    with pytest.raises(ParameterError, match="spectral"):
        b(spec)


def test_random_runs_are_not_sine_only(sdof):
    assert not LikelihoodBuilder(sdof).sine_only()
    assert not LikelihoodBuilder(sdof, "spectral").sine_only()


def test_spectral_builder_keeps_every_random_run(sdof):
    b = LikelihoodBuilder(sdof, "spectral", bin_stride=3)
    np.testing.assert_allclose(b.levels, [0.02, 0.6, 2.0])
    lik, _ = b(strip_model_error("linear"), levels=[0, 2])
    assert len(lik.obs_names) == 2


def _component_sine_only(tmp_path):
    """studies/plans/component-isolator-1.toml with only its three 2-s, 10-Hz sine runs
    (the machine test of a component rig: no random run)."""
    doc = tomllib.loads((PLANS / "component-isolator-1.toml").read_text())
    doc["runs"] = [r for r in doc["runs"] if r["type"] == "sine"]
    ds, _ = simulate_plan(Plan.from_dict(doc), tmp_path)
    return ds


def test_sine_only_component_test_uses_its_sine_runs(tmp_path):
    ds = _component_sine_only(tmp_path / "comp")
    assert {r.excitation for r in ds.runs} == {"sine"}
    assert reconstructable(ds) == (True, "")
    assert default_likelihood(ds) == "restoring-force"
    b = LikelihoodBuilder(tmp_path / "comp")
    # every sine run is kept (the 2-s records lose two drive periods at each end)
    assert b.kind == "restoring-force" and b.skipped == {}
    assert b.levels.size == len(ds.runs)
    lik, _ = b(add_effect(as_spec("paper"), "maxwell"))
    assert len(lik.runs) == len(ds.runs)
    tr, te = b.level_split()
    lik_tr, _ = b(as_spec("paper"), tr)
    assert len(lik_tr.runs) == tr.size
    # sine runs only: the evidence is grouped per run (ranking.significant's run rule)
    assert b.sine_only()


def test_data_no_likelihood_can_use_is_an_error_naming_what_each_needs(tmp_path):
    # the force cell's noise undeclared: no restoring force; no random runs, no table
    ds = _component_sine_only(tmp_path / "comp")
    ds = dataclasses.replace(ds, sensors=tuple(
        dataclasses.replace(x, noise_rms=None) if x.name == "f_cell" else x
        for x in ds.sensors))
    ok, why = reconstructable(ds)
    assert not ok and "f_cell" in why
    with pytest.raises(DatasetFormatError, match=r"restoring-force.*f_cell.*random or "
                       r"multisine runs \(spectral\).*modal table"):
        default_likelihood(ds)
    with pytest.raises(ParameterError, match="modal table"):
        LikelihoodBuilder(ds, "modal-table")
    with pytest.raises(ParameterError, match="random runs for the spectral"):
        LikelihoodBuilder(ds, "spectral")


def test_sdof_sine_only_data_without_a_table_is_refused_with_the_reason(tmp_path):
    doc = _plan("cubic_damping", levels=(1.0,), duration=2.0)
    doc["runs"] = [{"type": "sine", "level": 1.0, "frequency_hz": 39.0, "duration_s": 2.0,
                    "sample_rate_hz": 512.0}]
    ds, _ = simulate_plan(Plan.from_dict(doc), tmp_path / "sdof")
    ok, why = reconstructable(ds)
    assert not ok and "no random or multisine runs" in why and "component" in why
    with pytest.raises(DatasetFormatError, match="no random or multisine runs.*modal table"):
        default_likelihood(ds)
    with pytest.raises(ParameterError, match="restoring-force"):
        LikelihoodBuilder(ds, "restoring-force")
