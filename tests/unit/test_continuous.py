"""Exact continuous model of the m.d.o.f. rig: roots, counts, modes, FRFs (Eq. 1-2, 5-6)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from scipy.optimize import brentq

from sim.beam._assembly import flat_params, layouts
from sim.beam._dynstiff import segment_j0, segment_terms
from sim.beam.analytic import (
    beta_l_roots,
    eq6_matrix,
    rigid_beam_frequencies,
    two_dof_frequencies,
    uniform_beam_frequencies,
)
from sim.beam.continuous import count_below, frf, mode_shapes, natural_frequencies
from sim.errors import ParameterError
from sim.rigs import MdofRig, cylinder_rotary_inertia

PAPER = dict(L=0.670, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=1.3, m2=6.7)
KD_PAPER = (81.0e3, 148.7e3, 12.3e3)  # isolators 1, 2, 3 (Table 2)


def paper_rig(**kw):
    p = dict(PAPER, k_d=81.0e3)
    p.update(kw)
    return MdofRig(**p)


# --------------------------------------------------------------------------- oracles
def fe_frequencies(rig: MdofRig, n: int, n_el: int = 80) -> np.ndarray:
    """Independent oracle: consistent-mass Hermite FE (nodes at 0, a, a2, L, ~n_el elements),
    lumped m2, I2, m1 on k_d, rigid supports by DOF removal, elastic ones as springs. Hz."""
    L, EI, rhoA = rig.L, rig.EI, rig.rhoA
    key = sorted({0.0, rig.a, rig.a2, L})
    xs = np.unique(np.concatenate([np.linspace(p, q, max(1, round(n_el * (q - p) / L)) + 1)
                                   for p, q in zip(key[:-1], key[1:], strict=True) if q > p]))
    nn = xs.size
    nd = 2 * nn + 1
    K, M = np.zeros((nd, nd)), np.zeros((nd, nd))
    for e in range(nn - 1):
        h = xs[e + 1] - xs[e]
        h2 = h * h
        k = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h2, -6 * h, 2 * h2],
                                  [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h2, -6 * h, 4 * h2]])
        m = rhoA * h / 420 * np.array([[156, 22 * h, 54, -13 * h],
                                       [22 * h, 4 * h2, 13 * h, -3 * h2],
                                       [54, 13 * h, 156, -22 * h],
                                       [-13 * h, -3 * h2, -22 * h, 4 * h2]])
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += k
        M[s, s] += m
    ia, ia2 = int(np.argmin(abs(xs - rig.a))), int(np.argmin(abs(xs - rig.a2)))
    M[2 * ia2, 2 * ia2] += rig.m2
    M[2 * ia2 + 1, 2 * ia2 + 1] += rig.I2
    M[-1, -1] = rig.m1
    for i, j, v in ((2 * ia, 2 * ia, 1), (-1, -1, 1), (2 * ia, -1, -1), (-1, 2 * ia, -1)):
        K[i, j] += v * rig.k_d
    fixed = []
    for dof, kk in ((0, rig.k_t0), (1, rig.k_r0), (2 * nn - 2, rig.k_tL), (2 * nn - 1, rig.k_rL)):
        if np.isinf(kk):
            fixed.append(dof % nd)
        else:
            K[dof, dof] += kk
    free = [d for d in range(nd) if d not in fixed]
    w2 = sl.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True)
    return np.sqrt(np.abs(w2[:n])) / (2 * np.pi)


def eq6_roots(rig: MdofRig, f_hi: float, n_scan: int = 4000) -> np.ndarray:
    """Roots (Hz) of det of the paper's 9x9 system (Eq. 5-6) by a dense scan + brentq."""
    kw = dict(EI=rig.EI, rhoA=rig.rhoA, L=rig.L, a=rig.a, m1=rig.m1, k_d=rig.k_d, m2=rig.m2,
              I2=rig.I2)

    def d(w):
        return np.linalg.det(eq6_matrix(w, **kw))

    ws = np.linspace(1e-3, 2 * np.pi * f_hi, n_scan)
    v = np.linalg.det(eq6_matrix(ws, **kw))
    idx = np.nonzero(np.sign(v[1:]) != np.sign(v[:-1]))[0]
    return np.array([brentq(d, ws[i], ws[i + 1], xtol=1e-13, rtol=1e-15) for i in idx]) / (
        2 * np.pi)


