"""The §6 / Figure 13 reproduction: one clamp parameter, then predicted level trends."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

STUDY = Path(__file__).resolve().parents[2] / "studies" / "paper_reproduction.py"


@pytest.fixture(scope="module")
def rep(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("paper_reproduction", STUDY)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(mod)
    out = tmp_path_factory.mktemp("paper_reproduction")
    r = mod.run("k_r", out, verbose=False)
    r.png = out / "figure13.png"
    r.report_text = mod.report(r)
    return r


def test_nominal_beam_misses_and_one_clamp_parameter_fixes_it(rep):
    # §6: with the physical beam the model over-predicts the measured peaks
    assert np.max(np.abs(rep.nominal_misfit_hz)) > 1.0
    assert np.mean(rep.nominal_misfit_hz) > 0
    # one rotational clamp stiffness: all six lowest-level f1, f2 within 1.0 Hz
    assert rep.misfit_hz.shape == (3, 2)
    assert rep.max_misfit_hz <= 1.0
    assert np.all(np.abs(rep.f_pred_hz[:, 0, :] - rep.f_meas_hz[:, 0, :]) <= 1.0)
    # a compliant clamp: between free rotation and rigid, in both candidate fits
    assert 1e2 < rep.value < 1e8
    assert 1.0 < rep.fixity < 1e3  # k_r L / EI: much stiffer than the beam, not rigid
    assert rep.fits["E"][0] < 70e9  # E alone must drop to match: the clamp in disguise
    assert rep.fits["k_r"][2] <= 1.0


def test_predicted_trends_have_the_measured_signs_and_ordering(rep):
    df = rep.df_pred_hz  # (isolator, s.d.o.f. level, peak)
    # softening isolators (Table 2) lower both peaks, monotonically with level
    assert np.all(df[:, 1:, :] <= 1e-9)
    assert np.all(np.diff(df, axis=1) <= 1e-9)
    top = df[:, -1, :]
    # §5/§6: Isolator 3 shifts peak 1 more than Isolator 1 ...
    assert top[2, 0] < top[0, 0] < 0
    # ... while Isolator 1 shifts peak 2 more than peak 1, and Isolator 3 the reverse
    assert top[0, 1] < top[0, 0]
    assert abs(top[2, 1]) < abs(top[2, 0])
    # the measured changes show the same at the highest m.d.o.f. level
    meas = rep.df_meas_hz[:, -1, :]
    assert meas[2, 0] < meas[0, 0] < 0 and meas[0, 1] < meas[0, 0]
    # and predicted and measured agree in sign wherever a change was measured
    n = rep.df_meas_hz.shape[1]
    m, p = rep.df_meas_hz, df[:, :n, :]
    nz = np.isfinite(m) & (np.abs(m) > 0)
    assert np.all(np.sign(p[nz]) == np.sign(m[nz]))


def test_study_outputs(rep):
    assert rep.png.stat().st_size > 10_000
    assert rep.png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"largest misfit: {rep.max_misfit_hz:.3f} Hz" in rep.report_text
