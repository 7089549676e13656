"""What the data cannot tell apart: the loop's coverage notes (calib.discrepancy.loop.
coverage_notes) and the declared drive frequencies they rest on (drive_range_hz)."""

import types

import numpy as np
import pytest

from calib.discrepancy.builder import as_spec
from calib.discrepancy.candidates import library_candidates
from calib.discrepancy.loop import coverage_notes
from calib.discrepancy.report import write_html
from calib.models import parse_model_spec
from sim.effects.viscoelastic import Maxwell
from sim.measure.rf_dataset import drive_range_hz


def _run(**kw):
    base = dict(frequency_hz=None, start_hz=None, stop_hz=None, band_hz=None)
    return types.SimpleNamespace(**{**base, **kw})


def test_drive_range_of_each_excitation():
    assert drive_range_hz(_run(frequency_hz=10.0)) == (10.0, 10.0)
    assert drive_range_hz(_run(start_hz=105.0, stop_hz=5.0)) == (5.0, 105.0)
    assert drive_range_hz(_run(band_hz=(0.0, 100.0))) == (0.0, 100.0)
    assert drive_range_hz(_run()) is None


def test_a_maxwell_branch_at_one_frequency_is_a_stiffness_and_a_damping():
    # the physics behind the note: integrated in time along a 10-Hz sine, the branch's
    # steady force is Re K(w) x + (Im K(w) / w) v -- a spring and a dashpot that a free
    # k_d and c absorb exactly
    from sim.effects import Isolator
    from sim.integrate.component import component_force_batch

    fs, f = 4096.0, 10.0
    w = 2 * np.pi * f
    t = np.arange(int(2 * fs)) / fs
    x, v = 1e-4 * np.sin(w * t), 1e-4 * w * np.cos(w * t)
    th = np.array([[2.0e4, 20.0]])                    # k_m N/m, c_m N s/m: tau = 1 ms
    g, st, _ = component_force_batch(Isolator(Maxwell()), th, x, v, fs, substeps=4)
    K = 2.0e4 * 1j * w * 1e-3 / (1 + 1j * w * 1e-3)  # k_m i w tau / (1 + i w tau)
    late = t > 0.1                                     # 100 tau after the start
    assert st[0] == 0
    np.testing.assert_allclose(g[0, late], K.real * x[late] + K.imag / w * v[late],
                               atol=1e-4 * np.abs(K) * 1e-4)


def test_note_at_one_drive_frequency_names_the_rate_dependent_candidates():
    spec = as_spec("paper")
    cands = library_candidates(spec, "component", likelihood="restoring-force")
    notes = coverage_notes(spec, (10.0, 10.0), cands)
    assert len(notes) == 1 and "10 Hz" in notes[0]
    assert "maxwell" in notes[0] and "coulomb_friction" not in notes[0]
    # several frequencies, undeclared ones, or a damping the data cannot re-fit: no note
    assert coverage_notes(spec, (5.0, 50.0), cands) == []
    assert coverage_notes(spec, None, cands) == []
    fixed_c = parse_model_spec({"model": {"builtin": "linear"}, "fixed": {"c": 44.6},
                                "model_error": {"enabled": False}})
    assert coverage_notes(fixed_c, (10.0, 10.0), cands) == []


def test_notes_reach_the_report(tmp_path):
    d = {"baseline": "paper", "candidates": [], "selected": [],
         "iterations": [{"model": "paper", "error": 0.99, "elpd": -1.0}],
         "settings": {"dataset": "x"}, "notes": ["every run drives at 10 Hz: test"]}
    page = write_html(d, tmp_path / "r.html").read_text()
    assert "<b>Note:</b> every run drives at 10 Hz: test." in page


@pytest.mark.parametrize("kind", ["sdof"])
def test_no_note_without_rate_dependent_candidates(kind):
    spec = as_spec("paper")
    cands = [c for c in library_candidates(spec, kind) if not c.effect.linear]
    assert coverage_notes(spec, (10.0, 10.0), cands) == []