# --------------------------------------------------------------------------- segment
def _general_solution_matrix(EI, rhoA, l, w):
    """Independent segment dynamic stiffness from the general solution of EI v'''' = w^2 rhoA v.

    q = (v(0), v'(0), v(l), v'(l)); nodal forces (external) F = (EI v'''(0), -EI v''(0),
    -EI v'''(l), EI v''(l))."""
    k = (w**2 * rhoA / EI) ** 0.25

    def basis(x, d):  # d-th derivative of (cos, sin, cosh, sinh)(k x)
        c, s, C, S = np.cos(k * x), np.sin(k * x), np.cosh(k * x), np.sinh(k * x)
        tab = [[c, s, C, S], [-s, c, S, C], [-c, -s, C, S], [s, -c, S, C]]
        return k**d * np.array(tab[d])

    B = np.array([basis(0, 0), basis(0, 1), basis(l, 0), basis(l, 1)])
    F = EI * np.array([basis(0, 3), -basis(0, 2), -basis(l, 3), basis(l, 2)])
    return F @ np.linalg.inv(B)


def _segment_matrix(EI, rhoA, l, w):
    x = np.array([w**2 * rhoA * l**4 / EI])
    f, _ = segment_terms(x)
    f = {k: v[0] for k, v in f.items()}
    k3, k2, k1 = EI / l**3, EI / l**2, EI / l
    return np.array([[k3 * f["f11"], k2 * f["f12"], k3 * f["f13"], k2 * f["f14"]],
                     [k2 * f["f12"], k1 * f["f22"], -k2 * f["f14"], k1 * f["f24"]],
                     [k3 * f["f13"], -k2 * f["f14"], k3 * f["f11"], -k2 * f["f12"]],
                     [k2 * f["f14"], k1 * f["f24"], -k2 * f["f12"], k1 * f["f22"]]])


@pytest.mark.parametrize("lam", [0.3, 0.999, 1.001, 2.5, 4.7, 7.0, 12.0])
def test_segment_matrix_equals_general_solution(lam):
    EI, rhoA, l = 500.0, 2.5, 0.3
    w = lam**2 * np.sqrt(EI / rhoA) / l**2
    D = _segment_matrix(EI, rhoA, l, w)
    R = _general_solution_matrix(EI, rhoA, l, w)
    np.testing.assert_allclose(D, R, rtol=1e-9, atol=1e-9 * np.abs(R).max())


def test_segment_static_limit_is_hermite_stiffness():
    EI, l = 500.0, 0.3
    D = _segment_matrix(EI, 2.5, l, 0.0)
    H = EI / l**3 * np.array([[12, 6 * l, -12, 6 * l], [6 * l, 4 * l * l, -6 * l, 2 * l * l],
                              [-12, -6 * l, 12, -6 * l], [6 * l, 2 * l * l, -6 * l, 4 * l * l]])
    np.testing.assert_allclose(D, H, rtol=1e-15, atol=1e-12)


def test_segment_j0_counts_clamped_clamped_roots():
    roots = beta_l_roots("clamped-clamped", 12)
    lam = np.linspace(0.01, 40.0, 4001)
    expect = np.searchsorted(roots, lam)
    np.testing.assert_array_equal(segment_j0(lam**4), expect)


def test_compiled_kernel_equals_numpy_reference():
    """The fused numba count/det kernel reproduces the numpy assembly + LDL path."""
    from sim.beam._assembly import subset
    from sim.beam.continuous import _count, _count_np, _gfun, _gfun_np

    rng = np.random.default_rng(7)
    rig = paper_rig(k_d=rng.uniform(1e4, 2e5, 40), a=rng.choice([0.0, 0.2, 0.335], 40),
                    a2=rng.choice([0.335, 0.5, 0.67], 40), I2=0.01, k_r0=rng.uniform(1e3, 1e5, 40))
    _, P = flat_params(rig)
    for lay in layouts(P):
        Pg = subset(P, lay.idx)
        sel = np.repeat(np.arange(lay.idx.size), 25)
        w = 2 * np.pi * rng.uniform(0.0, 3000.0, sel.size)
        np.testing.assert_array_equal(_count(lay, Pg, sel, w), _count_np(lay, Pg, sel, w))
        np.testing.assert_allclose(_gfun(lay, Pg, sel, w), _gfun_np(lay, Pg, sel, w),
                                   rtol=1e-9)


