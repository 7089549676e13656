"""Nodal layout and assembly of the exact dynamic stiffness matrix of the m.d.o.f. rig.

Private helpers of :mod:`sim.beam.continuous`. The beam is cut at the nodes
{0, a, a2, L, extra points}; every uniform segment contributes its exact 4x4 matrix
(:mod:`sim.beam._dynstiff`), supports are nodal springs (``inf`` removes the DOF), m2 and
I2 are -omega^2 m2, -omega^2 I2 on the displacement / slope of the node at a2, and m1 is one
extra DOF joined to the beam node at a by the isolator (paper Eq. 2b, 6c-e).

Parameter sets whose nodes coincide differently (e.g. a == a2 in one set, a != a2 in
another) or whose supports are rigid in one and elastic in another need different matrix
layouts: the flat batch is split into *groups* of identical layout, each assembled as one
stack of small dense matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..jit import cached_njit
from ..rigs import MdofRig
from ._dynstiff import segment_j0, segment_terms

__all__ = ["FIELDS", "Layout", "flat_params", "layouts", "assemble", "ldl_inertia",
           "subset", "n_rigid_modes", "MERGE_TOL"]

FIELDS = ("L", "width", "thickness", "E", "rho", "m1", "k_d", "m2", "I2", "a", "a2", "c",
          "eta", "zeta_beam", "k_t0", "k_r0", "k_tL", "k_rL")
_SUPPORTS = ("k_t0", "k_r0", "k_tL", "k_rL")
#: nodes closer than MERGE_TOL * L are one node (the segment between them is rigid)
MERGE_TOL = 1e-9


def flat_params(rig) -> tuple[tuple[int, ...], dict[str, np.ndarray]]:
    """Batch shape B and every parameter broadcast to B and flattened, shape (N,)."""
    if not isinstance(rig, MdofRig):
        raise ParameterError("rig", "an sim.rigs.MdofRig", type(rig).__name__)
    B = rig.batch_shape
    P = {n: np.broadcast_to(np.asarray(getattr(rig, n), dtype=float), B).ravel()
         for n in FIELDS}
    P["EI"] = P["E"] * P["width"] * P["thickness"] ** 3 / 12.0
    P["rhoA"] = P["rho"] * P["width"] * P["thickness"]
    return B, P


def subset(P: dict[str, np.ndarray], idx) -> dict[str, np.ndarray]:
    return {k: v[idx] for k, v in P.items()}


@dataclass(frozen=True)
class Layout:
    """One matrix layout shared by the parameter sets ``idx`` (indices into the flat batch).

    Attributes:
        idx: (G,) flat batch indices.
        seg_len: (G, n_nodes - 1) segment lengths (m), all > MERGE_TOL * L.
        n_nodes: beam nodes; node j has full DOFs 2j (w) and 2j+1 (theta = dw/dy).
        node_a, node_a2: node of the isolator and of m2.
        node_extra: node of each extra point, tuple of length m.
        kmap: full DOF index -> kept DOF index (-1: removed by a rigid support);
            the m1 DOF is the last full DOF 2 n_nodes.
        rigid: (k_t0, k_r0, k_tL, k_rL) is inf, for the whole group.
    """

    idx: np.ndarray
    seg_len: np.ndarray
    n_nodes: int
    node_a: int
    node_a2: int
    node_extra: tuple[int, ...]
    kmap: np.ndarray
    rigid: tuple[bool, bool, bool, bool]

    @property
    def n_kept(self) -> int:
        return int(np.sum(self.kmap >= 0))

    @property
    def m1_dof(self) -> int:
        return int(self.kmap[2 * self.n_nodes])

    def w_dof(self, node: int) -> int:
        return int(self.kmap[2 * node])

    def theta_dof(self, node: int) -> int:
        return int(self.kmap[2 * node + 1])

    def take(self, sel) -> Layout:
        """The same layout restricted to rows ``sel`` of this group."""
        return Layout(self.idx[sel], self.seg_len[sel], self.n_nodes, self.node_a,
                      self.node_a2, self.node_extra, self.kmap, self.rigid)


def layouts(P: dict[str, np.ndarray], extra: np.ndarray | None = None) -> list[Layout]:
    """Split the flat batch into groups of identical layout.

    Args:
        P: flat parameters (``flat_params``).
        extra: (N, m) absolute positions (m) of additional nodes (response points), or None.
    """
    N = P["L"].shape[0]
    L = P["L"]
    cols = [np.zeros(N), L, P["a"], P["a2"]]
    if extra is not None:
        cols += list(np.asarray(extra, dtype=float).T)
    pos = np.column_stack(cols)
    if np.all(pos == pos[:1] * (L / L[0])[:, None]):  # same relative layout in every set
        order = np.broadcast_to(np.argsort(pos[0], kind="stable"), pos.shape)
    else:
        order = np.argsort(pos, axis=1, kind="stable")
    sp = np.take_along_axis(pos, order, axis=1)
    new = np.diff(sp, axis=1) > MERGE_TOL * L[:, None]
    rk_sorted = np.concatenate([np.zeros((N, 1), dtype=np.int64),
                                np.cumsum(new, axis=1)], axis=1)
    rank = np.empty_like(rk_sorted)
    np.put_along_axis(rank, order, rk_sorted, axis=1)
    rig = np.column_stack([np.isinf(P[k]) for k in _SUPPORTS]).astype(np.int64)
    key = np.column_stack([rank, rig])
    if np.all(key == key[:1]):  # one layout (the usual case): skip the row sort
        uniq, inv = key[:1], np.zeros(N, dtype=np.int64)
    else:
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        inv = np.ravel(inv)
    out = []
    for g, row in enumerate(uniq):
        idx = np.nonzero(inv == g)[0]
        rk = row[: pos.shape[1]]
        n_nodes = int(rk.max()) + 1
        npos = np.zeros((idx.size, n_nodes))
        for s in range(pos.shape[1] - 1, -1, -1):  # slots 0 (y=0), 1 (y=L) written last
            npos[:, rk[s]] = pos[idx, s]
        seg = np.diff(npos, axis=1)
        rflags = tuple(bool(v) for v in row[pos.shape[1]:])
        full = 2 * n_nodes + 1
        removed = set()
        for flag, dof in zip(rflags, (0, 1, 2 * (n_nodes - 1), 2 * (n_nodes - 1) + 1),
                             strict=True):
            if flag:
                removed.add(dof)
        kmap = -np.ones(full, dtype=np.int64)
        kept = [d for d in range(full) if d not in removed]
        kmap[kept] = np.arange(len(kept))
        out.append(Layout(idx, seg, n_nodes, int(rk[2]), int(rk[3]),
                          tuple(int(v) for v in rk[4:]), kmap, rflags))
    return out


def n_rigid_modes(P: dict[str, np.ndarray]) -> np.ndarray:
    """Zero-frequency (rigid-body) modes of the beam: 2 - rank of its support constraints.

    The rigid motion w = u + theta y is restrained by k_t0 (u), k_tL (u + theta L), k_r0
    and k_rL (theta); the isolator (k_d > 0) adds no rigid mode.
    """
    t0, tL = P["k_t0"] > 0, P["k_tL"] > 0
    r = (P["k_r0"] > 0) | (P["k_rL"] > 0)
    rank = np.where((t0 & tL) | ((t0 | tL) & r), 2, np.where(t0 | tL | r, 1, 0))
    return 2 - rank


def assemble(lay: Layout, P: dict[str, np.ndarray], w2, *, omega=None, damped=False,
             with_j0=True):
    """Dynamic stiffness D at omega^2 = ``w2``.

    Args:
        lay: the layout; ``P`` the flat parameters *of this group* (each shape (G,)).
        w2: (G, K) omega^2 (rad^2/s^2); may be negative (used for derivatives).
        omega: (G, K) omega (rad/s), needed only with ``damped`` (viscous c term).
        damped: complex stiffnesses: EI (1 + 2 i zeta_beam), k_d (1 + i eta) + i omega c.
        with_j0: compute the member count j0 (undamped only).

    Returns:
        D: (G, K, n, n) real or complex symmetric (n = kept DOFs);
        j0: (G, K) Wittrick-Williams member count (undamped only, else zeros);
        dhat: (G, K) product of the segments' pole-free delta factors.
    """
    w2 = np.asarray(w2, dtype=float)
    G, K = w2.shape
    EI = P["EI"][:, None]
    if damped:
        EI = EI * (1.0 + 2j * P["zeta_beam"][:, None])
    rhoA = P["rhoA"][:, None]
    n = lay.n_kept
    D = np.zeros((G, K, n, n), dtype=complex if damped else float)
    j0 = np.zeros((G, K), dtype=np.int64)
    dhat = np.ones((G, K), dtype=D.dtype)
    km = lay.kmap
    for s in range(lay.n_nodes - 1):
        ls = lay.seg_len[:, s][:, None]
        x = w2 * (rhoA * ls**4) / EI
        f, dh = segment_terms(x)
        dhat = dhat * dh
        if with_j0 and not damped:
            j0 += segment_j0(x)
        k3, k2, k1 = EI / ls**3, EI / ls**2, EI / ls
        ent = ((0, 0, k3 * f["f11"]), (0, 1, k2 * f["f12"]), (0, 2, k3 * f["f13"]),
               (0, 3, k2 * f["f14"]), (1, 1, k1 * f["f22"]), (1, 2, -k2 * f["f14"]),
               (1, 3, k1 * f["f24"]), (2, 2, k3 * f["f11"]), (2, 3, -k2 * f["f12"]),
               (3, 3, k1 * f["f22"]))
        for i, j, v in ent:
            ki, kj = km[2 * s + i], km[2 * s + j]
            if ki < 0 or kj < 0:
                continue
            D[:, :, ki, kj] += v
            if ki != kj:
                D[:, :, kj, ki] += v
    last = lay.n_nodes - 1
    for name, dof, flag in zip(_SUPPORTS, (0, 1, 2 * last, 2 * last + 1), lay.rigid,
                               strict=True):
        if not flag and km[dof] >= 0:
            D[:, :, km[dof], km[dof]] += P[name][:, None]
    iw, it = km[2 * lay.node_a2], km[2 * lay.node_a2 + 1]
    if iw >= 0:
        D[:, :, iw, iw] -= w2 * P["m2"][:, None]
    if it >= 0:
        D[:, :, it, it] -= w2 * P["I2"][:, None]
    kstar = np.broadcast_to(P["k_d"][:, None], (G, K)).astype(D.dtype)
    if damped:
        kstar = kstar * (1.0 + 1j * P["eta"][:, None]) + 1j * omega * P["c"][:, None]
    im1, ia = km[2 * lay.n_nodes], km[2 * lay.node_a]
    D[:, :, im1, im1] += kstar - w2 * P["m1"][:, None]
    if ia >= 0:
        D[:, :, ia, ia] += kstar
        D[:, :, ia, im1] -= kstar
        D[:, :, im1, ia] -= kstar
    return D, j0, dhat


def ldl_inertia(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Negative-eigenvalue count and determinant of real symmetric matrices (Sylvester).

    Gaussian elimination with symmetric diagonal pivoting (largest |diagonal| first, a
    congruence, so the inertia is exact in exact arithmetic); compiled with numba.
    Args: A (..., n, n) real symmetric. Returns (neg, det), each of shape A.shape[:-2].
    """
    shp = A.shape[:-2]
    n = A.shape[-1]
    A = np.ascontiguousarray(A, dtype=float).reshape(-1, n, n)
    neg, det = _ldl_kernel(A)
    return neg.reshape(shp), det.reshape(shp)


