"""calib.discrepancy.report.verdict: the one-line outcome of a diagnosis -- nothing selected
reads differently at the noise level and above it."""

from calib.discrepancy.ranking import NOISE_LEVEL_ERROR
from calib.discrepancy.report import verdict, write_html


def _d(selected, errors):
    return {"baseline": "paper", "candidates": [], "selected": selected,
            "iterations": [{"model": f"m{i}", "error": e, "elpd": 0.0}
                           for i, e in enumerate(errors)]}


def test_nothing_selected_at_the_noise_level_is_explained():
    v = verdict(_d([], [1.01]))
    assert v.startswith("nothing significant: the baseline explains") and "1.01" in v


def test_nothing_selected_above_the_noise_level_is_an_unexplained_misfit(tmp_path):
    err = 1.5 * NOISE_LEVEL_ERROR
    v = verdict(_d([], [err]))
    assert "above the noise level" in v and f"{err:.3g}" in v
    assert "explains the data" not in v
    page = write_html(_d([], [err]), tmp_path / "r.html").read_text()
    assert "above the noise level" in page


def test_selected_effects_with_the_final_error():
    v = verdict(_d(["maxwell"], [1.36, 1.04]))
    assert v == "maxwell (error 1.04)"


def test_nothing_selected_but_the_first_candidate_fits_to_the_noise():
    d = _d([], [16.2])
    d["candidates"] = [{"effect": "maxwell", "evaluable": True, "screened": False,
                        "delta_elpd": 6.5e6, "delta_elpd_se": 3.6e6, "error_after": 0.957},
                       {"effect": "bouc_wen", "evaluable": True, "error_after": 16.2}]
    v = verdict(d)
    assert "maxwell (ranked first)" in v and "0.957" in v and "16.2" in v
    assert "did not reach its basin" not in v
    d["candidates"][0]["error_after"] = 1.5 * NOISE_LEVEL_ERROR
    assert "a misfit no candidate explains" in verdict(d)