# --------------------------------------------------------------------------- bare beam
@pytest.mark.parametrize("boundary,a", [("clamped-clamped", 0.31), ("pinned-pinned", 0.29),
                                        ("clamped-free", 0.23), ("clamped-pinned", 0.4)])
def test_bare_beam_frequencies_match_beta_l(boundary, a):
    """m1 decoupled (k_d tiny), m2 = 0: the beam modes are the textbook ones to 1e-6."""
    rig = MdofRig(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=1.0,
                  k_d=1e-4, a=a, a2=0.5, boundary=boundary)
    f = natural_frequencies(rig, 5)
    np.testing.assert_allclose(f[0], np.sqrt(1e-4) / (2 * np.pi), rtol=1e-6)  # m1 on k_d
    ref = uniform_beam_frequencies(rig.EI, rig.rhoA, rig.L, boundary, 4)
    np.testing.assert_allclose(f[1:], ref, rtol=1e-6)


def test_free_free_beam_rigid_modes_then_elastic():
    rig = MdofRig(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=1.0,
                  k_d=1e-4, a=0.2, boundary="free-free")
    f = natural_frequencies(rig, 5)
    assert f[0] == 0.0 and f[1] == 0.0
    # m1 on k_d against the free rigid beam's point mass at a: 1/m_a = 1/m + (a - L/2)^2/I_c
    inv_ma = 1 / rig.beam_mass + (rig.a - rig.L / 2) ** 2 / (rig.beam_mass * rig.L**2 / 12)
    np.testing.assert_allclose(f[2], np.sqrt(1e-4 * (1 / rig.m1 + inv_ma)) / (2 * np.pi),
                               rtol=1e-6)
    ref = uniform_beam_frequencies(rig.EI, rig.rhoA, rig.L, "free-free", 2)
    np.testing.assert_allclose(f[3:], ref, rtol=1e-6)
    assert count_below(rig, 1e-6) == 2


# --------------------------------------------------------------------------- independent
@pytest.mark.parametrize("a", [0.335, 0.2, 0.05])
def test_matches_paper_eq6_determinant(a):
    """The paper's own 9x9 formulation (Eq. 5-6, m1 and m2 at a) gives the same roots."""
    rig = paper_rig(a=a, a2=a, I2=0.012)
    f = natural_frequencies(rig, None, f_max_hz=400.0)
    ref = eq6_roots(rig, 400.0)
    assert f.size == ref.size >= 3
    np.testing.assert_allclose(f, ref, rtol=1e-10)


def test_general_layout_matches_fine_fe():
    """a != a2, elastic supports, I2: a layout Eq. 6 does not cover, against FE."""
    rig = paper_rig(a=0.21, a2=0.47, I2=0.02, k_r0=3e3, k_tL=4e6, k_rL=np.inf,
                    boundary="clamped-clamped")
    f = natural_frequencies(rig, 5)
    fe = fe_frequencies(rig, 5)
    np.testing.assert_allclose(f, fe, rtol=2e-6)
    assert np.all(fe >= f * (1 - 1e-8))  # FE (Rayleigh-Ritz) bounds from above


def test_isolator_or_mass_at_a_support():
    """a = 0 on a clamped end: m1 sits on k_d over rigid ground; m2 at a clamped end is inert."""
    rig = paper_rig(a=0.0, a2=0.67)
    f = natural_frequencies(rig, 2)
    bare = uniform_beam_frequencies(rig.EI, rig.rhoA, rig.L, "clamped-clamped", 1)[0]
    np.testing.assert_allclose(np.sort(f), np.sort([np.sqrt(rig.k_d / rig.m1) / (2 * np.pi),
                                                    bare]), rtol=1e-10)


