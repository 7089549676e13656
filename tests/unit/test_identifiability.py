"""Fisher-information identifiability: analytic information, unidentified parameters and the
alpha-gamma trade-off of Eq. 8 on a narrow level range."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from calib.identifiability import IsocalIdentifiabilityWarning, fisher_identifiability
from calib.models import builtin_spec
from calib.problem import CalibrationProblem
from sim.dataset import ModalTable

M1 = 1.33


def _problem(levels, f, zeta, model, use_damping=True, gamma_ref_m=None):
    import dataclasses

    from calib.paper import load_bundled
    ds = load_bundled("sdof-isolator-1")
    n = len(levels)
    t = ModalTable(level_rms_n=levels, mode=[1] * n, frequency_hz=f, damping_ratio=zeta)
    ds = dataclasses.replace(ds, modal=t)
    kw = {"gamma_ref_m": gamma_ref_m} if model == "paper" else {}
    return CalibrationProblem(ds, builtin_spec(model, model_error=False, **kw),
                              use_damping=use_damping)


def test_linear_f_only_information_is_analytic_and_c_unidentified():
    # f = sqrt(k/m)/2pi does not depend on c: c carries no information; k_d's Fisher
    # information is n (df/dk / sd)^2 with df/dk = f / (2 k)
    lv = [0.01, 0.1, 1.0]
    pb = _problem(lv, [39.3, 39.3, 39.3], [0.07] * 3, "linear", use_damping=False)
    k, c = 8.0e4, 45.0
    with pytest.warns(IsocalIdentifiabilityWarning, match="c"):
        rep = fisher_identifiability(pb.likelihood, pb.space, np.array([k, c]))
    f = math.sqrt(k / M1) / (2 * math.pi)
    sd = 0.1 / math.sqrt(12.0)
    psd = pb.space.priors[0].std
    expect = 3 * (f / (2 * k) / sd) ** 2 * psd**2
    assert rep.info_ratio[0] == pytest.approx(expect, rel=1e-4)
    assert rep.info_ratio[1] == pytest.approx(0.0, abs=1e-12)
    assert rep.rank == 1 and rep.weak == ["c"]
    assert rep.relative_sd[1] == pytest.approx(1.0, rel=1e-9)


def test_linear_with_damping_fully_identified():
    pb = _problem([0.01, 0.1], [39.3, 39.3], [0.068, 0.068], "linear")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rep = fisher_identifiability(pb.likelihood, pb.space, np.array([8.1e4, 44.7]))
    assert rep.rank == 2 and not rep.weak and not rep.collinear
    assert np.all(rep.relative_sd < 0.05)


def test_alpha_gamma_trade_off_on_a_narrow_level_range():
    theta = np.array([8.1e4, 44.7, 2.0, 3e8])
    narrow = _problem([0.5, 0.6], [39.0, 38.9], [0.068, 0.068], "paper")
    with pytest.warns(IsocalIdentifiabilityWarning, match="alpha-gamma"):
        rep = fisher_identifiability(narrow.likelihood, narrow.space, theta)
    i, j = rep.names.index("alpha"), rep.names.index("gamma")
    assert abs(rep.correlation[i, j]) > 0.95
    # two levels, three non-linear effects to explain (k_eq at 2 levels, k_d): alpha is
    # left to its prior -- only gamma sigma^(alpha-1) at the two levels is seen
    assert rep.rank < 4 and "alpha" in rep.weak
    # a two-decade range separates the power (slope of Delta f against level) from gamma
    wide = _problem([0.02, 0.2, 2.0], [39.3, 39.2, 38.0], [0.068] * 3, "paper")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IsocalIdentifiabilityWarning)
        rep2 = fisher_identifiability(wide.likelihood, wide.space, theta)
    # (alpha and gamma stay correlated in these co-ordinates: gamma's unit N/m^alpha
    # changes with alpha, so d gamma / d alpha = -gamma ln(sigma) at micrometres)
    assert rep2.rank == 4 and "alpha" not in rep2.weak
    assert rep2.relative_sd[i] < 0.2 * rep.relative_sd[i]
    # the eps parametrisation (eps = gamma x_ref^(alpha-1) / k_d at x_ref = 10 um, within
    # the data's deflections) makes the trade-off far less degenerate (1 - |r| >= 10 x)
    wide_eps = _problem([0.02, 0.2, 2.0], [39.3, 39.2, 38.0], [0.068] * 3, "paper",
                        gamma_ref_m=1e-5)
    th_eps = theta.copy()
    th_eps[3] = theta[3] * 1e-5 ** (theta[2] - 1) / theta[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IsocalIdentifiabilityWarning)
        rep3 = fisher_identifiability(wide_eps.likelihood, wide_eps.space, th_eps)
    assert rep3.names[3] == "eps_gamma"
    assert 1 - abs(rep3.correlation[i, j]) > 10 * (1 - abs(rep2.correlation[i, j]))
