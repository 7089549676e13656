"""The bundled Silverbox excerpt (real electronic Duffing oscillator, volts as given).

Physics of the real circuit: the best linear approximation's resonance is near 68 Hz at
the lowest level and rises with level (a hardening spring); both well outside the BLA's
own noise. Also: the study's exact periodic decimation and the excerpt's provenance.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sim.dataset import read_dataset
from sim.measure.periodic import analyse_run

ROOT = Path(__file__).resolve().parents[2]
EXCERPT = ROOT / "calib" / "data" / "real" / "silverbox-excerpt"


def _resonance(bla, band=(40.0, 100.0)):
    """Natural frequency (Hz) of the BLA by the s.d.o.f. fit 1/G = a - m w^2 + i c w
    (linear least squares on the lines in ``band``), and its s.d. from the BLA noise
    (refits of perturbed BLAs)."""
    sel = (bla.frequency_hz >= band[0]) & (bla.frequency_hz <= band[1])
    w = 2 * np.pi * bla.frequency_hz[sel]

    def fit(G):
        A = np.column_stack([np.ones_like(w), -w**2])
        a, m = np.linalg.lstsq(A, np.real(1.0 / G[sel]), rcond=None)[0]
        return np.sqrt(a / m) / (2 * np.pi)

    g = np.random.default_rng(0)
    sd = np.sqrt(bla.variance / 2)
    draws = [fit(bla.G + sd * (g.standard_normal(sd.size) + 1j * g.standard_normal(sd.size)))
             for _ in range(50)]
    return fit(bla.G), float(np.std(draws))


def test_excerpt_is_small_and_cited():
    size = sum(p.stat().st_size for p in EXCERPT.iterdir())
    assert size <= 1_000_000
    text = (EXCERPT / "README.md").read_text()
    assert "Wigren" in text and "Noel" in text
    ds = read_dataset(EXCERPT)
    assert ds.rig.kind == "sdof" and ds.rig.m1_kg is None and "volts" in ds.description


def test_bla_resonance_near_68hz_rises_with_level():
    ds = read_dataset(EXCERPT)
    assert len(ds.runs) == 5
    res = []
    for run in ds.runs:
        assert run.excitation == "multisine" and run.periods >= 2
        res.append(_resonance(analyse_run(run, "f1", "x1").bla))
    f = np.array([r[0] for r in res])
    sd = np.array([r[1] for r in res])
    assert 66.0 < f[0] < 70.5  # README: about 68.6 Hz at low level
    assert np.all(np.diff(f) > 3 * np.hypot(sd[1:], sd[:-1]))  # hardening, not noise
    assert f[-1] > 1.1 * f[0]


def test_study_periodic_decimation_is_exact_for_band_limited_periodic_signals():
    spec = importlib.util.spec_from_file_location("real_silverbox",
                                                  ROOT / "studies" / "real_silverbox.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    n, P, D = 64, 3, 4
    k = np.arange(1, 7)  # lines below the new Nyquist line n / (2 D) = 8
    t = np.arange(n * P)
    ph = np.random.default_rng(1).random(k.size) * 2 * np.pi
    x = np.sum(np.cos(2 * np.pi * k[:, None] * t / n + ph[:, None]), axis=0)
    assert np.allclose(mod.periodic_decimate(x, D), x[::D], atol=1e-12)
    with pytest.raises(ValueError):
        mod.periodic_decimate(x[:-1], D)
