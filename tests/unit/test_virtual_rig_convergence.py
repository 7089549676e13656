"""The virtual rig's default integration ("auto") gives data converged to continuous time.

Reference: the periodic steady state of the linear s.d.o.f. rig under the recorded
(periodic, band-limited) force, computed in the frequency domain from the textbook
accelerance -w^2 / (k - m w^2 + i w c) -- not by the code under test.
"""

import numpy as np
import pytest

from sim.limits import use_limits
from sim.virtual_rig import simulate_plan

M1, K, C = 1.33, 81e3, 44.6
FS = 256.0


def _plan(oversample, noise):
    p = {"format": "isocal-rig-plan/1", "name": "conv", "seed": 3,
         "rig": {"kind": "sdof", "m1_kg": M1},
         "isolator": {"effects": ["linear_spring", "viscous_damper"],
                      "params": {"k_d": K, "c": C}},
         "sensors": [{"name": "f1", "quantity": "force", "at": "m1", "noise_rms": 0.0},
                     {"name": "a1", "quantity": "acceleration", "at": "m1",
                      "noise_rms": noise}],
         "runs": [{"type": "random", "levels": [0.1, 0.9], "duration_s": 8.0,
                   "sample_rate_hz": FS, "band_hz": [0.0, 100.0]}]}
    if oversample is not None:
        p["simulation"] = {"oversample": oversample}
    return p


def _exact(f):
    w = 2 * np.pi * np.fft.rfftfreq(f.size, 1 / FS)
    return np.fft.irfft(-(w**2) / (K - M1 * w**2 + 1j * w * C) * np.fft.rfft(f), f.size)


def _rel_errors(ds):
    return [np.linalg.norm(r.data["a1"] - _exact(r.data["f1"])) /
            np.linalg.norm(_exact(r.data["f1"])) for r in ds.runs]


def test_default_noise_free_records_equal_the_exact_steady_state(tmp_path):
    ds, truth = simulate_plan(_plan(None, 0.0), tmp_path / "auto")
    assert truth["simulation"]["oversample"] == "auto"
    for run in truth["runs"]:
        assert run["oversample_check"]["converged"]
        assert run["oversample"] >= 16  # Richardson from (r / 2, r), r doubled from 4
    # REL_TOL 1e-6 on the step-halving change of the extrapolated records
    assert max(_rel_errors(ds)) < 1e-6
    # the old default, plain first-order hold at oversample 4: ~(pi f / (4 fs))^2 / 3
    old, _ = simulate_plan(_plan(4, 0.0), tmp_path / "four")
    assert min(_rel_errors(old)) > 1e-3


def test_noisy_sensor_error_is_far_below_the_noise_over_the_whole_record(tmp_path):
    noise = 2e-3
    ds, truth = simulate_plan(_plan(None, noise), tmp_path / "noisy")
    for run, info in zip(ds.runs, truth["runs"], strict=True):
        assert info["oversample_check"]["converged"]
        e = run.data["a1"] - _exact(run.data["f1"])  # = the sensor noise + the model error
        assert np.std(e) == pytest.approx(noise, rel=4 / np.sqrt(e.size))
    # the discretisation part alone: the noise is the same draw (same seeds) at any rate
    with use_limits(max_oversample=512):  # the reference rate is above the default limit
        fine, _ = simulate_plan(dict(_plan(512, noise), name="conv"), tmp_path / "fine")
    d = np.concatenate([a.data["a1"] - b.data["a1"] for a, b in zip(ds.runs, fine.runs,
                                                                    strict=True)])
    assert np.linalg.norm(d) / noise < 0.05  # AUTO_TOL 0.02 per run, 2 runs
