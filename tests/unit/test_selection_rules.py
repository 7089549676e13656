"""calib.discrepancy.selection: the material-improvement rule on the null and on nested
candidates (Monte Carlo against the chi^2 argument), the model-error allowance (declared
noise 1/3 of the true noise), unreliable PSIS-LOO, ties, and a failing candidate in the
loop (one small virtual-rig diagnose).

The Monte Carlo models are Gaussian linear regressions with a known (declared) noise sd
and a flat prior, whose leave-one-out predictive is exact: N(x_i b_-i, sd^2 / (1 - h_i))
with h_i the leverage; the baseline is y = a + b x, the candidate adds the flexible
columns x^2, x^3, |x| (p = 3); observations come in 6 "levels" of growing amplitude,
and the held-out error is fitted on every other level, as in the loop.
"""

import math

import numpy as np
import pytest
from scipy import stats

from calib.discrepancy import ranking, selection
from calib.discrepancy.ranking import LooResult

N, G, P = 600, 6, 3
AMP = np.array([0.3, 0.5, 0.8, 1.2, 1.6, 2.0])


def _loo(X, y, sd):
    """Exact LOO pointwise elpd and normalised residuals of least squares (known sd)."""
    inv = np.linalg.inv(X.T @ X)
    r = y - X @ (inv @ X.T @ y)
    h = np.einsum("ij,jk,ik->i", X, inv, X)
    return -0.5 * np.log(2 * np.pi * sd**2 / (1 - h)) - 0.5 * r**2 / ((1 - h) * sd**2), r / sd


