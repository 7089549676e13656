"""Gaussian equivalent linearisation (sim.linearize): analytic values, exact band variances,
viscoelastic FRFs, m.d.o.f. modes, batching, statuses and errors.

References are independent of the code under test: closed-form Gaussian moments,
the white-noise variance G0/(4 k c), scipy adaptive quadrature of G0 |H|^2 built from
``complex_stiffness`` or ``sim.beam.fe.frf``, polynomial roots, scipy.linalg.eig.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from scipy.special import gamma as Gamma

from sim.beam import fe
from sim.effects import (
    BergFriction,
    BoucWen,
    CoulombFriction,
    CubicDamping,
    CustomElement,
    LinearSpring,
    Maxwell,
    PolynomialStiffness,
    ViscousDamper,
    linear_model,
    paper_model,
)
from sim.errors import ParameterError
from sim.linearize import LinStatus, equivalent_linearization, split_gauss_hermite
from sim.rigs import MdofRig, SdofRig
from sim.structure import LinearStructure, sdof_structure

M1, KD, ZETA = 1.3, 81.0e3, 0.068  # Table 2, Isolator 1 (kg, N/m, 1)
C = 2 * ZETA * math.sqrt(KD * M1)  # SI viscous coefficient, 44.6 N s/m
LEVELS = np.array([12.8, 86.2, 157.7, 293.7, 884.2]) * 1e-3  # Table 2, N r.m.s.
BAND = (0.0, 1024.0)
B_ALPHA2 = 2 * math.sqrt(2 / math.pi)  # E|u|^3 for u ~ N(0, 1)


@pytest.fixture(scope="module")
def sdof():
    return sdof_structure(SdofRig(m1=M1, k_d=KD))


def g0(level):
    return np.asarray(level) ** 2 / (BAND[1] - BAND[0])


def band_var_quad(H, lo, hi, poles_hz=()):
    """int_lo^hi |H(f)|^2 df by adaptive quadrature, split at the resonances."""
    pts = sorted({lo, hi, *[p for p in poles_hz if lo < p < hi]})
    total = 0.0
    for a, b in zip(pts[:-1], pts[1:], strict=False):
        total += scipy.integrate.quad(lambda f: abs(H(f)) ** 2, a, b, limit=400,
                                      epsabs=0.0, epsrel=1e-11)[0]
    return total


# --- quadrature rule ------------------------------------------------------------------
@pytest.mark.parametrize("n", [4, 12])
def test_split_rule_integrates_half_range_moments_exactly(n):
    u, w = split_gauss_hermite(n)
    for p in range(0, 2 * n):
        exact = 2 ** (p / 2) * Gamma((p + 1) / 2) / math.sqrt(math.pi)  # E|u|^p
        assert np.sum(w * np.abs(u) ** p) == pytest.approx(exact, rel=1e-11)
    # a discontinuous law: E[u sign(u)] = sqrt(2/pi); odd moments vanish
    assert np.sum(w * u * np.sign(u)) == pytest.approx(math.sqrt(2 / math.pi), rel=1e-13)
    assert abs(np.sum(w * u**3)) < 1e-13


# --- analytic linearisation coefficients ----------------------------------------------
def test_linear_isolator_gives_k_d_exactly_and_white_noise_variances(sdof):
    r = equivalent_linearization(sdof, linear_model(), [KD, C], level_rms_n=LEVELS)
    assert np.all(r.status == LinStatus.OK)
    np.testing.assert_array_equal(r.k_eq, KD)
    np.testing.assert_array_equal(r.c_eq, C)
    # sigma_x^2 = G0/(4 k c) on an infinite band; the 0-1024 Hz band misses a tail of
    # relative size ~ (2 pi)^-4 / (3 m^2 f^3 ...) < 1e-6
    np.testing.assert_allclose(r.sigma_dx**2, g0(LEVELS) / (4 * KD * C), rtol=2e-6)
    # velocity: G0/(4 m c) minus the tail int_{f_hi}^inf G0/(m w)^2 df (0.34 %)
    tail = g0(LEVELS) / (M1**2 * 4 * math.pi**2 * BAND[1])
    np.testing.assert_allclose(r.sigma_dv**2, g0(LEVELS) / (4 * M1 * C) - tail, rtol=1e-5)
    f_n = math.sqrt(KD / M1) / (2 * math.pi)
    np.testing.assert_allclose(r.f_n[..., 0], f_n, rtol=1e-12)
    np.testing.assert_allclose(r.zeta[..., 0], ZETA, rtol=1e-12)
    np.testing.assert_array_equal(r.residual_ratio, 0.0)


@pytest.mark.parametrize("band", [(0.0, 1024.0), (30.0, 45.0), (39.0, 41.0), (50.0, 300.0)])
def test_band_limited_variance_is_exact_for_any_band(sdof, band):
    """Closed-form partial-fraction integral vs adaptive quadrature, band edges anywhere."""
    r = equivalent_linearization(sdof, linear_model(), [KD, C], level_rms_n=0.3,
                                 band_hz=band)
    G = 0.3**2 / (band[1] - band[0])

    def Hx(f):
        w = 2 * math.pi * f
        return 1.0 / (KD - M1 * w**2 + 1j * w * C)

    f_n = math.sqrt(KD / M1) / (2 * math.pi)
    vx = G * band_var_quad(Hx, *band, [f_n])
    vv = G * band_var_quad(lambda f: 2j * math.pi * f * Hx(f), *band, [f_n])
    assert r.sigma_dx**2 == pytest.approx(vx, rel=1e-9)
    assert r.sigma_dv**2 == pytest.approx(vv, rel=1e-9)


def test_eq8_alpha2_closed_form_and_self_consistency(sdof):
    gam = 6.0e8  # N/m^2, softening
    r = equivalent_linearization(sdof, paper_model(), [KD, C, 2.0, gam], level_rms_n=LEVELS,
                                 tol=1e-12)
    assert np.all(r.status == LinStatus.OK)
    s = r.sigma_dx
    np.testing.assert_allclose(r.k_eq, KD - gam * B_ALPHA2 * s, rtol=1e-11)
    # self-consistency with the independent white-noise formula at k_eq
    np.testing.assert_allclose(s**2, g0(LEVELS) / (4 * r.k_eq * C), rtol=2e-6)
    np.testing.assert_allclose(r.f_n[..., 0], np.sqrt(r.k_eq / M1) / (2 * np.pi),
                               rtol=1e-12)
    assert np.all(np.diff(r.f_n[..., 0]) < 0)  # softening: f_n drops with level
    np.testing.assert_array_equal(r.c_eq, C)
    # Gaussian linearisation residual: E[r^2] = gamma^2 sigma^4 (3 - 8/pi)
    resid = gam * s**2 * math.sqrt(3 - 8 / math.pi)
    geq = np.sqrt(r.k_eq**2 * s**2 + C**2 * r.sigma_dv**2)
    np.testing.assert_allclose(r.residual_ratio, resid / geq, rtol=1e-9)


def test_cubic_alpha3_power_law_and_hardening_polynomial(sdof):
    lv = 0.8842
    gam = 2.0e13  # N/m^3
    r = equivalent_linearization(sdof, paper_model(), [KD, C, 3.0, gam], level_rms_n=lv,
                                 tol=1e-12)
    assert r.k_eq == pytest.approx(KD - 3 * gam * r.sigma_dx**2, rel=1e-11)
    assert r.sigma_dx**2 == pytest.approx(0.8842**2 / 1024 / (4 * r.k_eq * C), rel=2e-6)
    k3 = 4.0e13
    iso = LinearSpring() + ViscousDamper() + PolynomialStiffness(orders=(3,))
    h = equivalent_linearization(sdof, iso, [KD, C, k3], level_rms_n=lv, tol=1e-12)
    assert h.k_eq == pytest.approx(KD + 3 * k3 * h.sigma_dx**2, rel=1e-11)
    assert h.f_n[0] > math.sqrt(KD / M1) / (2 * math.pi)  # hardening raises f_n


@pytest.mark.parametrize("alpha", [1.5, 2.5])
def test_non_integer_alpha_matches_gamma_function_moment(sdof, alpha):
    gam = 1.0e6 * 1e-5 ** (2.0 - alpha) * 600.0  # ~ same softening as alpha=2, 6e8
    r = equivalent_linearization(sdof, paper_model(), [KD, C, alpha, gam], level_rms_n=0.8842,
                                 tol=1e-12, n_quad=16)
    s = r.sigma_dx
    moment = 2 ** ((alpha + 1) / 2) * Gamma(alpha / 2 + 1) / math.sqrt(math.pi)
    k_nl = -gam * moment * s ** (alpha - 1)
    assert r.k_eq - KD == pytest.approx(k_nl, rel=1e-6)
    assert abs(k_nl) > 1e-3 * KD  # the non-linear part is not negligible


def test_cubic_damping_c_eq(sdof):
    c3 = 2.0e6  # N s^3/m^3
    iso = linear_model() + CubicDamping()
    r = equivalent_linearization(sdof, iso, [KD, C, c3], level_rms_n=LEVELS, tol=1e-12)
    np.testing.assert_allclose(r.c_eq, C + 3 * c3 * r.sigma_dv**2, rtol=1e-11)
    np.testing.assert_array_equal(r.k_eq, KD)
    assert np.all(np.diff(r.zeta[..., 0]) > 0)


def test_coulomb_friction_is_pure_damping_with_sqrt_2_over_pi(sdof):
    """c_eq = F_c E|dv| / sigma_v^2 = F_c sqrt(2/pi) / sigma_v (smoothing v_eps << sigma)."""
    fc = 0.05
    iso = linear_model() + CoulombFriction(v_eps=1e-7)
    r = equivalent_linearization(sdof, iso, [KD, C, fc], level_rms_n=LEVELS[2:], tol=1e-12)
    assert np.all(r.sigma_dv > 500 * 1e-7)
    np.testing.assert_allclose(r.c_eq, C + fc * math.sqrt(2 / math.pi) / r.sigma_dv,
                               rtol=1e-5)
    np.testing.assert_array_equal(r.k_eq, KD)


def test_coupled_custom_law_uses_two_dimensional_grid(sdof):
    """G = b dx^2 dv: E[dx G] = 0, E[dv G]/sigma_v^2 = b sigma_x^2 (independence)."""
    e = CustomElement(lambda dx, dv, b: b * dx**2 * dv, params=[("b", "N s/m^3", 1e11)],
                      name="coupled")
    b = 3.0e11
    r = equivalent_linearization(sdof, linear_model() + e, [KD, C, b], level_rms_n=0.8842,
                                 tol=1e-12)
    assert r.k_eq == pytest.approx(KD, rel=1e-12)
    assert r.c_eq == pytest.approx(C + b * r.sigma_dx**2, rel=1e-10)
    assert r.c_eq - C > 1e-4 * C


@pytest.mark.parametrize("iso_name", ["eq8", "cubic_damping"])
def test_compiled_engine_equals_numpy_engine(sdof, iso_name):
    """sim.linearize._fast (numba) against the vectorised numpy path, statuses included."""
    if iso_name == "eq8":
        iso = paper_model()
        th = np.array([[KD, C, 2.0, 6e8], [KD, C, 2.7, 6e8 * 1e-5 ** -0.7],
                       [KD, C, 2.0, 1e11], [KD, C, 2.0, 2e9], [KD, C, 0.5, 1e8]])
    else:
        iso = linear_model() + CubicDamping()
        th = np.array([[KD, C, 2e6], [KD, 0.0, 5e7], [0.5 * KD, C, 1e5]])
    a = equivalent_linearization(sdof, iso, th, level_rms_n=LEVELS)
    b = equivalent_linearization(sdof, iso, th, level_rms_n=LEVELS, engine="compiled")
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    for name in ("k_eq", "c_eq", "k_static", "sigma_dx", "sigma_dv", "f_n", "zeta",
                 "residual_ratio"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-10,
                                   atol=0, err_msg=name)
    assert len(set(a.status.ravel().tolist())) >= 2  # several statuses exercised


# --- frequency-dependent linear elements ----------------------------------------------
def test_maxwell_element_enters_frf_exactly(sdof):
    km, cm = 2.0e4, 20.0
    mx = Maxwell()
    iso = LinearSpring() + ViscousDamper() + mx
    r = equivalent_linearization(sdof, iso, [KD, C, km, cm], level_rms_n=0.5)
    assert r.status == LinStatus.OK
    assert r.k_static == pytest.approx(KD)  # a Maxwell branch has no static stiffness

    def Hx(f):
        ks = mx.complex_stiffness(np.array([km, cm]), np.array([f]))[0]
        w = 2 * math.pi * f
        return 1.0 / (KD + ks - M1 * w**2 + 1j * w * C)

    G = 0.5**2 / 1024
    assert r.sigma_dx**2 == pytest.approx(G * band_var_quad(Hx, *BAND, [40.0, 159.0]),
                                          rel=1e-8)
    vv = G * band_var_quad(lambda f: 2j * math.pi * f * Hx(f), *BAND, [40.0, 159.0])
    assert r.sigma_dv**2 == pytest.approx(vv, rel=1e-8)
    # characteristic equation (m s^2 + c s + k)(k_m + c_m s) + k_m c_m s = 0
    roots = np.roots(np.polymul([M1, C, KD], [cm, km]) + np.array([0, 0, km * cm, 0]))
    osc = roots[roots.imag > 0][0]
    assert r.f_n[0] == pytest.approx(abs(osc) / (2 * math.pi), rel=1e-10)
    assert r.zeta[0] == pytest.approx(-osc.real / abs(osc), rel=1e-10)


# --- Bouc-Wen hysteresis (Wen's statistical linearisation) ---------------------------
def test_wen_coefficients_closed_form_n1_and_brute_force_n2():
    from sim.linearize.quadrature import wen_coefficients

    rule = split_gauss_hermite(12)
    beta, gam = np.array([1e4, 2e4]), np.array([1e4, -5e3])
    sv, sz = np.array([1e-3, 2e-3]), np.array([3e-5, 5e-5])
    r = np.array([0.4, -0.2]) * sv * sz
    Ce, Ke = wen_coefficients(beta, gam, np.ones(2), sv, sz, r, rule)
    q = math.sqrt(2 / math.pi)  # Wen (1980), n = 1
    np.testing.assert_allclose(Ce, 1 - q * (beta * r / sv + gam * sz), rtol=1e-13)
    np.testing.assert_allclose(Ke, -q * (beta * sv + gam * r / sz), rtol=1e-13)
    # n = 2: E[d zdot / d v], E[d zdot / d z] by brute-force 2-D quadrature (scipy)
    b2, g2, s_v, s_z, rho = 2e8, 1e8, 1e-3, 4e-5, 0.3
    Ce2, Ke2 = wen_coefficients(np.array([b2]), np.array([g2]), np.array([2.0]),
                                np.array([s_v]), np.array([s_z]),
                                np.array([rho * s_v * s_z]), split_gauss_hermite(16))

    def expect(h):
        def dens(z1, z2):  # standard bivariate normal in (v, z) with correlation rho
            return math.exp(-(z1**2 - 2 * rho * z1 * z2 + z2**2) / (2 * (1 - rho**2))) / (
                2 * math.pi * math.sqrt(1 - rho**2))
        tot = 0.0
        for lo1, hi1 in ((-9, 0), (0, 9)):
            for lo2, hi2 in ((-9, 0), (0, 9)):
                tot += scipy.integrate.dblquad(lambda z2, z1: h(s_v * z1, s_z * z2)
                                               * dens(z1, z2), lo1, hi1, lo2, hi2,
                                               epsabs=1e-12, epsrel=1e-10)[0]
        return tot

    ce_ref = expect(lambda v, z: 1 - b2 * math.copysign(1, v) * abs(z) * z - g2 * z * z)
    ke_ref = expect(lambda v, z: -2 * b2 * abs(v) * abs(z) - 2 * g2 * v * z)
    assert Ce2[0] == pytest.approx(ce_ref, rel=1e-8)
    assert Ke2[0] == pytest.approx(ke_ref, rel=1e-8)


def test_bouc_wen_small_amplitude_is_a_spring_and_hysteresis_softens_and_damps(sdof):
    iso = linear_model() + BoucWen()
    kb, beta = 4.0e4, 1.0e4  # z_max = 1/(beta + gamma) = 67 um
    th = np.array([KD, C, kb, beta, 0.5 * beta, 1.0])
    r = equivalent_linearization(sdof, iso, th, level_rms_n=np.array([1e-5, 0.3, 0.8842]))
    assert np.all(r.status == LinStatus.OK)
    # sigma_z << z_max: z follows dx, the element is a spring k_bw (Bouc-Wen, A = 1)
    f_small = math.sqrt((KD + kb) / M1) / (2 * math.pi)
    assert r.f_n[0, 0] == pytest.approx(f_small, rel=1e-3)
    assert r.zeta[0, 0] == pytest.approx(C / (2 * math.sqrt((KD + kb) * M1)), rel=1e-2)
    assert np.all(np.diff(r.f_n[:, 0]) < 0) and np.all(np.diff(r.zeta[:, 0]) > 0)
    assert r.k_static[0] == pytest.approx(KD)  # linearised hysteresis: no static part


def test_hysteretic_stiffness_poles_are_the_linearised_state_space_poles(sdof):
    # the FRF 1 / (KD + i w C - M1 w^2 + k_bw C_e i w / (i w - K_e)) has its poles at the
    # roots of (M1 s^2 + C s + KD)(s - K_e) + k_bw C_e s: the oscillatory root must be the
    # solver's f_n, zeta (eigenvalues of its state matrix)
    iso = linear_model() + BoucWen()
    th = np.array([KD, C, 4.0e4, 1.0e4, 0.5e4, 1.0])
    r = equivalent_linearization(sdof, iso, th, level_rms_n=np.array([0.3, 0.8842]))
    assert np.all(r.status == LinStatus.OK) and r.bw_k.shape == (2, 1)
    for i in range(2):
        ce, ke = r.bw_c_e[i, 0], r.bw_k_e[i, 0]
        assert 0 < ce < 1 and ke < 0  # hysteresis: softer and lossy
        poly = np.polymul([M1, C, KD], [1.0, -ke]) + np.array([0, 0, 4.0e4 * ce, 0])
        osc = [z for z in np.roots(poly) if z.imag > 0][0]
        assert r.f_n[i, 0] == pytest.approx(abs(osc) / (2 * math.pi), rel=1e-9)
        assert r.zeta[i, 0] == pytest.approx(-osc.real / abs(osc), rel=1e-9)
    f = np.array([0.0, 10.0, 40.0])
    K = r.hysteretic_stiffness(f)
    assert K.shape == (2, 3) and K[0, 0] == 0  # no static stiffness from the hysteresis
    iw = 2j * np.pi * f[2]
    assert K[1, 2] == pytest.approx(4.0e4 * r.bw_c_e[1, 0] * iw / (iw - r.bw_k_e[1, 0]))
    assert K[1, 2].imag > 0  # dissipative: positive loss stiffness
    # a stateless isolator: no hysteretic part
    r0 = equivalent_linearization(sdof, paper_model(), [KD, C, 2.0, 1e8], level_rms_n=0.3)
    assert np.all(r0.hysteretic_stiffness(f) == 0)


def test_supports_agrees_with_what_the_solver_accepts(sdof):
    from sim.effects import EFFECTS, ClampCompliance, Element
    from sim.linearize import supports, unsupported_reason

    checked = 0
    for name, cls in EFFECTS.items():
        if not issubclass(cls, Element) or name in ("linear_spring", "viscous_damper"):
            continue
        iso = linear_model() + cls()
        try:
            equivalent_linearization(sdof, iso, iso.default_theta(), level_rms_n=0.1,
                                     max_iter=3)
            accepted = True
        except ParameterError as e:
            assert name in str(e)
            accepted = False
        assert supports(cls()) == supports(cls) == supports(iso) == accepted, name
        assert (unsupported_reason(iso) == "") == accepted
        checked += 1
    assert checked >= 10
    assert supports(BoucWen()) and not supports(BergFriction())
    assert "berg_friction" in unsupported_reason(linear_model() + BergFriction())
    with pytest.raises(ParameterError, match="element"):
        supports(ClampCompliance())  # a rig effect is not an isolator element


# --- m.d.o.f. (FE) structure ----------------------------------------------------------
@pytest.fixture(scope="module")
def mdof4():
    rig = MdofRig(L=0.670, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=1.3,
                  m2=6.7, I2=0.03, k_d=KD, zeta_beam=0.02)
    return fe.mdof_structure(rig, 4, reduction="rotations")


def test_mdof_linear_isolator_modes_and_variance(mdof4):
    r = equivalent_linearization(mdof4, linear_model(), [KD, C], level_rms_n=0.2)
    M, Cm, K = fe.with_linear_isolator(mdof4, KD, C)
    n = mdof4.n_dof
    lam = scipy.linalg.eig(np.block([[np.zeros((n, n)), np.eye(n)],
                                     [-np.linalg.solve(M, K), -np.linalg.solve(M, Cm)]]))[0]
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    np.testing.assert_allclose(r.f_n, np.abs(lam) / (2 * np.pi), rtol=1e-10)
    np.testing.assert_allclose(r.zeta, -lam.real / np.abs(lam), rtol=1e-9)
    # undamped frequencies are close to |lambda| (light damping) -- and distinct
    f_und = fe.natural_frequencies(mdof4, KD)
    np.testing.assert_allclose(r.f_n, f_und, rtol=0.01)
    # sigma_dx from the FE FRFs of m1 and of the beam DOF under the isolator
    i, j = mdof4.isolator

    def Hx(f):
        h = fe.frf(mdof4, KD, C, np.array([f]), [i, j])
        return h[0, 0] - h[1, 0]

    G = 0.2**2 / 1024
    ref = G * band_var_quad(Hx, *BAND, list(f_und))
    assert r.sigma_dx**2 == pytest.approx(ref, rel=1e-8)


def test_mdof_eq8_softening_shifts_both_isolator_modes(mdof4):
    r = equivalent_linearization(mdof4, paper_model(), [KD, C, 2.0, 6.0e8],
                                 level_rms_n=LEVELS)
    assert np.all(r.status == LinStatus.OK)
    np.testing.assert_allclose(r.k_eq, KD - 6.0e8 * B_ALPHA2 * r.sigma_dx, rtol=1e-6)
    f_lin = fe.natural_frequencies(mdof4, r.k_eq)  # undamped, at each k_eq
    np.testing.assert_allclose(r.f_n[..., :2], f_lin[..., :2], rtol=0.01)
    assert np.all(np.diff(r.f_n[..., 0]) < 0) and np.all(np.diff(r.f_n[..., 1]) < 0)


@pytest.mark.parametrize("a_frac", [0.5, 0.27])
def test_mdof_fixed_point_is_self_consistent_with_the_full_eigen_solution(mdof4, a_frac):
    """The iteration's rank-one pole updates (RankOneVariance) against a fresh eigen-
    decomposition of the linear rig at the converged (k_eq, c_eq); a = L/2 has a mode with
    a node at the isolator (uncoupled), a = 0.27 L couples every mode."""
    rig = MdofRig(L=0.670, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=1.3,
                  m2=6.7, I2=0.03, k_d=KD, zeta_beam=0.02, a=a_frac * 0.670)
    st = fe.mdof_structure(rig, 4, reduction="rotations")
    th = np.array([[KD, C, 2.0, 6.0e8], [KD, C, 2.5, 3.0e8 * 1e-5 ** -0.5],
                   [KD, C, 3.0, 1.0e13]])
    r = equivalent_linearization(st, paper_model(), th, level_rms_n=LEVELS, tol=1e-12)
    assert np.all(r.status == LinStatus.OK)
    ref = equivalent_linearization(st, linear_model(), np.stack([r.k_eq, r.c_eq], -1),
                                   level_rms_n=LEVELS[-1])
    np.testing.assert_allclose(r.sigma_dx[:, -1], ref.sigma_dx[:, -1], rtol=1e-9)
    np.testing.assert_allclose(r.sigma_dv[:, -1], ref.sigma_dv[:, -1], rtol=1e-9)
    np.testing.assert_allclose(r.f_n[:, -1], ref.f_n[:, -1], rtol=1e-10)
    np.testing.assert_allclose(r.zeta[:, -1], ref.zeta[:, -1], rtol=1e-8)
    assert np.all(r.k_eq[:, -1] < 0.99 * KD)  # a real shift, not the base system


# --- batching, reproducibility, statuses -------------------------------------------------
def test_batch_equals_loop_and_is_reproducible(sdof):
    rng = np.random.default_rng(7)
    th = np.column_stack([KD * rng.uniform(0.8, 1.2, 6), C * rng.uniform(0.5, 2, 6),
                          rng.uniform(1.5, 3.0, 6), rng.uniform(0, 1, 6)])
    th[:, 3] *= 2e8 * 1e-5 ** (2 - th[:, 2]) * 3  # a few percent softening
    iso = paper_model()
    r = equivalent_linearization(sdof, iso, th, level_rms_n=LEVELS)
    assert r.k_eq.shape == (6, 5) and r.f_n.shape == (6, 5, 1)
    for i in range(6):
        for j, lv in enumerate(LEVELS):
            s = equivalent_linearization(sdof, iso, th[i], level_rms_n=lv)
            for name in ("k_eq", "c_eq", "sigma_dx", "sigma_dv", "f_n", "zeta", "status"):
                np.testing.assert_allclose(getattr(r, name)[i, j], getattr(s, name),
                                           rtol=1e-9, atol=0)
    r2 = equivalent_linearization(sdof, iso, th, level_rms_n=LEVELS)
    for name in ("k_eq", "sigma_dx", "f_n", "zeta", "iterations"):
        np.testing.assert_array_equal(getattr(r, name), getattr(r2, name))
    # a batched structure (one m1 per set) broadcasts with theta's batch
    m1 = np.linspace(1.0, 2.0, 6)
    rb = equivalent_linearization(sdof_structure(SdofRig(m1=m1, k_d=KD)), iso, th,
                                  level_rms_n=LEVELS[-1])
    for i in (0, 5):
        s = equivalent_linearization(sdof_structure(SdofRig(m1=m1[i], k_d=KD)), iso, th[i],
                                     level_rms_n=LEVELS[-1])
        assert rb.f_n[i, 0] == pytest.approx(s.f_n[0], rel=1e-12)
    empty = equivalent_linearization(sdof, iso, np.zeros((0, 4)), level_rms_n=LEVELS)
    assert empty.f_n.shape == (0, 5, 1)


def test_non_physical_and_invalid_sets_are_statuses_without_nan(sdof):
    th = np.array([[KD, C, 2.0, 6.0e8],      # fine
                   [KD, C, 2.0, 1.0e11],     # k_eq <= 0: collapse
                   [KD, C, 0.5, 6.0e8],      # alpha <= 1: out of bounds
                   [np.nan, C, 2.0, 6.0e8],  # NaN
                   [KD, C, 2.0, 2.0e9]])     # converges, but multivalued within 5 sigma
    r = equivalent_linearization(sdof, paper_model(), th, level_rms_n=0.8842)
    assert list(r.status) == [LinStatus.OK, LinStatus.NON_PHYSICAL, LinStatus.INVALID_THETA,
                              LinStatus.INVALID_THETA, LinStatus.MULTIVALUED]
    for name in ("k_eq", "c_eq", "k_static", "sigma_dx", "sigma_dv", "f_n", "zeta",
                 "residual_ratio"):
        assert np.all(np.isfinite(getattr(r, name))), name
    assert r.sigma_dx[1] == 0 and r.f_n[1, 0] == 0
    # the good sets are unaffected by their neighbours
    one = equivalent_linearization(sdof, paper_model(), th[0], level_rms_n=0.8842)
    assert r.f_n[0, 0] == pytest.approx(one.f_n[0], rel=1e-12)
    # the MULTIVALUED set's tangent k_d - 2 gamma |dx| vanishes inside 5 sigma
    assert KD / (2 * 2.0e9) < 5 * r.sigma_dx[4] and r.k_eq[4] > 0.5 * KD
    assert list(r.status_names()) == ["OK", "NON_PHYSICAL", "INVALID_THETA",
                                      "INVALID_THETA", "MULTIVALUED"]


def test_not_converged_status_when_iterations_run_out(sdof):
    r = equivalent_linearization(sdof, paper_model(), [KD, C, 2.0, 1.5e9],
                                 level_rms_n=0.8842, max_iter=1)
    assert r.status == LinStatus.NOT_CONVERGED and r.iterations == 1
    assert np.isfinite(r.f_n).all() and r.f_n[0] > 0


def test_residual_ratio_separates_weak_from_strong_nonlinearity(sdof):
    """The documented validity indicator (limit 1-2 of the package docstring)."""
    weak = equivalent_linearization(sdof, paper_model(), [KD, C, 2.0, 7.9e8],
                                    level_rms_n=LEVELS)
    iso = linear_model() + CoulombFriction(v_eps=1e-5)
    strong = equivalent_linearization(sdof, iso, [KD, 2 * 0.02 * math.sqrt(KD * M1), 0.2],
                                      level_rms_n=0.8842)
    assert np.all(weak.residual_ratio < 0.07) and np.all(weak.reliable())
    assert strong.residual_ratio > 0.3 and not strong.reliable()
    assert np.all(np.diff(weak.residual_ratio) > 0)


# --- input errors ------------------------------------------------------------------------
def test_input_errors_name_the_parameter(sdof):
    with pytest.raises(ParameterError, match="berg_friction"):
        equivalent_linearization(sdof, linear_model() + BergFriction(), [KD, C, 2.0, 2e-5],
                                 level_rms_n=0.1)
    with pytest.raises(ParameterError, match="level_rms_n"):
        equivalent_linearization(sdof, linear_model(), [KD, C], level_rms_n=-1.0)
    with pytest.raises(ParameterError, match="band_hz"):
        equivalent_linearization(sdof, linear_model(), [KD, C], level_rms_n=0.1,
                                 band_hz=(100.0, 10.0))
    with pytest.raises(ParameterError, match="theta"):
        equivalent_linearization(sdof, linear_model(), [KD, C, 1.0], level_rms_n=0.1)
    with pytest.raises(ParameterError, match="structure"):
        equivalent_linearization(SdofRig(m1=M1, k_d=KD), linear_model(), [KD, C],
                                 level_rms_n=0.1)
    bad_m = LinearStructure(M=np.zeros((1, 1)), C=np.zeros((1, 1)), K=np.zeros((1, 1)),
                            dofs=("m1",), isolator=(0, None))
    with pytest.raises(ParameterError, match="structure"):
        equivalent_linearization(bad_m, linear_model(), [KD, C], level_rms_n=0.1)
    with pytest.raises(ParameterError, match="engine"):
        equivalent_linearization(sdof, linear_model(), [KD, C], level_rms_n=0.1,
                                 engine="fortran")
    with pytest.raises(ParameterError, match="isolator"):
        equivalent_linearization(sdof, "paper", [KD, C], level_rms_n=0.1)
