"""The discrepancy loop's screen: cut records (an in-memory view that keeps every level)
and the keep rule of calib.discrepancy.screen.choose."""

import pickle
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from calib.discrepancy.builder import LikelihoodBuilder, shortened_dataset, strip_model_error
from calib.discrepancy.ranking import LooResult
from calib.discrepancy.screen import ScreenSettings, choose
from calib.posterior import LogPosterior
from sim.dataset import read_dataset
from sim.errors import ParameterError
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

PLANS = Path(__file__).resolve().parents[2] / "studies" / "plans"


@pytest.fixture(scope="module")
def poly(tmp_path_factory):
    doc = tomllib.loads((PLANS / "hidden_polynomial_stiffness.toml").read_text())
    doc["seed"] = 5
    doc["runs"][0]["levels"] = [0.6, 2.0]
    doc["runs"][0]["duration_s"] = 8.0
    doc.setdefault("simulation", {})["oversample"] = 8
    out = tmp_path_factory.mktemp("screen") / "poly"
    simulate_plan(Plan.from_dict(doc), out)
    return out, doc["isolator"]["params"]


def test_cut_view_keeps_prefix_and_levels(poly):
    out, _ = poly
    ds = read_dataset(out)
    cut = shortened_dataset(ds, 2.0)
    for r, c in zip(ds.runs, cut.runs, strict=True):
        n = int(round(2.0 * r.sample_rate_hz))
        assert c.n_samples == n and c.duration_s == pytest.approx(2.0)
        for k in r.data:
            np.testing.assert_array_equal(c.data[k], r.data[k][:n])
        # the level of the whole record (the r.m.s. of the first 2 s differs)
        assert c.level_rms_n == r.level_rms_n
    assert cut.path == ds.path
    with pytest.raises(ParameterError, match="max_duration_s"):
        shortened_dataset(ds, 0.0)


def test_shortened_builder_pickles_and_sees_less_information(poly):
    out, truth = poly
    b = LikelihoodBuilder(out)
    s = b.shortened(2.0)
    assert b.shortened(100.0) is None  # nothing to cut
    np.testing.assert_allclose(s.levels, b.levels)
    assert s.record_seconds() == pytest.approx([2.0] * len(b.record_seconds()))
    s2 = pickle.loads(pickle.dumps(s))  # workers re-read the data set and re-cut it
    assert s2.record_seconds() == s.record_seconds()
    assert s.shortened(4.0) is None  # a cut cannot be lengthened
    # (a 1-s cut may leave a run without a usable band: it is then left out)
    assert all(t == pytest.approx(1.0) for t in s.shortened(1.0).record_seconds())
    # the screen's premise: the log-likelihood gap between the true model and the same
    # model without its hidden k2 grows ~ with the record length (4x here)
    from calib.discrepancy.candidates import add_effect
    spec = add_effect(strip_model_error("linear"), "polynomial_stiffness")
    gaps = []
    for bb in (b, s):
        lik, space = bb(spec)
        lp = LogPosterior(space, lik)
        th = np.array([[truth.get(n, 0.0) for n in space.names]] * 2)
        th[1, space.names.index("k2")] = 0.0
        v = lp.evaluate(th)[0]
        gaps.append(float(v[0] - v[1]))
    assert gaps[1] > 0
    assert 2.0 < gaps[0] / gaps[1] < 8.0, gaps


def _fit(pointwise):
    p = np.asarray(pointwise, float)
    return SimpleNamespace(loo=LooResult(p.sum(), 0.0, p, np.zeros(p.size), 1.0))


def test_choose_keeps_top_and_close_drops_far_and_hopeless():
    rng = np.random.default_rng(0)
    n = 400
    base = rng.normal(0.0, 1.0, n)

    def noise(s):  # zero-sum: each delta below is exactly n x its offset
        x = rng.normal(0.0, s, n)
        return x - x.mean()
    fits = {
        "best": _fit(base + 0.05 + noise(0.1)),       # d ~ 20, se ~ 2
        "close": _fit(base + 0.045 + noise(0.1)),     # ~2 below the best, se ~ 2.8
        "far": _fit(base - 0.2 + noise(0.1)),         # ~100 below: out
        "second": _fit(base + 0.0 + noise(0.01)),     # top 3 whatever its evidence
        "third": _fit(base - 0.001 + noise(0.01)),
        "null": _fit(base - 0.002 + noise(0.01)),     # near the best? no: hopeless
    }
    cur = _fit(base)
    st = ScreenSettings(keep=3, margin=2.0)
    dec = choose(fits, cur, 4.0, st)
    assert set(dec) == set(fits)
    kept = {k for k, v in dec.items() if v.kept}
    # best, close and the next one (top 3); third: 4th, ~20 (7 paired se) below the best
    assert kept == {"best", "close", "second"}
    assert "below the best" in dec["third"].why and "below the best" in dec["far"].why
    assert all(v.kept or v.why.startswith("screened out") for v in dec.values())
    # the screened numbers are the paired delta against the current model
    d_far = float(np.sum(fits["far"].loo.pointwise - base))
    assert dec["far"].delta_elpd == pytest.approx(d_far)
    # a candidate within margin of a best that is itself noise cannot reach significance
    # on 4x the record: only the top `keep` are fitted fully (the no-effect case)
    nulls = {f"n{i}": _fit(base + noise(0.01) - 0.0025) for i in range(8)}
    dn = choose(nulls, cur, 4.0, st)
    assert sum(v.kept for v in dn.values()) == 3
    # a weak real effect (screened z ~ 1.5) stays in even outside the top 3
    weak = dict(nulls)
    for i in range(3):  # three rivals ahead of it, d ~ 5
        weak[f"r{i}"] = _fit(base + 0.0125 + noise(0.1))
    weak["weak"] = _fit(base + 0.0075 + noise(0.1))  # d ~ 3, se ~ 2
    dw = choose(weak, cur, 4.0, st)
    assert dw["weak"].kept and not any(dw[k].kept for k in nulls)
    with pytest.raises(ValueError, match="scale"):
        choose(fits, cur, 0.5, st)
