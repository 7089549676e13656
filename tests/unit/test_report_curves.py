"""calib.discrepancy.curves: the report's model-against-data curves, on the bundled
hidden-maxwell set at its known truth (no fitting).

At the true model (linear + Maxwell) the residuals must be noise: mean |z|^2 and the
time-domain residual's r.m.s. in noise sd units near 1, few bands above the noise limit,
the measured effective f_n / zeta within their sd (plus the measured motion's small
errors-in-variables bias) of the model's. Without the Maxwell
element (k_d, c at the truth) the misfit must show where it is: bands above the noise near
the resonance (~40 Hz) at the highest level. A linear model's effective f_n / zeta are
sqrt(k_d / m1) / 2 pi and c / (2 sqrt(k_d m1)) exactly. band_excess: false-alarm rate p
under the noise law (Monte Carlo).
"""

import json
import math

import numpy as np
import pytest

from calib.discrepancy.curves import band_excess, model_curves

M1 = 1.33  # kg, hidden-maxwell's rig.m1_kg


def _truth():
    from importlib.resources import files
    t = json.loads((files("calib") / "data" / "hidden" / "hidden-maxwell.truth.json")
                   .read_text())
    return t["isolator"]["params"]


@pytest.fixture(scope="module")
def curves():
    p = _truth()
    d = {"baseline": "linear", "selected": ["maxwell"],
         "baseline_params": {"k_d": p["k_d"], "c": p["c"]}, "final_params": dict(p),
         "settings": {"likelihood": "restoring-force", "dataset": "hidden-maxwell"}}
    return model_curves(d)


def test_true_model_residuals_are_noise(curves):
    assert curves.models == {"baseline": "linear", "selected": "linear + maxwell"}
    assert len(curves.runs) >= 3
    for rc in curves.runs:
        n = rc.z2["selected"].size
        # mean of n Exp(1) values: sd 1 / sqrt(n) (~0.015 here); 5 sd + leakage slack
        assert np.mean(rc.z2["selected"]) == pytest.approx(1.0, abs=5 / math.sqrt(n) + 0.02)
        # the time-domain residual in units of the noise sd derived from S_k
        r = rc.resid["selected"]
        assert np.sqrt(np.mean(r**2)) == pytest.approx(1.0, abs=0.06)
        _, _, _, ex = band_excess(rc.f_bins, rc.z2["selected"], 40, 1e-3)
        assert ex.sum() <= 2


def test_missing_maxwell_shows_near_resonance(curves):
    top = curves.runs[-1]
    assert top.level_rms_n == max(rc.level_rms_n for rc in curves.runs)
    fc, mean, thr, ex = band_excess(top.f_bins, top.z2["baseline"], 40, 1e-3)
    assert ex.sum() >= 3
    # the worst band within the rig's resonance region (f_n ~ 39.7 Hz)
    assert 30.0 < fc[np.argmax(mean / thr)] < 50.0
    assert np.mean(top.z2["baseline"]) > np.mean(top.z2["selected"]) + 0.1


def test_effective_properties(curves):
    p = _truth()
    tr = curves.trend
    assert tr.quantity == "f_n/zeta"
    assert np.all(np.diff(tr.levels) > 0)
    base = tr.model["baseline"]
    f_lin = math.sqrt(p["k_d"] / M1) / (2 * math.pi)
    z_lin = p["c"] / (2 * math.sqrt(p["k_d"] * M1))
    np.testing.assert_allclose(base["f_n"], f_lin, rtol=1e-9)
    np.testing.assert_allclose(base["zeta"], z_lin, rtol=1e-9)
    m, s = tr.measured, tr.model["selected"]
    assert np.all(m["f_sd"] > 0) and np.all(m["zeta_sd"] > 0)
    # within their sd plus the errors-in-variables bias of the measured motion (curves
    # module doc: 0.1-0.2 % of zeta at the truth, several sd at 2 N)
    assert np.all(np.abs(m["f_n"] - s["f_n"]) < 4 * m["f_sd"] + 1e-4 * s["f_n"])
    assert np.all(np.abs(m["zeta"] - s["zeta"]) < 4 * m["zeta_sd"] + 3e-3 * s["zeta"])
    # that bias is small against what the plot is for (level trends of percents)
    assert np.all(np.abs(m["zeta"] - s["zeta"]) < 0.01 * s["zeta"])


def test_band_excess_false_alarm_rate():
    rng = np.random.default_rng(5)
    f = np.linspace(10.0, 200.0, 4000)
    hits = total = 0
    for _ in range(200):
        _, mean, thr, ex = band_excess(f, rng.exponential(1.0, f.size), 40, 0.01)
        hits += int(ex.sum())
        total += ex.size
    # binomial(8000, 0.01): 80 +- 8.9
    assert 80 - 4 * 8.9 < hits < 80 + 4 * 8.9
    z2 = rng.exponential(1.0, f.size)
    z2[(f > 50) & (f < 60)] *= 2.0
    fc, _, _, ex = band_excess(f, z2, 40, 1e-3)
    assert np.all(ex[(fc > 51) & (fc < 59)])


