"""Virtual-rig plans: validation errors name the plan file and the field; expansion; model."""

import copy
import math

import numpy as np
import pytest

from sim.errors import DatasetFormatError
from sim.virtual_rig import Plan, build_model, linear_modes, load_plan


def sdof_plan(**over):
    d = {
        "name": "p", "seed": 1,
        "rig": {"kind": "sdof", "m1_kg": 1.33},
        "isolator": {"effects": ["linear_spring", "viscous_damper", "power_law_stiffness"],
                     "params": {"k_d": 81e3, "c": 44.6, "alpha": 2.0, "gamma": 5e8}},
        "sensors": [{"name": "f1", "quantity": "force", "at": "m1", "noise_rms": 1e-4},
                    {"name": "a1", "quantity": "acceleration", "at": "m1",
                     "noise_rms": 2e-3}],
        "runs": [{"type": "random", "level": 0.1, "duration_s": 4.0,
                  "sample_rate_hz": 2048.0, "band_hz": [0.0, 1024.0]}],
    }
    d.update(over)
    return d


def mdof_plan():
    d = sdof_plan()
    d["rig"] = {"kind": "mdof", "m1_kg": 1.33,
                "beam": {"length_m": 0.67, "width_m": 0.1, "thickness_m": 0.00956,
                         "youngs_modulus_pa": 70e9, "density_kg_m3": 2700.0,
                         "boundary": "clamped-clamped"},
                "m2": {"mass_kg": 6.7, "location_m": 0.335},
                "isolator": {"location_m": 0.335}}
    d["model"] = {"n_elements": 4, "reduction": "rotations", "zeta_beam": 0.01}
    return d


def error_of(doc):
    with pytest.raises(DatasetFormatError) as ei:
        Plan.from_dict(doc)
    return ei.value


@pytest.mark.parametrize("field,value,expect", [
    ("k_d", -1.0, "[0, inf"),
    ("alpha", 1.0, "(1, inf"),
    ("alpha", 0.5, "(1, inf"),
    ("c", -3.0, "[0, inf"),
])
def test_out_of_bounds_parameter_names_the_field(field, value, expect):
    d = sdof_plan()
    d["isolator"]["params"][field] = value
    e = error_of(d)
    assert e.file == "plan.toml"
    assert e.field == f"isolator.params.{field}"
    assert expect in e.expected and e.got == value


def test_unknown_effect_lists_the_registry():
    d = sdof_plan()
    d["isolator"]["effects"][2] = "power_law"
    e = error_of(d)
    assert e.field == "isolator.effects[3]" and e.got == "power_law"
    for valid in ("linear_spring", "power_law_stiffness", "bouc_wen", "clamp_compliance"):
        assert valid in e.expected


def test_unknown_and_missing_parameters():
    d = sdof_plan()
    d["isolator"]["params"]["beta"] = 1.0
    e = error_of(d)
    assert e.field == "isolator.params.beta"
    assert all(n in e.expected for n in ("k_d", "c", "alpha", "gamma"))
    d = sdof_plan()
    del d["isolator"]["params"]["gamma"]
    e = error_of(d)
    assert e.field == "isolator.params.gamma" and "true value" in e.expected


def test_sample_rate_below_twice_the_band_names_the_rate():
    d = sdof_plan()
    d["runs"][0]["band_hz"] = [0.0, 1500.0]
    e = error_of(d)
    assert e.field == "runs[1].sample_rate_hz" and "3000" in e.expected


@pytest.mark.parametrize("path,field", [
    (("rig", "kind"), "rig.kind"),
    (("runs", 0, "sample_rate_hz"), "runs[1].sample_rate_hz"),
    (("runs", 0, "duration_s"), "runs[1].duration_s"),
    (("sensors", 1, "noise_rms"), "sensors[2].noise_rms"),
    (("seed",), "seed"),
    (("isolator", "params"), "isolator.params"),
])
def test_missing_required_key_is_named(path, field):
    d = sdof_plan()
    node = d
    for k in path[:-1]:
        node = node[k]
    del node[path[-1]]
    assert error_of(d).field == field


