"""Default priors from the data (issue 17 item 3): the linear scales of a data set
(sim.measure.linear_scales), the log-normal prior kind, the effects' data-scaled priors
(sim.effects.scaling via Effect.scaled_prior), calib.likelihood.data_priors and the
bound warning (calib.diagnostics.bound_warnings).

Truth comes from the virtual-rig plans written here (a linear s.d.o.f. rig at the paper's
and at 100x its stiffness and damping, m1 declared or not, and a component test).
"""

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import calib
from calib.diagnostics import IsocalBoundWarning, bound_warnings
from calib.discrepancy.builder import LikelihoodBuilder
from calib.discrepancy.candidates import add_effect
from calib.likelihood.data_priors import scale_to_data
from calib.models import builtin_spec, parse_model_spec
from calib.priors import make_prior
from calib.space import ParameterSpace
from sim.effects import Param, Prior
from sim.measure.linear_scales import data_scales
from sim.virtual_rig import simulate_plan

M1 = 1.33


def _sdof_plan(k, c, name):
    fs = 2048.0 if k < 1e6 else 8192.0
    lv = k / 81e3  # the same deflections at every stiffness
    return {"name": name, "seed": 3,
            "rig": {"kind": "sdof", "m1_kg": M1, "isolator": {"name": "linear"}},
            "isolator": {"effects": ["linear_spring", "viscous_damper"],
                         "params": {"k_d": k, "c": c}},
            "sensors": [{"name": "f1", "quantity": "force", "at": "m1",
                         "noise_rms": 1e-3 * lv},
                        {"name": "a1", "quantity": "acceleration", "at": "m1",
                         "noise_rms": 2e-3}],
            "runs": [{"type": "random", "levels": [0.1 * lv, 1.0 * lv], "duration_s": 4.0,
                      "sample_rate_hz": fs, "band_hz": [0.0, 0.45 * fs]}]}


COMPONENT = {
    "name": "component", "seed": 9,
    "rig": {"kind": "component", "isolator": {"name": "damper"}},
    "isolator": {"effects": ["linear_spring", "viscous_damper"],
                 "params": {"k_d": 7.8e3, "c": 4.8e3}},
    "sensors": [{"name": "x", "quantity": "displacement", "at": "base", "noise_rms": 1e-7},
                {"name": "f", "quantity": "force", "at": "m1", "noise_rms": 1e-2}],
    "runs": [{"type": "random", "levels": [1e-4, 1e-3], "band_hz": [1.0, 100.0],
              "duration_s": 8.0, "sample_rate_hz": 1024.0}],
}


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    d = tmp_path_factory.mktemp("scales")
    out = {}
    for key, (k, c) in {"paper": (81e3, 44.6), "x100": (8.1e6, 4.46e3)}.items():
        out[key] = simulate_plan(_sdof_plan(k, c, key), d / key)[0]
    out["component"] = simulate_plan(COMPONENT, d / "component")[0]
    return out


@pytest.mark.parametrize("key,k,c", [("paper", 81e3, 44.6), ("x100", 8.1e6, 4.46e3)])
def test_linear_scales_of_an_sdof_rig_at_two_scales(sets, key, k, c):
    s = data_scales(sets[key])
    # the dynamic-stiffness fit: k within 5 %, c within 20 % (Welch leakage at resonance
    # biases the damping of a lightly damped mode upwards), a prior centre, not a result
    assert s.k_d == pytest.approx(k, rel=0.05)
    assert s.c == pytest.approx(c, rel=0.2)
    assert not s.m1_fitted and s.m1 == M1
    # the r.m.s. deflection at the highest level: white force F over the band on the
    # linear oscillator, x^2 = G0 / (4 k c) with G0 = F^2 / B (B the force band); the
    # fitted c's bias enters as c^-1/2, 4 s records: within 25 %
    ds = sets[key]
    run = max(ds.runs, key=lambda r: r.level_rms_n)
    F = run.level_rms_n
    x_th = math.sqrt(F ** 2 / run.band_hz[1] / (4 * k * c))
    assert s.x_rms == pytest.approx(x_th, rel=0.25)


