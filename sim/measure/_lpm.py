"""The local polynomial method (LPM) on DFT bins and the sub-band floors of
:mod:`sim.measure.noise_estimate` (split from it for size).

Pintelon, Schoukens, Vandersteen, Barbe, MSSP 24 (2010) 573-595: around every bin the
output is fitted by G U + T with G, T local polynomials; the residual variance estimates
the noise (+ stochastic non-linear distortion), leakage included in T. The chi-square
dof of a mean over bins is exact for white noise (overlapping windows share bins).
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from ..errors import ParameterError

__all__ = ["lpm", "MIN_BINS"]

#: fewest DFT bins per sub-band (fewer sub-bands when a region is short)
MIN_BINS = 48


def lpm(U, Y=None, *, order: int = 2, half_width: int = 4):
    """Local polynomial method over DFT bins: per-bin residual variance and FRF.

    Around every bin k the window k-n..k+n (n = half_width) is fitted by
    Y_{k+r} = G(r) U_{k+r} + T(r) with G, T polynomials of degree ``order`` in r
    (Pintelon et al. 2010). Without Y, U itself is fitted by T alone (an output-only
    spectrum: leakage and smooth signal removed, the noise left).

    Args:
        U: DFT values (K,) complex (the input, or the only channel).
        Y: DFT values (K,) of the output, or None.

    Returns:
        (centres (M,) int bin indices into U, v (M,) residual variance: an unbiased
        estimate of E|V_k|^2, G (M,) complex FRF at the centre (None without Y),
        q = complex degrees of freedom per window).
    """
    return _lpm(U, Y, order, half_width)[:4]


def _lpm(U, Y, order, half_width):
    if int(order) != order or order < 0:
        raise ParameterError("order", "an integer >= 0 (LPM polynomial degree)", order)
    if int(half_width) != half_width or half_width < 1:
        raise ParameterError("half_width", "an integer >= 1 (LPM window half width, bins)",
                             half_width)
    order, half_width = int(order), int(half_width)
    U = np.asarray(U, dtype=complex)
    if Y is not None and not np.any(U):
        raise ParameterError("U", "a regressor that is not identically zero", "all zero")
    W = 2 * half_width + 1
    if U.size < W:
        raise ParameterError("U", f"at least {W} DFT bins for the LPM window", U.size)
    r = np.arange(-half_width, half_width + 1) / max(half_width, 1)
    P = r[:, None] ** np.arange(order + 1)
    if Y is None:
        target = sliding_window_view(U, W)
        A = np.broadcast_to(P.astype(complex), (target.shape[0],) + P.shape)
    else:
        target = sliding_window_view(np.asarray(Y, dtype=complex), W)
        Uw = sliding_window_view(U, W)
        A = np.concatenate([Uw[:, :, None] * P, np.broadcast_to(P, Uw.shape + P.shape[1:])],
                           axis=2)
    p = A.shape[2]
    q = W - p
    if q < 1:
        raise ParameterError("half_width", f"a window 2 n + 1 > {p} parameters", half_width)
    Q, R = np.linalg.qr(A)
    c = np.einsum("mwp,mw->mp", Q.conj(), target)
    res = target - np.einsum("mwp,mp->mw", Q, c)
    v = np.sum(np.abs(res) ** 2, axis=1) / q
    centres = np.arange(target.shape[0]) + half_width
    G = None
    if Y is not None:
        theta = np.linalg.solve(R, c[..., None])[..., 0]
        G = theta[:, 0]
    return centres, v, G, q, _dof_function(Q, q)


def _dof_function(Q, q, chunk=4096):
    """nu(i0, i1): chi-square dof of mean(v[i0:i1]) for white noise (independent DFT
    bins): the sum is V^H A V with A = sum of the windows' residual projectors / q, so
    nu = 2 tr(A)^2 / tr(A^2) exactly (overlapping windows share bins). Q: (M, W, p)
    orthonormal bases of the windows' regressors; projectors built in chunks."""
    M, W = Q.shape[:2]
    t = [np.zeros(M)] + [np.zeros(max(M - d, 0)) for d in range(1, W)]
    for a in range(0, M, chunk):
        b = min(M, a + chunk + W)
        Mk = np.eye(W) - np.einsum("mwp,mvp->mwv", Q[a:b], Q[a:b].conj())
        e = min(M, a + chunk) - a  # windows whose products start in this chunk
        t[0][a:a + e] = np.einsum("mij,mji->m", Mk[:e], Mk[:e]).real / q**2
        for d in range(1, W):
            e_d = min(e, Mk.shape[0] - d)
            if e_d > 0:
                t[d][a:a + e_d] = np.einsum("mij,mji->m", Mk[:e_d, d:, d:],
                                            Mk[d:d + e_d, :W - d, :W - d]).real / q**2
    cums = [np.concatenate([[0.0], np.cumsum(td)]) for td in t]

    def nu(i0: int, i1: int) -> float:
        m = i1 - i0
        tr2 = cums[0][i1] - cums[0][i0]
        for d in range(1, min(W, m)):
            tr2 += 2.0 * (cums[d][i1 - d] - cums[d][i0])
        return 2.0 * m * m / tr2

    return nu


