"""``isocal calibrate`` on a bundled data set: the three files, summary.json = arviz on
posterior.nc, a self-contained report, errors as exit status 1."""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np
import pytest

from calib.cli import calibrate_cmd
from calib.diagnostics import IsocalSamplingWarning, import_arviz
from calib.results import ensemble_rhat, load
from sim.errors import IsocalError


def _cli(argv):
    parser = argparse.ArgumentParser(prog="isocal")
    sub = parser.add_subparsers(dest="command")
    calibrate_cmd.register(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except IsocalError:
        return 1


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IsocalSamplingWarning)
        rc = _cli(["calibrate", "sdof-isolator-2", "--model", "linear", "--out", str(out),
                   "--seed", "3", "--walkers", "10", "--ensembles", "2", "--steps", "300",
                   "--quiet", "--keep-all"])
    return rc, out


def test_writes_three_files(run):
    rc, out = run
    assert rc == 0
    for f in ("posterior.nc", "summary.json", "report.html"):
        assert (out / f).stat().st_size > 0


def test_summary_equals_arviz_on_the_file(run):
    _, out = run
    az = import_arviz()
    s = json.loads((out / "summary.json").read_text())
    idata = load(out / "posterior.nc")
    for g in ("posterior", "sample_stats", "log_likelihood", "posterior_predictive",
              "observed_data", "constant_data"):
        assert g in idata.groups()
    names = list(idata.posterior.data_vars)
    assert names == ["k_d", "c", "sigma_f_model", "sigma_zeta_model"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        st = az.summary(idata, kind="stats", round_to="none")
        ess = az.ess(idata, method="bulk")
    rh = ensemble_rhat(idata)
    for n in names:
        p = s["parameters"][n]
        x = idata.posterior[n].values
        if p["mean"] is None:  # heavy tail: quantiles only (calib.problem.stable_moments)
            assert p["sd"] is None and p["moments"].startswith("omitted")
        else:
            assert p["mean"] == pytest.approx(float(st.loc[n, "mean"]), rel=1e-12)
            assert p["sd"] == pytest.approx(float(st.loc[n, "sd"]), rel=1e-12)
        assert p["median"] == pytest.approx(float(np.median(x)), rel=1e-12)
        assert p["q05"] == pytest.approx(float(np.quantile(x, 0.05)), rel=1e-12)
        assert p["q95"] == pytest.approx(float(np.quantile(x, 0.95)), rel=1e-12)
        assert p["r_hat"] == pytest.approx(rh[n], rel=1e-12)
        assert p["ess_bulk"] == pytest.approx(float(ess[n].values), rel=1e-12)
    # pointwise log-likelihood per named observation (Table 2: 5 f_n and 5 zeta)
    assert list(idata.log_likelihood["f"].coords["f_obs"].values)[0] == "f_n@13.1mN"
    assert idata.log_likelihood["f"].shape[-1] == 5
    # physics: k_d near m_d (2 pi f_n)^2 of Table 2's mean f_n for Isolator 2 (no k_d
    # value from the code: the observed frequencies set it)
    f = idata.observed_data["f"].values
    k_mean = 1.33 * (2 * np.pi * f.mean()) ** 2
    assert abs(s["parameters"]["k_d"]["median"] - k_mean) < 0.02 * k_mean
    assert "diagnostics" in s and "identifiability" in s


def test_report_is_self_contained(run):
    _, out = run
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 4
    assert "http://" not in html and "https://" not in html
    assert "k_d" in html and "R-hat" in html


def test_unknown_model_is_an_error(tmp_path):
    assert _cli(["calibrate", "sdof-isolator-1", "--model", "nope", "--out",
                 str(tmp_path)]) == 1


@pytest.mark.parametrize("moves", ["t-mixture", "laplace-t"])
def test_independence_moves_reach_the_same_posterior(run, tmp_path, moves):
    """``--moves t-mixture`` / ``laplace-t`` (independence-t fitted to the walkers / fixed
    at the Laplace fit, + stretch), run to the adaptive stopping rule, give the stretch
    run's posterior of the physical parameters: medians and sds equal within 4
    Monte-Carlo standard errors of the two runs (from their bulk ESS; the model-error
    scales are heavy-tailed, their sd's MC error is not Gaussian)."""
    rc, out = run
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IsocalSamplingWarning)
        rc2 = _cli(["calibrate", "sdof-isolator-2", "--model", "linear", "--out",
                    str(tmp_path), "--seed", "4", "--walkers", "8", "--ensembles", "2",
                    "--max-steps", "4000", "--moves", moves, "--quiet"])
    assert rc == 0 and rc2 == 0
    summ = json.loads((tmp_path / "summary.json").read_text())
    assert summ["diagnostics"]["moves"] == moves
    a = json.loads((out / "summary.json").read_text())["parameters"]
    b = json.loads((tmp_path / "summary.json").read_text())["parameters"]
    for name in ("k_d", "c"):
        pa, pb = a[name], b[name]
        mc = np.sqrt(1.0 / pa["ess_bulk"] + 1.0 / pb["ess_bulk"])
        # MC se of a median ~ 1.25 sd / sqrt(ESS); of an sd ~ sd / sqrt(2 ESS)
        assert abs(pb["median"] - pa["median"]) < 4 * 1.25 * pa["sd"] * mc, (name, pa, pb)
        assert abs(pb["sd"] / pa["sd"] - 1.0) < 4 * mc / np.sqrt(2), (name, pa, pb)
    assert all(p["r_hat"] < 1.01 for p in b.values())
