"""The two-stage discrepancy loop on short virtual-rig records: the screen (2-s cut of
8-s runs) keeps the hidden effect, which is then fitted fully, ranked first and selected;
screened-out candidates are reported but never ranked first or selected; ``screen=False``
is the single-stage loop (each candidate evaluated from the baseline on the full data)."""

import json

import pytest
from _virtual import loop_dataset

from calib.discrepancy.builder import LikelihoodBuilder
from calib.discrepancy.loop import CandidateResult, _rank, diagnose, evaluate_candidate
from calib.discrepancy.report import write_report

FAST = {"n_draws": 200, "n_proposal": 600, "n_starts": 3, "sindy": False,
        "max_iterations": 1, "seed": 0}


@pytest.fixture(scope="module")
def poly(tmp_path_factory):
    return loop_dataset(tmp_path_factory.mktemp("scr"), "polynomial_stiffness", 21,
                        levels=(0.6, 2.0), duration=8.0)


def test_screen_keeps_the_hidden_effect(poly, tmp_path):
    ds, truth = poly
    cands = ["cubic_damping", "quadratic_damping", "polynomial_stiffness"]
    d = diagnose(ds, "linear", candidates=cands, screen_duration_s=2.0, screen_keep=1,
                 **FAST)
    assert d.settings["screen"]["duration_s"] == 2.0
    first = d.candidates[0]
    assert first.effect == "polynomial_stiffness" and not first.screened
    assert d.selected == ["polynomial_stiffness"]
    # screened evidence of the same sign, smaller than the full one (shorter records)
    assert 0 < first.screen_delta_elpd < first.delta_elpd
    assert first.params["k2"] == pytest.approx(truth["k2"], rel=0.2)
    others = d.candidates[1:]
    assert others and all(c.screened and not c.significant for c in others)
    assert all(c.reason.startswith("screened out") for c in others)
    doc = json.loads(write_report(d, tmp_path / "r")[0].read_text())
    assert [c["screened"] for c in doc["candidates"]] == [False] + [True] * len(others)
    assert "screened out" in (tmp_path / "r" / "report.html").read_text()


def test_no_screen_is_the_single_stage_loop(poly):
    ds, _ = poly
    d = diagnose(ds, "linear", candidates=["cubic_damping", "polynomial_stiffness"],
                 screen=False, screen_keep=0, **FAST)
    assert d.settings["screen"] is None
    b = LikelihoodBuilder(ds)
    for c in d.candidates:
        assert not c.screened
        ref = evaluate_candidate(b, d.baseline_fit, c.effect, seed=0, n_draws=200,
                                 n_proposal=600, heldout_before=c.heldout_before)
        assert (c.delta_elpd, c.delta_elpd_se, c.params) == (ref.delta_elpd,
                                                             ref.delta_elpd_se, ref.params)


def test_screened_out_never_ranks_first():
    full = CandidateResult("a", "f", True, delta_elpd=5.0, delta_elpd_se=1.0)
    out = CandidateResult("b", "f", True, delta_elpd=50.0, delta_elpd_se=1.0,
                          screened=True, reason="screened out: test")
    bad = CandidateResult("c", "f", False)
    assert [r.effect for r in _rank([bad, out, full])] == ["a", "b", "c"]
