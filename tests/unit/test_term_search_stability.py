"""Stability selection of the term search (calib.discrepancy.term_stability) and the
loop's ordering/pruning of candidates by its probabilities (candidates.sindy_order).

Synthetic component-type runs: a random resonance-shaped motion built in the frequency
domain, a known force law along it, white or coloured sensor noise. Assertions: a cubic
stiffness gives its family P >= 0.8 and the friction / damping / hysteresis /
viscoelastic families P <= 0.3; a linear isolator (the null) gives every family
P <= 0.3, also with coloured force noise much larger than white (the whitening) and
on an s.d.o.f. reconstruction whose dx is noise-dominated at low frequencies (the
coherence screen; without it a Maxwell branch reaches P >= 0.8).
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.discrepancy.candidates import as_candidate, sindy_order
from calib.discrepancy.term_search import term_search
from sim.measure.restoring_force import component_restoring_force

FS, T, BAND = 512.0, 8.0, (8.0, 150.0)
K, C, M1 = 81.0e3, 44.6, 1.3
LEVELS = (2e-6, 6e-6, 1.8e-5)  # r.m.s. dx of the three runs (m)


def _motion(x_rms, g):
    n = int(FS * T)
    f = np.fft.rfftfreq(n, 1 / FS)
    F = (g.standard_normal(f.size) + 1j * g.standard_normal(f.size)) * ((f > 10) & (f < 140))
    w = 2 * np.pi * f
    H = F / (K - M1 * w**2 + 1j * w * C)
    x, v = np.fft.irfft(H, n), np.fft.irfft(1j * w * H, n)
    s = x_rms / np.std(x)
    return x * s, v * s


def _coloured(n, g, sigma):
    """Noise of r.m.s. sigma with a 1/f^2 power spectrum above 8 Hz (red)."""
    f = np.fft.rfftfreq(n, 1 / FS)
    S = (g.standard_normal(f.size) + 1j * g.standard_normal(f.size)) / np.maximum(f, 8.0)
    e = np.fft.irfft(S, n)
    return e * sigma / np.std(e)


def _runs(law, seed, noise_f=2e-3, noise_x=2e-8, colour=0.0):
    g = np.random.default_rng(seed)
    out = []
    for lev in LEVELS:
        x, v = _motion(lev, g)
        n = x.size
        e = noise_f * g.standard_normal(n) + (_coloured(n, g, colour) if colour else 0.0)
        out.append(component_restoring_force(law(x, v) + e, x + noise_x * g.standard_normal(n),
                                             FS, band_hz=BAND, noise_force=noise_f,
                                             noise_displacement=noise_x))
    return out


def linear(x, v):
    return K * x + C * v


ABSENT_FOR_CUBIC = ("friction", "nonlinear_damping", "hysteresis", "viscoelastic",
                    "asymmetric_stiffness")


@pytest.mark.parametrize("seed", [0, 1])
def test_cubic_stiffness_family_high_others_low(seed):
    k3 = 0.01 * K / LEVELS[-1] ** 2  # 1 % of the linear force at the top level's r.m.s.
    ts = term_search(_runs(lambda x, v: linear(x, v) + k3 * x**3, seed), rng=seed)
    assert ts.method == "stability"
    assert ts.families["power_stiffness"] >= 0.8
    assert ts.ranked[0].term.name == "dx^3"
    for f in ABSENT_FOR_CUBIC:
        assert ts.families[f] <= 0.3, (f, ts.families)
    # the full-data coefficient recovers the law (not a number copied from the code)
    assert ts.ranked[0].coefficient == pytest.approx(k3, rel=0.1)


@pytest.mark.parametrize("seed", [2, 3])
def test_null_every_family_low(seed):
    ts = term_search(_runs(linear, seed), rng=seed)
    assert max(ts.families.values()) <= 0.3, ts.families
    assert ts.selected == ()


def test_null_with_coloured_noise_stays_low():
    # red force noise 10x the white noise: the per-block variance whitens it
    ts = term_search(_runs(linear, 4, colour=2e-2), rng=4)
    assert max(ts.families.values()) <= 0.3, ts.families


def test_same_seed_same_probabilities_and_method_check():
    runs = _runs(linear, 5)
    a = term_search(runs, rng=7)
    b = term_search(runs, rng=7)
    assert [r.inclusion_probability for r in a.ranked] == \
        [r.inclusion_probability for r in b.ranked]
    from sim.errors import ParameterError

    with pytest.raises(ParameterError, match="method"):
        term_search(runs, method="lasso")


def _cands(*names):
    return [as_candidate(n) for n in names]


def test_sindy_order_prunes_only_with_a_confident_proposal():
    cands = _cands("cubic_damping", "coulomb_friction", "maxwell", "clamp_compliance")
    p = {"cubic_damping": 0.05, "coulomb_friction": 0.95, "maxwell": 0.5}
    out = sindy_order(cands, p)
    assert [c.name for c in out] == ["coulomb_friction", "maxwell", "clamp_compliance",
                                     "cubic_damping"]
    pruned = [c for c in out if not c.evaluable]
    assert [c.name for c in pruned] == ["cubic_damping"]
    assert "P = 0.05" in pruned[0].reason and "coulomb_friction" in pruned[0].reason
    # no confident proposal: order only; prune=False: order only; failed search: as is
    weak = {"cubic_damping": 0.05, "coulomb_friction": 0.6}
    assert all(c.evaluable for c in sindy_order(cands, weak))
    assert all(c.evaluable for c in sindy_order(cands, p, prune=False))
    assert sindy_order(cands, {"error": "x"}) == cands


def _sdof_runs(seed, sigma_a=0.05):
    """s.d.o.f.-rig reconstruction (G = F - m1 a, dx from a) of a linear isolator, the
    accelerometer noise undeclared and the wide default band: at the low levels dx is
    mostly integrated noise at low frequencies (errors in variables, shared with G)."""
    from sim.measure.restoring_force import sdof_restoring_force

    g = np.random.default_rng(seed)
    out = []
    for lev in LEVELS:
        x, v = _motion(lev, g)
        n = x.size
        w = 2 * np.pi * np.fft.rfftfreq(n, 1 / FS)
        a = np.fft.irfft(-(w**2) * np.fft.rfft(x), n)
        F = M1 * a + linear(x, v)
        out.append(sdof_restoring_force(F + 2e-3 * g.standard_normal(n),
                                        a + sigma_a * g.standard_normal(n), FS, M1,
                                        band_hz=(2.0, 200.0)))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_errors_in_variables_screened_by_coherence(seed):
    from calib.discrepancy.term_search import _pooled, candidate_terms, fit_linear_baseline
    from calib.discrepancy.term_stability import stability_fit

    runs = _sdof_runs(seed)
    ts = term_search(runs, rng=seed)
    assert max(ts.families.values()) <= 0.3, ts.families
    # without the coherence screen the attenuated low-frequency stiffness is a "certain"
    # Maxwell branch: the failure the screen removes
    k, c = fit_linear_baseline(runs)
    dx, dv = _pooled(runs)
    terms = candidate_terms(np.sqrt(np.mean(dx**2)), np.sqrt(np.mean(dv**2)))
    off = stability_fit(runs, [r.G - k * r.dx - c * r.dv for r in runs], terms,
                        min_coherence=0.0, rng=np.random.default_rng(seed))
    assert off["p_family"]["viscoelastic"] >= 0.8