def test_unknown_m1_is_fitted_by_the_mass_line(sets):
    ds = sets["x100"]
    ds = dataclasses.replace(ds, rig=dataclasses.replace(ds.rig, m1_kg=None))
    s = data_scales(ds)
    assert s.m1_fitted and s.m1 == pytest.approx(M1, rel=0.05)
    assert s.k_d == pytest.approx(8.1e6, rel=0.05)


def test_component_scales_from_the_dynamic_stiffness(sets):
    s = data_scales(sets["component"])
    # c w / k = 4 .. 390 in the band: the real part (k) is a small part of |G / dx|, so
    # a prior centre within a factor 1.5, c within 10 %
    assert 7.8e3 / 1.5 < s.k_d < 7.8e3 * 1.5
    assert s.c == pytest.approx(4.8e3, rel=0.1)
    assert s.m1 is None


def test_lognormal_prior_is_normalised_and_truncated():
    d = make_prior("c", Prior("lognormal", (50.0, 2.0)))
    assert float(d.ppf(0.5)) == pytest.approx(50.0, rel=1e-9)
    # one sd of log x is a factor gsd: 84.13 % quantile at 100
    assert float(d.ppf(0.841344746)) == pytest.approx(100.0, rel=1e-6)
    t = make_prior("c", Prior("lognormal", (50.0, 100.0, 0.05, 5e4)))
    x = np.geomspace(0.05, 5e4, 200001)
    p = np.exp(t.logpdf(x))
    assert np.trapezoid(p, x) == pytest.approx(1.0, rel=1e-3)
    assert t.logpdf(0.04) == -np.inf and t.logpdf(6e4) == -np.inf
    # the vectorised joint prior of a space equals the per-parameter densities
    sp = ParameterSpace([Param("c", "N s/m", "", 50.0, (0, math.inf),
                               Prior("lognormal", (50.0, 100.0, 0.05, 5e4)))])
    v = np.array([[0.1], [50.0], [4e4]])
    assert np.allclose(sp.log_prior(v), t.logpdf(v[:, 0]))


def test_scaled_spec_contains_the_truth_at_100x(sets):
    spec = scale_to_data(builtin_spec("linear"), sets["x100"])
    pri = {f.param.name: f.param.prior for f in spec.free}
    for n, true in (("k_d", 8.1e6), ("c", 4.46e3)):
        assert pri[n].kind == "lognormal"
        med, gsd, lo, hi = pri[n].args
        assert lo < true < hi and abs(math.log(true / med)) < math.log(gsd)
        assert "data-scaled" in spec.prior_notes[n]
    # the library default would have put both outside: k_d <= 1e6, c <= 1e3
    assert spec.describe()["free"]["k_d"]["prior_source"].startswith("lognormal")
    assert scale_to_data(spec, sets["x100"]) is spec  # idempotent


def test_user_prior_is_kept_and_candidates_scale_the_same_way(sets):
    doc = {"model": {"builtin": "linear"},
           "free": {"c": {"prior": "lognormal", "args": [50.0, 2.0]}}}
    spec = scale_to_data(parse_model_spec(doc), sets["x100"])
    pri = {f.param.name: f.param.prior for f in spec.free}
    assert pri["c"] == Prior("lognormal", (50.0, 2.0))
    assert "user-given" in spec.prior_notes["c"]
    b = LikelihoodBuilder.__new__(LikelihoodBuilder)  # the loop's path: builder.scaled
    b.dataset = sets["x100"]
    s = b.scales
    aug = b.scaled(add_effect(builtin_spec("linear", model_error=False),
                              "coulomb_friction"))
    pri = {f.param.name: f.param.prior for f in aug.free}
    assert pri["F_c"].args[0] == pytest.approx(0.1 * s.f_rms)
    assert pri["k_d"].args[0] == pytest.approx(s.k_d)