def test_typo_key_is_an_error_not_metadata():
    d = sdof_plan()
    d["runs"][0]["duraton_s"] = 4.0
    e = error_of(d)
    assert e.field == "runs[1].duraton_s" and "duration_s" in e.expected


def test_sine_above_the_anti_alias_passband_is_refused():
    d = sdof_plan()
    d["runs"] = [{"type": "sine", "level": 0.1, "frequency_hz": 900.0, "duration_s": 1.0,
                  "sample_rate_hz": 2048.0}]
    e = error_of(d)
    assert e.field == "runs[1].frequency_hz" and "819.2" in e.expected


def test_sensor_rules_of_each_kind():
    d = sdof_plan()
    d["sensors"].append({"name": "ab", "quantity": "acceleration", "at": "base",
                         "noise_rms": 0.0})
    assert error_of(d).field == "sensors[3].at"
    d = sdof_plan()
    d["sensors"] = d["sensors"][1:]
    assert error_of(d).field == "sensors"  # no force on m1
    d = sdof_plan()
    d["isolator"]["effects"].append("clamp_compliance")
    d["isolator"]["params"]["k_r"] = 1e4
    assert error_of(d).field == "isolator.effects"  # rig effect outside mdof


def test_levels_expand_to_one_run_each_with_distinct_files():
    d = sdof_plan()
    d["runs"][0].pop("level")
    d["runs"][0]["levels"] = [0.0128, 0.0862, 0.8842]
    p = Plan.from_dict(d)
    assert [r.level for r in p.runs] == [0.0128, 0.0862, 0.8842]
    assert len({r.file for r in p.runs}) == 3
    assert all(r.source == 1 and r.duration_s == 4.0 for r in p.runs)
    d["runs"][0]["level"] = 0.1
    assert error_of(d).field == "runs[1].level"  # level and levels


def test_plan_file_name_is_the_error_file(tmp_path):
    f = tmp_path / "my-plan.toml"
    f.write_text('name = "x"\nseed = 1\n[rig]\nkind = "sdof"\nm1_kg = -1.0\n')
    with pytest.raises(DatasetFormatError) as ei:
        load_plan(f)
    assert ei.value.file == str(f) and ei.value.field == "rig.m1_kg"


def test_sdof_linear_modes_are_the_textbook_values():
    p = Plan.from_dict(sdof_plan())
    _, st = build_model(p)
    m = linear_modes(st, 81e3, 44.6)
    wn = math.sqrt(81e3 / 1.33)
    assert m["natural_frequencies_hz"] == pytest.approx([wn / (2 * math.pi)], rel=1e-12)
    assert m["damping_ratios"] == pytest.approx([44.6 / (2 * math.sqrt(81e3 * 1.33))],
                                                rel=1e-12)


def test_clamp_compliance_lowers_the_mdof_frequencies_towards_pinned():
    base = Plan.from_dict(mdof_plan())
    d = mdof_plan()
    d["isolator"]["effects"].append("clamp_compliance")
    d["isolator"]["params"]["k_r"] = 2e3
    soft = Plan.from_dict(d)
    rig, st = build_model(soft)
    assert rig.k_r0 == 2e3 and rig.k_rL == 2e3 and math.isinf(rig.k_t0)
    f0 = np.array(linear_modes(build_model(base)[1], 81e3, 44.6)["undamped_frequencies_hz"])
    f1 = np.array(linear_modes(st, 81e3, 44.6)["undamped_frequencies_hz"])
    assert np.all(f1 < f0)
    d2 = copy.deepcopy(mdof_plan())
    d2["rig"]["beam"]["boundary"] = "pinned-pinned"
    fp = np.array(linear_modes(build_model(Plan.from_dict(d2))[1], 81e3,
                               44.6)["undamped_frequencies_hz"])
    assert np.all(f1 > fp)  # between pinned and clamped
