"""``isocal calibrate --likelihood spectral | time-domain`` on a small virtual-rig data set.

Ground truth: an s.d.o.f. linear isolator (k_d = 81 kN/m, c = 44.6 N s/m, m1 = 1.33 kg:
f_n = 39.3 Hz) simulated by the virtual rig (``sim.virtual_rig.simulate_plan``) at three
r.m.s. levels, 8-s random records at 256 Hz, accelerometer noise 2 mm/s^2 (declared
noise_rms); truth from the data set's truth.json.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from calib.cli import main
from calib.diagnostics import IsocalSamplingWarning, import_arviz
from calib.identifiability import IsocalIdentifiabilityWarning
from calib.laplace import laplace as calib_laplace
from calib.problem import CalibrationProblem, default_likelihood
from calib.results import load
from sim.errors import ParameterError
from sim.virtual_rig import simulate_plan

PLAN = {"format": "isocal-rig-plan/1", "name": "spectral-cli", "seed": 4,
        "rig": {"kind": "sdof", "m1_kg": 1.33},
        "isolator": {"effects": ["linear_spring", "viscous_damper"],
                     "params": {"k_d": 81e3, "c": 44.6}},
        "sensors": [{"name": "f1", "quantity": "force", "at": "m1", "noise_rms": 0.0},
                    {"name": "a1", "quantity": "acceleration", "at": "m1",
                     "noise_rms": 2e-3}],
        "runs": [{"type": "random", "levels": [0.02, 0.1, 0.5], "duration_s": 8.0,
                  "sample_rate_hz": 256.0, "band_hz": [0.0, 100.0]}],
        "simulation": {"oversample": 16}}


def _main(argv):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IsocalSamplingWarning)
        warnings.simplefilter("ignore", IsocalIdentifiabilityWarning)
        return main(argv)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("vr") / "spectral-cli"
    simulate_plan(PLAN, out)
    truth = json.loads(out.with_name(out.name + ".truth.json").read_text())
    return out, truth["isolator"]["params"]


@pytest.fixture(scope="module")
def spectral_run(dataset, tmp_path_factory):
    ds, _ = dataset
    out = tmp_path_factory.mktemp("cal-spec")
    rc = _main(["calibrate", str(ds), "--model", "linear", "--out", str(out),
                "--likelihood", "spectral", "--seed", "1", "--walkers", "8",
                "--ensembles", "2", "--steps", "300",
                "--map-starts", "4", "--quiet"])
    return rc, out


def test_spectral_writes_three_files(spectral_run):
    rc, out = spectral_run
    assert rc == 0
    for f in ("posterior.nc", "summary.json", "report.html"):
        assert (out / f).stat().st_size > 0
    s = json.loads((out / "summary.json").read_text())
    assert s["problem"]["likelihood"] == "spectral"
    # the modal-table error scales are not parameters of the FRF likelihood
    assert list(s["parameters"]) == ["k_d", "c"]


def test_spectral_90_interval_contains_truth(spectral_run, dataset):
    _, out = spectral_run
    _, truth = dataset
    p = json.loads((out / "summary.json").read_text())["parameters"]
    for n in ("k_d", "c"):
        assert p[n]["q05"] <= truth[n] <= p[n]["q95"], (n, p[n], truth[n])
    # 8-s records at SNR ~ 10^2-10^4: k_d to better than 0.2 %, c to 2 %
    assert p["k_d"]["sd"] < 2e-3 * truth["k_d"]
    assert p["c"]["sd"] < 2e-2 * truth["c"]


def test_spectral_summary_agrees_with_arviz(spectral_run):
    _, out = spectral_run
    az = import_arviz()
    s = json.loads((out / "summary.json").read_text())["parameters"]
    idata = load(out / "posterior.nc")
    assert any(v.startswith("H_a1_") for v in idata.observed_data.data_vars)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        st = az.summary(idata, kind="stats", round_to="none")
    for n in ("k_d", "c"):
        x = idata.posterior[n].values.ravel()
        assert s[n]["mean"] == pytest.approx(float(st.loc[n, "mean"]), rel=1e-9)
        assert s[n]["sd"] == pytest.approx(float(st.loc[n, "sd"]), rel=1e-9)
        assert s[n]["q05"] == pytest.approx(np.quantile(x, 0.05), rel=1e-12)
        assert s[n]["q95"] == pytest.approx(np.quantile(x, 0.95), rel=1e-12)


def test_spectral_report_has_frf_figure(spectral_run):
    _, out = spectral_run
    doc = (out / "report.html").read_text()
    i = doc.index("id='frf'")
    assert "data:image/png;base64," in doc[i:i + 400]
    assert "Likelihood: spectral" in doc
    j = doc.index("id='modes-vs-level'")
    assert "data:image/png;base64," in doc[j:j + 200]


def test_spectral_predictive_covers_measured_h1(spectral_run):
    """Posterior predictive calibration: ~90 % of measured H1 parts inside the 90 % band
    of replicated FRFs (the Bendat-Piersol noise model is right for these data)."""
    _, out = spectral_run
    idata = load(out / "posterior.nc")
    inside = []
    for n in idata.observed_data.data_vars:
        y = idata.observed_data[n].values
        pp = idata.posterior_predictive[n].values.reshape((-1,) + y.shape)
        lo, hi = np.quantile(pp, [0.05, 0.95], axis=0)
        inside.append(((y >= lo) & (y <= hi)).ravel())
    frac = np.concatenate(inside).mean()
    assert 0.84 < frac < 0.96, frac


def test_table_only_data_spectral_exits_1(tmp_path, capsys):
    rc = _main(["calibrate", "sdof-isolator-2", "--model", "linear", "--out",
                str(tmp_path / "x"), "--likelihood", "spectral", "--quiet"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "sdof-isolator-2" in err and "spectral" in err and "modal-table" in err
    assert not (tmp_path / "x" / "posterior.nc").exists()


def test_default_likelihood(dataset):
    # the loop's rule (calib.likelihood.factory.default_kind): force and acceleration at
    # m1 with declared noise and m1_kg -> the isolator force is reconstructable
    ds, _ = dataset
    assert default_likelihood(ds) == "restoring-force"
    assert default_likelihood("sdof-isolator-2") == "modal-table"


def test_spec_subtable_options_and_errors(dataset, tmp_path):
    """[likelihood.spectral] options reach the likelihood (bin stride = bin spacing);
    the top-level band_hz (modal-table force band) does not; unknown keys are errors."""
    ds, _ = dataset
    spec = tmp_path / "m.toml"
    spec.write_text('[model]\neffects = ["linear_spring", "viscous_damper"]\n'
                    '[free.k_d]\n[free.c]\n[likelihood]\nband_hz = [0.0, 1024.0]\n'
                    '[likelihood.spectral]\nbin_stride = 3\nband_hz = [20.0, 60.0]\n')
    pb = CalibrationProblem(ds, str(spec), likelihood="spectral")
    for sp, run in zip(pb.inner.spectra, pb.inner.runs, strict=True):
        df = run.fs_hz / round(4.0 * run.fs_hz)  # default 4-s Welch segments
        assert np.allclose(np.diff(sp.f_hz), 3 * df)
        assert sp.f_hz.min() >= 20.0 and sp.f_hz.max() <= 60.0
    with pytest.raises(ParameterError, match="decimate"):
        CalibrationProblem(ds, str(spec), likelihood="spectral", decimate=2)


def test_time_domain_noise_prior_and_map(dataset, tmp_path):
    """Time-domain: sigma_a1 free with a half-normal prior scaled to the declared
    noise_rms (3 x 2 mm/s^2 / sqrt(decimate)); the MAP of a short CLI run recovers k_d
    within 2 % and c within 2 %, and sigma_a1 is the white sensor noise after the ideal
    decimation by 2: 2 mm/s^2 / sqrt(2) (within 10 %). oversample 16 = the virtual rig's
    integration rate: the default 4 leaves a first-order-hold model error that biases c
    (~0.4 %) and inflates sigma at this SNR."""
    ds, truth = dataset
    pb = CalibrationProblem(ds, "linear", likelihood="time-domain", decimate=2)
    j = pb.space.index("sigma_a1")
    assert pb.space.priors[j].std == pytest.approx(3 * 2e-3 / np.sqrt(2) * np.sqrt(
        1 - 2 / np.pi), rel=2e-3)
    out = tmp_path / "td"
    rc = _main(["calibrate", str(ds), "--model", "linear", "--out", str(out),
                "--likelihood", "time-domain", "--decimate", "2", "--oversample", "16",
                "--seed", "2",
                "--walkers", "8", "--ensembles", "2", "--steps", "20",
                "--map-starts", "2", "--quiet"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["parameters"]) == {"k_d", "c", "sigma_a1"}
    assert s["diagnostics"]["moves"] == "laplace-t"  # "auto" with the time domain
    assert s["map"]["k_d"] == pytest.approx(truth["k_d"], rel=0.02)
    assert s["map"]["c"] == pytest.approx(truth["c"], rel=0.02)
    assert s["map"]["sigma_a1"] == pytest.approx(2e-3 / np.sqrt(2), rel=0.10)
    doc = (out / "report.html").read_text()
    assert "id='timeseries'" in doc


def test_eps_gamma_columns_reach_the_likelihood_as_gamma():
    """With the built-in paper model the spectral problem samples eps_gamma; its
    log-likelihood equals the FRF likelihood's at gamma = eps k_d / x_ref^(alpha - 1)
    (docs/model-spec.md; x_ref = the spec's gamma_ref_m, from the data's deflections)."""
    pb = CalibrationProblem("hidden-maxwell", "paper", likelihood="spectral")
    assert pb.space.names == ("k_d", "c", "alpha", "eps_gamma")
    th = np.array([[5e4, 30.0, 2.0, 0.01], [5e4, 30.0, 2.5, -0.02]])
    x_ref = pb.spec.gamma_ref_m
    assert 1e-7 < x_ref < 1e-3  # m: the data's largest r.m.s. deflection
    g = th[:, 3] * th[:, 0] / x_ref ** (th[:, 2] - 1.0)
    phys = np.column_stack([th[:, :3], g])
    a = pb.likelihood.log_likelihood(th)
    b = pb.inner.log_likelihood(phys)
    assert np.all(np.isfinite(a))
    np.testing.assert_allclose(a, b, rtol=1e-12)


def test_time_domain_default_run_converges_and_covers_the_truth(tmp_path, capfd):
    """The time-domain likelihood with the sampler's defaults ("auto": the Laplace-t
    mixture, max(8, 2 n_free) walkers) run to the adaptive stopping rule (50 tau, R-hat
    < 1.01): converged in a few hundred steps, with the posterior of the Laplace fit of
    the same likelihood (medians within 0.2 sd of its mode, sds within 10 %: the posterior
    is near-Gaussian; the MC error at ESS ~ 1000 is ~0.04 sd) and the truth within 3
    posterior sd (this seed's data put c 2.3 sd from it, k_d 1.6). The data come from the
    virtual rig's converged ("auto") integration: the module's r = 16 records carry a
    discretisation error far above the noise (sim/virtual_rig/_motion.py), which this
    high-SNR posterior would see as a bias."""
    plan = {k: v for k, v in PLAN.items() if k != "simulation"}
    ds = tmp_path / "td-auto-data"
    simulate_plan(plan, ds)
    truth = json.loads(ds.with_name(ds.name + ".truth.json").read_text())
    truth = truth["isolator"]["params"]
    out = tmp_path / "td-auto"
    rc = _main(["calibrate", str(ds), "--model", "linear", "--out", str(out),
                "--likelihood", "time-domain", "--decimate", "2",
                "--seed", "3", "--ensembles", "2", "--map-starts", "2", "--no-report"])
    assert rc == 0
    err = capfd.readouterr().err  # progress: the MAP stages, then the sampler's checks
    assert "MAP: warm start" in err and "MAP found" in err and "proposal ready" in err
    assert err.index("MAP found") < err.index("] step ")
    s = json.loads((out / "summary.json").read_text())
    d = s["diagnostics"]
    assert d["moves"] == "laplace-t" and d["converged"] and d["n_walkers"] == 8
    assert s["map_start"] == "spectral MAP"  # the time-domain MAP's warm start
    assert d["n_steps"] <= 1000 and d["acceptance_mean"] > 0.4
    pb = CalibrationProblem(ds, "linear", likelihood="time-domain", decimate=2)
    t = np.array([truth["k_d"], truth["c"], 2e-3 / np.sqrt(2)])
    lap = calib_laplace(pb.likelihood.log_likelihood, t * [1.0002, 1.002, 1.05],
                        t * [1e-4, 1e-3, 1e-2])
    for j, n in enumerate(("k_d", "c")):
        p = s["parameters"][n]
        assert abs(p["median"] - lap.x[j]) < 0.2 * lap.sd[j], (n, p, lap.x[j], lap.sd[j])
        assert abs(p["sd"] / lap.sd[j] - 1) < 0.1, (n, p, lap.sd[j])
        assert abs(p["median"] - truth[n]) < 3 * p["sd"], (n, p, truth[n])