def test_bound_warning_says_which_parameter_and_which_end():
    p = Param("c", "N s/m", "", 10.0, (0.0, math.inf), Prior("log-uniform", (1.0, 1e3)))
    q = Param("sigma", "1", "", 0.1, (0.0, math.inf), Prior("halfnormal", (1.0,)))
    sp = ParameterSpace([p, q])
    rng = np.random.default_rng(0)
    at = np.column_stack([1e3 - rng.uniform(0, 1.0, 4000), rng.uniform(0, 1e-3, 4000)])
    w = bound_warnings(sp, at, at[0])
    assert len(w) == 1 and w[0].startswith("c:") and "upper bound 1000" in w[0]
    inside = np.column_stack([rng.lognormal(math.log(30), 0.1, 4000),
                              rng.uniform(0.1, 0.2, 4000)])
    assert bound_warnings(sp, inside, inside[0]) == []


def _table_x100():
    """Table 2 of the paper (bundled sdof-isolator-1) with the isolator 100x stiffer and
    more damped: f_n x 10, zeta unchanged, levels x 100 (the same deflections)."""
    from calib.paper import load_dataset
    from sim.dataset.records import ModalTable

    ds = load_dataset("sdof-isolator-1")
    t = ds.modal
    t2 = ModalTable(level_rms_n=np.asarray(t.level_rms_n) * 100, mode=t.mode,
                    frequency_hz=np.asarray(t.frequency_hz) * 10,
                    damping_ratio=t.damping_ratio, frequency_sd_hz=None,
                    damping_ratio_sd=None)
    iso = dataclasses.replace(ds.rig.isolator, stiffness_n_per_m=None)
    return dataclasses.replace(ds, modal=t2, rig=dataclasses.replace(ds.rig, isolator=iso))


def test_calibrate_at_100x_with_default_priors_is_inside_and_warns_with_old_ones(tmp_path):
    from calib.problem import CalibrationProblem, calibrate

    ds = _table_x100()
    f = np.asarray(ds.modal.frequency_hz)
    z = np.asarray(ds.modal.damping_ratio)
    k_lo, k_hi = M1 * (2 * np.pi * f.min()) ** 2, M1 * (2 * np.pi * f.max()) ** 2
    c_lo = 2 * z.min() * np.sqrt(k_lo * M1)
    c_hi = 2 * z.max() * np.sqrt(k_hi * M1)
    with pytest.warns(UserWarning):  # a short run: the N/tau diagnostic fails, said so
        r = calibrate(CalibrationProblem(ds, "linear", band_hz=[0.0, 4096.0]),
                      tmp_path / "new", seed=1, n_steps=300)
    p = r.summary["parameters"]
    assert r.summary["warnings"] == []
    # the effective k_d, c lie in the range the table's levels imply (m1 (2 pi f)^2,
    # 2 zeta sqrt(k m1)), far above the library priors' 1e6 N/m and 1e3 N s/m bounds
    assert k_lo < p["k_d"]["q05"] and p["k_d"]["q95"] < k_hi
    assert c_lo < p["c"]["q05"] and p["c"]["q95"] < c_hi
    free = r.summary["problem"]["model"]["free"]
    assert "data-scaled" in free["k_d"]["prior_source"]
    # the paper isolator's priors, given explicitly (kept): k_d piles against 1e6, said
    doc = {"model": {"builtin": "linear"},
           "free": {"k_d": {"prior": "log-uniform", "args": [1e3, 1e6]}}}
    with warnings.catch_warnings(record=True) as wl:
        warnings.simplefilter("always")
        r = calibrate(CalibrationProblem(ds, parse_model_spec(doc), band_hz=[0.0, 4096.0]),
                      tmp_path / "old", seed=1, n_steps=300)
    loud = [str(w.message) for w in wl if w.category is IsocalBoundWarning]
    assert loud and loud[0].startswith("k_d: the posterior piles against its upper bound")
    assert any(w.startswith("k_d:") for w in r.summary["warnings"])
    html = (tmp_path / "old" / "report.html").read_text()
    assert "piles against" in html and "<li>none</li>" not in html.split("Warnings")[1]


