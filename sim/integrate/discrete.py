"""Exact discretisation of the linear part of Eq. 7 over one step (first-order-hold input).

The rig's linear structure (M, C, K of :class:`sim.structure.LinearStructure`) plus the
isolator's *linear* elements (LinearSpring k_d, ViscousDamper c, placed along the isolator
vector a with dx = a . x) form the state-space system, s = [x, v] of size 2n,

    s' = A s + B u(t),   A = [[0, I], [-M^-1 K', -M^-1 C']],
    K' = K + k_lin a a^T,  C' = C + c_lin a a^T,
    B = [[0, 0], [M^-1 e_drive, -M^-1 a]],   u = [f1(t), r(t)],

where r = G - k_lin dx - c_lin dv is the isolator's non-linear remainder (the summation of
Eq. 7). Over one step of length h with each input a polynomial u(t_k + s h) = u0 + u1 s +
u2 s^2 (0 <= s <= 1),

    s_{k+1} = Phi s_k + Gamma0 u0 + Gamma1 u1 + Gamma2 u2,
    Gamma_p = int_0^h exp(A (h - tau)) B (tau / h)^p d tau,

all obtained at once from ``scipy.linalg.expm`` of the augmented matrix
[[A h, B h, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]] (blocks of Phi, Gamma0,
Gamma1, Gamma2/2), computed in the balanced co-ordinates (x, h v). The external force
is piecewise linear (u2 = 0): exact. The remainder is interpolated by the quadratic
through r_{k-1}, r_k, r_{k+1} (exponential Adams-Moulton 3) or the line through r_k,
r_{k+1} (exponential trapezoid); see :mod:`sim.integrate.compiled`.

``order=4`` adds one more block, [[A h, B h, 0, 0, 0], [0, 0, I, 0, 0], [0, 0, 0, I, 0],
[0, 0, 0, 0, I], [0, 0, 0, 0, 0]] (blocks Phi, Gamma0, Gamma1, Gamma2/2, Gamma3/6): cubic
inputs u0 + u1 s + u2 s^2 + u3 s^3 are integrated exactly. The force gets Gamma0..Gamma3
in this monomial basis (``g_f0 .. g_f3``; the compiled core forms the cubic's coefficients
per step); the remainder the exponential Adams-Moulton 4 weights (``g4_rn .. g4_rpp``) of
the cubic through r_{k-2}, r_{k-1}, r_k, r_{k+1} (nodes s = -2, -1, 0, 1). For order 2 / 3
the matrices come from the 3-block exponential exactly as before (bit-identical);
``g_f2 .. g_f5, g4_*`` are then zeros. ``force_degree=5`` (order 4) extends the chain to 6
blocks for Gamma4 = 24 E_4, Gamma5 = 120 E_5 (``g_f4, g_f5``: a quintic force).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["Discretisation", "discretise", "AM4_CUBIC"]


@dataclass(frozen=True)
class Discretisation:
    """Step matrices of one parameter set (shapes for n DOFs; S = 2 n).

    Attributes:
        Phi: (S, S) state transition exp(A h).
        g_f0, g_f1: (S,) response to the force's value / increment over the step.
        g_rn, g_rc, g_rp: (S,) response to r_{k+1}, r_k, r_{k-1} (quadratic rule).
        g_rn1, g_rc1: (S,) response to r_{k+1}, r_k (linear rule, first step).
        g_f2 .. g_f5: (S,) response to the force's s^2 .. s^5 coefficients (order 4; g_f4,
            g_f5 only with ``force_degree=5``; else 0).
        g4_rn, g4_rc, g4_rp, g4_rpp: (S,) response to r_{k+1}, r_k, r_{k-1}, r_{k-2}
            (exponential AM4 rule, order 4; else 0).
        Ds: (n, S) accelerations per unit state: a = Ds s + b_f f + b_r r.
        gs: (S,) linear isolator force per unit state: G = gs . s + r.
        b_f, b_r: (n,).
        h: step (s).

    With linear internal states (``lin_states``) S = 2 n + n_zl: s = [x, v, z_lin].
    """

    Phi: np.ndarray
    g_f0: np.ndarray
    g_f1: np.ndarray
    g_rn: np.ndarray
    g_rc: np.ndarray
    g_rp: np.ndarray
    g_rn1: np.ndarray
    g_rc1: np.ndarray
    g_f2: np.ndarray
    g_f3: np.ndarray
    g_f4: np.ndarray
    g_f5: np.ndarray
    g4_rn: np.ndarray
    g4_rc: np.ndarray
    g4_rp: np.ndarray
    g4_rpp: np.ndarray
    Ds: np.ndarray
    gs: np.ndarray
    b_f: np.ndarray
    b_r: np.ndarray
    h: float


#: monomial coefficients (rows: 1, s, s^2, s^3) of the cubic through r at s = -2, -1, 0, 1
#: per node value (columns r_{k-2}, r_{k-1}, r_k, r_{k+1}): the AM4 interpolant
AM4_CUBIC = np.linalg.inv(np.vander(np.array([-2.0, -1.0, 0.0, 1.0]), 4, increasing=True))


def discretise(M, C, K, a_vec, drive: int, k_lin: float, c_lin: float, h: float,
               lin_states=None, order: int = 3, force_degree: int = 3):
    """Build the :class:`Discretisation` of one unbatched structure.

    Args:
        M, C, K: (n, n) structure matrices (kg, N s/m, N/m), without the isolator.
        a_vec: (n,) isolator vector (dx = a . x).
        drive: DOF index of the external force.
        k_lin: isolator linear stiffness moved into the exact part (N/m).
        c_lin: isolator linear viscous damping moved into the exact part (N s/m).
        h: step (s).
        lin_states: None, or the linear internal states of the isolator's linear
            elements with memory (Maxwell, Prony, fractional Kelvin-Voigt), moved into
            the exact part: (g_z (n_zl,), A_x (n_zl,), A_v (n_zl,), A_z (n_zl, n_zl)) with
            G_lin += g_z . z, z' = A_x dx + A_v dv + A_z z (their dx, dv terms belong in
            k_lin, c_lin).
        order: 4 adds the cubic-input matrices (module doc); 2 or 3: as before.
        force_degree: with order 4, 5 adds Gamma4, Gamma5 (a quintic force input).
    """
    M = np.asarray(M, float)
    n = M.shape[0]
    a = np.asarray(a_vec, float)
    Kt = np.asarray(K, float) + k_lin * np.outer(a, a)
    Ct = np.asarray(C, float) + c_lin * np.outer(a, a)
    Minv = np.linalg.inv(M)
    Minv = 0.5 * (Minv + Minv.T)
    if lin_states is None:
        gz = Ax = Av = np.zeros(0)
        Az = np.zeros((0, 0))
    else:
        gz, Ax, Av, Az = (np.asarray(v, float) for v in lin_states)
    nzl = gz.size
    S = 2 * n + nzl
    A = np.zeros((S, S))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = -Minv @ Kt
    A[n:2 * n, n:2 * n] = -Minv @ Ct
    if nzl:
        A[n:2 * n, 2 * n:] = -np.outer(Minv @ a, gz)
        A[2 * n:, :n] = np.outer(Ax, a)
        A[2 * n:, n:2 * n] = np.outer(Av, a)
        A[2 * n:, 2 * n:] = Az
    e = np.zeros(n)
    e[drive] = 1.0
    b_f = Minv @ e
    b_r = -Minv @ a
    B = np.zeros((S, 2))
    B[n:2 * n, 0] = b_f
    B[n:2 * n, 1] = b_r
    gs = np.concatenate([k_lin * a, c_lin * a, gz])
    m = 2
    # balanced form: with v~ = h v the blocks of A h are O(1) (I, -M^-1 K' h^2, -M^-1 C' h)
    # instead of spanning h ... (w h)^2 / h, so expm needs few squarings and stays accurate
    D = np.concatenate([np.ones(n), np.full(n, h), np.ones(nzl)])
    # input blocks: Gamma0 .. Gamma_{nb-1}
    nb = (6 if force_degree == 5 else 4) if order == 4 else 3
    Z = np.zeros((S + nb * m, S + nb * m))
    Z[:S, :S] = (D[:, None] * A / D[None, :]) * h
    Z[:S, S:S + m] = D[:, None] * B * h
    for j in range(nb - 1):
        Z[S + j * m:S + (j + 1) * m, S + (j + 1) * m:S + (j + 2) * m] = np.eye(m)
    E = scipy.linalg.expm(Z)
    Phi = E[:S, :S] * D[None, :] / D[:, None]
    G0 = E[:S, S:S + m] / D[:, None]
    G1 = E[:S, S + m:S + 2 * m] / D[:, None]
    G2 = 2.0 * E[:S, S + 2 * m:S + 3 * m] / D[:, None]
    # remainder r(s) = r_k + s (r_{k+1} - r_{k-1})/2 + s^2 (r_{k+1} - 2 r_k + r_{k-1})/2
    r0, r1, r2 = G0[:, 1], G1[:, 1], G2[:, 1]
    c = np.ascontiguousarray
    zero = np.zeros(S)
    if nb >= 4:
        G3 = 6.0 * E[:S, S + 3 * m:S + 4 * m] / D[:, None]
        Gr = np.stack([r0, r1, r2, G3[:, 1]], axis=1) @ AM4_CUBIC  # (S, 4): r_{k-2}..r_{k+1}
        ext = dict(g_f2=c(G2[:, 0]), g_f3=c(G3[:, 0]), g4_rn=c(Gr[:, 3]), g4_rc=c(Gr[:, 2]),
                   g4_rp=c(Gr[:, 1]), g4_rpp=c(Gr[:, 0]), g_f4=zero, g_f5=zero)
        if nb == 6:
            ext["g_f4"] = c(24.0 * E[:S, S + 4 * m] / D)
            ext["g_f5"] = c(120.0 * E[:S, S + 5 * m] / D)
    else:
        ext = dict(g_f2=zero, g_f3=zero, g4_rn=zero, g4_rc=zero, g4_rp=zero, g4_rpp=zero,
                   g_f4=zero, g_f5=zero)
    return Discretisation(
        Phi=c(Phi), g_f0=c(G0[:, 0]), g_f1=c(G1[:, 0]),
        g_rn=c(0.5 * (r1 + r2)), g_rc=c(r0 - r2), g_rp=c(0.5 * (r2 - r1)),
        g_rn1=c(r1), g_rc1=c(r0 - r1), **ext,
        Ds=c(A[n:2 * n, :]), gs=c(gs), b_f=c(b_f), b_r=c(b_r), h=float(h),
    )
