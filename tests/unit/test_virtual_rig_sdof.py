"""Virtual s.d.o.f. rig: the whole chain against the analytic rig (paper §4).

A linear isolator (k_d, c) on m1: the simulated data, read back from disk, must give the
analytic accelerance (sim.sdof.frf) through H1, and the modal fit must recover f_n and
zeta of truth.json -- which must themselves be sqrt(k/m)/2 pi and c/(2 sqrt(k m)).
"""

import copy
import json
import math

import numpy as np
import pytest

from sim.dataset import read_dataset
from sim.errors import IntegrationError
from sim.excitation import random_force, step_schedule
from sim.measure import fit_modes, frf_estimate, sine_phasors, stepped_sine_frf
from sim.rigs import SdofRig
from sim.sdof import frf
from sim.virtual_rig import simulate_plan, truth_path_for

M1, K, C = 1.33, 81.0e3, 44.6
FS = 2048.0
F_NOISE, A_NOISE = 1e-2, 5e-4

PLAN = {
    "name": "linear-sdof", "seed": 11,
    "rig": {"kind": "sdof", "m1_kg": M1, "isolator": {"name": "linear"}},
    "isolator": {"effects": ["linear_spring", "viscous_damper"],
                 "params": {"k_d": K, "c": C}},
    "sensors": [
        {"name": "f1", "quantity": "force", "at": "m1", "noise_rms": F_NOISE},
        {"name": "a1", "quantity": "acceleration", "at": "m1", "noise_rms": A_NOISE},
        {"name": "a1m", "quantity": "acceleration", "at": "m1", "direction": "-x",
         "noise_rms": 0.0},
        {"name": "d1", "quantity": "displacement", "at": "m1", "noise_rms": 0.0},
    ],
    "runs": [
        # periodic (pseudo-)random multisine: 32 periods of 2 s -> leakage-free H1
        {"type": "random", "level": 1.0, "duration_s": 64.0, "sample_rate_hz": FS,
         "band_hz": [0.0, 200.0], "periods": 32, "amplitudes": "flat",
         "file": "pseudo.npz"},
        # true random, one period over the record: the paper's Hann-window Welch H1
        {"type": "random", "level": 1.0, "duration_s": 64.0, "sample_rate_hz": FS,
         "band_hz": [0.0, 200.0], "file": "random.csv"},
        {"type": "sine", "level": 0.5, "frequency_hz": 30.0, "duration_s": 2.0,
         "sample_rate_hz": FS, "file": "sine.npz"},
        {"type": "sweep-up", "level": 0.5, "start_hz": 5.0, "stop_hz": 105.0,
         "step_hz": 20.0, "dwell_s": 1.0, "sample_rate_hz": FS, "file": "up.npz"},
        {"type": "sweep-down", "level": 0.5, "start_hz": 105.0, "stop_hz": 5.0,
         "step_hz": 20.0, "dwell_s": 1.0, "sample_rate_hz": FS, "file": "down.npz"},
    ],
}
RIG = SdofRig(m1=M1, k_d=K, c=C)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("vr") / "sdof"
    ds, truth = simulate_plan(PLAN, out)
    return out, ds, truth


def test_truth_has_the_textbook_modes_and_sits_beside_the_data_set(made):
    out, ds, truth = made
    tp = truth_path_for(out)
    assert tp.parent == out.parent and not (out / tp.name).exists()
    assert json.loads(tp.read_text()) == truth
    assert truth["linear"]["natural_frequencies_hz"] == pytest.approx(
        [math.sqrt(K / M1) / (2 * math.pi)], rel=1e-12)
    assert truth["linear"]["damping_ratios"] == pytest.approx(
        [C / (2 * math.sqrt(K * M1))], rel=1e-12)
    assert [r["status"] for r in truth["runs"]] == ["OK"] * 5
    assert truth["isolator"]["params"] == {"k_d": K, "c": C}