def test_closely_spaced_roots_all_found():
    """m1/k_d tuned to the 2nd (antisymmetric) beam mode, isolator just off its node (weak
    coupling): an avoided crossing with a gap ~1e-4. Both roots found, count consistent,
    each a sign change of the paper's determinant, both equal to a fine FE solution."""
    base = dict(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=0.01,
                a=0.67 * (0.5 + 1e-4), a2=0.67 * (0.5 + 1e-4))
    rig0 = MdofRig(k_d=1.0, **base)
    f2 = uniform_beam_frequencies(rig0.EI, rig0.rhoA, rig0.L, "clamped-clamped", 2)[1]
    kd0 = 0.01 * (2 * np.pi * f2) ** 2
    kd = kd0 * np.linspace(0.97, 1.03, 601)
    f = natural_frequencies(MdofRig(k_d=kd, **base), 3)
    gap = (f[:, 2] - f[:, 1]) / f[:, 1]
    i = int(np.argmin(gap))
    assert 0 < i < kd.size - 1
    rig = MdofRig(k_d=kd[i], **base)
    fi = natural_frequencies(rig, 3)
    assert 0 < (fi[2] - fi[1]) / fi[1] < 3e-4
    # count: exactly one root below the midpoint, two above the pair
    mid = 0.5 * (fi[1] + fi[2])
    np.testing.assert_array_equal(count_below(rig, [fi[1] * (1 - 1e-7), mid,
                                                    fi[2] * (1 + 1e-7)]), [1, 2, 3])
    # independent: each root is a sign change of det(Eq. 6) within +-1e-3 of the gap
    kw = dict(EI=rig.EI, rhoA=rig.rhoA, L=rig.L, a=rig.a, m1=rig.m1, k_d=rig.k_d)
    d = fi[2] - fi[1]
    for r in fi[1:]:
        lo, hi = 2 * np.pi * (r - 1e-3 * d), 2 * np.pi * (r + 1e-3 * d)
        assert np.linalg.det(eq6_matrix(lo, **kw)) * np.linalg.det(eq6_matrix(hi, **kw)) < 0
    fe = fe_frequencies(rig, 3, n_el=160)
    np.testing.assert_allclose(fi, fe, rtol=1e-6)
    np.testing.assert_allclose(fe[2] - fe[1], d, rtol=0.05)


def test_exact_double_root_is_returned_twice():
    """Pinned-pinned beam, isolator at mid-span (node of mode 2). k_d is tuned (from the
    independent modal sum of the mid-span receptance) so that the m1 mode lands exactly on
    the untouched antisymmetric mode: a double root. The count jumps by two there and the
    root is returned twice."""
    base = dict(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=0.05,
                boundary="pinned-pinned")
    rig0 = MdofRig(k_d=1.0, **base)
    EI, rhoA, L = rig0.EI, rig0.rhoA, rig0.L
    n = np.arange(1, 40001, 2)
    wn2 = ((n * np.pi / L) ** 2 * np.sqrt(EI / rhoA)) ** 2
    w2 = ((2 * np.pi / L) ** 2 * np.sqrt(EI / rhoA)) ** 2  # mode 2
    R = np.sum(2 / (rhoA * L) / (wn2 - w2))  # mid-span receptance at omega_2 (m/N)
    kd = 1 / (1 / (0.05 * w2) - R)
    assert kd > 0
    rig = MdofRig(k_d=kd, **base)
    f = natural_frequencies(rig, 3)
    f2 = np.sqrt(w2) / (2 * np.pi)
    np.testing.assert_allclose(f[1:], [f2, f2], rtol=1e-9)
    assert f[0] < 0.9 * f2
    np.testing.assert_array_equal(count_below(rig, [f2 * (1 - 1e-7), f2 * (1 + 1e-7)]), [1, 3])
    # the double root's two shapes span its eigenspace mass-orthonormally (quadrature)
    y = np.linspace(0, L, 2001)
    ms = mode_shapes(rig, 3, y=y)
    wts = np.full(y.size, 2.0)
    wts[1:-1:2] = 4.0
    wts[[0, -1]] = 1.0
    wts *= (y[1] - y[0]) / 3
    Mg = rhoA * np.einsum("my,ny,y->mn", ms.beam, ms.beam, wts) + 0.05 * np.outer(ms.m1, ms.m1)
    np.testing.assert_allclose(Mg, np.eye(3), atol=1e-7)
    # detuned by 1e-3: the pair separates and FE sees the same two roots
    rig = MdofRig(k_d=kd * 1.001, **base)
    f = natural_frequencies(rig, 3)
    assert 1e-5 < (f[2] - f[1]) / f[1] < 1e-3
    np.testing.assert_allclose(f, fe_frequencies(rig, 3, n_el=160), rtol=1e-6)


