"""``isocal calibrate`` on a component test: the restoring-force likelihood as a
calibration problem (calib._series._build_restoring_force).

Synthetic ground truth from the virtual rig (a linear isolator between a driven base and a
blocked force cell, white sensor noise of declared r.m.s.); checked: the default
likelihood, the posterior against the truth and its width against the analytic Fisher
information of the linear equation error, the written files, and the refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calib.cli import main
from calib.problem import CalibrationProblem, default_likelihood
from sim.errors import ParameterError
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

TRUE = {"k_d": 81.0e3, "c": 44.6}


@pytest.fixture(scope="module")
def component(tmp_path_factory):
    plan = Plan.from_dict({
        "format": "isocal-rig-plan/1", "name": "component-linear", "seed": 21,
        "rig": {"kind": "component", "isolator": {"name": "linear mount"}},
        "isolator": {"effects": ["linear_spring", "viscous_damper"], "params": TRUE},
        "sensors": [{"name": "x_base", "quantity": "displacement", "at": "base",
                     "noise_rms": 1e-6},
                    {"name": "f_cell", "quantity": "force", "at": "m1", "noise_rms": 0.05}],
        "runs": [{"type": "sine", "levels": [3e-4], "frequency_hz": f, "duration_s": 2.0,
                  "sample_rate_hz": 2048.0} for f in (10.0, 30.0)],
    })
    out = tmp_path_factory.mktemp("calrf") / "ds"
    ds, _ = simulate_plan(plan, out)
    return ds, out


def test_component_default_and_posterior_against_truth_and_fisher(component, tmp_path):
    ds, path = component
    assert default_likelihood(ds) == "restoring-force"
    out = tmp_path / "cal"
    rc = main(["calibrate", str(path), "--model", "linear", "--out", str(out),
               "--steps", "400", "--ensembles", "2", "--walkers", "16", "--quiet"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["problem"]["likelihood"] == "restoring-force"
    assert s["problem"]["runs"] and s["problem"]["rig"] == {}
    assert "force-psd" in (out / "report.html").read_text()
    # declared noise kept and said so (summary.json and the report's noise section)
    assert s["noise"]["f_cell"] == {"rms": 0.05, "method": "declared", "dof": None,
                                    "band_hz": None, "note": "noise_rms declared in "
                                    "dataset.toml"}
    assert "id='noise'" in (out / "report.html").read_text()
    # analytic Fisher information of G = k X + c V + CN(0, S_k) at the truth
    # (S_k = sw2 (sigma_F^2 + sigma_X^2 g_k |k + i w c|^2) treated as known):
    # I_kk = sum 2 |X|^2 / S, I_cc = sum 2 |V|^2 / S, I_kc = sum 2 Re(X* V) / S
    pb = CalibrationProblem(ds, "linear", likelihood="restoring-force")
    lik = pb.inner
    th = np.array([[TRUE["k_d"], TRUE["c"]]])
    S = lik.noise_variance(th)
    Inf = np.zeros((2, 2))
    for p, n in zip(lik._prep, lik.obs_names, strict=True):  # one observable per run
        X, V, v = p.XW, p.VW, S[n][0]
        Inf += 2 * np.array([[np.sum(abs(X) ** 2 / v), np.sum((np.conj(X) * V).real / v)],
                             [np.sum((np.conj(X) * V).real / v), np.sum(abs(V) ** 2 / v)]])
    sd = np.sqrt(np.diag(np.linalg.inv(Inf)))
    for j, name in enumerate(("k_d", "c")):
        q = s["parameters"][name]
        assert abs(q["mean"] - TRUE[name]) < 4.0 * q["sd"], name
        assert 0.75 < q["sd"] / sd[j] < 1.33, (name, q["sd"], sd[j])


def test_restoring_force_refusals_name_the_problem(component, tmp_path):
    ds, _ = component
    with pytest.raises(ParameterError, match="restoring-force"):
        CalibrationProblem("mdof-isolator-2", "linear", likelihood="restoring-force")
    with pytest.raises(ParameterError, match="option of the restoring-force"):
        CalibrationProblem(ds, "linear", likelihood="restoring-force", nperseg=256)
    # spectral needs random runs: these are sine runs only
    with pytest.raises(ParameterError, match="random"):
        CalibrationProblem(ds, "linear", likelihood="spectral")