def test_data_set_reads_back_and_round_trips(made, tmp_path):
    out, ds, _ = made
    again = read_dataset(out)
    assert again == ds
    assert again.rig.kind == "sdof" and again.rig.m1_kg == M1
    assert [s.noise_rms for s in again.sensors] == [F_NOISE, A_NOISE, 0.0, 0.0]
    assert again.runs[0].n_samples == int(64 * FS)


def test_same_seed_identical_files_other_seed_other_noise(made, tmp_path):
    out, ds, _ = made
    small = copy.deepcopy(PLAN)
    small["runs"] = [dict(small["runs"][0], duration_s=4.0, periods=2),
                     dict(small["runs"][1], duration_s=4.0)]
    a, _ = simulate_plan(small, tmp_path / "a")
    b, _ = simulate_plan(small, tmp_path / "b")
    for name in ("dataset.toml", "pseudo.npz", "random.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    other = dict(small, seed=12)
    c, _ = simulate_plan(other, tmp_path / "c")
    for ra, rc in zip(a.runs, c.runs, strict=True):
        # a new excitation (force band 0-200 Hz over 4 s: ~1600 independent samples) ...
        assert abs(np.corrcoef(ra.data["f1"], rc.data["f1"])[0, 1]) < 0.1
        # ... and new sensor noise (a1 + a1m is the noise of a1: white, 8192 samples)
        na, nc = (r.data["a1"] + r.data["a1m"] for r in (ra, rc))
        assert abs(np.corrcoef(na, nc)[0, 1]) < 0.05
        assert ra.rms("f1") == pytest.approx(rc.rms("f1"), rel=0.01)


def test_recorded_force_is_the_seeded_ideal_force_plus_its_noise(made):
    _, ds, truth = made
    run, info = ds.runs[1], truth["runs"][1]
    f = run.data["f1"]
    n = f.size
    ideal = random_force(64.0, FS, 1.0, (0.0, 200.0), info["seeds"]["excitation"]).f
    e = f - ideal
    assert np.sqrt(np.mean(e**2)) == pytest.approx(F_NOISE, abs=4 * F_NOISE / np.sqrt(2 * n))
    # planned r.m.s. within its sampling error: rms^2 = L^2 + sigma^2 +- 2 L sigma / sqrt(n)
    assert abs(np.mean(f**2) - 1.0 - F_NOISE**2) < 4 * 2 * F_NOISE / np.sqrt(n)
    assert run.level_rms_n == 1.0  # declared nominal level


def test_direction_and_displacement_sensors(made):
    _, ds, truth = made
    for run, info in zip(ds.runs, truth["runs"], strict=True):
        np.testing.assert_array_equal(run.data["a1m"], -run.plus_x("a1m"))
        # a1m is a1 without noise, negated: a1 + a1m is the a1 noise
        resid = run.data["a1"] + run.data["a1m"]
        assert np.std(resid) == pytest.approx(A_NOISE, rel=0.05)
        # sdof: the isolator's relative displacement is x1
        assert info["dx_rms_m"] == pytest.approx(run.rms("d1"), rel=2e-3)


def test_pseudo_random_h1_is_the_analytic_accelerance_within_1_percent(made):
    _, ds, _ = made
    run = ds.runs[0]
    e = frf_estimate(run.data["f1"], run.data["a1"], FS, nperseg=4096, window="boxcar",
                     overlap=0.0)
    sel = (e.f_hz >= 5.0) & (e.f_hz <= 100.0)
    ratio = e.h1[sel] / frf(RIG, e.f_hz[sel])
    assert np.max(np.abs(ratio - 1.0)) < 0.01
    # and the accelerance from the displacement sensor (H1 of d1, times -w^2)
    ed = frf_estimate(run.data["f1"], run.data["d1"], FS, nperseg=4096, window="boxcar",
                      overlap=0.0)
    w = 2 * np.pi * ed.f_hz[sel]
    assert np.max(np.abs(-w**2 * ed.h1[sel] / frf(RIG, ed.f_hz[sel]) - 1.0)) < 0.01


@pytest.mark.parametrize("run_index,nperseg,window", [(0, 4096, "boxcar"),
                                                      (1, 4096, "hann")])
def test_modal_fit_recovers_truth(made, run_index, nperseg, window):
    _, ds, truth = made
    run = ds.runs[run_index]
    e = frf_estimate(run.data["f1"], run.data["a1"], FS, nperseg=nperseg, window=window,
                     overlap=0.0 if window == "boxcar" else 0.5)
    fit = fit_modes(e.f_hz, e.h1, band_hz=(5.0, 100.0), n_modes=1)
    f_true = truth["linear"]["natural_frequencies_hz"][0]
    z_true = truth["linear"]["damping_ratios"][0]
    assert fit.frequencies_hz[0] == pytest.approx(f_true, abs=0.1)
    assert fit.damping_ratios[0] == pytest.approx(z_true, abs=0.002)
    if window == "hann":  # the paper's chain: a few % on every line of 5-100 Hz
        sel = (e.f_hz >= 5.0) & (e.f_hz <= 100.0)
        err = np.abs(e.h1[sel] / frf(RIG, e.f_hz[sel]) - 1.0)
        assert np.median(err) < 0.01 and np.max(err) < 0.06


def test_steady_sine_response_is_the_frf_times_the_force(made):
    _, ds, _ = made
    run = ds.runs[2]
    d = run.data["a1m"] * -1.0
    X = sine_phasors(d, FS, [30.0])[0]
    F = sine_phasors(run.data["f1"], FS, [30.0])[0]
    assert abs(F) == pytest.approx(0.5, rel=1e-3)
    assert X / F == pytest.approx(frf(RIG, 30.0), rel=2e-3)


def test_stepped_sweeps_give_the_frf_at_every_step_up_and_down(made):
    _, ds, _ = made
    out = {}
    for run in ds.runs[3:]:
        direction = "up" if run.excitation == "sweep-up" else "down"
        sch = step_schedule(run.start_hz, run.stop_hz, run.step_hz, run.dwell_s,
                            run.sample_rate_hz, direction, run.meta["settle_s"])
        res = stepped_sine_frf(run.data["f1"], -run.data["a1m"], sch, FS)
        # the force phasor's noise over a steady part of n samples: F_NOISE sqrt(2 / n)
        n = int(sch.stop[0] - sch.steady_start[0])
        tol = 5 * F_NOISE * np.sqrt(2.0 / n) / 0.5
        np.testing.assert_allclose(res.H, frf(RIG, res.f_hz), rtol=tol)
        out[direction] = dict(zip(res.f_hz.tolist(), res.H, strict=True))
    assert sorted(out["up"]) == sorted(out["down"]) == [5.0, 25.0, 45.0, 65.0, 85.0, 105.0]


def test_multivalued_run_fails_naming_the_run_and_writes_nothing(tmp_path):
    plan = copy.deepcopy(PLAN)
    plan["isolator"] = {"effects": ["linear_spring", "viscous_damper", "power_law_stiffness"],
                        "params": {"k_d": K, "c": C, "alpha": 2.0, "gamma": 5e9}}
    plan["runs"] = [{"type": "random", "level": 0.05, "duration_s": 2.0,
                     "sample_rate_hz": FS, "file": "gentle.npz"},
                    {"type": "random", "level": 2.0, "duration_s": 2.0,
                     "sample_rate_hz": FS, "file": "hard.npz"}]
    with pytest.raises(IntegrationError) as ei:
        simulate_plan(plan, tmp_path / "mv")
    msg = str(ei.value)
    assert "hard.npz" in msg and "MULTIVALUED" in msg and "gentle" not in msg
    assert not (tmp_path / "mv").exists() and not truth_path_for(tmp_path / "mv").exists()