# --------------------------------------------------------------------------- limits
def test_rigid_beam_limit_converges_at_rate_one_over_EI():
    p = dict(L=0.67, width=0.1, thickness=0.00956, rho=2700.0, m1=1.3, k_d=8.1e4, m2=6.7,
             I2=0.02, boundary="free-free", k_t0=1.5e5, k_tL=1.5e5)
    lim = rigid_beam_frequencies(MdofRig(E=70e9, **p))
    closed = two_dof_frequencies(1.3, 8.1e4, MdofRig(E=70e9, **p).beam_mass + 6.7, 3e5)
    assert np.min(np.abs(lim[:, None] - closed[None, :]), axis=0).max() < 1e-9
    errs = []
    for s in (1e3, 1e4, 1e5):
        f = natural_frequencies(MdofRig(E=70e9 * s, **p), 3)
        errs.append(np.max(np.abs(f - lim) / lim))
    assert errs[-1] < 3e-5
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 7) & (ratios < 14))  # O(1/EI)


def test_stiff_clamped_beam_first_mode_is_series_spring():
    """EI -> inf, clamped-clamped: w1^2 = k_eff/m1 with 1/k_eff = 1/k_d + a^3 b^3/(3 EI L^3)
    up to O(EI^-2) (beam quasi-static at w1)."""
    errs = []
    for s in (1e1, 1e2, 1e3):
        rig = paper_rig(E=70e9 * s, a=0.25, a2=0.25)
        b = rig.L - rig.a
        keff = 1 / (1 / rig.k_d + rig.a**3 * b**3 / (3 * rig.EI * rig.L**3))
        f1 = natural_frequencies(rig, 1)[0]
        errs.append(abs(f1 - np.sqrt(keff / rig.m1) / (2 * np.pi)) / f1)
    r = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((r > 60) & (r < 160))


# --------------------------------------------------------------------------- symmetric
def test_symmetric_case_antisymmetric_mode_independent_of_isolator():
    """a = a2 = L/2 (paper §5): one mode (second bending) has a node at the mount, so it
    does not depend on k_d or m1; with I2 = 0 it is the bare clamped beam's 2nd mode."""
    I2 = cylinder_rotary_inertia(6.7, 0.06, 0.075)
    sets = [natural_frequencies(paper_rig(k_d=kd, m1=m1, I2=I2), 4)
            for kd in KD_PAPER for m1 in (1.3, 4.0)]
    common = sets[0][[np.all([np.min(np.abs(s - v)) < 1e-9 * v for s in sets]) for v in sets[0]]]
    assert common.size == 1
    f = natural_frequencies(paper_rig(I2=0.0, k_d=np.array(KD_PAPER)), 4)
    f2 = uniform_beam_frequencies(paper_rig().EI, paper_rig().rhoA, 0.67, "clamped-clamped", 2)
    assert np.all(np.min(np.abs(f - f2[1]), axis=1) < 1e-9 * f2[1])


