"""Virtual component test (displacement in, force out): the force cell records the force law.

Eq. 8 with viscous damping is checked against the closed form k dx + c dv - gamma dx |dx|
written out here; a Maxwell branch (internal state) against its complex stiffness
k_m i w c_m / (k_m + i w c_m) in steady state.
"""

import copy
import math

import numpy as np
import pytest

from sim.dataset import read_dataset
from sim.errors import IntegrationError
from sim.measure import sine_phasors
from sim.virtual_rig import simulate_plan

FS = 2048.0
K, C, GAMMA = 81.0e3, 44.6, 5.0e7
F_NOISE = 1e-3
PLAN = {
    "name": "component", "seed": 9,
    "rig": {"kind": "component", "isolator": {"name": "Isolator 1 (virtual)"}},
    "isolator": {"effects": ["linear_spring", "viscous_damper", "power_law_stiffness"],
                 "params": {"k_d": K, "c": C, "alpha": 2.0, "gamma": GAMMA}},
    "sensors": [
        {"name": "x", "quantity": "displacement", "at": "base", "noise_rms": 0.0},
        {"name": "v", "quantity": "velocity", "at": "base", "noise_rms": 0.0},
        {"name": "f", "quantity": "force", "at": "m1", "noise_rms": F_NOISE},
    ],
    "runs": [
        {"type": "sine", "levels": [1e-4, 5e-4], "frequency_hz": 10.0, "duration_s": 1.0,
         "sample_rate_hz": FS},
        {"type": "random", "level": 1.5e-4, "band_hz": [1.0, 100.0], "duration_s": 4.0,
         "sample_rate_hz": FS},
        {"type": "sweep-up", "level": 1e-4, "start_hz": 5.0, "stop_hz": 50.0,
         "rate_hz_per_s": 45.0, "sample_rate_hz": FS},
    ],
}


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    return simulate_plan(PLAN, tmp_path_factory.mktemp("vr") / "component")


def test_force_is_the_force_law_at_the_imposed_motion_plus_noise(made):
    ds, truth = made
    assert read_dataset(ds.path) == ds
    for run in ds.runs:
        # README convention: the driven base reads -dx, the cell at m1 reads -G(dx, dv)
        dx, dv = -run.data["x"], -run.data["v"]
        law = K * dx + C * dv - GAMMA * dx * np.abs(dx)
        e = -run.data["f"] - law
        n = e.size
        assert abs(np.mean(e)) < 4 * F_NOISE / math.sqrt(n)
        assert np.std(e) == pytest.approx(F_NOISE, abs=4 * F_NOISE / math.sqrt(2 * n))
    amp = [r.meta.get("amplitude_m") for r in ds.runs]
    assert amp[:2] == [1e-4, 5e-4]
    assert -ds.runs[0].data["x"].min() == pytest.approx(1e-4, rel=1e-3)


def test_imposed_motion_is_the_planned_one(made):
    ds, truth = made
    sine, rnd = ds.runs[1], ds.runs[2]
    t = np.arange(sine.n_samples) / FS
    # the planned waveform is the isolator's dx; the base sensor reads x_base = -dx
    np.testing.assert_allclose(-sine.data["x"], 5e-4 * np.sin(2 * np.pi * 10 * t),
                               atol=1e-15)
    np.testing.assert_allclose(-sine.data["v"], 5e-4 * 2 * np.pi * 10 *
                               np.cos(2 * np.pi * 10 * t), atol=1e-12)
    assert rnd.rms("x") == pytest.approx(1.5e-4, rel=1e-12)
    assert rnd.meta["level_rms_m"] == 1.5e-4
    assert truth["runs"][2]["dx_rms_m"] == pytest.approx(1.5e-4, rel=1e-6)


@pytest.mark.slow  # compiles the RK4 state driver (~8 s)
def test_maxwell_branch_has_its_complex_stiffness(tmp_path):
    plan = copy.deepcopy(PLAN)
    km, cm = 2.0e4, 20.0
    plan["isolator"] = {"effects": ["linear_spring", "maxwell"],
                        "params": {"k_d": K, "k_m": km, "c_m": cm}}
    plan["sensors"][2]["noise_rms"] = 0.0
    plan["runs"] = [{"type": "sine", "level": 1e-4, "frequency_hz": f, "duration_s": 1.0,
                     "sample_rate_hz": FS, "preroll_s": 0.05, "file": f"maxwell_{i}.npz"}
                    for i, f in enumerate((2.0, 30.0, 150.0))]
    ds, _ = simulate_plan(plan, tmp_path / "mx")
    for run, f in zip(ds.runs, (2.0, 30.0, 150.0), strict=True):
        X = sine_phasors(run.data["x"], FS, [f])[0]
        F = sine_phasors(run.data["f"], FS, [f])[0]
        w = 2 * np.pi * f
        k_star = K + km * 1j * w * cm / (km + 1j * w * cm)
        assert F / X == pytest.approx(k_star, rel=1e-5)


def test_displacement_beyond_the_single_valued_range_fails(tmp_path):
    plan = copy.deepcopy(PLAN)
    x_star = K / (2 * GAMMA)  # Eq. 8 tangent k_d - 2 gamma |dx| vanishes: 0.81 mm
    plan["runs"] = [{"type": "sine", "level": 1.2 * x_star, "frequency_hz": 10.0,
                     "duration_s": 1.0, "sample_rate_hz": FS, "file": "big.npz"}]
    with pytest.raises(IntegrationError, match=r"big\.npz.*MULTIVALUED"):
        simulate_plan(plan, tmp_path / "big")
    assert not (tmp_path / "big").exists()