@cached_njit(nogil=True)
def _ldl_kernel(A):  # pragma: no cover - compiled
    M, n, _ = A.shape
    neg = np.zeros(M, dtype=np.int64)
    det = np.ones(M)
    W = np.empty((n, n))
    tiny = 2.2250738585072014e-308
    for m in range(M):
        for i in range(n):
            for j in range(n):
                W[i, j] = A[m, i, j]
        cnt = 0
        d = 1.0
        for k in range(n):
            p = k
            best = abs(W[k, k])
            for i in range(k + 1, n):
                if abs(W[i, i]) > best:
                    best = abs(W[i, i])
                    p = i
            if p != k:
                for j in range(n):
                    t = W[k, j]
                    W[k, j] = W[p, j]
                    W[p, j] = t
                for i in range(n):
                    t = W[i, k]
                    W[i, k] = W[i, p]
                    W[i, p] = t
            piv = W[k, k]
            if piv == 0.0:
                piv = tiny
            if piv < 0.0:
                cnt += 1
            d *= piv
            for i in range(k + 1, n):
                r = W[i, k] / piv
                if r != 0.0:
                    for j in range(k + 1, n):
                        W[i, j] -= r * W[k, j]
        neg[m] = cnt
        det[m] = d
    return neg, det


def _blocks(EI, rhoA, l, w2):
    """2x2 blocks (A, B, C) of a segment matrix [[A, B], [B^T, C]] (arrays (..., 2, 2))."""
    f, _ = segment_terms(w2 * rhoA * l**4 / EI)
    k3, k2, k1 = EI / l**3, EI / l**2, EI / l
    A = np.stack([np.stack([k3 * f["f11"], k2 * f["f12"]], -1),
                  np.stack([k2 * f["f12"], k1 * f["f22"]], -1)], -2)
    Bm = np.stack([np.stack([k3 * f["f13"], k2 * f["f14"]], -1),
                   np.stack([-k2 * f["f14"], k1 * f["f24"]], -1)], -2)
    C = np.stack([np.stack([k3 * f["f11"], -k2 * f["f12"]], -1),
                  np.stack([-k2 * f["f12"], k1 * f["f22"]], -1)], -2)
    return A, Bm, C


def interior_field(EI, rhoA, w2, l1, l2, q_left, q_right):
    """Exact (w, dw/dy) inside a segment from its end values, by condensing an inner node.

    The segment [y_s, y_s + l1 + l2] is cut at y = y_s + l1 into two exact sub-segments;
    the inner node carries no load, so (C_1 + A_2) u = -(B_1^T q_left + B_2 q_right).

    Args:
        EI, rhoA, w2, l1, l2: broadcasting arrays (N m^2, kg/m, rad^2/s^2, m, m), l1, l2 > 0.
        q_left, q_right: (..., 2) end values (w, theta).

    Returns:
        (..., 2) values (w, theta) at the inner point.
    """
    _, B1, C1 = _blocks(EI, rhoA, l1, w2)
    A2, B2, _ = _blocks(EI, rhoA, l2, w2)
    rhs = -(np.einsum("...ji,...j->...i", B1, q_left) + np.einsum("...ij,...j->...i", B2,
                                                                    q_right))
    return np.linalg.solve(C1 + A2, rhs[..., None])[..., 0]
