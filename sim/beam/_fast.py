"""Compiled (numba) undamped evaluation of the Wittrick-Williams count and det function.

The root finder of :mod:`sim.beam.continuous` calls, for M (parameter set, frequency)
pairs at a time, J(omega) = J0 + s{D(omega)} and g(omega) = det D(omega) * prod delta_s.
This kernel fuses the segment terms (:mod:`sim.beam._dynstiff`, same formulas and series),
the assembly (:mod:`sim.beam._assembly`) and the diagonal-pivoted LDL^T per pair, so no
(M, n, n) temporaries are built. The numpy path stays the reference (tests compare both).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import cached_njit
from ._dynstiff import _COEF, SERIES_X

__all__ = ["count_and_det"]

_C = np.stack([_COEF[k] for k in ("delta", "f11", "f12", "f13", "f14", "f22", "f24")])


@cached_njit(nogil=True)
def _horner(c, x):  # pragma: no cover - compiled
    r = c[c.size - 1]
    for k in range(c.size - 2, -1, -1):
        r = r * x + c[k]
    return r


@cached_njit(nogil=True)
def _kernel(w, seg, EI, rhoA, m1, kd, m2, I2, kt0, kr0, ktL, krL, kmap, n_nodes, node_a,
            node_a2, rigid, coef, series_x, want_count):  # pragma: no cover - compiled
    M = w.size
    nf = 2 * n_nodes + 1
    n = 0
    for d in range(nf):
        if kmap[d] >= 0:
            n += 1
    cnt = np.zeros(M, dtype=np.int64)
    gval = np.zeros(M)
    D = np.empty((n, n))
    f = np.empty(6)
    pi = math.pi
    tiny = 2.2250738585072014e-308
    for m in range(M):
        for i in range(n):
            for j in range(n):
                D[i, j] = 0.0
        w2 = w[m] * w[m]
        j0 = 0
        dh = 1.0
        for s in range(n_nodes - 1):
            ls = seg[m, s]
            x = w2 * rhoA[m] * ls**4 / EI[m]
            lam = math.sqrt(math.sqrt(x))
            e = math.exp(-lam)
            hh = 2.0 * e / (1.0 + e * e)
            if x < series_x:
                den = _horner(coef[0], x)
                for k in range(6):
                    f[k] = _horner(coef[k + 1], x) / den
                dh *= den * hh
            else:
                t = (1.0 - e * e) / (1.0 + e * e)
                sn, cs = math.sin(lam), math.cos(lam)
                den = hh - cs
                l2 = lam * lam
                l3 = l2 * lam
                f[0] = l3 * (sn + cs * t) / den
                f[1] = l2 * sn * t / den
                f[2] = -l3 * (sn * hh + t) / den
                f[3] = l2 * (1.0 - cs * hh) / den
                f[4] = lam * (sn - cs * t) / den
                f[5] = lam * (t - sn * hh) / den
                dh *= den / x
            if want_count:
                i = math.floor(lam / pi)
                sg = 1.0
                if x >= series_x and hh - math.cos(lam) < 0.0:
                    sg = -1.0
                par = 1.0 if i % 2 == 0 else -1.0
                j0 += int(i - 0.5 * (1.0 - par * sg))
            k3 = EI[m] / ls**3
            k2 = EI[m] / ls**2
            k1 = EI[m] / ls
            v = (k3 * f[0], k2 * f[1], k3 * f[2], k2 * f[3], k1 * f[4], -k2 * f[3],
                 k1 * f[5], k3 * f[0], -k2 * f[1], k1 * f[4])
            ii = (0, 0, 0, 0, 1, 1, 1, 2, 2, 3)
            jj = (0, 1, 2, 3, 1, 2, 3, 2, 3, 3)
            for q in range(10):
                a = kmap[2 * s + ii[q]]
                b = kmap[2 * s + jj[q]]
                if a >= 0 and b >= 0:
                    D[a, b] += v[q]
                    if a != b:
                        D[b, a] += v[q]
        last = n_nodes - 1
        sup = (kt0[m], kr0[m], ktL[m], krL[m])
        sdof = (0, 1, 2 * last, 2 * last + 1)
        for q in range(4):
            if not rigid[q] and kmap[sdof[q]] >= 0:
                D[kmap[sdof[q]], kmap[sdof[q]]] += sup[q]
        a = kmap[2 * node_a2]
        if a >= 0:
            D[a, a] -= w2 * m2[m]
        a = kmap[2 * node_a2 + 1]
        if a >= 0:
            D[a, a] -= w2 * I2[m]
        i1 = kmap[2 * n_nodes]
        D[i1, i1] += kd[m] - w2 * m1[m]
        ia = kmap[2 * node_a]
        if ia >= 0:
            D[ia, ia] += kd[m]
            D[ia, i1] -= kd[m]
            D[i1, ia] -= kd[m]
        # LDL^T with symmetric diagonal pivoting
        neg = 0
        det = 1.0
        for k in range(n):
            p = k
            best = abs(D[k, k])
            for i in range(k + 1, n):
                if abs(D[i, i]) > best:
                    best = abs(D[i, i])
                    p = i
            if p != k:
                for j in range(n):
                    tmp = D[k, j]
                    D[k, j] = D[p, j]
                    D[p, j] = tmp
                for i in range(n):
                    tmp = D[i, k]
                    D[i, k] = D[i, p]
                    D[i, p] = tmp
            piv = D[k, k]
            if piv == 0.0:
                piv = tiny
            if piv < 0.0:
                neg += 1
            det *= piv
            for i in range(k + 1, n):
                r = D[i, k] / piv
                if r != 0.0:
                    for j in range(k + 1, n):
                        D[i, j] -= r * D[k, j]
        cnt[m] = j0 + neg
        gval[m] = det * dh
    return cnt, gval


def count_and_det(lay, P, sel, w, *, want_count=True):
    """(J(omega), g(omega)) for group rows ``sel`` at omega ``w`` (rad/s), each (M,).

    ``P`` holds the group's flat parameters (:func:`sim.beam._assembly.subset`).
    """
    sel = np.asarray(sel)
    w = np.ascontiguousarray(w, dtype=float)
    g = {k: np.ascontiguousarray(P[k][sel]) for k in ("EI", "rhoA", "m1", "k_d", "m2", "I2",
                                                       "k_t0", "k_r0", "k_tL", "k_rL")}
    seg = np.ascontiguousarray(lay.seg_len[sel])
    return _kernel(w, seg, g["EI"], g["rhoA"], g["m1"], g["k_d"], g["m2"], g["I2"],
                   g["k_t0"], g["k_r0"], g["k_tL"], g["k_rL"], np.ascontiguousarray(lay.kmap),
                   lay.n_nodes, lay.node_a, lay.node_a2,
                   np.array(lay.rigid, dtype=np.bool_), _C, SERIES_X, want_count)
