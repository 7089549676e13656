"""``isocal effects``: every registered effect listed with units, bounds and priors."""

from __future__ import annotations

import argparse
import json

import pytest

from calib.cli import effects_cmd
from sim.effects import EFFECTS, get_effect
from sim.errors import ParameterError


def _run(argv, capsys):
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    effects_cmd.register(sub)
    args = p.parse_args(["effects", *argv])
    rc = args.func(args)
    return rc, capsys.readouterr().out


def test_json_lists_every_effect_with_parameters(capsys):
    rc, out = _run(["--json"], capsys)
    assert rc == 0
    data = json.loads(out)
    listed = {d["name"]: d for d in data["effects"]}
    assert set(listed) == set(EFFECTS)
    for name, d in listed.items():
        e = get_effect(name)
        assert [p["name"] for p in d["params"]] == list(e.param_names)
        for p, par in zip(d["params"], e.params, strict=True):
            assert p["unit"] == par.unit and p["prior"]["kind"] == par.prior.kind
            assert len(p["bounds"]) == 2 and p["default"] == par.default
    assert listed["clamp_compliance"]["kind"] == "rig"
    assert listed["berg_friction"]["has_events"] is True
    assert listed["power_law_stiffness"]["params"][0]["strict"] == [True, False]


def test_text_listing_and_composition(capsys):
    rc, out = _run(["maxwell", "--compose", "linear_spring+maxwell+maxwell"], capsys)
    assert rc == 0
    assert "k_m" in out and "N s/m" in out and "log-uniform" in out
    assert "theta = (k_d, k_m, c_m, k_m_2, c_m_2)" in out


def test_unknown_effect_is_a_parameter_error(capsys):
    with pytest.raises(ParameterError) as exc:
        _run(["no_such_effect"], capsys)
    assert exc.value.name == "effect"
    with pytest.raises(ParameterError) as exc:
        _run(["--compose", "linear_spring+clamp_compliance"], capsys)
    assert exc.value.name == "--compose"
