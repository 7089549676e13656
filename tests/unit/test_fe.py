"""Lumped FE model of the m.d.o.f. rig (sim.beam.fe): convergence, statics, reductions.

Reference values are computed here independently: beta_n L roots of the characteristic
equations by scipy root finding, static deflections from textbook beam formulae, damping
ratios from the state-space eigenvalues. Nothing is copied from the code under test.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq

from sim.beam import fe
from sim.beam._hermite import build_mesh
from sim.errors import ParameterError
from sim.rigs import MdofRig

PAPER = dict(L=0.670, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=1.3)
KD = (81.0e3, 148.7e3, 12.3e3)  # the paper's three isolators (Table 2), N/m


def rig(**kw):
    p = dict(PAPER, k_d=81.0e3)
    p.update(kw)
    return MdofRig(**p)


def char_roots(fun, n):
    """First n positive roots of fun(beta L) = 0 by sign-change scan + brentq."""
    x = np.linspace(0.5, 40.0, 40001)
    v = fun(x)
    idx = np.nonzero(np.sign(v[:-1]) != np.sign(v[1:]))[0][:n]
    return np.array([brentq(fun, x[i], x[i + 1], xtol=1e-14) for i in idx])


# beta L equations: clamped-clamped, pinned-pinned, clamped-free (cantilever)
CHAR = {
    "clamped-clamped": lambda b: np.cos(b) * np.cosh(b) - 1.0,
    "pinned-pinned": lambda b: np.sin(b),
    "clamped-free": lambda b: np.cos(b) * np.cosh(b) + 1.0,
}


def analytic_hz(r, boundary, n):
    bl = char_roots(CHAR[boundary], n)
    return bl**2 / r.L**2 * np.sqrt(r.EI / r.rhoA) / (2 * np.pi)


def bare_beam_hz(r, n_el, n, **kw):
    """Beam modes with m1 decoupled (k_d = 0: m1 is a zero-frequency mode, dropped)."""
    s = fe.mdof_structure(r, n_el, **kw)
    f = fe.natural_frequencies(s, 0.0, n + 1)
    assert f[0] < 1e-6  # the free m1
    return f[1:]


# ---- convergence to the continuous beam ---------------------------------------------

@pytest.mark.parametrize("boundary", list(CHAR))
def test_consistent_mass_converges_at_rate_h4_from_above(boundary):
    r = rig(boundary=boundary)
    exact = analytic_hz(r, boundary, 3)
    err = {n: bare_beam_hz(r, n, 3) / exact - 1.0 for n in (4, 8, 16)}
    for n in err:  # conforming consistent FE = Rayleigh-Ritz: upper bounds
        assert np.all(err[n] > 0)
    rate = np.log2(err[8] / err[16])
    assert np.all((rate > 3.7) & (rate < 4.3)), rate
    assert np.all(err[16] < 2e-4)


@pytest.mark.parametrize("boundary", list(CHAR))
def test_lumped_mass_converges(boundary):
    r = rig(boundary=boundary)
    exact = analytic_hz(r, boundary, 2)
    err = {n: np.abs(bare_beam_hz(r, n, 2, mass="lumped") / exact - 1.0)
           for n in (8, 16, 32)}
    rate = np.log2(err[16] / err[32])
    assert np.all(rate > 1.7), rate  # HRZ rotary term: O(h^2)
    assert np.all(err[32] < 2e-3)


def test_rotation_reduced_model_converges():
    r = rig()
    exact = analytic_hz(r, "clamped-clamped", 2)
    err = [np.abs(bare_beam_hz(r, n, 2, reduction="rotations") / exact - 1.0)
           for n in (8, 16, 32)]
    assert np.all(err[1] < err[0]) and np.all(err[2] < err[1])
    assert np.all(np.log2(err[1] / err[2]) > 1.9)


# ---- mesh and DOFs -----------------------------------------------------------------

def test_mesh_has_nodes_at_a_and_a2_and_is_as_uniform_as_possible():
    L, a, a2, n = 0.67, 0.23 * 0.67, 0.71 * 0.67, 10
    m = build_mesh(L, a, a2, n)
    assert m.nodes[0] == 0.0 and m.nodes[-1] == pytest.approx(L, abs=1e-15)
    assert m.nodes[m.node_a] == pytest.approx(a, abs=1e-15)
    assert m.nodes[m.node_a2] == pytest.approx(a2, abs=1e-15)
    seg = np.diff([0.0, a, a2, L])
    best = min(max(seg / np.array(c)) for c in itertools.product(range(1, n), repeat=3)
               if sum(c) == n)
    assert m.lengths.max() == pytest.approx(best, rel=1e-12)
    s = fe.mdof_structure(rig(a=a, a2=a2), n)
    k = int(s.dofs[s.isolator[1]][1:])
    assert s.dofs[s.isolator[1]][0] == "w" and s.nodes[k] == pytest.approx(a, abs=1e-15)


@pytest.mark.parametrize("n_be", [2, 4, 6])
def test_dof_counts_are_the_papers(n_be):
    """Clamped-clamped: N_T = 2 (N_be - 1) + 1 full, (N_be - 1) + 1 reduced (paper §7)."""
    assert fe.mdof_structure(rig(), n_be).n_dof == 2 * (n_be - 1) + 1
    red = fe.mdof_structure(rig(), n_be, reduction="rotations")
    assert red.n_dof == (n_be - 1) + 1
    assert all(d[0] != "t" for d in red.dofs) and not red.includes_I2


def test_rotation_reduction_leaves_I2_out():
    f0 = fe.natural_frequencies(fe.mdof_structure(rig(m2=6.7, I2=0.0), 6,
                                                  reduction="rotations"), 81e3)
    f1 = fe.natural_frequencies(fe.mdof_structure(rig(m2=6.7, I2=0.5), 6,
                                                  reduction="rotations"), 81e3)
    np.testing.assert_array_equal(f0, f1)


@pytest.mark.parametrize("kw", [{}, {"mass": "lumped"}, {"reduction": "rotations"},
                                {"reduction": "guyan"}])
def test_rigid_body_mass_and_free_free_modes(kw):
    """Free-free: a rigid translation carries m1 + m2 + rhoA L; two zero frequencies."""
    r = rig(boundary="free-free", m2=6.7, I2=0.03, a=0.3 * 0.67, a2=0.6 * 0.67)
    s = fe.mdof_structure(r, 8, **kw)
    u = np.array([1.0 if d[0] in "mw" else 0.0 for d in s.dofs])
    assert u @ s.M @ u == pytest.approx(r.m1 + r.m2 + r.beam_mass, rel=1e-12)
    f = fe.natural_frequencies(s, 81e3, 3)
    assert np.all(f[:2] < 1e-5 * f[2])
    if not kw:  # consistent Hermite mass is exact for a rigid rotation about y = 0
        y = s.nodes
        u = np.array([1.0 if d[0] == "t" else (y[int(d[1:])] if d[0] == "w" else r.a)
                      for d in s.dofs])
        expect = r.rhoA * r.L**3 / 3 + r.m2 * r.a2**2 + r.I2 + r.m1 * r.a**2
        assert u @ s.M @ u == pytest.approx(expect, rel=1e-12)


def test_isolator_on_a_clamped_end_is_a_sdof_on_ground():
    s = fe.mdof_structure(rig(a=0.0), 6)
    assert s.isolator[1] is None
    f = fe.natural_frequencies(s, 81e3)
    m1_mode = np.sqrt(81e3 / PAPER["m1"]) / (2 * np.pi)
    assert np.min(np.abs(f - m1_mode)) < 1e-9 * m1_mode


# ---- statics -----------------------------------------------------------------------

def _beam_compliance(r, boundary, a):
    """Point-load deflection at the load point a of a uniform beam (m/N), textbook."""
    L, EI, b = r.L, r.EI, r.L - a
    if boundary == "clamped-clamped":
        return a**3 * b**3 / (3 * EI * L**3)
    if boundary == "pinned-pinned":
        return a**2 * b**2 / (3 * EI * L)
    return a**3 / (3 * EI)


@pytest.mark.parametrize("boundary", list(CHAR))
@pytest.mark.parametrize("kw", [{}, {"mass": "lumped"}, {"reduction": "rotations"},
                                {"reduction": "guyan"}, {"reduction": "guyan",
                                                         "masters": ("w3",)}])
def test_static_compliance_is_isolator_in_series_with_beam(boundary, kw):
    L = PAPER["L"]
    a = 0.37 * L
    r = rig(boundary=boundary, a=a, a2=0.8 * L, m2=6.7, I2=0.03)
    k_d = 81.0e3
    _, _, K = fe.with_linear_isolator(fe.mdof_structure(r, 7, **kw), k_d)
    got = np.linalg.inv(K)[0, 0]
    assert got == pytest.approx(1 / k_d + _beam_compliance(r, boundary, a), rel=1e-9)


def test_static_compliance_with_finite_support_springs():
    L = PAPER["L"]
    a = 0.3 * L
    b = L - a
    k_d, kt0, ktL, kr0 = 81e3, 2.0e6, 5.0e6, 3.0e4
    # pinned-pinned on translational springs (statically determinate)
    r = rig(boundary="pinned-pinned", a=a, k_t0=kt0, k_tL=ktL)
    _, _, K = fe.with_linear_isolator(fe.mdof_structure(r, 9), k_d)
    expect = 1 / k_d + a**2 * b**2 / (3 * r.EI * L) + (b / L) ** 2 / kt0 + (a / L) ** 2 / ktL
    assert np.linalg.inv(K)[0, 0] == pytest.approx(expect, rel=1e-9)
    # cantilever on a compliant root: translational and rotational springs in series
    r = rig(boundary="clamped-free", a=a, k_t0=kt0, k_r0=kr0)
    _, _, K = fe.with_linear_isolator(fe.mdof_structure(r, 9, reduction="rotations"), k_d)
    expect = 1 / k_d + a**3 / (3 * r.EI) + a**2 / kr0 + 1 / kt0
    assert np.linalg.inv(K)[0, 0] == pytest.approx(expect, rel=1e-9)


# ---- reductions --------------------------------------------------------------------

def test_guyan_frequencies_are_upper_bounds_converging_with_masters():
    L = PAPER["L"]
    r = rig(a=0.3 * L, a2=0.55 * L, m2=6.7, I2=0.03)
    k_d, n_el, nm = 81e3, 12, 4
    full = fe.mdof_structure(r, n_el)
    f_full = fe.natural_frequencies(full, k_d, nm)
    w = [d for d in full.dofs if d[0] == "w"]
    t = [d for d in full.dofs if d[0] == "t"]
    sets = [w[::4], w[::2], w, w + t[::2]]
    errs = []
    for masters in sets:
        g = fe.mdof_structure(r, n_el, reduction="guyan", masters=masters)
        assert set(masters) <= set(g.dofs)
        f = fe.natural_frequencies(g, k_d, nm)
        assert np.all(f >= f_full * (1 - 1e-12))  # Rayleigh-Ritz
        errs.append(f / f_full - 1)
    errs = np.array(errs)
    assert np.all(np.diff(errs, axis=0) <= 1e-12)  # nested subspaces: monotone
    assert errs[-1, 0] < 1e-2 * errs[0, 0]


@pytest.mark.parametrize("k_d", KD)
def test_paper_reduced_model_error_within_residual_bound(k_d):
    """N_be = 4 'rotations' model (the paper's) against a converged consistent model.

    The bound (derived in residual_frequency_bounds) is a theorem for any trial vector:
    the converged f_j must lie in [f_lower_j, f_upper_j]; intervals must be disjoint so
    that they identify the modes.
    """
    r = rig(k_d=k_d, m2=6.7, I2=0.03)
    red = fe.mdof_structure(r, 4, reduction="rotations")
    ref = fe.mdof_structure(r, 32)
    f_ref = fe.natural_frequencies(ref, k_d, 2)
    f_fine = fe.natural_frequencies(fe.mdof_structure(r, 16), k_d, 2)
    assert np.all(np.abs(f_fine / f_ref - 1) < 1e-5)  # the reference is converged
    for it in (0, 1, 2):
        fa, lo, hi = fe.residual_frequency_bounds(red, ref, k_d, 2, inverse_iterations=it)
        np.testing.assert_allclose(fa, fe.natural_frequencies(red, k_d, 2), rtol=1e-12)
        assert np.all((lo <= f_ref) & (f_ref <= hi)), (lo, f_ref, hi)
    assert hi[0] < lo[1]
    assert np.all(np.abs(fa - f_ref) <= hi - fa)


# ---- damping -----------------------------------------------------------------------

def _damping_ratios(M, C, K):
    n = M.shape[-1]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    s = scipy.linalg.eigvals(A)
    s = s[s.imag > 1e-6]
    s = s[np.argsort(np.abs(s))]
    return -s.real / np.abs(s)


@pytest.mark.parametrize("boundary", ["clamped-clamped", "free-free"])
def test_rayleigh_damping_gives_zeta_on_first_two_bare_beam_modes(boundary):
    """Free-free: the fit skips the two rigid-body modes (first two *elastic* modes)."""
    zeta = 0.02
    s = fe.mdof_structure(rig(zeta_beam=zeta, boundary=boundary), 10)
    M, C, K = fe.with_linear_isolator(s, 0.0)
    z = _damping_ratios(M, C, K)
    np.testing.assert_allclose(z[:2], zeta, rtol=1e-8)
    assert np.all(z[2:6] > zeta)  # stiffness-proportional term grows with frequency
    if boundary != "clamped-clamped":
        return
    # coefficients come from the bare beam (without m2): check on analytic beta_n L
    r2 = rig(zeta_beam=zeta, m2=6.7, I2=0.03)
    alpha, beta = fe.mdof_structure(r2, 16).rayleigh
    w = 2 * np.pi * analytic_hz(r2, "clamped-clamped", 2)
    np.testing.assert_allclose(alpha / (2 * w) + beta * w / 2, zeta, rtol=1e-4)


def test_modal_damping_gives_zeta_on_all_bare_beam_modes():
    zeta = 0.015
    s = fe.mdof_structure(rig(zeta_beam=zeta), 8, damping="modal")
    z = _damping_ratios(*fe.with_linear_isolator(s, 0.0))
    np.testing.assert_allclose(z[:8], zeta, rtol=1e-8)


# ---- FRF ---------------------------------------------------------------------------

def test_frf_static_limit_eq2b_ratio_and_reciprocity():
    L = PAPER["L"]
    a = 0.4 * L
    r = rig(a=a, a2=0.5 * L, m2=6.7, I2=0.03, zeta_beam=0.01)
    s = fe.mdof_structure(r, 10)
    k_d, c = 81e3, 12.0
    h0 = fe.frf(s, k_d, c, [0.0], "m1")
    assert h0[0] == pytest.approx(1 / k_d + _beam_compliance(r, "clamped-clamped", a),
                                  rel=1e-9)
    f = np.linspace(1.0, 200.0, 57)
    wa = s.dofs[s.isolator[1]]
    other = "w7"
    # force on the beam: m1 follows Eq. 2b, X1 / W_a = (k_d + i w c)/(k_d + i w c - w^2 m1)
    x1 = fe.frf(s, k_d, c, f, "m1", other)
    xa = fe.frf(s, k_d, c, f, wa, other)
    w = 2 * np.pi * f
    kc = k_d + 1j * w * c
    np.testing.assert_allclose(x1 / xa, kc / (kc - w**2 * r.m1), rtol=1e-9)
    np.testing.assert_allclose(fe.frf(s, k_d, c, f, other, "m1"), x1, rtol=1e-10)
    acc = fe.frf(s, k_d, c, f, ["m1", wa], quantity="accelerance")
    np.testing.assert_allclose(acc[0], -(w**2) * fe.frf(s, k_d, c, f, "m1"), rtol=1e-12)
    mob = fe.frf(s, k_d, c, f, wa, quantity="mobility")
    np.testing.assert_allclose(mob, 1j * w * acc[1] / -(w**2), rtol=1e-12)


def test_undamped_frf_equals_modal_sum():
    s = fe.mdof_structure(rig(m2=6.7, I2=0.03, a=0.3 * 0.67), 6)
    k_d = 148.7e3
    fn, phi = fe.mode_shapes(s, k_d)
    M, _, _ = fe.with_linear_isolator(s, k_d)
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(s.n_dof), atol=1e-10)
    f = np.array([5.0, 33.3, 71.0, 250.0])
    w2 = (2 * np.pi * f) ** 2
    i, j = 0, s.isolator[1]
    modal = np.sum(phi[i] * phi[j] / ((2 * np.pi * fn) ** 2 - w2[:, None]), axis=-1)
    np.testing.assert_allclose(fe.frf(s, k_d, 0.0, f, j), modal, rtol=1e-8)


# ---- batching and validation -------------------------------------------------------

@pytest.mark.parametrize("kw", [{}, {"reduction": "rotations"}, {"reduction": "guyan"},
                                {"damping": "modal"}])
def test_batched_assembly_equals_loop(kw):
    L = np.array([0.66, 0.67, 0.68])
    E = np.array([[68e9], [72e9]])
    r = rig(L=L, E=E, a=0.3 * L, a2=0.55 * L, m2=6.7, I2=0.03, zeta_beam=0.01,
            boundary="clamped-free", k_t0=np.array([1e7, 2e7, 3e7]))
    k_d = np.array([[81e3], [12.3e3]])
    s = fe.mdof_structure(r, 7, **kw)
    assert s.M.shape == (2, 3, s.n_dof, s.n_dof)
    f = fe.natural_frequencies(s, k_d, 4)
    H = fe.frf(s, k_d, 5.0, [10.0, 40.0], "m1")
    for i, j in itertools.product(range(2), range(3)):
        ri = rig(L=L[j], E=E[i, 0], a=0.3 * L[j], a2=0.55 * L[j], m2=6.7, I2=0.03,
                 zeta_beam=0.01, boundary="clamped-free", k_t0=[1e7, 2e7, 3e7][j])
        si = fe.mdof_structure(ri, 7, **kw)
        assert si.dofs == s.dofs
        for A, Ai in ((s.M, si.M), (s.C, si.C), (s.K, si.K)):
            np.testing.assert_allclose(A[i, j], Ai, rtol=1e-12, atol=1e-12 * np.abs(Ai).max())
        np.testing.assert_allclose(f[i, j], fe.natural_frequencies(si, k_d[i, 0], 4),
                                   rtol=1e-10)
        np.testing.assert_allclose(H[i, j], fe.frf(si, k_d[i, 0], 5.0, [10.0, 40.0], "m1"),
                                   rtol=1e-10)


def _raises(name, fn, *args, **kw):
    with pytest.raises(ParameterError) as ei:
        fn(*args, **kw)
    assert ei.value.name == name
    return ei.value


def test_bad_inputs_name_the_parameter():
    L = PAPER["L"]
    r = rig(a=0.3 * L, a2=0.6 * L)
    s = fe.mdof_structure(r, 6)
    _raises("n_elements", fe.mdof_structure, r, 2)
    _raises("n_elements", fe.mdof_structure, r, 4.0)
    _raises("mass", fe.mdof_structure, r, 6, mass="diagonal")
    _raises("mass", fe.mdof_structure, r, 6, mass="consistent", reduction="rotations")
    _raises("reduction", fe.mdof_structure, r, 6, reduction="modal")
    _raises("masters", fe.mdof_structure, r, 6, reduction="guyan", masters=("w99",))
    _raises("masters", fe.mdof_structure, r, 6, masters=("w2",))
    _raises("damping", fe.mdof_structure, r, 6, damping="hysteretic")
    _raises("rig", fe.mdof_structure, {"L": 0.67}, 6)
    _raises("k_t0", fe.mdof_structure, rig(k_t0=np.array([np.inf, 1e7])), 6)
    _raises("a2", fe.mdof_structure, rig(a=np.array([0.2, 0.4]), a2=0.3), 6)
    _raises("k_d", fe.natural_frequencies, s, -1.0)
    _raises("n_modes", fe.natural_frequencies, s, 81e3, 0)
    _raises("response_dof", fe.frf, s, 81e3, 0.0, [1.0], "w99")
    _raises("drive_dof", fe.frf, s, 81e3, 0.0, [1.0], "m1", 99)
    _raises("quantity", fe.frf, s, 81e3, 0.0, [1.0], "m1", quantity="force")
    _raises("f_hz", fe.frf, s, 81e3, 0.0, [-1.0], "m1")
    _raises("reference", fe.residual_frequency_bounds, s,
            fe.mdof_structure(r, 6, reduction="guyan"), 81e3)
    e = _raises("masters", fe.mdof_structure, rig(boundary="free-free"), 4,
                reduction="guyan", masters=("w2",))
    assert "K_ss" in str(e)


@pytest.mark.parametrize("kw", [{}, {"reduction": "rotations"}])
def test_static_deflection_curve_between_nodes_is_exact(kw):
    """Force on m1 = unit point load at a; Hermite cubics reproduce the exact piecewise-
    cubic Euler-Bernoulli static deflection at any y (rotations recovered statically)."""
    L = PAPER["L"]
    a = 0.37 * L
    r = rig(a=a, a2=0.8 * L)
    s = fe.mdof_structure(r, 7, **kw)
    _, _, K = fe.with_linear_isolator(s, 81e3)
    x = np.linalg.solve(K, np.eye(s.n_dof)[0])
    y = np.linspace(0.0, L, 23)

    def cc(y, a):  # fixed-fixed, unit load at a, valid for y <= a
        b = L - a
        return b**2 * y**2 * (3 * a * L - (3 * a + b) * y) / (6 * r.EI * L**3)

    exact = np.where(y <= a, cc(y, a), cc(L - y, L - a))
    np.testing.assert_allclose(fe.deflection(s, x, y), exact, rtol=1e-9,
                               atol=1e-12 * exact.max())

    def dcc(y, a):  # d/dy of cc
        b = L - a
        return b**2 * (6 * a * L * y - 3 * (3 * a + b) * y**2) / (6 * r.EI * L**3)

    slope = np.where(y <= a, dcc(y, a), -dcc(L - y, L - a))
    np.testing.assert_allclose(fe.deflection(s, x, y, slope=True), slope, rtol=1e-8,
                               atol=1e-10 * np.abs(slope).max())
