"""Model specs: built-ins, the TOML format (docs/model-spec.md), errors naming file and key."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from calib.models import builtin_spec, load_model_spec, parse_model_spec, resolve_model
from calib.problem import CalibrationProblem
from sim.errors import ParameterError

SPEC = """
[model]
name = "maxwell-test"
effects = ["linear_spring", "viscous_damper", "power_law_stiffness"]

[free.k_d]
prior = "log-uniform"
args = [5e4, 2e5]
bounds = [6e4, 1e9]

[free.c]

[free.gamma]
prior = "normal"
args = [0.0, 1e9]

[fixed]
alpha = 2.0
m1 = 1.4

[model_error]
f_hz = { prior = "halfnormal", args = [0.3] }
"""


def _write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_builtins_parameters_and_priors():
    lin = builtin_spec("linear")
    assert lin.isolator.param_names == ("k_d", "c")
    assert lin.free_names == ("k_d", "c", "sigma_f_model", "sigma_zeta_model")
    pap = builtin_spec("paper", model_error=False, gamma_ref_m=None)
    assert pap.free_names == ("k_d", "c", "alpha", "gamma")
    sp = pap.space()
    # alpha > 1 strictly (Eq. 8 needs a super-linear power); gamma prior sd 1e10
    assert sp.bounds[sp.index("alpha")][0] >= 1.0
    g = sp.priors[sp.index("gamma")]
    assert g.kind == "normal" and g.args == (0.0, 1e10)
    eps = builtin_spec("paper", model_error=False)
    assert eps.free_names == ("k_d", "c", "alpha", "eps_gamma") and eps.gamma_ref_m == 1e-5
    assert resolve_model("linear").name == "linear"
    with pytest.raises(ParameterError, match="--model"):
        builtin_spec("cubic")


def test_toml_spec_parsed(tmp_path):
    spec = load_model_spec(_write(tmp_path, SPEC))
    assert spec.name == "maxwell-test"
    assert spec.isolator.param_names == ("k_d", "c", "alpha", "gamma")
    assert spec.fixed_isolator == {"alpha": 2.0}
    assert spec.rig_overrides == {"m1": 1.4}
    sp = spec.space(("sigma_f_model",))
    assert sp.names == ("k_d", "c", "gamma", "sigma_f_model")
    assert sp.order == ("k_d", "c", "alpha", "gamma", "sigma_f_model")
    # user bounds intersected with the prior support: [6e4, 2e5]
    assert tuple(sp.bounds[0]) == (6e4, 2e5)
    # an empty table keeps the effect's documented default prior
    assert sp.priors[1].kind == "log-uniform"
    assert sp.priors[3].kind == "halfnormal" and sp.priors[3].args == (0.3,)
    # a log-uniform density: log p(2x) - log p(x) = -log 2 for k_d
    x = np.array([[7e4, 40.0, 1e8, 0.1], [1.4e5, 40.0, 1e8, 0.1]])
    lp = sp.log_prior(x)
    assert lp[1] - lp[0] == pytest.approx(-math.log(2.0))
    # rig overrides reach the rig
    pb = CalibrationProblem("sdof-isolator-1", spec)
    assert pb.rig.m1 == 1.4


def test_spec_is_frozen_and_picklable():
    import pickle

    spec = builtin_spec("paper")
    back = pickle.loads(pickle.dumps(spec))
    assert back.free_names == spec.free_names and back.gamma_ref_m == spec.gamma_ref_m
    pb = CalibrationProblem("sdof-isolator-1", spec)
    pb2 = pickle.loads(pickle.dumps(pb))  # process pools / Dask ship whole problems
    th = pb.space.full_theta(np.array([[8.5e4, 44.0, 1.4, 0.2, 0.1, 0.003]]))
    assert np.array_equal(pb.likelihood.log_likelihood_pointwise(th),
                          pb2.likelihood.log_likelihood_pointwise(th))
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.name = "x"
    with pytest.raises(TypeError):
        spec.rig_overrides["m1"] = 2.0


def test_rig_parameter_free(tmp_path):
    text = """
[model]
builtin = "linear"
[free.k_r]
prior = "log-uniform"
args = [1e3, 1e6]
[fixed]
I2 = 0.0
zeta_beam = 0.01
[model_error]
enabled = false
[likelihood]
modes = [1, 2]
"""
    spec = load_model_spec(_write(tmp_path, text))
    assert spec.rig_free == ("k_r",)
    assert spec.param_order() == ("k_d", "c", "k_r")
    pb = CalibrationProblem("mdof-isolator-1", spec)
    assert pb.space.names == ("k_d", "c", "k_r")
    assert set(pb.observations.mode.tolist()) == {1, 2}


@pytest.mark.parametrize("text, key", [
    ('[model]\neffects = ["no_such_effect"]\n', "model].effects[0]"),
    ('[model]\neffects = ["linear_spring"]\n[free.k_d]\nprior = "weird"\nargs = [1]\n',
     "free.k_d"),
    ('[model]\neffects = ["linear_spring", "viscous_damper"]\n[free.k_d]\n', "free/fixed"),
    ('[model]\nbuiltin = "linear"\n[fixed]\nbanana = 1.0\n', "fixed.banana"),
    ('[model]\nbuiltin = "linear"\n[fixed]\nk_d = -5.0\n', "fixed.k_d"),
    ('[model]\nbuiltin = "linear"\n[likelihood]\nmodes = 3\n', "likelihood.modes"),
    ('[model]\nbuiltin = "linear"\n[extra]\na = 1\n', "extra"),
    ('[model]\nbuiltin = "linear"\n[free.k_d]\nprior = "uniform"\nargs = [1.0, 2.0]\n'
     'bounds = [10.0, 20.0]\n', "free.k_d"),
])
def test_errors_name_file_and_key(tmp_path, text, key):
    p = _write(tmp_path, text, "bad.toml")
    with pytest.raises(ParameterError) as e:
        load_model_spec(p)
    assert str(p) in str(e.value) and key in str(e.value)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ParameterError, match="TOML"):
        resolve_model(tmp_path / "none.toml")
    p = _write(tmp_path, "[model\n")
    with pytest.raises(ParameterError, match="valid TOML"):
        load_model_spec(p)


def test_missing_rig_value_names_spec_table():
    # mdof-isolator-1 does not give I2 (m2's size is unknown): the error says where to
    # put it in the model spec
    spec = parse_model_spec({"model": {"builtin": "linear"},
                             "likelihood": {"modes": [1, 2]}})
    with pytest.raises(ParameterError, match=r"I2.*\[fixed\]"):
        CalibrationProblem("mdof-isolator-1", spec)
