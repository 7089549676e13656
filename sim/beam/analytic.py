"""Closed forms and characteristic equations for the beam of the m.d.o.f. rig.

* :func:`beta_l_roots` -- roots beta_n L of the textbook characteristic equations of a
  uniform Euler-Bernoulli beam, solved to machine precision (no tables).
* :func:`uniform_beam_frequencies` -- omega_n = (beta_n L)^2 sqrt(EI / (rhoA L^4)).
* :func:`two_dof_frequencies` -- the 2-DOF closed form: m1 on k_d on a mass M on a spring K.
* :func:`rigid_beam_frequencies` -- the exact EI -> inf limit of the continuous model
  (:mod:`sim.beam.continuous`): a rigid beam on its end springs, carrying m2/I2, with m1 on
  the isolator.
* :func:`eq6_matrix` -- the paper's own formulation (Eq. 2, 5, 6): the 9 x 9 boundary /
  matching-condition matrix of the clamped-clamped beam with m1, m2, I2 at y = a; its
  determinant vanishes at the natural frequencies. An independent reference for the
  dynamic-stiffness solver.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .._validate import as_param
from ..errors import ParameterError
from ..rigs import MdofRig

__all__ = ["BEAM_BOUNDARIES", "beta_l_roots", "uniform_beam_frequencies",
           "two_dof_frequencies", "rigid_beam_frequencies", "eq6_matrix"]

#: characteristic equation of each boundary (for the elastic roots x = beta L > 0)
BEAM_BOUNDARIES: dict[str, str] = {
    "clamped-clamped": "cos x cosh x = 1",
    "free-free": "cos x cosh x = 1 (elastic modes; the two rigid-body modes x = 0 excluded)",
    "pinned-pinned": "sin x = 0",
    "clamped-free": "cos x cosh x = -1",
    "clamped-pinned": "tan x = tanh x",
}


def _cc(x):  # cos x cosh x - 1, divided by cosh x (no overflow)
    return math.cos(x) - 1.0 / math.cosh(x)


def _cf(x):  # cos x cosh x + 1, divided by cosh x
    return math.cos(x) + 1.0 / math.cosh(x)


def _cp(x):  # sin x cosh x - cos x sinh x, divided by cosh x
    return math.sin(x) - math.cos(x) * math.tanh(x)


def beta_l_roots(boundary: str, n: int) -> np.ndarray:
    """First ``n`` elastic roots x_k = beta_k L of a uniform beam's characteristic equation.

    Each root is bracketed in an interval holding exactly one root ([k pi, (k+1) pi] for
    clamped-clamped / free-free, [(k-1) pi, k pi] for clamped-free, [k pi, (k+1/2) pi] for
    clamped-pinned) and solved with Brent's method to machine precision; pinned-pinned is
    x_k = k pi exactly. Equations in :data:`BEAM_BOUNDARIES`.

    Returns:
        (n,) float array, ascending, dimensionless.
    """
    if boundary not in BEAM_BOUNDARIES:
        raise ParameterError("boundary", "one of " + ", ".join(BEAM_BOUNDARIES), boundary)
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ParameterError("n", "a positive integer", n)
    n = int(n)
    pi = math.pi
    kw = {"xtol": 1e-300, "rtol": 4.0 * np.finfo(float).eps, "maxiter": 200}
    if boundary == "pinned-pinned":
        return pi * np.arange(1, n + 1, dtype=float)
    out = np.empty(n)
    for k in range(1, n + 1):
        if boundary in ("clamped-clamped", "free-free"):
            out[k - 1] = brentq(_cc, k * pi, (k + 1) * pi, **kw)
        elif boundary == "clamped-free":
            out[k - 1] = brentq(_cf, (k - 1) * pi, k * pi, **kw)
        else:
            out[k - 1] = brentq(_cp, k * pi, (k + 0.5) * pi, **kw)
    return out


def uniform_beam_frequencies(EI, rhoA, L, boundary: str, n: int) -> np.ndarray:
    """Natural frequencies (Hz) of a uniform beam: f_k = (beta_k L)^2 / (2 pi L^2) sqrt(EI/rhoA).

    Args:
        EI: bending stiffness (N m^2); rhoA: mass per length (kg/m); L: length (m) --
            floats or arrays broadcasting to a batch shape B.
        boundary, n: as :func:`beta_l_roots`.

    Returns:
        B + (n,) Hz.
    """
    EI = np.asarray(as_param("EI", EI, unit="N m^2"))
    rhoA = np.asarray(as_param("rhoA", rhoA, unit="kg/m"))
    L = np.asarray(as_param("L", L, unit="m"))
    x = beta_l_roots(boundary, n)
    c = np.sqrt(EI / rhoA) / L**2 / (2.0 * np.pi)
    return c[..., None] * x**2


def two_dof_frequencies(m1, k_d, M, K) -> np.ndarray:
    """Closed-form frequencies (Hz) of m1 on k_d on a mass M that sits on a spring K.

    det [[K + k_d - w^2 M, -k_d], [-k_d, k_d - w^2 m1]] = 0 gives
    w^2 = (p -/+ sqrt(p^2 - 4 K k_d / (M m1))) / 2, p = (K + k_d)/M + k_d/m1 (the lower root
    in the cancellation-free form 2 q / (p + sqrt(...)), q = K k_d / (M m1)).

    Args:
        m1 (kg), k_d (N/m), M (kg), K (N/m, may be 0): broadcasting arrays, shape B.

    Returns:
        B + (2,) Hz, ascending.
    """
    m1 = np.asarray(as_param("m1", m1, unit="kg"))
    k_d = np.asarray(as_param("k_d", k_d, unit="N/m"))
    M = np.asarray(as_param("M", M, unit="kg"))
    K = np.asarray(as_param("K", K, unit="N/m", allow_zero=True))
    p = (K + k_d) / M + k_d / m1
    q = K * k_d / (M * m1)
    r = np.sqrt(np.maximum(p * p - 4.0 * q, 0.0))
    w2 = np.stack([2.0 * q / (p + r), 0.5 * (p + r)], axis=-1)
    return np.sqrt(w2) / (2.0 * np.pi)


def rigid_beam_frequencies(rig: MdofRig) -> np.ndarray:
    """Exact EI -> inf limit of the continuous model's low natural frequencies (Hz).

    As EI -> inf (rhoA fixed) every bending frequency goes to infinity and the beam moves
    as a rigid body w(y) = u + theta y on its end springs. The remaining modes are those of
    the rigid-body system with DOFs (u, theta, x1):

        M = rhoA L [[1, L/2], [L/2, L^2/3]] + m2 [[1, a2], [a2, a2^2]] + diag(0, I2),
        K = k_t0 e0 e0^T + k_tL eL eL^T + (k_r0 + k_rL) diag(0, 1) + k_d coupling of
            x1 to w(a) = u + theta a,   e0 = (1, 0), eL = (1, L),

    with rigid (inf) springs imposed as constraints. The error of the continuous model
    relative to this limit is O(1/EI). For a = a2 = L/2 with k_t0 = k_tL = K/2 the
    translation is exactly :func:`two_dof_frequencies` (m1, k_d, rhoA L + m2, K).

    Returns:
        B + (n,) Hz ascending, n = 3 minus the number of rigid constraints (rigid-body
        modes of an unsupported beam appear as 0).
    """
    if not isinstance(rig, MdofRig):
        raise ParameterError("rig", "an sim.rigs.MdofRig", type(rig).__name__)
    B = rig.batch_shape

    def f(name):
        return np.broadcast_to(np.asarray(getattr(rig, name), dtype=float), B).ravel()

    L, m1, kd, m2, I2, a, a2 = (f(n) for n in ("L", "m1", "k_d", "m2", "I2", "a", "a2"))
    mb = np.broadcast_to(np.asarray(rig.beam_mass, dtype=float), B).ravel()
    sup = {n: f(n) for n in ("k_t0", "k_r0", "k_tL", "k_rL")}
    rigid = np.column_stack([np.isinf(v) for v in sup.values()])
    keys, inv = np.unique(rigid, axis=0, return_inverse=True)
    inv = np.ravel(inv)
    res = None
    for g, key in enumerate(keys):
        idx = np.nonzero(inv == g)[0]
        G = idx.size
        Lg, ag, a2g, mbg, m2g = L[idx], a[idx], a2[idx], mb[idx], m2[idx]
        Mb = np.zeros((G, 3, 3))
        Mb[:, 0, 0] = mbg + m2g
        Mb[:, 0, 1] = Mb[:, 1, 0] = mbg * Lg / 2 + m2g * a2g
        Mb[:, 1, 1] = mbg * Lg**2 / 3 + m2g * a2g**2 + I2[idx]
        Mb[:, 2, 2] = m1[idx]
        kt0, kr0, ktL, krL = (np.where(np.isinf(v[idx]), 0.0, v[idx]) for v in sup.values())
        Kb = np.zeros((G, 3, 3))
        Kb[:, 0, 0] = kt0 + ktL
        Kb[:, 0, 1] = Kb[:, 1, 0] = ktL * Lg
        Kb[:, 1, 1] = ktL * Lg**2 + kr0 + krL
        e = np.stack([np.ones(G), ag, -np.ones(G)], axis=-1)  # x1 - w(a)
        Kb += kd[idx][:, None, None] * e[:, :, None] * e[:, None, :]
        # rigid supports: constraints G_c (u, theta) = 0 -> null-space basis T
        cons = []
        if key[0]:
            cons.append(np.stack([np.ones(G), np.zeros(G)], -1))
        if key[2]:
            cons.append(np.stack([np.ones(G), Lg], -1))
        if key[1] or key[3]:
            cons.append(np.stack([np.zeros(G), np.ones(G)], -1))
        if cons:
            _, sv, vt = np.linalg.svd(np.stack(cons, axis=1))
            rank = int(np.sum(sv[0] > 1e-12 * sv[0, 0]))
            Tb = np.swapaxes(vt[:, rank:, :], 1, 2)  # (G, 2, 2 - rank)
        else:
            Tb = np.broadcast_to(np.eye(2), (G, 2, 2))
        nb = Tb.shape[2]
        T = np.zeros((G, 3, nb + 1))
        T[:, :2, :nb] = Tb
        T[:, 2, nb] = 1.0
        Tt = np.swapaxes(T, 1, 2)
        Ci = np.linalg.inv(np.linalg.cholesky(Tt @ Mb @ T))
        w2 = np.linalg.eigvalsh(Ci @ (Tt @ Kb @ T) @ np.swapaxes(Ci, 1, 2))
        fr = np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi)
        if res is None:
            res = np.full((L.size, fr.shape[1]), np.nan)
        if fr.shape[1] != res.shape[1]:
            raise ParameterError("k_t0, k_r0, k_tL, k_rL",
                                 "the same rigid (inf) supports in every parameter set")
        res[idx] = fr
    return res.reshape(B + (res.shape[1],))


def eq6_matrix(omega, *, EI, rhoA, L, a, m1, k_d, m2=0.0, I2=0.0) -> np.ndarray:
    """Paper Eq. (2), (5a-d), (6a-e) as a 9 x 9 linear system M(omega) c = 0 (clamped ends).

    Unknowns c = (A1..A4, B1..B4, Phi): phi1(y) = A1 cos ky + A2 sin ky + A3 cosh ky +
    A4 sinh ky on [0, a]; phi2 = the same in xi = L - y on [a, L] (B1..B4); Phi the
    amplitude of m1; k^4 = omega^2 rhoA / EI. Rows: Eq. 5a-d (clamped at y = 0 and L),
    6a-b (continuity of displacement and slope), 6c (shear jump: isolator and m2), 6d
    (moment jump: I2), 6e (m1), each scaled by powers of k (and EI) to be dimensionless.
    The isolator and m2 are both at y = a (the paper's a = a2 = L/2 generalised to any a).

    Args:
        omega: rad/s, scalar or array shape W (> 0).
        EI, rhoA, L, a, m1, k_d, m2, I2: scalars (SI units).

    Returns:
        (..., 9, 9) real array; its determinant changes sign at each simple natural
        frequency (no poles, entire in k).
    """
    w = np.asarray(omega, dtype=float)
    k = np.sqrt(np.sqrt(w * w * rhoA / EI))
    b = L - a
    z = np.zeros_like(k)
    o = np.ones_like(k)
    c1, s1, C1, S1 = np.cos(k * a), np.sin(k * a), np.cosh(k * a), np.sinh(k * a)
    c2, s2, C2, S2 = np.cos(k * b), np.sin(k * b), np.cosh(k * b), np.sinh(k * b)
    ek3 = EI * k**3
    rows = [
        [o, z, o, z, z, z, z, z, z],  # 5a phi1(0) = 0
        [z, o, z, o, z, z, z, z, z],  # 5c phi1'(0) = 0 (/k)
        [z, z, z, z, o, z, o, z, z],  # 5b phi2(L) = 0
        [z, z, z, z, z, o, z, o, z],  # 5d phi2'(L) = 0 (/k)
        [c1, s1, C1, S1, -c2, -s2, -C2, -S2, z],  # 6a
        [-s1, c1, S1, C1, -s2, c2, S2, C2, z],  # 6b  phi1' + dphi2/dxi = 0 (/k)
    ]
    g = (w * w * m2 - k_d) / ek3
    rows.append([s1 + g * c1, -c1 + g * s1, S1 + g * C1, C1 + g * S1,  # 6c (/EI k^3)
                 s2, -c2, S2, C2, k_d / ek3])
    h = w * w * I2 / (EI * k)
    rows.append([-c1 + h * s1, -s1 - h * c1, C1 - h * S1, S1 - h * C1,  # 6d (/EI k^2)
                 c2, s2, -C2, -S2, z])
    rows.append([-c1, -s1, -C1, -S1, z, z, z, z, o - w * w * m1 / k_d])  # 6e (/k_d)
    return np.moveaxis(np.array([np.broadcast_arrays(*r) for r in rows], dtype=float),
                       (0, 1), (-2, -1))