def test_spectral_curves_are_the_frf_model():
    """Spectral likelihood: the baseline curve is the s.d.o.f. accelerance
    -w^2 / (k_d - m1 w^2 + i w c) exactly; the true model's residuals are near the noise,
    the baseline's far above it around the resonance."""
    p = _truth()
    d = {"baseline": "linear", "selected": ["maxwell"],
         "baseline_params": {"k_d": p["k_d"], "c": p["c"]}, "final_params": dict(p),
         "settings": {"likelihood": "spectral", "dataset": "hidden-maxwell",
                      "likelihood_options": {"band_hz": [20.0, 80.0], "bin_stride": 3}}}
    c = model_curves(d)
    assert c.likelihood == "spectral" and c.trend.measured is None
    np.testing.assert_allclose(c.trend.model["baseline"]["f_n"],
                               math.sqrt(p["k_d"] / M1) / (2 * math.pi), rtol=1e-3)
    assert len(c.runs) == 5
    for rc in c.runs:
        w = 2 * np.pi * rc.f_hz
        h = -(w**2) / (p["k_d"] - M1 * w**2 + 1j * w * p["c"])
        np.testing.assert_allclose(rc.model["baseline"], h, rtol=1e-9)
        assert rc.unit == "(m/s²)/N"
        assert np.mean(rc.z2["selected"]) < 1.3
        assert np.mean(rc.z2["baseline"]) > 10
    fc, mean, thr, ex = band_excess(c.runs[-1].f_bins, c.runs[-1].z2["baseline"], 30)
    assert 30.0 < fc[np.argmax(mean)] < 50.0


def test_report_embeds_the_curves_or_says_why(curves, tmp_path):
    from calib.discrepancy.report import write_html, write_report

    p = _truth()
    d = {"baseline": "linear", "selected": ["maxwell"], "candidates": [
        {"effect": "maxwell", "delta_elpd": 3600.0, "delta_elpd_se": 580.0,
         "significant": True, "evaluable": True}],
         "iterations": [{"model": "linear", "error": 1.09, "elpd": 0.0},
                        {"model": "linear + maxwell", "error": 1.0, "elpd": 1.0}],
         "baseline_params": {"k_d": p["k_d"], "c": p["c"]}, "final_params": dict(p),
         "settings": {"likelihood": "restoring-force", "dataset": "hidden-maxwell",
                      "k_se": 3.0, "min_elpd": 4.0}}
    page = write_html(d, tmp_path / "r.html", curves).read_text()
    n_img = page.count('<img src="data:image/png;base64,')
    # residual spectra + one per run + f_n/zeta trend + ranking + error history
    assert n_img == 1 + len(curves.runs) + 3
    assert "bands above noise" in page and "Model curves not available" not in page
    # without a data set to rebuild the likelihood: the report, and the reason
    d2 = {**d, "settings": {**d["settings"], "dataset": "no-such-dataset"}}
    _, page2 = write_report(d2, tmp_path / "x")
    doc = page2.read_text()
    assert "Model curves not available" in doc and "no-such-dataset" in doc
    assert doc.count('<img src="data:image/png;base64,') == 2  # ranking, error history


def test_modal_table_trend_is_the_table_against_the_model(tmp_path):
    """Paper data (Table 2, s.d.o.f. isolator 1): measured points are the table's mode-1
    rows; a linear model's first mode is sqrt(k_d / m1) / 2 pi (its damping ratio
    c / (2 sqrt(k_d m1)) to the small shift of the damped peak)."""
    from calib.discrepancy.builder import LikelihoodBuilder
    from calib.discrepancy.report import write_html

    k, c = 81095.4, 20.0
    d = {"baseline": "linear", "selected": [], "baseline_params": {"k_d": k, "c": c},
         "candidates": [], "iterations": [{"model": "linear", "error": 5.0, "elpd": 0.0}],
         "settings": {"likelihood": "modal-table", "dataset": "sdof-isolator-1"}}
    cv = model_curves(d)
    assert cv.runs == [] and cv.trend is not None
    t = LikelihoodBuilder("sdof-isolator-1", "modal-table").dataset.modal
    np.testing.assert_allclose(cv.trend.measured["f_n"], np.asarray(t.frequency_hz))
    np.testing.assert_allclose(cv.trend.measured["zeta"], np.asarray(t.damping_ratio))
    base = cv.trend.model["baseline"]
    np.testing.assert_allclose(base["f_n"], math.sqrt(k / M1) / (2 * math.pi), rtol=1e-3)
    np.testing.assert_allclose(base["zeta"], c / (2 * math.sqrt(k * M1)), rtol=1e-2)
    page = write_html(d, tmp_path / "r.html", cv).read_text()
    assert page.count('<img src="data:image/png;base64,') == 2  # trend, error history