def test_mode_shapes_orthonormal_by_quadrature_and_boundary_conditions():
    rig = paper_rig(a=0.22, a2=0.67 * 0.6, I2=0.015, boundary="clamped-free")
    y = np.linspace(0, rig.L, 2001)
    ms = mode_shapes(rig, 4, y=y)
    np.testing.assert_allclose(ms.frequencies_hz, natural_frequencies(rig, 4), rtol=1e-14)
    phi, dphi = ms.beam, ms.slope
    i2 = int(np.argmin(abs(y - rig.a2)))
    assert abs(y[i2] - rig.a2) < 1e-12
    wts = np.full(y.size, 2.0)
    wts[1:-1:2] = 4.0
    wts[0] = wts[-1] = 1.0
    wts *= (y[1] - y[0]) / 3  # Simpson
    Mg = (np.einsum("my,ny,y->mn", phi, phi, wts) * rig.rhoA
          + rig.m1 * np.outer(ms.m1, ms.m1) + rig.m2 * np.outer(phi[:, i2], phi[:, i2])
          + rig.I2 * np.outer(dphi[:, i2], dphi[:, i2]))
    np.testing.assert_allclose(Mg, np.eye(4), atol=1e-8)
    # clamped end: no displacement, no slope; free end moves
    assert np.all(np.abs(phi[:, 0]) == 0) and np.all(np.abs(dphi[:, 0]) == 0)
    assert np.all(np.abs(phi[:, -1]) > 1e-3)
    # slope is the derivative of the displacement (away from the kink I2 puts at a2)
    ok = np.abs(np.arange(y.size) - i2) > 2
    ok[[0, -1]] = False
    np.testing.assert_allclose(np.gradient(phi, y, axis=1)[:, ok], dphi[:, ok],
                               atol=2e-4 * np.abs(dphi).max())


def test_bare_cantilever_mode_shape_is_textbook():
    rig = MdofRig(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=1.0,
                  k_d=1e-4, a=0.3, boundary="clamped-free")
    ms = mode_shapes(rig, 3)
    y = ms.y
    for n, x in enumerate(beta_l_roots("clamped-free", 2), start=1):
        b = x / rig.L
        sig = (np.cosh(x) + np.cos(x)) / (np.sinh(x) + np.sin(x))
        ref = np.cosh(b * y) - np.cos(b * y) - sig * (np.sinh(b * y) - np.sin(b * y))
        ref /= np.sqrt(rig.rhoA * np.trapezoid(ref**2, y) + 0.0)
        got = ms.beam[n]
        got = got * np.sign(got[-1]) * np.sign(ref[-1])
        np.testing.assert_allclose(got, ref, atol=2e-3 * np.abs(ref).max())


def test_symmetric_mode_shapes():
    ms = mode_shapes(paper_rig(I2=0.05), 3)
    phi = ms.beam
    k = int(np.argmin(np.abs(ms.m1)))  # the antisymmetric mode
    assert abs(ms.m1[k]) < 1e-8 * np.abs(phi[k]).max()
    np.testing.assert_allclose(phi[k], -phi[k][::-1], atol=1e-8 * np.abs(phi[k]).max())
    for j in {0, 1, 2} - {k}:
        np.testing.assert_allclose(phi[j], phi[j][::-1], atol=1e-9 * np.abs(phi[j]).max())
    # paper §5: mode 1 m1 in phase with the beam centre, mode 2 out of phase
    c = phi.shape[1] // 2
    sym = [j for j in range(3) if j != k]
    assert ms.m1[sym[0]] * phi[sym[0], c] > 0 and ms.m1[sym[1]] * phi[sym[1], c] < 0


# --------------------------------------------------------------------------- FRFs
def _damped(**kw):
    return paper_rig(a=0.3, a2=0.41, I2=0.01, eta=0.08, c=15.0, zeta_beam=0.01, **kw)


def test_frf_reciprocity():
    rig = _damped()
    f = np.linspace(1.0, 300.0, 37)
    h1 = frf(rig, f, response=0.12, drive="m1")
    h2 = frf(rig, f, response="m1", drive=0.12)
    np.testing.assert_allclose(h1, h2, rtol=1e-10)
    h3 = frf(rig, f, response=0.12, drive=0.55)
    h4 = frf(rig, f, response=0.55, drive=0.12)
    np.testing.assert_allclose(h3, h4, rtol=1e-10)
    assert np.all(np.abs(h1.imag) > 0)


