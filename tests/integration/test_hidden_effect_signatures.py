"""The discrepancy loop, part 1, on simulated data with a hidden effect.

S.d.o.f. rig (m1 = 1.3 kg, k_d = 81 kN/m, c = 44.6 N s/m: the paper's Isolator 1) driven
by band-limited random forces at three levels (0.1-0.9 N r.m.s.), simulated at 4096 Hz,
anti-alias filtered and decimated to 512 Hz like the paper's chain, with sensor noise. One
hidden effect at a time, each sized to change f_n or zeta by a few percent at the highest
level (or more at the lowest, for friction). The calibrated baseline is the linear model
with (k_d, c) fitted by least squares on G. Asserted: the term search ranks the true
family first with the highest inclusion probability, the designed signature names the
family, null data select nothing, and adding the found term makes the misfit fall. The
m.d.o.f. clamp compliance shows as a mode-selective misfit (FE model).

One isolator composition holds every hidden effect (the inactive ones at zero strength),
so that the compiled integrator is built once.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.discrepancy import signatures as S
from calib.discrepancy.term_search import (
    FAMILY_EFFECTS,
    fit_linear_baseline,
    model_force,
    term_search,
)
from sim.beam import fe
from sim.effects import (
    BoucWen,
    ClampCompliance,
    CoulombFriction,
    CubicDamping,
    LinearSpring,
    Maxwell,
    PolynomialStiffness,
    ViscousDamper,
    get_effect,
)
from sim.excitation import random_force
from sim.integrate import simulate
from sim.measure import anti_alias, decimate
from sim.measure.restoring_force import sdof_restoring_force
from sim.rigs import MdofRig, SdofRig
from sim.structure import sdof_structure

M1, K, C = 1.3, 81.0e3, 44.6
FS, R, T = 512.0, 8, 8.0
LEVELS = (0.1, 0.3, 0.9)
NOISE = 1e-3  # N and m/s^2, white, per sample

ISO = (LinearSpring() + ViscousDamper() + CoulombFriction(v_eps=2e-4) + CubicDamping()
       + Maxwell() + PolynomialStiffness(orders=(2,)) + BoucWen())
TAU = 1.0 / (2 * np.pi * 39.7)
#: theta = (k_d, c, F_c, c3, k_m, c_m, k2, k_bw, beta, gamma_bw, n); zero = inactive
HIDDEN = {
    "null": {},
    "friction": {"F_c": 0.025},
    "cubic_damping": {"c3": 8e4},
    "maxwell": {"k_m": 1e4},
    "asymmetric": {"k2": 1.5e8},
    "bouc_wen": {"k_bw": 8e3},
}
FAMILY = {"friction": "friction", "cubic_damping": "nonlinear_damping",
          "maxwell": "viscoelastic", "asymmetric": "asymmetric_stiffness",
          "bouc_wen": "hysteresis"}


def _theta(effect):
    p = dict(k_d=K, c=C, F_c=0.0, c3=0.0, k_m=0.0, c_m=1e4 * TAU, k2=0.0, k_bw=0.0,
             beta=3e4, gamma_bw=3e4, n=1.0)
    p.update(HIDDEN[effect])
    return np.array([p[n] for n in ISO.param_names])


def _runs(effect, seed=0):
    st = sdof_structure(SdofRig(m1=M1, k_d=K, c=C))
    out = []
    for i, lev in enumerate(LEVELS):
        fsim = FS * R
        exc = random_force(T, fsim, lev, (1.0, 150.0), rng=1000 * seed + i)
        s = simulate(st, ISO, _theta(effect), exc.f, fsim)
        assert s.ok, s.message
        f = decimate(anti_alias(exc.f, fsim, 200.0, 8), R)
        a = decimate(anti_alias(s.a[:, 0], fsim, 200.0, 8), R)
        g = np.random.default_rng(1000 * seed + 50 + i)
        out.append(sdof_restoring_force(f + NOISE * g.standard_normal(f.size),
                                        a + NOISE * g.standard_normal(f.size), FS, M1,
                                        band_hz=(8.0, 150.0), noise_force=NOISE,
                                        noise_accel=NOISE, level_rms_n=lev,
                                        excitation="random", name=f"{effect}_{lev}"))
    return out


@pytest.fixture(scope="module")
def data():
    return {e: _runs(e) for e in HIDDEN}


def _baseline(runs):
    k, c = fit_linear_baseline(runs)
    return k, c, [k * r.dx + c * r.dv for r in runs]


@pytest.mark.parametrize("effect", list(FAMILY))
def test_term_search_puts_the_true_family_first(data, effect):
    runs = data[effect]
    ts = term_search(runs, rng=0)
    best = ts.ranked[0]
    assert best.family == FAMILY[effect], ts.reading
    assert best.inclusion_probability == max(r.inclusion_probability for r in ts.ranked)
    assert ts.families[FAMILY[effect]] == 1.0
    assert best.admissible
    assert ts.best is best and FAMILY[effect] in ts.reading


def test_null_data_select_nothing(data):
    runs = data["null"]
    ts = term_search(runs, rng=0)
    assert ts.selected == () and "no missing term" in ts.reading
    _, _, Gm = _baseline(runs)
    sigs = [S.amplitude_trend(runs, Gm), S.asymmetry(runs, Gm),
            S.frequency_dependence(runs, Gm)]
    assert S.summarize(sigs) == []


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_null_data_select_nothing_other_seeds(seed):
    ts = term_search(_runs("null", seed), rng=seed)
    assert ts.selected == ()


@pytest.mark.parametrize("effect, signature", [
    ("friction", S.amplitude_trend), ("cubic_damping", S.amplitude_trend),
    ("bouc_wen", S.amplitude_trend), ("maxwell", S.frequency_dependence),
    ("asymmetric", S.asymmetry)])
def test_signature_reading_names_the_family(data, effect, signature):
    runs = data[effect]
    _, _, Gm = _baseline(runs)
    sig = signature(runs, Gm)
    assert sig.significant and sig.family == FAMILY[effect], sig.reading


@pytest.mark.parametrize("effect", ["cubic_damping", "asymmetric"])
def test_adding_the_found_term_makes_the_misfit_fall(data, effect):
    runs = data[effect]
    k, c, Gm = _baseline(runs)
    ts = term_search(runs, rng=0)
    best = ts.best
    elem = get_effect(best.term.effect, **({"orders": (2,)} if best.term.effect ==
                                            "polynomial_stiffness" else {}))
    assert best.term.effect in FAMILY_EFFECTS[best.family]
    iso = LinearSpring() + ViscousDamper() + elem
    dk, dc = ts.linear_correction
    theta = np.concatenate([[k + dk, c + dc], [best.parameters[n] for n in elem.param_names]])
    before = np.sqrt(np.mean(np.concatenate([(r.G - g)[r.valid]
                                             for r, g in zip(runs, Gm, strict=True)]) ** 2))
    Gm2 = model_force(runs, iso, theta)
    after = np.sqrt(np.mean(np.concatenate([(r.G - g)[r.valid]
                                            for r, g in zip(runs, Gm2, strict=True)]) ** 2))
    # the error falls, to what the true (hidden) model itself leaves (noise, out-of-band
    # motion that the accelerometers cannot measure)
    Gt = model_force(runs, ISO, _theta(effect))
    truth = np.sqrt(np.mean(np.concatenate([(r.G - g)[r.valid]
                                            for r, g in zip(runs, Gt, strict=True)]) ** 2))
    assert after < 0.5 * before
    assert after < 1.05 * truth
    # the found parameter is the hidden one
    hidden = HIDDEN[effect]
    (name, value), = hidden.items()
    assert best.parameters[name] == pytest.approx(value, rel=0.1)
    # and a new search on the augmented model finds nothing further (the bootstrap
    # search; the stability search's false hysteresis here is the next test)
    assert term_search(runs, G_model=Gm2, rng=1, method="bootstrap").selected == ()


@pytest.mark.xfail(strict=True, reason="known limitation (issue 18): after the asymmetric "
                   "quadratic term is added, the stability search selects bouc_wen at P 0.94")
def test_stability_search_finds_nothing_after_the_asymmetric_term(data):
    runs = data["asymmetric"]
    k, c, Gm = _baseline(runs)
    ts = term_search(runs, rng=0)
    best = ts.best
    elem = get_effect(best.term.effect, **({"orders": (2,)} if best.term.effect ==
                                            "polynomial_stiffness" else {}))
    iso = LinearSpring() + ViscousDamper() + elem
    dk, dc = ts.linear_correction
    theta = np.concatenate([[k + dk, c + dc], [best.parameters[n] for n in elem.param_names]])
    assert term_search(runs, G_model=model_force(runs, iso, theta), rng=1).selected == ()


def _mdof_rig(**kw):
    return MdofRig(L=0.670, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=M1,
                   k_d=K, m2=6.7, I2=0.012, **kw)


def test_clamp_compliance_shows_as_mode_selective_misfit():
    """Measured: compliant clamps (ClampCompliance, k_r = 5e4 N m/rad); model: ideal
    clamps with the right isolator; levels soften the isolator (Table 2 trend)."""
    k_levels = K * np.array([1.0, 0.95, 0.9, 0.85])
    ideal = fe.mdof_structure(_mdof_rig(), 8)
    clamp = ClampCompliance()
    real = fe.mdof_structure(clamp.apply(_mdof_rig(), clamp.default_theta()), 8)
    f_model = np.array([fe.natural_frequencies(ideal, k, 3) for k in k_levels])
    f_meas = np.array([fe.natural_frequencies(real, k, 3) for k in k_levels])
    se = 0.002 * f_meas  # modal-fit standard errors of 0.2 %
    g = np.random.default_rng(3)
    f_noisy = f_meas + se * g.standard_normal(f_meas.shape)
    e = np.array([S.isolator_energy_fractions(ideal, k, n_modes=3) for k in k_levels])
    assert e[0, 2] < 1e-6 < e[0, 0]  # mode 3 (a = L/2 is its node) has no isolator share
    sig = S.mode_selective_misfit(f_noisy, se, f_model, e)
    assert sig.significant and sig.family == "boundary"
    assert "clamp" in sig.reading
    # mode 3 has no isolator share: no isolator stiffness can absorb its misfit
    np.testing.assert_allclose(sig.unexplained[:, 2], sig.misfit[:, 2], atol=1e-9)
    assert np.all(np.abs(sig.unexplained[:, 2] / sig.misfit_se[:, 2]) > S.Z_CRIT)
    # control: an isolator stiffness error alone follows the energy shares -> no boundary
    f_iso = np.array([fe.natural_frequencies(ideal, 0.93 * k, 3) for k in k_levels])
    ctrl = S.mode_selective_misfit(f_iso + se * g.standard_normal(f_iso.shape), se,
                                   f_model, e)
    assert not ctrl.significant and ctrl.family is None
    np.testing.assert_allclose(ctrl.dk_rel, -0.07, atol=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("effect", list(FAMILY))
def test_term_search_true_family_first_other_seeds(effect, seed):
    ts = term_search(_runs(effect, seed), rng=seed)
    assert ts.ranked[0].family == FAMILY[effect], ts.reading
    assert ts.families[FAMILY[effect]] == 1.0


@pytest.mark.slow
@pytest.mark.parametrize("c3, family", [(0.0, None), (3e5, "nonlinear_damping")])
def test_mdof_restoring_force_term_search(c3, family):
    """m.d.o.f. rig (FE, N_be = 4): G from m1's row, dx from m1 and the beam sensor under
    the isolator; hidden cubic damping found, null data select nothing."""
    from sim.measure.restoring_force import mdof_restoring_force

    st = fe.mdof_structure(_mdof_rig(zeta_beam=0.01), 4, reduction="rotations")
    iso = LinearSpring() + ViscousDamper() + CubicDamping()
    i, j = st.isolator
    beam = [k for k, nm in enumerate(st.dofs) if nm.startswith("w")]
    ys = np.array([st.nodes[int(st.dofs[k][1:])] for k in beam])
    a_loc = float(st.nodes[int(st.dofs[j][1:])])
    runs = []
    for n, lev in enumerate(LEVELS):
        fsim = FS * R
        exc = random_force(T, fsim, lev, (1.0, 150.0), rng=n)
        s = simulate(st, iso, np.array([K, C, c3]), exc.f, fsim)
        assert s.ok
        f = decimate(anti_alias(exc.f, fsim, 200.0, 8), R)
        a = decimate(anti_alias(s.a, fsim, 200.0, 8, axis=0), R, axis=0)
        g = np.random.default_rng(50 + n)
        N = f.size
        runs.append(mdof_restoring_force(
            f + NOISE * g.standard_normal(N), a[:, i] + NOISE * g.standard_normal(N),
            np.stack([a[:, k] + NOISE * g.standard_normal(N) for k in beam]), ys, a_loc, FS,
            M1, band_hz=(8.0, 150.0), noise_force=NOISE, noise_accel=NOISE))
    ts = term_search(runs, rng=0)
    if family is None:
        assert ts.selected == ()
    else:
        assert ts.best.family == family and ts.best.term.name == "dv^3"
        assert ts.best.parameters["c3"] == pytest.approx(c3, rel=0.15)