def test_undeclared_m1_is_free_and_every_advised_fix_works(sets):
    from calib.problem import CalibrationProblem

    ds = sets["x100"]
    ds = dataclasses.replace(ds, rig=dataclasses.replace(ds.rig, m1_kg=None))
    lin = {"model": {"builtin": "linear"}}
    advised = {"default": lin, "fixed": {**lin, "fixed": {"m1": M1}},
               "free": {**lin, "free": {"m1": {"prior": "lognormal", "args": [1.0, 10.0]}}}}
    for how, doc in advised.items():
        pb = CalibrationProblem(ds, parse_model_spec(doc), likelihood="spectral",
                                nperseg=4096, band_hz=[5.0, 2000.0])
        names = pb.space.names
        assert ("m1" in names) == (how != "fixed"), how
        if how == "default":  # centred on the mass line, stated
            pr = pb.space.priors[names.index("m1")]
            assert abs(math.log(M1 / pr.args[0])) < 0.05
            assert "mass line" in pb.spec.prior_notes["m1"]
        if "m1" in names:  # the data see m1: the truth beats a 1.5x heavier mass
            th = {"k_d": 8.1e6, "c": 4.46e3, "m1": M1}
            t = np.array([[th[n] for n in names]])
            t2 = t.copy()
            t2[0, names.index("m1")] *= 1.5
            lp = pb.log_post.evaluate(np.vstack([t, t2]))[0]
            assert np.isfinite(lp[0]) and lp[0] > lp[1] + 10


def test_prior_overrides_from_the_cli_text_and_a_spec_table_reach_candidates(sets):
    from calib.models import parse_prior_option, with_prior_overrides

    key, pr = parse_prior_option("coulomb_friction.F_c=lognormal:50,2")
    assert key == "coulomb_friction.F_c" and pr == Prior("lognormal", (50.0, 2.0))
    base = with_prior_overrides(builtin_spec("linear", model_error=False),
                                {key: pr, "c": Prior("lognormal", (10.0, 3.0))})
    aug = scale_to_data(add_effect(base, "coulomb_friction"), sets["x100"])
    pri = {f.param.name: f.param.prior for f in aug.free}
    assert pri["F_c"] == pr and pri["c"] == Prior("lognormal", (10.0, 3.0))
    assert pri["k_d"].kind == "lognormal" and pri["k_d"].args[1] == 100.0  # data-scaled
    doc = {"model": {"builtin": "linear"},
           "priors": {"coulomb_friction.F_c": {"prior": "lognormal", "args": [50, 2]}}}
    spec = parse_model_spec(doc)
    aug = add_effect(spec, "coulomb_friction")
    assert {f.param.name: f.param.prior for f in aug.free}["F_c"] == pr
    with pytest.raises(Exception, match="effect.parameter"):
        with_prior_overrides(spec, {"nonsense.F_c": pr})
    with pytest.raises(Exception, match="NAME=KIND:ARGS"):
        parse_prior_option("F_c lognormal 50 2")