def test_frf_static_limit_equals_beam_formulas():
    # clamped-clamped, load on m1 through k_d at a: 1/k_d + a^3 b^3 / (3 EI L^3)
    rig = _damped()
    a, b, L, EI = rig.a, rig.L - rig.a, rig.L, rig.EI
    static = 1 / (rig.k_d * (1 + 1j * rig.eta)) + a**3 * b**3 / (
        3 * EI * (1 + 2j * rig.zeta_beam) * L**3)
    np.testing.assert_allclose(frf(rig, [0.0])[0], static, rtol=1e-10)
    np.testing.assert_allclose(frf(rig, [1e-3])[0], static, rtol=1e-6)
    # pinned-pinned, beam point y < a due to a force on m1: P b y (L^2 - b^2 - y^2)/(6EI L)
    pp = paper_rig(boundary="pinned-pinned", a=0.4, a2=0.1)
    y, b = 0.15, pp.L - pp.a
    h = frf(pp, [0.0], response=y, drive="m1")[0]
    np.testing.assert_allclose(h.real, b * y * (pp.L**2 - b**2 - y**2) / (6 * pp.EI * pp.L),
                               rtol=1e-10)
    # cantilever, force at the free tip, m1 follows the beam at a: a^2 (3L - a)/(6 EI)
    cf = paper_rig(boundary="clamped-free", a=0.25, a2=0.5)
    h = frf(cf, [0.0], response="m1", drive=cf.L)[0]
    np.testing.assert_allclose(h.real, cf.a**2 * (3 * cf.L - cf.a) / (6 * cf.EI), rtol=1e-10)


def test_frf_peaks_at_natural_frequencies_as_damping_vanishes():
    rig = paper_rig(a=0.3, a2=0.41, I2=0.01, eta=1e-5, zeta_beam=1e-6)
    fn = natural_frequencies(rig, 4)
    for f in fn:
        grid = f * (1 + np.linspace(-2e-4, 2e-4, 4001))
        h = np.abs(frf(rig, grid, response=0.12, drive=0.12))
        fp = grid[np.argmax(h)]
        assert abs(fp - f) / f < 2e-7
        assert h.max() > 20 * max(h[0], h[-1])


def test_frf_quantities():
    rig = _damped()
    f = np.array([3.0, 30.0, 90.0])
    w = 2 * np.pi * f
    h = frf(rig, f)
    np.testing.assert_allclose(frf(rig, f, quantity="mobility"), 1j * w * h, rtol=1e-14)
    np.testing.assert_allclose(frf(rig, f, quantity="accelerance"), -(w**2) * h, rtol=1e-14)
    # far above the isolator resonance, m1 is mass-controlled: accelerance -> 1/m1
    hi = frf(paper_rig(k_d=50.0), [2.0e3], quantity="accelerance")[0]
    np.testing.assert_allclose(hi, -1 / 1.3 * -1, rtol=1e-3)


def test_frf_rigid_support_point_and_singular_static():
    rig = _damped()
    assert np.all(frf(rig, [10.0, 20.0], response=0.0) == 0)
    ff = paper_rig(boundary="free-free")
    h = frf(ff, [0.0, 10.0])
    assert np.isnan(h[0]) and np.isfinite(h[1])