def _case(rng, *, s_true=1.0, b=0.0, sd=1.0):
    """One data set and the loop's evidence for the candidate: (d, se, decide kwargs)."""
    g = np.repeat(np.arange(G), N // G)
    x = rng.uniform(-1, 1, N) * AMP[g]
    X0 = np.column_stack([np.ones(N), x])
    X1 = np.column_stack([X0, x**2, x**3, np.abs(x)])
    y = 1.0 + 2.0 * x + b * x**3 + rng.normal(0.0, s_true, N)
    e0, r0 = _loo(X0, y, sd)
    e1, r1 = _loo(X1, y, sd)
    dd = e1 - e0
    tr = g % 2 == 0

    def heldout(X):
        beta = np.linalg.lstsq(X[tr], y[tr], rcond=None)[0]
        return math.sqrt(np.mean(((y - X @ beta)[~tr] / sd) ** 2))

    errs = {"all": math.sqrt(np.mean(r0**2)),
            **{f"level{k}": math.sqrt(np.mean(r0[g == k] ** 2)) for k in range(G)}}
    kw = dict(error_before=errs["all"], error_after=math.sqrt(np.mean(r1**2)),
              errors_before=errs, heldout_before=heldout(X0), heldout_after=heldout(X1),
              p=P, n_eff=N)
    return float(dd.sum()), math.sqrt(N * np.var(dd)), kw


# ---- 1. material improvement ------------------------------------------------------

def test_null_error_fall_is_the_chi2_quantile():
    # e_after / e_before = sqrt(1 - chi2_p / N) for least squares on a correct baseline
    for p, n in ((1, 200), (3, 1000), (5, 50)):
        x = stats.chi2.ppf(0.999, p) / n
        assert selection.null_error_fall(p, n) == pytest.approx(1 - math.sqrt(1 - x))
        assert selection.null_error_fall(p, n) == pytest.approx(x / 2, rel=0.1 + x)
    assert selection.material_threshold(3, 10**6) == selection.MATERIAL_FALL
    assert selection.material_threshold(3, 100) > 0.05  # few observations: more needed


def test_nested_null_candidate_lowers_the_error_by_p_over_2n_and_rarely_materially():
    """Monte Carlo of a nested candidate on a correct baseline (any noise scale): the
    relative fall of e^2 averages p / N (Cochran: chi^2 falls by chi^2_p), and the fall of
    e exceeds the threshold in ~0.1 % (at most 0.4 % of 4000)."""
    rng = np.random.default_rng(11)
    n, reps = 300, 4000
    thr = selection.material_threshold(P, n)
    falls, sq = [], []
    for i in range(reps):
        x = rng.uniform(-1, 1, n)
        X0 = np.column_stack([np.ones(n), x])
        X1 = np.column_stack([X0, x**2, x**3, np.abs(x)])
        y = 1 + 2 * x + rng.normal(0, 3.0 if i % 2 else 1.0, n)  # scale-free
        r0 = y - X0 @ np.linalg.lstsq(X0, y, rcond=None)[0]
        r1 = y - X1 @ np.linalg.lstsq(X1, y, rcond=None)[0]
        e0, e1 = math.sqrt(np.mean(r0**2)), math.sqrt(np.mean(r1**2))
        falls.append(selection.relative_fall(e0, e1))
        sq.append(1 - e1**2 / e0**2)
    # E[chi2_p / chi2_(n-2)] ~ p / (n - 4): sd of the mean ~ sqrt(2 p) / n / sqrt(reps)
    assert np.mean(sq) == pytest.approx(P / (n - 4), rel=0.05)
    assert np.mean(np.asarray(falls) > thr) <= 0.004


def test_material_effect_passes_and_immaterial_high_snr_evidence_does_not():
    # nested candidate with a real effect (b = 2: ~ 14 % error fall): adopted always
    rng = np.random.default_rng(3)
    hits = [selection.decide(d, se, **kw) for d, se, kw in
            (_case(rng, b=2.0) for _ in range(50))]
    assert all(h["significant"] and h["material"] for h in hits)
    assert np.mean([h["error_fall"] for h in hits]) > 0.1
    # the issue's real-data cases: significant by ELPD, error unchanged to 4 digits / at
    # the noise already -> not adopted, and the row says why
    for eb, ea in ((1.2345, 1.2344), (1.01, 1.005)):
        out = selection.decide(5.0, 0.9, error_before=eb, error_after=ea,
                               errors_before={"all": eb}, heldout_before=None,
                               heldout_after=None, p=4, n_eff=5000)
        assert ranking.significant(5.0, 0.9, eb, ea) and not out["significant"]
        assert "immaterial" in out["reason"]
    # the held-out error must fall materially too
    out = selection.decide(500.0, 20.0, error_before=2.0, error_after=1.0,
                           errors_before={"all": 2.0}, heldout_before=2.1,
                           heldout_after=2.09, p=2, n_eff=5000)
    assert not out["significant"] and "held-out" in out["reason"]


# ---- 3. model-error allowance ------------------------------------------------------

def test_declared_noise_a_third_of_the_true_noise():
    """White misfit at 3x the declared noise everywhere: nothing selected (<= 1 %); with
    a hidden x^3 effect: still found (>= 98 %); at an effect on the detection edge the
    decision equals the one with the noise declared right (>= 97 %)."""
    rng = np.random.default_rng(5)
    null = [_case(rng, s_true=3.0) for _ in range(300)]
    assert all(kw["error_before"] > 2.5 for _, _, kw in null)
    # the floor: the least misfitting of 6 levels of 100 (chi^2_100 / 100 >= ~0.6)
    assert all(selection.error_allowance(kw["errors_before"]) > 5 for _, _, kw in null)
    assert np.mean([selection.decide(d, se, **kw)["significant"] for d, se, kw in null]) \
        <= 0.01
    found = [selection.decide(d, se, **kw)["significant"]
             for d, se, kw in (_case(rng, s_true=3.0, b=2.0) for _ in range(100))]
    assert np.mean(found) >= 0.98
    # an effect at the detection edge: the same data with the noise declared right, and
    # with it declared a third: the allowance gives the right-noise decision (the plain
    # rule would not: its min_elpd is met 9x too easily), and on s^2 = 9 the scaled
    # evidence is the right-noise evidence (exact for this linear-Gaussian model)
    agree, plain, right_rate = 0, 0, 0
    for _ in range(200):
        st = rng.bit_generator.state
        d, se, kw = _case(rng, s_true=3.0, b=1.0)
        rng.bit_generator.state = st
        dr, ser, kwr = _case(rng, s_true=3.0, b=1.0, sd=3.0)  # same data, right noise
        assert selection.error_allowance(kwr["errors_before"]) == 1.0
        assert selection.scaled_evidence(d, se, 9.0, P)[0] == pytest.approx(dr, abs=0.2)
        right = selection.decide(dr, ser, **kwr)["significant"]
        agree += selection.decide(d, se, **kw)["significant"] == right
        plain += ranking.significant(d, se, kw["error_before"], kw["error_after"])
        right_rate += ranking.significant(dr, ser, kwr["error_before"], kwr["error_after"])
    assert agree / 200 >= 0.97
    assert plain / 200 >= right_rate / 200 + 0.05


def test_allowance_scales_evidence_only_for_a_flat_large_misfit():
    flat = {"all": 9.1, "run1": 9.0, "run2": 9.3}
    assert selection.error_allowance(flat) == pytest.approx(81.0)
    # structured: large where the effect acts, at the noise elsewhere -> no allowance
    assert selection.error_allowance({"all": 6.0, "low": 1.05, "high": 8.4}) == 1.0
    assert selection.error_allowance({"all": 1.1}) == 1.0
    # the real-data case: 5.0 +- 0.9 at error 9x noise everywhere is below 0
    out = selection.decide(5.0, 0.9, error_before=9.1, error_after=8.0,
                           errors_before=flat, heldout_before=None, heldout_after=None,
                           p=4, n_eff=5000)
    assert out["delta_elpd_scaled"] == pytest.approx(5.0 / 81 - 2 * (1 - 1 / 81))
    assert not out["significant"] and "allowance" in out["reason"]
    # sine-only per-run gains are scaled too: [6, 7] at 3x noise no longer pass
    kw = dict(error_before=3.0, error_after=2.0, heldout_before=None,
              heldout_after=None, p=2, n_eff=500, gains=[6.0, 7.0])
    assert selection.decide(13.0, 6.0, errors_before={"all": 1.0}, **kw)["significant"]
    assert not selection.decide(13.0, 6.0, errors_before={"all": 3.0, "a": 3.0},
                                **kw)["significant"]


# ---- 2. sound importance weights -------------------------------------------------

def test_unreliable_loo_is_judged_on_the_heldout_error_or_reported():
    n = 2000
    k = np.full(n, 0.2)
    bad = k.copy()
    bad[:120] = 0.9  # the issue's 120 bad Pareto k values
    assert selection.loo_reliable(k, bad) == (False, pytest.approx(0.06))
    assert selection.loo_reliable(k, k)[0]
    kw = dict(error_before=2.0, error_after=1.2, errors_before={"all": 2.0}, p=2,
              n_eff=n, pareto_k=bad)
    out = selection.decide(500.0, 20.0, heldout_before=None, heldout_after=None, **kw)
    assert out["status"] == "unreliable" and not out["significant"]
    assert "no held-out" in out["reason"]
    out = selection.decide(500.0, 20.0, heldout_before=2.1, heldout_after=1.3, **kw)
    assert out["status"] == "unreliable" and out["significant"]
    out = selection.decide(500.0, 20.0, heldout_before=2.1, heldout_after=2.095, **kw)
    assert not out["significant"]
    # the same evidence with sound weights: the usual rule
    kw["pareto_k"] = k
    assert selection.decide(500.0, 20.0, heldout_before=None, heldout_after=None,
                            **kw)["status"] == "ok"


def test_psis_flags_an_influential_point():
    """arviz's Pareto k on draws where one observation dominates the posterior is > 0.7
    there, and loo_reliable counts it (1 of 20 points: 5 % > 1 %)."""
    rng = np.random.default_rng(2)
    y = rng.normal(0, 1, 20)
    y[0] = 15.0  # an outlier: its LOO weights 1 / p(y_0 | mu) vary by e^(15 sd(mu))
    mu = rng.normal(y.mean(), 1 / math.sqrt(20), 4000)
    ll = stats.norm.logpdf(y[None, :], mu[:, None], 1.0)
    r = ranking.loo(ll)
    assert r.pareto_k[0] > selection.BAD_K
    assert not selection.loo_reliable(r.pareto_k)[0]


# ---- 5. ties ----------------------------------------------------------------------

class _Row:
    def __init__(self, effect, family, pointwise, base, significant=True):
        self.effect, self.family, self.evaluable, self.screened = effect, family, True, False
        self.significant = significant
        half = pointwise.size // 2
        self.fit = type("F", (), {"loo": LooResult(pointwise.sum(), 0, pointwise,
                                                   np.zeros_like(pointwise), 1),
                                  "info": {"obs_sizes": [half, pointwise.size - half]},
                                  "errors": {"all": 1.0, "low": 1.0, "high": 1.0}})()
        self.delta_elpd = float(np.sum(pointwise - base))


def test_ties_within_two_paired_se_with_what_separates_them():
    rng = np.random.default_rng(4)
    base = rng.normal(-1, 0.1, 500)
    a = base + 0.2 + rng.normal(0, 0.05, 500)
    b = a + rng.normal(0, 0.05, 500)        # same gain: within noise of a ...
    b[250:] += 0.02                         # ... but better on the "high" observable
    b[:250] -= 0.02                         # and worse on the "low" one
    c = base + 0.05 + rng.normal(0, 0.05, 500)  # far below
    rows = sorted([_Row("power_law_stiffness", "power_law_stiffness", a, base),
                   _Row("bouc_wen", "bouc_wen", b, base), _Row("cubic_damping",
                   "cubic_damping", c, base)], key=lambda r: -r.delta_elpd)
    t = selection.find_ties(rows)
    assert len(t) == 1 and set(t[0]["models"]) == {"power_law_stiffness", "bouc_wen"}
    assert t[0]["gap"] <= 2 * t[0]["se"] and "loop area" in t[0]["separate_by"]
    by = {o["observable"]: o for o in t[0]["by_observable"]}
    assert sum(o["gap"] for o in by.values()) == pytest.approx(t[0]["gap"])
    # bouc_wen (b) leads on "high" by 250 x 0.02 = 5 (se ~ sqrt(250 * 2) 0.05 ~ 1.1),
    # the power law on "low" by as much: the per-observable gaps show where they differ
    sign = 1 if t[0]["models"][0] == "bouc_wen" else -1
    assert sign * by["high"]["gap"] > 3 * by["high"]["se"]
    assert -sign * by["low"]["gap"] > 3 * by["low"]["se"]
    for r in rows:
        r.significant = False
    assert selection.find_ties(rows) == []  # nothing adopted: no tie to report


# ---- 4. a failing candidate in the loop ---------------------------------------------

@pytest.fixture(scope="module")
def poly(tmp_path_factory):
    import tomllib
    from pathlib import Path

    from sim.virtual_rig import simulate_plan
    from sim.virtual_rig.plan import Plan

    plans = Path(__file__).resolve().parents[2] / "studies" / "plans"
    doc = tomllib.loads((plans / "hidden_polynomial_stiffness.toml").read_text())
    doc["seed"] = 5
    doc["runs"][0]["levels"] = [0.6, 2.0]
    doc["runs"][0]["duration_s"] = 8.0
    doc.setdefault("simulation", {})["oversample"] = 8
    out = tmp_path_factory.mktemp("selection") / "poly"
    simulate_plan(Plan.from_dict(doc), out)
    return out


def test_failing_candidate_is_reported_and_the_loop_goes_on(poly, monkeypatch):
    from calib.discrepancy import loop

    real = loop.add_effect

    def add_effect(spec, cand):
        if cand.name == "cubic_damping":
            raise RuntimeError("boom in its fit")
        return real(spec, cand)

    monkeypatch.setattr(loop, "add_effect", add_effect)
    d = loop.diagnose(poly, "linear", candidates=["polynomial_stiffness", "cubic_damping",
                                                  "quadratic_damping"],
                      max_iterations=1, n_draws=200, n_proposal=800, n_starts=2,
                      sindy=False, screen=False)
    rows = {r["effect"]: r for r in d.to_dict()["rounds"][0]}
    assert rows["cubic_damping"]["status"] == "failed"
    assert "boom in its fit" in rows["cubic_damping"]["reason"]
    assert rows["quadratic_damping"]["status"] in ("ok", "unreliable")
    # the hidden effect is still found, through the new rules, with their numbers
    assert d.selected == ["polynomial_stiffness"]
    sel = rows["polynomial_stiffness"]["selection"]
    assert sel["material"] and sel["error_fall"] > sel["threshold"]
    assert isinstance(d.to_dict()["ties"], list)
    # the tie record on real fits (forced: any gap counts): per-run gaps sum to the gap
    t = selection.find_ties(d.rounds[0], k=1e12)
    assert [x["models"] for x in t] == [["polynomial_stiffness", "quadratic_damping"]]
    by = t[0]["by_observable"]
    assert len(by) >= 2 and sum(o["gap"] for o in by) == pytest.approx(t[0]["gap"])


def test_cli_prints_ties_and_where_they_differ():
    from calib.cli.diagnose_cmd import tie_lines

    tie = {"round": 1, "models": ["power_law_stiffness", "bouc_wen"], "gap": 1.0, "se": 2.0,
           "separate_by": "the loop area at the lowest level",
           "by_observable": [{"observable": "run1", "gap": -5.0, "se": 1.0},
                             {"observable": "run2", "gap": 1.0, "se": 1.0}]}
    out = "\n".join(tie_lines([tie]))
    assert "tie (round 1): power_law_stiffness and bouc_wen" in out
    assert "loop area" in out and "run1: bouc_wen fits better (5.0 +- 1.0)" in out
    assert "run2:" not in out  # within 2 se: no lean


def test_report_rows_show_failed_and_unreliable(tmp_path):
    from calib.discrepancy.report import write_html

    d = {"baseline": "linear", "selected": [],
         "iterations": [{"model": "linear", "error": 1.5, "elpd": 0.0}],
         "candidates": [
             {"effect": "bouc_wen", "evaluable": True, "status": "unreliable",
              "delta_elpd": 5.0, "delta_elpd_se": 0.9, "error_after": 1.5,
              "reason": "LOO unreliable (6.0 % of points Pareto k > 0.7)"},
             {"effect": "cubic_damping", "evaluable": False, "status": "failed",
              "reason": "RuntimeError: boom in its fit"}]}
    page = write_html(d, tmp_path / "r.html").read_text()
    assert "bouc_wen</b> (unreliable)" in page and "cubic_damping</b> (failed)" in page
    assert "boom in its fit" in page and "Pareto k" in page