def _bins(n: int, fs: float, lo: float, hi: float):
    f = np.fft.rfftfreq(n, 1.0 / fs)
    return (f >= lo) & (f <= hi) & (f > 0) & (f < fs / 2)


def _sub_bands(f, v, corr, nb, nu):
    """Split bins into nb (fewer if < MIN_BINS each, >= 2) equal-count sub-bands:
    [(lo, hi, mean v, rel s.e., dof, i0, i1)];
    nu(i0, i1): the chi-square dof of a mean over bins i0..i1-1."""
    out = []
    nb = int(np.clip(f.size // MIN_BINS, 2, nb))
    for idx in np.array_split(np.arange(f.size), nb):
        if idx.size == 0:
            continue
        i0, i1 = int(idx[0]), int(idx[-1]) + 1
        d = nu(i0, i1)
        out.append((float(f[i0]), float(f[i1 - 1]), float(np.mean(v[idx] - corr[idx])),
                    float(np.sqrt(2.0 / d)), d, i0, i1))
    return out


def _plateau(bands, tol):
    """Longest run of adjacent sub-bands consistent with their pooled mean (3 s.e. + tol);
    ties: the lower level. Returns (i0, i1) inclusive."""
    best, nbest, lbest = (0, 0), 0, np.inf
    for i0 in range(len(bands)):
        for i1 in range(i0, len(bands)):
            seg = bands[i0:i1 + 1]
            w = np.array([b[6] - b[5] for b in seg], float)
            m = np.sum(w * [b[2] for b in seg]) / w.sum()
            ok = all(abs(b[2] - m) <= m * (3 * b[3] + tol) for b in seg)
            if not ok:
                break
            n = int(w.sum())
            if n > nbest or (n == nbest and m < lbest):
                best, nbest, lbest = (i0, i1), n, m
    return best


def _far_floor(bands, k_se=2.0):
    """Out of band: from the sub-band farthest from the excitation down towards it, while
    each agrees with the pool beyond it within k_se s.e. (harmonics and leakage decay away
    from the band; leaving a clean sub-band out costs dof, not bias); 3 s.e. if 2 left a
    single sub-band. (i0, i1) inclusive."""
    i1 = len(bands) - 1
    i0 = i1
    while i0 > 0:
        seg = bands[i0:i1 + 1]
        w = np.array([b[6] - b[5] for b in seg], float)
        m = float(np.sum(w * [b[2] for b in seg]) / w.sum())
        b = bands[i0 - 1]
        scale = max(m, b[2])  # the s.e. of either, at the larger level (no false floor)
        se_pool = scale * np.sqrt(2.0 / sum(c[4] for c in seg))
        if abs(b[2] - m) > k_se * np.hypot(se_pool, scale * b[3]):
            break
        i0 -= 1
    if i0 == i1 and k_se < 3.0:
        return _far_floor(bands, 3.0)
    return i0, i1
