"""One likelihood factory (calib.likelihood.factory): calibrate and the discrepancy loop
share its kind list, its default rule and the restoring-force run selection."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from calib.likelihood import factory
from sim.errors import ParameterError

HIDDEN = Path(__file__).resolve().parents[2] / "calib" / "data" / "hidden" / "hidden-maxwell"


def test_calibrate_and_the_loop_use_the_same_rule_and_kinds():
    from calib.discrepancy import builder, candidates
    from calib.problem import LIKELIHOODS, default_likelihood

    assert default_likelihood is factory.default_kind is builder.default_likelihood
    assert LIKELIHOODS == factory.KINDS
    assert builder.KINDS == candidates.LIKELIHOOD_KINDS == factory.LOOP_KINDS
    assert set(factory.LOOP_KINDS) < set(factory.KINDS)


def test_calibrate_cli_offers_every_kind():
    from calib.cli import calibrate_cmd

    sub = argparse.ArgumentParser().add_subparsers()
    calibrate_cmd.register(sub)
    p = sub.choices["calibrate"]
    act = next(a for a in p._actions if a.dest == "likelihood")
    assert tuple(act.choices) == factory.KINDS


def test_default_kind_follows_the_data():
    assert factory.default_kind("sdof-isolator-1") == "modal-table"   # paper table only
    assert factory.default_kind(HIDDEN) == "restoring-force"          # sensors with noise


def test_rf_selection_keeps_usable_runs_and_refuses_table_data():
    runs, skipped = factory.rf_selection(HIDDEN)
    usable = factory.rf_runs(HIDDEN)
    assert runs and {r.file for r in runs} <= {r.file for r in usable}
    assert len(runs) + len(skipped) == len(usable)
    with pytest.raises(ParameterError, match="reconstructed.*no runs"):
        factory.rf_selection("sdof-isolator-1")
