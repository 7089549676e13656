"""Noise from the data used by the likelihoods (issue 17 items 1, 2, 4): undeclared sensor
noise estimated (between-period for multisine runs, the random-run estimator otherwise)
within 10 % of the virtual rig's truth; the restoring-force likelihood then available on
s.d.o.f. data whose motion is measured as displacement or velocity, its posterior of k_d,
c holding the truth and its standardised residuals of unit power."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize

from calib.likelihood import factory
from calib.likelihood.restoring_force import RestoringForceLikelihood
from sim.dataset import read_dataset
from sim.effects import linear_model
from sim.measure.band_motion import band_motion
from sim.measure.data_noise import dataset_noise, noise_report, with_data_noise
from sim.measure.rf_dataset import steady_run
from sim.virtual_rig import simulate_plan

M1, K, C, FS = 1.33, 81.0e3, 44.6, 1024.0
NOISE = {"f1": 1e-2, "a1": 5e-3, "v1": 2e-5, "x1": 2e-7}


def _plan(seed, motion=("x1",), exc="multisine", level=1.0, declare=False):
    q = {"a1": "acceleration", "v1": "velocity", "x1": "displacement"}
    run = ({"type": "multisine", "level": level, "periods": 8, "samples_per_period": 2048,
            "sample_rate_hz": FS, "band_hz": [2.0, 200.0], "transient_periods": 1,
            "file": "ms.npz"} if exc == "multisine" else
           {"type": "random", "levels": [level], "duration_s": 16.0, "sample_rate_hz": FS,
            "band_hz": [0.0, 200.0]})
    sens = [{"name": "f1", "quantity": "force", "at": "m1", "noise_rms": NOISE["f1"]}]
    sens += [{"name": m, "quantity": q[m], "at": "m1", "noise_rms": NOISE[m]} for m in motion]
    return {"name": "wire", "seed": seed, "rig": {"kind": "sdof", "m1_kg": M1},
            "isolator": {"effects": ["linear_spring", "viscous_damper"],
                         "params": {"k_d": K, "c": C}},
            "sensors": sens, "chain": {"declare_noise": declare}, "runs": [run]}


def _data(tmp_path, name, **kw):
    simulate_plan(_plan(**kw), tmp_path / name)
    return read_dataset(tmp_path / name)


@pytest.mark.parametrize("seed,level", [(3, 1.0), (8, 0.3)])
def test_multisine_noise_undeclared_within_10_percent(tmp_path, seed, level):
    ds = _data(tmp_path, "ms", seed=seed, level=level, motion=("a1", "x1"))
    assert all(s.noise_rms is None for s in ds.sensors)
    est = dataset_noise(ds)
    for name in ("f1", "a1", "x1"):
        e = est[name]
        assert e.method == "between-period", e.note
        assert abs(e.rms / NOISE[name] - 1) < 0.10, (name, e.rms, e.note)
        # 7 steady periods: chi-square dof N (P - 1) = 2048 x 6 (each complex bin 2 (P - 1)
        # over N / 2 bins): relative s.e. of rms ~ 1/sqrt(2 dof) = 0.6 %
        assert e.dof == pytest.approx(2048 * 6)


def test_declared_noise_kept_and_recorded(tmp_path):
    ds = _data(tmp_path, "d", seed=4, declare=True)
    prep = with_data_noise(ds)
    assert [s.noise_rms for s in prep.sensors] == [NOISE["f1"], NOISE["x1"]]
    rep = noise_report(prep)
    assert rep["f1"]["method"] == "declared" and rep["f1"]["dof"] is None
    assert set(rep["x1"]) == {"rms", "method", "dof", "band_hz", "note"}


def test_steady_run_drops_transient_periods(tmp_path):
    ds = _data(tmp_path, "ms", seed=5)
    r = ds.runs[0]
    s = steady_run(r)
    assert s.n_samples == 7 * 2048 and s.transient_periods == 0 and s.periods == 7
    np.testing.assert_array_equal(s.data["f1"], r.data["f1"][2048:])


def test_band_motion_exact_on_periodic_lines():
    """x = sum of sines on DFT lines: acceleration -w^2 x and velocity exactly (periodic
    DFT), from any of the three quantities; the window is 1 on the lines in the band."""
    n, fs = 4096, 512.0
    t = np.arange(n) / fs
    lines = (40, 90, 300)
    w = [2 * np.pi * k * fs / n for k in lines]
    x = sum(np.sin(wi * t + k) for k, wi in enumerate(w))
    v = sum(wi * np.cos(wi * t + k) for k, wi in enumerate(w))
    a = sum(-wi**2 * np.sin(wi * t + k) for k, wi in enumerate(w))
    for y, q in ((x, "displacement"), (v, "velocity"), (a, "acceleration")):
        xb, vb, ab = band_motion(y, fs, (2.0, 100.0), q, periodic=True)
        for got, want in ((xb, x), (vb, v), (ab, a)):
            assert np.max(np.abs(got - want)) < 1e-9 * np.max(np.abs(want))


def _posterior(lik):
    """MAP and Laplace s.d. of (k_d, c) under flat priors."""
    sc = np.array([K, C])

    def nll(u):
        return -float(lik.log_likelihood_pointwise((u * sc)[None, :]).sum())

    res = optimize.minimize(nll, [1.05, 0.9], method="Nelder-Mead",
                            options={"xatol": 1e-7, "fatol": 1e-3, "maxiter": 2000})
    u, h = res.x, 1e-4
    H = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h, np.eye(2)[j] * h
            H[i, j] = (nll(u + ei + ej) - nll(u + ei - ej) - nll(u - ei + ej)
                       + nll(u - ei - ej)) / (4 * h * h)
    return u * sc, np.sqrt(np.diag(np.linalg.inv(H))) * sc


@pytest.mark.parametrize("exc,motion,seed", [("multisine", "x1", 11), ("random", "x1", 12),
                                             ("multisine", "v1", 13)])
def test_restoring_force_with_any_motion_sensor_and_estimated_noise(tmp_path, exc, motion,
                                                                    seed):
    ds = _data(tmp_path, "d", seed=seed, exc=exc, motion=(motion,))
    assert factory.default_kind(ds) == "restoring-force"
    ch = factory.likelihood_choice(ds)
    assert ch["kind"] == "restoring-force" and "restoring-force" not in ch["unavailable"]
    prep = factory.prepared(ds)
    for s in prep.sensors:
        assert abs(s.noise_rms / NOISE[s.name] - 1) < 0.10, (s.name, s.meta)
    lik = RestoringForceLikelihood.from_dataset(prep, linear_model())
    assert lik.runs[0].motion_order == {"x1": 0, "v1": 1}[motion]
    assert lik.runs[0].periodic == (exc == "multisine")
    z = lik.residuals(np.array([[K, C]]))
    z2 = np.mean([np.mean(np.abs(v) ** 2) for v in z.values()])
    assert z2 == pytest.approx(1.0, abs=0.1)  # the propagated per-bin noise is right
    mean, sd = _posterior(lik)
    assert np.all(np.abs(mean - [K, C]) < 3.5 * sd), (mean, sd)
    assert np.all(sd / [K, C] < 0.05)  # and informative


def test_no_estimate_falls_back_with_the_reason(tmp_path):
    """A random run white up to f_s / 2: the force noise has no out-of-band floor and no
    reference, so it cannot be estimated (None + reason); the restoring-force likelihood
    is then unavailable, the default falls back to spectral, and the choice says why."""
    plan = _plan(7, exc="random")
    plan["runs"][0]["band_hz"] = [0.0, FS / 2]
    simulate_plan(plan, tmp_path / "d")
    ds = read_dataset(tmp_path / "d")
    est = dataset_noise(ds)
    assert est["f1"].rms is None and est["f1"].note
    ok, why = factory.reconstructable(ds)
    assert not ok and "'f1'" in why and "none estimated" in why
    ch = factory.likelihood_choice(ds)
    assert ch["kind"] == "spectral" == factory.default_kind(ds)
    assert ch["unavailable"]["restoring-force"] == why


def test_silverbox_excerpt_restoring_force_with_m1_given():
    """The real multisine excerpt (voltages; displacement at m1; no noise, no m1 declared):
    between-period noise for both channels; restoring-force unavailable for the missing
    m1 only, and built on all five periodic runs once m1 is given (a model's fixed m1)."""
    from calib.models import builtin_spec
    from calib.problem import CalibrationProblem

    path = Path(__file__).resolve().parents[2] / "calib/data/real/silverbox-excerpt"
    ch = factory.likelihood_choice(path)
    assert ch["kind"] == "spectral" and "m1" in ch["unavailable"]["restoring-force"]
    rep = noise_report(factory.prepared(path))
    assert {v["method"] for v in rep.values()} == {"between-period"}
    assert factory.likelihood_choice(path, m1=7e-6)["kind"] == "restoring-force"
    spec = dataclasses.replace(builtin_spec("linear"), rig_overrides={"m1": 7e-6})
    pb = CalibrationProblem(path, spec, likelihood="restoring-force")
    runs = pb.inner.runs
    assert len(runs) == 5 and all(r.periodic and r.motion_order == 0 for r in runs)