def test_loop_fit_against_a_bound_is_widened_and_refitted():
    from calib.discrepancy.fitting import fit_model
    from calib.likelihood.data_priors import widen_priors

    ds = _table_x100()
    f = np.asarray(ds.modal.frequency_hz)
    k_lo, k_hi = M1 * (2 * np.pi * f.min()) ** 2, M1 * (2 * np.pi * f.max()) ** 2
    b = LikelihoodBuilder(ds, "modal-table", band_hz=[0.0, 4096.0])
    doc = {"model": {"builtin": "linear"}, "model_error": {"enabled": False},
           "free": {"k_d": {"prior": "log-uniform", "args": [1e3, 1e6]},
                    "c": {"prior": "log-uniform", "args": [1.0, 1e4]}}}
    fit = fit_model(b, parse_model_spec(doc), rng=0, n_draws=200, n_proposal=800,
                    n_proposal_min=400)
    bd = fit.info["bounds"]
    assert bd["hits"] and bd["hits"][0].startswith("k_d:")
    assert bd["widened"]["k_d"][1] == str(Prior("log-uniform", (1e3, 1e8)))
    assert bd["remaining"] == []
    assert k_lo < fit.theta_map["k_d"] < k_hi  # the refit reaches the data's range
    # an end that is the parameter's admissible bound cannot move, and says so
    spec = parse_model_spec({"model": {"builtin": "paper"}})
    hit = [{"name": "alpha", "end": "lower", "bound": 1.0, "value": 1.0, "message": ""}]
    alpha = next(f.param for f in spec.free if f.param.name == "alpha")
    spec = dataclasses.replace(spec, free=tuple(
        dataclasses.replace(f, param=dataclasses.replace(
            alpha, prior=Prior("uniform", (1.0, 3.5)))) if f.param.name == "alpha" else f
        for f in spec.free))
    _, widened, cannot = widen_priors(spec, hit)
    assert not widened and "admissible" in cannot["alpha"]


def test_multisine_circuit_in_volts_gets_its_own_scales():
    """The bundled Silverbox excerpt (an electronic Duffing oscillator, voltages as force
    and motion, m1 unknown): the BLA fit gives k_d ~ 1 V/V (the issue's least-squares
    value, "true ~ 1 V/V"), 1e3 below the library prior's floor, and a fitted mass."""
    from calib.paper import load_dataset

    ds = load_dataset(str(Path(calib.__file__).parent / "data/real/silverbox-excerpt"))
    s = data_scales(ds)
    assert 0.5 < s.k_d < 2.0 and s.m1_fitted and s.m1 > 0
    spec = scale_to_data(builtin_spec("paper", gamma_ref_m=None), ds)
    names = {f.param.name: f for f in spec.free}
    assert "m1" in names and names["m1"].role == "rig"
    lo, hi = names["k_d"].param.prior.args[2:]
    assert lo < 1.0 < hi


def test_component_damper_at_4800_ns_per_m_calibrates_inside_default_priors(sets):
    """The issue's damper (least squares c ~ 4800 N s/m, k_d ~ 7.8e3 N/m; the library
    prior's c <= 1000) on the virtual component rig: the loop's fit with the default
    (data-scaled) priors has no bound finding and its 5-95 % interval holds the truth."""
    from calib.discrepancy.fitting import fit_model

    b = LikelihoodBuilder(sets["component"])
    fit = fit_model(b, builtin_spec("linear", model_error=False), rng=0, n_draws=200,
                    n_proposal=800, n_proposal_min=400)
    assert fit.info["bounds"]["hits"] == []
    q = np.quantile(fit.draws, [0.05, 0.95], axis=0)
    for j, (n, true) in enumerate((("k_d", 7.8e3), ("c", 4.8e3))):
        assert fit.names[j] == n and q[0, j] < true < q[1, j]


def test_a_scaled_spec_pickles_with_its_priors_and_notes(sets):
    import pickle

    from calib.models import with_prior_overrides

    s = with_prior_overrides(builtin_spec("linear"), {"coulomb_friction.F_c":
                                                      Prior("lognormal", (1.0, 2.0))})
    s = scale_to_data(s, sets["x100"])
    t = pickle.loads(pickle.dumps(s))  # process pools ship specs to workers
    assert t.prior_notes == s.prior_notes and t.data_scales == s.data_scales
    assert t.prior_overrides == s.prior_overrides and t.free == s.free
