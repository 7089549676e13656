"""Term search (calib.discrepancy.term_search) on component-type data with known laws.

The motion is a random, resonance-shaped displacement built here in the frequency domain;
the force is the law of a ``sim.effects`` element evaluated along it (stateful laws by
``sim.integrate.simulate_component``), plus sensor noise. Assertions: the true family's
term ranks first with inclusion probability 1, its coefficient recovers the law's
parameter, and a linear isolator selects nothing.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.discrepancy.term_search import (
    FAMILY_EFFECTS,
    candidate_terms,
    fit_linear_baseline,
    term_search,
)
from sim.effects import (
    EFFECTS,
    BoucWen,
    CoulombFriction,
    CubicDamping,
    LinearSpring,
    Maxwell,
    PolynomialStiffness,
    ViscousDamper,
)
from sim.errors import ParameterError
from sim.integrate import simulate_component
from sim.measure.restoring_force import component_restoring_force

FS, T, BAND = 512.0, 8.0, (8.0, 150.0)
K, C, M1 = 81.0e3, 44.6, 1.3
LEVELS = (2e-6, 6e-6, 1.8e-5)  # r.m.s. dx of the three runs (m)


def _motion(x_rms, seed):
    """Periodic random dx with the spectral shape of the s.d.o.f. rig's response, inside
    the flat part of the band window (so that the model evaluated on the reconstructed
    motion is exact; out-of-band motion is not measurable, see restoring_force)."""
    n = int(FS * T)
    f = np.fft.rfftfreq(n, 1 / FS)
    g = np.random.default_rng(seed)
    F = (g.standard_normal(f.size) + 1j * g.standard_normal(f.size)) * ((f > 10) & (f < 140))
    w = 2 * np.pi * f
    x = np.fft.irfft(F / (K - M1 * w**2 + 1j * w * C), n)
    v = np.fft.irfft(1j * w * F / (K - M1 * w**2 + 1j * w * C), n)
    s = x_rms / np.std(x)
    return x * s, v * s


def _runs(law, seed, noise=(2e-3, 2e-8)):
    """law(x, v) -> G; noise (force N, displacement m) r.m.s."""
    out = []
    g = np.random.default_rng(1000 + seed)
    for i, lev in enumerate(LEVELS):
        x, v = _motion(lev, 10 * seed + i)
        G = law(x, v)
        out.append(component_restoring_force(G + noise[0] * g.standard_normal(x.size),
                                             x + noise[1] * g.standard_normal(x.size), FS,
                                             band_hz=BAND, noise_force=noise[0],
                                             noise_displacement=noise[1]))
    return out


def _stateful(elem, theta):
    iso = LinearSpring() + ViscousDamper() + elem
    th = np.concatenate([[K, C], theta])

    def law(x, v):
        s = simulate_component(iso, th, x, FS, dv=v)
        assert s.ok, s.message
        return s.G

    return law


def linear(x, v):
    return K * x + C * v


def test_library_maps_to_registered_effects():
    terms = candidate_terms(1e-5, 3e-3)
    fams = {t.family for t in terms}
    assert fams == set(FAMILY_EFFECTS)
    for t in terms:
        assert t.effect in EFFECTS and t.effect in FAMILY_EFFECTS[t.family]
        params = t.parameters(1.0)
        names = set(EFFECTS[t.effect](**({"orders": (2,)} if t.effect ==
                                          "polynomial_stiffness" else {})).param_names)
        assert set(params) <= names


@pytest.mark.parametrize("seed", [0, 1])
def test_linear_isolator_selects_nothing(seed):
    ts = term_search(_runs(linear, seed), rng=seed)
    assert ts.selected == ()
    assert max(ts.families.values()) < ts.inclusion_threshold
    assert "no missing term" in ts.reading


def test_cubic_damping_term_first_and_coefficient():
    c3 = 2e5
    ts = term_search(_runs(lambda x, v: linear(x, v) + c3 * v**3, 0), rng=0)
    best = ts.best
    assert best.term.name == "dv^3" and best.inclusion_probability == 1.0
    assert best.family == "nonlinear_damping" and "cubic_damping" in best.effects
    assert best.parameters["c3"] == pytest.approx(c3, rel=0.05)
    assert ts.explained_share > 0.9


def test_asymmetric_quadratic_stiffness_first_and_coefficient():
    k2 = 1.5e8
    ts = term_search(_runs(lambda x, v: linear(x, v) + k2 * x**2, 0), rng=0)
    assert ts.best.term.name == "dx^2" and ts.best.family == "asymmetric_stiffness"
    assert ts.best.parameters["k2"] == pytest.approx(k2, rel=0.05)


def test_softening_power_law_first():
    gamma = 5e7  # Eq. 8 with alpha = 2 (the paper's Isolator 1 value)
    ts = term_search(_runs(lambda x, v: linear(x, v) - gamma * x * np.abs(x), 0), rng=0)
    assert ts.best.term.name == "dx|dx|^1"
    assert ts.best.parameters["gamma"] == pytest.approx(gamma, rel=0.05)


def test_coulomb_friction_first():
    Fc = 0.05
    el = CoulombFriction(v_eps=5e-5)
    ts = term_search(_runs(lambda x, v: linear(x, v) + el.force([Fc], x, v), 1), rng=1)
    assert ts.best.family == "friction" and ts.best.inclusion_probability == 1.0
    assert ts.best.admissible
    assert ts.families["friction"] == max(ts.families.values())


def test_maxwell_branch_first_with_stiffness():
    f_ref = 40.0
    tau = 1.0 / (2 * np.pi * f_ref)
    km = 1e4
    ts = term_search(_runs(_stateful(Maxwell(), [km, km * tau]), 0), rng=0)
    assert ts.best.family == "viscoelastic"
    p = ts.best.parameters
    # the selected branch's corner is within a factor 2 of the true one
    assert 0.5 < (p["c_m"] / p["k_m"]) / tau < 2.0
    assert ts.best.admissible


def test_bouc_wen_hysteresis_first():
    zmax = 1.2e-5
    b = 1.0 / (2 * zmax)
    ts = term_search(_runs(_stateful(BoucWen(), [8e3, b, b, 1.0]), 0), rng=0)
    assert ts.best.family == "hysteresis" and ts.best.inclusion_probability == 1.0
    assert ts.best.parameters["k_bw"] > 0


def test_calibrated_model_given_as_isolator_leaves_nothing():
    iso = LinearSpring() + ViscousDamper() + PolynomialStiffness(orders=(2,))
    k2 = 1.5e8
    runs = _runs(lambda x, v: linear(x, v) + k2 * x**2, 2)
    ts = term_search(runs, isolator=iso, theta=[K, C, k2], rng=2)
    assert ts.selected == ()
    # and the residual is the noise only
    assert ts.residual_share < 3 * runs[-1].sigma_G / runs[-1].G_rms


def test_linear_baseline_recovers_k_c():
    k, c = fit_linear_baseline(_runs(linear, 3))
    assert k == pytest.approx(K, rel=1e-3) and c == pytest.approx(C, rel=2e-2)


def test_same_seed_same_answer_and_cubic_damping_model_path():
    runs = _runs(lambda x, v: linear(x, v) + 2e5 * v**3, 4)
    a = term_search(runs, rng=5)
    b = term_search(runs, rng=5)
    assert [r.inclusion_probability for r in a.ranked] == \
        [r.inclusion_probability for r in b.ranked]
    iso = LinearSpring() + ViscousDamper() + CubicDamping()
    c = term_search(runs, isolator=iso, theta=[K, C, 2e5], rng=5)
    assert c.selected == ()


def test_validation():
    runs = _runs(linear, 0)
    with pytest.raises(ParameterError, match="threshold"):
        term_search(runs, threshold=2.0)
    with pytest.raises(ParameterError, match="n_bootstrap"):
        term_search(runs, n_bootstrap=3)
    with pytest.raises(ParameterError, match="theta"):
        term_search(runs, isolator=LinearSpring() + ViscousDamper())
    with pytest.raises(ParameterError, match="G_model"):
        term_search(runs, G_model=[np.zeros(3)])
    with pytest.raises(ParameterError, match="samples"):
        term_search([])
