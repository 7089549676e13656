"""ModalTableLikelihood: observations, predictions against closed forms and independent
implementations, Gaussian values, invalid regions (-inf, never NaN), vectorisation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calib.likelihood.modal_table import (
    ModalObservations,
    ModalPredictor,
    ModalTableLikelihood,
    rounding_resolution,
)
from calib.paper import load_bundled
from sim.beam.continuous import natural_frequencies
from sim.dataset import ModalTable, rig_from_dataset
from sim.effects import PowerLawStiffness, linear_model, paper_model
from sim.linearize.core import equivalent_linearization
from sim.rigs import SdofRig
from sim.structure import sdof_structure

M1 = 1.33
LEVELS = np.array([0.0128, 0.0862, 0.1577, 0.2937, 0.8842])


def _sdof_lik(model_error=False, iso=None):
    ds = load_bundled("sdof-isolator-1")
    iso = iso or linear_model()
    obs = ModalObservations.from_table(ds.modal, kind_sdof=True)
    pred = ModalPredictor(SdofRig(m1=M1, k_d=8e4), iso, iso.param_names, levels=obs.levels)
    return ModalTableLikelihood(obs, pred, model_error=model_error), obs


def test_rounding_resolution_and_sd():
    assert rounding_resolution([39.3, 38.0, 37.4]) == pytest.approx(0.1)
    assert rounding_resolution([26.0, 63.0]) == pytest.approx(1.0)
    assert rounding_resolution([0.068, 0.072, np.nan]) == pytest.approx(0.001)
    _, obs = _sdof_lik()
    f = np.array(obs.kind) == "f"
    # uniform rounding error of a value printed to 0.1 Hz: sd = 0.1 / sqrt(12)
    assert np.allclose(obs.sd[f], 0.1 / math.sqrt(12.0))
    assert np.allclose(obs.sd[~f], 0.001 / math.sqrt(12.0))


def test_mdof_observations_skip_missing_cells_and_name_each():
    ds = load_bundled("mdof-isolator-1")
    obs = ModalObservations.from_table(ds.modal, kind_sdof=False)
    n_f = int(np.isfinite(ds.modal.frequency_hz).sum())
    n_z = int(np.isfinite(ds.modal.damping_ratio).sum())
    assert len(obs.names) == n_f + n_z == 7 + 2
    assert "f_1@13.4mN" in obs.names and "zeta_2@13.4mN" in obs.names
    assert "f_3" in obs.names  # level-independent row, no level in its name
    assert "zeta_1@161.1mN" not in obs.names  # empty cell skipped
    assert obs.level_index[obs.names.index("f_3")] == -1
    sel = ModalObservations.from_table(ds.modal, kind_sdof=False, modes=[1, 2])
    assert "f_3" not in sel.names and len(sel.names) == 8


def test_table_sd_columns_take_precedence():
    t = ModalTable(level_rms_n=[0.1, 0.2], mode=[1, 1], frequency_hz=[40.0, 39.0],
                   damping_ratio=[0.05, 0.06], frequency_sd_hz=[0.2, np.nan],
                   damping_ratio_sd=[0.004, 0.005])
    obs = ModalObservations.from_table(t, kind_sdof=True)
    assert obs.sd[0] == 0.2 and obs.sd_source[0] == "table"
    assert obs.sd[1] == pytest.approx(1.0 / math.sqrt(12.0))  # 40, 39: printed to 1 Hz
    assert obs.sd[2:].tolist() == [0.004, 0.005]


def test_linear_sdof_closed_form_and_gaussian_value():
    lik, obs = _sdof_lik(model_error=True)
    k, c, sf, sz = 8.0e4, 45.0, 0.4, 0.002
    theta = np.array([[k, c, sf, sz]])
    f_n = math.sqrt(k / M1) / (2 * math.pi)
    zeta = c / (2 * math.sqrt(k * M1))
    mu, ok = lik.predict_mean(theta)
    assert ok[0]
    assert np.allclose(mu["f"], f_n, rtol=1e-12) and np.allclose(mu["zeta"], zeta, rtol=1e-12)
    ll = lik.log_likelihood_pointwise(theta)[0]
    f = np.array(obs.kind) == "f"
    s = np.where(f, np.hypot(obs.sd, sf), np.hypot(obs.sd, sz))
    m = np.where(f, f_n, zeta)
    expect = -0.5 * ((obs.value - m) / s) ** 2 - np.log(s) - 0.5 * math.log(2 * math.pi)
    assert np.allclose(ll, expect, rtol=1e-12)


def test_linear_mdof_modes_match_the_exact_continuous_model():
    ds = load_bundled("mdof-isolator-1")
    rig = rig_from_dataset(ds, I2=0.0, k_r0=1.77e4, k_rL=1.77e4)
    iso = linear_model()
    exact = natural_frequencies(rig.replace(k_d=8.1e4), 2)
    pred = ModalPredictor(rig, iso, iso.param_names, levels=[0.1], n_modes=2, n_elements=8)
    f, z, ok = pred(np.array([[8.1e4, 0.0]]))
    assert ok.all()
    assert np.allclose(f[0, 0], exact, atol=0.02)  # FE (8 elements) vs exact roots
    assert np.allclose(z, 0.0, atol=1e-9)  # no damping anywhere
    # damping from c only: zeta grows with c, frequencies barely move
    f2, z2, ok2 = pred(np.array([[8.1e4, 45.0]]))
    assert ok2.all() and np.all(z2 > 0.005) and np.allclose(f2, f, atol=0.1)


def test_fast_sdof_eq8_matches_sim_linearize():
    iso = paper_model()
    rig = SdofRig(m1=M1, k_d=8e4)
    pred = ModalPredictor(rig, iso, iso.param_names, levels=LEVELS)
    assert pred.fast_power
    th = np.array([[8.1e4, 44.7, 2.0, 3e8], [8.1e4, 44.7, 1.5, 2e6], [8.1e4, 30.0, 2.7, 1e11],
                   [8.1e4, 44.7, 2.0, -2e8]])
    f, z, ok = pred(th)
    ref = equivalent_linearization(sdof_structure(rig), iso, th, level_rms_n=LEVELS,
                                   tol=1e-12)
    assert np.all(ok == (ref.status == 0))
    assert np.allclose(f[..., 0][ok], ref.f_n[..., 0][ok], rtol=1e-6)
    assert np.allclose(z[..., 0][ok], ref.zeta[..., 0][ok], rtol=1e-6)


def test_weak_cubic_first_order_shift():
    """alpha = 3: k_eq = k - 3 gamma sigma^2; for a weak non-linearity and a band far above
    f_n, sigma^2 -> G0 / (4 k c) (white-noise s.d.o.f. variance), so the first-order shift
    is Delta f / f = -3 gamma sigma^2 / (2 k)."""
    iso = paper_model()
    k, c = 8e4, 40.0
    lv = np.array([0.5, 1.0])
    pred = ModalPredictor(SdofRig(m1=M1, k_d=k), iso, iso.param_names, levels=lv,
                          band_hz=(0.0, 20000.0))
    g = 2e11
    f, _, ok = pred(np.array([[k, c, 3.0, g]]))
    f0 = math.sqrt(k / M1) / (2 * math.pi)
    sig2 = lv**2 / 20000.0 / (4 * k * c)
    eps = 3 * g * sig2 / k
    assert ok.all() and np.all(eps < 0.02)
    assert np.allclose((f[0, :, 0] - f0) / f0, -eps / 2, rtol=0.05)


def test_invalid_regions_give_minus_inf_never_nan():
    lik, _ = _sdof_lik(iso=paper_model())
    th = np.array([
        [8.1e4, 44.7, 2.0, 3e8],       # valid
        [-1.0, 44.7, 2.0, 3e8],        # k_d out of bounds
        [8.1e4, 44.7, 0.9, 3e8],       # alpha <= 1
        [8.1e4, 5000.0, 2.0, 0.0],     # overdamped: zeta > 1, no mode
        [8.1e4, 44.7, 2.0, 1e10],      # beyond |gamma|_m: multi-valued / k_eq <= 0
        [np.nan, 44.7, 2.0, 3e8],
    ])
    ll = lik.log_likelihood_pointwise(th)
    assert not np.isnan(ll).any()
    assert np.all(np.isfinite(ll[0]))
    assert np.all(ll[1:] == -np.inf)


def test_vectorised_equals_row_by_row():
    lik, _ = _sdof_lik(iso=paper_model())
    rng = np.random.default_rng(3)
    th = np.column_stack([rng.uniform(6e4, 1e5, 20), rng.uniform(20, 60, 20),
                          rng.uniform(1.5, 2.5, 20), rng.uniform(-1e8, 4e8, 20)])
    batch = lik.log_likelihood_pointwise(th)
    rows = np.vstack([lik.log_likelihood_pointwise(t[None]) for t in th])
    assert np.array_equal(batch, rows)


def test_with_observed_and_predictive_noise():
    lik, obs = _sdof_lik()
    th = np.array([[8.0e4, 45.0]])
    mu, _ = lik.predict_mean(th)
    syn = lik.with_observed(mu)
    ll = syn.log_likelihood_pointwise(th)[0]
    # at the truth with zero residuals every term is -log(sd) - log(2 pi)/2
    assert np.allclose(ll, -np.log(obs.sd) - 0.5 * math.log(2 * math.pi))
    reps = syn.predict(np.repeat(th, 4000, 0), rng=1)
    r = (reps["f"] - mu["f"]) / obs.sd[np.array(obs.kind) == "f"]
    assert abs(r.std() - 1.0) < 0.03 and abs(r.mean()) < 0.03


def test_generic_path_for_unsupported_fast_composition():
    # two power laws: not the fast path; same physics as one with gamma_1 + gamma_2
    iso2 = linear_model() + PowerLawStiffness() + PowerLawStiffness()
    iso1 = paper_model()
    r2 = ModalPredictor(SdofRig(m1=M1, k_d=8e4), iso2, iso2.param_names, levels=LEVELS)
    r1 = ModalPredictor(SdofRig(m1=M1, k_d=8e4), iso1, iso1.param_names, levels=LEVELS)
    assert not r2.fast_power
    f2, _, ok2 = r2(np.array([[8.1e4, 44.7, 2.0, 1e8, 2.0, 2e8]]))
    f1, _, ok1 = r1(np.array([[8.1e4, 44.7, 2.0, 3e8]]))
    assert ok1.all() and ok2.all()
    assert np.allclose(f1, f2, rtol=1e-6)


def test_table_without_modal_data_is_an_error():
    from sim.errors import DatasetFormatError
    with pytest.raises(DatasetFormatError, match="modal"):
        ModalObservations.from_table(None, kind_sdof=True)
    t = ModalTable(level_rms_n=[0.1], mode=[1], frequency_hz=[40.0], damping_ratio=[0.05])
    only_zeta = ModalTable(level_rms_n=[0.1], mode=[1], frequency_hz=[np.nan],
                           damping_ratio=[0.05])
    with pytest.raises(DatasetFormatError, match="non-empty"):
        ModalObservations.from_table(only_zeta, kind_sdof=True, use_damping=False)
    from sim.errors import ParameterError
    with pytest.raises(ParameterError, match="likelihood.modes"):
        ModalObservations.from_table(t, kind_sdof=True, modes=[2])


def test_fused_eq8_path_equals_the_stepwise_route_and_honours_free_m1():
    """The compiled s.d.o.f. Eq. 8 path equals eps -> gamma (``physical``) +
    ``validate_theta`` + the closed-form kernel set by set (invalid sets included), and
    a free rig mass m1 changes f_n like sqrt(m_a / m_b) in the linear limit."""
    iso = paper_model()
    rig = SdofRig(m1=M1, k_d=8e4)
    names = ("k_d", "c", "alpha", "eps_gamma")
    pred = ModalPredictor(rig, iso, names, levels=LEVELS, gamma_ref_m=1e-5)
    rng = np.random.default_rng(2)
    th = np.array([8.1e4, 44.7, 2.0, 0.04]) * (1 + 0.4 * rng.standard_normal((500, 4)))
    th[::7, 2] = 0.9  # alpha <= 1: out of bounds
    th[::11, 3] = np.nan
    th[::13, 1] = -1.0  # c < 0
    th[::17, 3] = 5.0  # k_eq <= 0
    f, z, ok = pred(th)
    phys = pred.physical(th)
    valid = (iso.validate_theta(phys) == 0) & np.all(np.isfinite(phys), axis=1)
    f2, z2, ok2 = np.zeros_like(f), np.zeros_like(z), np.zeros_like(ok)
    i = np.flatnonzero(valid)
    fs, zs, oks = pred._sdof_power(phys[i])
    f2[i], z2[i], ok2[i] = np.where(oks[..., None], fs, 0), np.where(oks[..., None], zs, 0), oks
    assert 0.3 < ok.mean() < 0.95 and np.array_equal(ok, ok2)
    assert np.allclose(f, f2, rtol=1e-13, atol=0) and np.allclose(z, z2, rtol=1e-13, atol=0)
    assert np.all(ok[::7] == 0) and np.all(ok[::13] == 0)
    pm = ModalPredictor(rig, iso, ("k_d", "c", "alpha", "gamma", "m1"), ("m1",),
                        levels=LEVELS)
    fm, _, okm = pm(np.array([[8e4, 40.0, 2.0, 0.0, 1.0], [8e4, 40.0, 2.0, 0.0, 4.0]]))
    assert okm.all() and np.allclose(fm[0] / fm[1], 2.0, rtol=1e-12)
    assert np.allclose(fm[0, :, 0], math.sqrt(8e4 / 1.0) / (2 * math.pi), rtol=1e-12)