# --------------------------------------------------------------------------- batches
def test_vectorised_equals_scalar_loop():
    kd = np.array([12.3e3, 81e3, 148.7e3, 5e4, 9e4, 2e5])
    E = np.array([60e9, 70e9, 75e9, 70e9, 68e9, 71e9])
    a = np.array([0.335, 0.335, 0.2, 0.0, 0.5, 0.67])  # different layouts in one batch
    a2 = np.array([0.335, 0.1, 0.2, 0.3, 0.5, 0.67])
    rig = paper_rig(k_d=kd, E=E, a=a, a2=a2, I2=0.01)
    f = natural_frequencies(rig, 3)
    c = count_below(rig, [40.0, 100.0])
    h = frf(rig, [5.0, 50.0], response=0.3)
    assert f.shape == (6, 3) and c.shape == (6, 2) and h.shape == (6, 2)
    for i in range(6):
        r = paper_rig(k_d=kd[i], E=E[i], a=a[i], a2=a2[i], I2=0.01)
        np.testing.assert_allclose(f[i], natural_frequencies(r, 3), rtol=1e-12)
        np.testing.assert_array_equal(c[i], count_below(r, [40.0, 100.0]))
        np.testing.assert_allclose(h[i], frf(r, [5.0, 50.0], response=0.3), rtol=1e-12)
    assert len(layouts(flat_params(rig)[1])) > 1
    ms = mode_shapes(rig, 2, y=[0.1, 0.3, 0.5])
    for i in (0, 3, 5):
        r = paper_rig(k_d=kd[i], E=E[i], a=a[i], a2=a2[i], I2=0.01)
        mi = mode_shapes(r, 2, y=[0.1, 0.3, 0.5])
        np.testing.assert_allclose(ms.beam[i], mi.beam, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(ms.m1[i], mi.m1, rtol=1e-8, atol=1e-12)
    # 2-D batch keeps its shape
    f2 = natural_frequencies(paper_rig(k_d=kd.reshape(2, 3), E=E.reshape(2, 3)), 2)
    assert f2.shape == (2, 3, 2)


def test_f_max_and_counts_agree():
    rig = paper_rig(I2=0.02)
    f = natural_frequencies(rig, None, f_max_hz=500.0)
    assert f.ndim == 1 and np.all(f < 500.0)
    assert f.size == count_below(rig, 500.0)
    np.testing.assert_array_equal(count_below(rig, f * (1 + 1e-9)), np.arange(1, f.size + 1))
    np.testing.assert_array_equal(count_below(rig, f * (1 - 1e-9)), np.arange(f.size))
    fb = natural_frequencies(paper_rig(k_d=np.array(KD_PAPER)), 3, f_max_hz=70.0)
    assert fb.shape == (3, 3)
    assert np.all(np.isnan(fb[:, 2])) and np.all(np.isfinite(fb[:, :2]))


def test_paper_rig_sanity():
    """Paper §5-6: two modes below ~70 Hz per isolator; nominal beam predicts f1, f2 above
    the measured ones (Table 3: 26.0/45.3, 26.8/60.2, 14.5/31.0 Hz)."""
    measured = np.array([[26.0, 45.3], [26.8, 60.2], [14.5, 31.0]])
    rig = paper_rig(k_d=np.array(KD_PAPER))
    np.testing.assert_array_equal(count_below(rig, 70.0), [2, 2, 2])
    f = natural_frequencies(rig, 2)
    assert np.all(f > measured) and np.all(f < 1.15 * measured)


def test_bad_input_raises_parameter_error_naming_it():
    for name, val in (("L", -0.67), ("L", 0.0), ("m1", np.nan), ("k_d", -1.0),
                      ("thickness", 0.0), ("m2", -1.0)):
        with pytest.raises(ParameterError, match=name):
            natural_frequencies(paper_rig(**{name: val}))
    with pytest.raises(ParameterError, match="'a'"):
        natural_frequencies(paper_rig(a=0.8))
    with pytest.raises(ParameterError, match="a2"):
        natural_frequencies(paper_rig(a2=-0.1))
    with pytest.raises(ParameterError, match="k_d"):
        natural_frequencies(paper_rig().replace(k_d=np.array([1e4, np.nan])))
    rig = paper_rig()
    with pytest.raises(ParameterError, match="n_modes"):
        natural_frequencies(rig, 0)
    with pytest.raises(ParameterError, match="f_max_hz"):
        natural_frequencies(rig, 3, f_max_hz=-5.0)
    with pytest.raises(ParameterError, match="f_hz"):
        count_below(rig, [-1.0])
    with pytest.raises(ParameterError, match="f_hz"):
        frf(rig, [np.nan])
    with pytest.raises(ParameterError, match="response"):
        frf(rig, [1.0], response=0.9)
    with pytest.raises(ParameterError, match="drive"):
        frf(rig, [1.0], drive="beam")
    with pytest.raises(ParameterError, match="quantity"):
        frf(rig, [1.0], quantity="receptance")
    with pytest.raises(ParameterError, match="'y'"):
        mode_shapes(rig, 2, y=[0.1, 0.7])
    with pytest.raises(ParameterError, match="rig"):
        natural_frequencies(object())
