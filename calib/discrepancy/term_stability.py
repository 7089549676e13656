"""Term search by stability selection on the whitened, frequency-domain equation error.

Why: the time-domain least squares of :mod:`.term_search` treats millions of correlated
samples as evidence; with a residual that holds any structure (reconstruction error,
errors in dx, a law the library matches only roughly) every term's coefficient is then
"significant" in every resample and the probabilities say nothing. Here

1. *Frequency domain.* Residual r and features of each run (valid segment, Hann taper)
   are Fourier transformed; only lines inside the run's band are kept. The regression is
   linear, so it is the same problem, but distinct lines of a stationary record are
   nearly uncorrelated.
2. *Whitening from the data (FGLS).* The lines are cut into blocks of ``block_lines``
   neighbours; each block's equation-error variance is estimated from the residual of
   the full-library fit (all terms + dx, dv) on that block, and the rows are divided by
   its square root. No declared noise is needed; coloured noise and structure that no
   term explains both widen the variance (a model-error allowance).
3. *Selection per subsample.* Forward stepwise on the whitened rows (dx, dv always in,
   projected out): the term of largest chi-square gain dchi2 is added while
   dchi2 >= max(chi2_min, min_gain x (chi2 explained by the whole library)) and its sign
   is physical (``CandidateTerm.admissible``). chi2_min tests significance, min_gain asks
   that a term carry a material share of what the library can explain at all.
4. *Stability selection* (Meinshausen & Buehlmann 2010; complementary pairs, Shah &
   Samworth 2013): ``n_pairs`` random halvings of the blocks, each half fitted; a term's
   inclusion probability is the share of halves that select it (of a family: any term).

The selection threshold (``inclusion_threshold``, default 0.6) and min_gain were chosen
by the calibration study studies/sindy_calibration.py on virtual-rig data (null plan
and one hidden effect per plan, several seeds): the null's terms stay well below it.
"""

from __future__ import annotations

import numpy as np

from sim.errors import ParameterError

from .term_search import _banded_feature

__all__ = ["MIN_BLOCKS", "stability_fit"]

#: fewest coherent blocks the halvings need (each half >= 4 independent blocks)
MIN_BLOCKS = 8


def _spectral_rows(runs, res_list, feats, block_lines, Gs):
    """Per run: Hann-tapered DFT of [dx, dv, features, r] over the valid segment, the
    in-band lines as real rows (Re, Im); returns rows (m, p+4: dx, dv, features, r, G),
    each row's block id and the number of blocks."""
    rows, blocks = [], []
    b0 = 0
    for r, res, F, G in zip(runs, res_list, feats, Gs, strict=True):
        idx = np.flatnonzero(r.valid)
        seg = slice(idx[0], idx[-1] + 1)
        A = np.column_stack([r.dx[seg], r.dv[seg], F[seg], res[seg], G[seg]])
        n = A.shape[0]
        w = np.hanning(n)
        S = np.fft.rfft(A * w[:, None], axis=0)
        f = np.fft.rfftfreq(n, 1.0 / r.fs_hz)
        lo, hi = r.band_hz
        keep = (f > max(lo, 0.0)) & (f < hi) & (f > 0)
        S = S[keep]
        if S.shape[0] < 2 * block_lines:
            continue
        nb = S.shape[0] // block_lines
        S = S[:nb * block_lines]
        bid = b0 + np.repeat(np.arange(nb), block_lines)
        rows += [S.real, S.imag]
        blocks += [bid, bid]
        b0 += nb
    if not rows:
        raise ParameterError("samples", f"runs with >= {2 * block_lines} DFT lines in band")
    return np.vstack(rows), np.concatenate(blocks), b0


def _coherent_blocks(X, g, bid, nb, gmin):
    """Blocks whose force the motion predicts: gamma^2 = 1 - RSS / |G|^2 >= gmin, RSS of
    the block's own least squares of G - (the full library's non-linear part, fitted on
    all rows) on (dx, dv) (a complex stiffness K(w) per block). Returns the kept rows'
    mask and the number of blocks dropped."""
    beta, *_ = np.linalg.lstsq(X[:, :-1], X[:, -1], rcond=None)
    g0, g = g, g - X[:, 2:-1] @ beta[2:]
    keep = np.zeros(nb, dtype=bool)
    for b in range(nb):
        m = bid == b
        A = X[m, :2]
        y = g[m]
        c, *_ = np.linalg.lstsq(A, y, rcond=None)
        den = float(g0[m] @ g0[m])
        keep[b] = den > 0 and 1.0 - float(np.sum((y - A @ c) ** 2)) / den >= gmin
    return keep[bid], int(nb - keep.sum())


def _grams(X, bid, nb):
    """Gram matrix of the rows of each block: (nb, q, q)."""
    G = np.zeros((nb, X.shape[1], X.shape[1]))
    np.add.at(G, bid, X[:, :, None] * X[:, None, :])
    return G


def _schur(M):
    """Gram of [features, y] with dx, dv (first two columns) projected out."""
    B = np.linalg.solve(M[:2, :2], M[:2, 2:])
    return M[2:, 2:] - M[2:, :2] @ B


def _ls(S, sel, p):
    """Coefficients on ``sel`` and the chi-square they explain, from projected Gram S."""
    if not sel:
        return np.zeros(0), 0.0
    Sa = S[np.ix_(sel, sel)]
    b = S[sel, p]
    try:
        c = np.linalg.solve(Sa, b)
    except np.linalg.LinAlgError:
        c = np.linalg.lstsq(Sa, b, rcond=None)[0]
    return c, float(b @ c)


def _forward(S, terms, chi2_min, min_gain):
    """Forward stepwise selection (module doc, step 3) -> (selected indices, coefs)."""
    p = len(terms)
    _, full = _ls(S, list(range(p)), p)
    need = max(chi2_min, min_gain * full)
    sel: list[int] = []
    cur = 0.0
    coef = np.zeros(0)
    while len(sel) < p:
        best, best_g, best_c = None, need, None
        for j in range(p):
            if j in sel or S[j, j] <= 0:
                continue
            c, ex = _ls(S, sel + [j], p)
            g = ex - cur
            if g >= best_g and terms[j].admissible(c[-1]):
                best, best_g, best_c = j, g, c
        if best is None:
            break
        sel.append(best)
        cur += best_g
        coef = best_c
    return sel, coef


def stability_fit(runs, res_list, terms, *, n_pairs=25, block_lines=16, chi2_min=25.0,
                  min_gain=0.1, min_coherence=0.9, feats=None, rng=None):
    """Inclusion probabilities by stability selection (module doc).

    Args:
        runs: RestoringForce runs; res_list: residual force per run (N), full length.
        terms: CandidateTerm library. n_pairs: complementary halvings (2 fits each).
        block_lines: DFT lines per whitening/resampling block.
        chi2_min, min_gain: the selection rule's significance and materiality.
        feats: per run, the (n, p) band-windowed features (computed when None).
        rng: numpy Generator.

    Returns:
        dict with "p_term" (p,), "p_family" {family: P}, "coef_full" (p,) (SI, least
        squares on the full-data selection, 0 off it), "coef_draws" (2 n_pairs, p),
        "chi2_explained" (full library, whitened), "n_rows", "n_blocks".
    """
    if feats is None:
        feats = [np.column_stack([_banded_feature(t, r) for t in terms])
                 for r in runs]
    X, bid, nb = _spectral_rows(runs, res_list, feats, block_lines, [r.G for r in runs])
    p = len(terms)
    g, X = X[:, -1], X[:, :-1]
    n_dropped = 0
    if min_coherence > 0:
        m, n_dropped = _coherent_blocks(X, g, bid, nb, min_coherence)
        if not m.any():
            raise ParameterError("samples", f"a band where the motion predicts the force "
                                 f"linearly (coherence >= {min_coherence}) in some block")
        _, bid = np.unique(bid[m], return_inverse=True)
        X, nb = X[m], int(bid.max()) + 1
    if nb < MIN_BLOCKS:
        raise ParameterError("samples", f"random-excitation runs with >= {MIN_BLOCKS} "
                             f"blocks of {block_lines} DFT lines in band where the motion "
                             f"predicts the force (got {nb}; fixed-sine records carry their"
                             " evidence in a few lines: term_search(method='bootstrap'))")
    s = np.sqrt(np.mean(X**2, axis=0))
    s[s == 0] = 1.0
    X = X / s
    # FGLS: each block's equation-error variance from the full-library fit
    beta, *_ = np.linalg.lstsq(X[:, :-1], X[:, -1], rcond=None)
    e2 = np.bincount(bid, weights=(X[:, -1] - X[:, :-1] @ beta) ** 2, minlength=nb)
    cnt = np.bincount(bid, minlength=nb)
    dof = max(1.0, 1.0 - (p + 2) / X.shape[0])
    var = e2 / np.maximum(cnt, 1) / dof
    pos = var[var > 0]
    var = np.where(var > 0, var, pos.min() if pos.size else 1.0)
    Xw = X / np.sqrt(var[bid])[:, None]
    Gb = _grams(Xw, bid, nb)
    S_full = _schur(Gb.sum(axis=0))
    sel_full, c_full = _forward(S_full, terms, chi2_min, min_gain)
    _, chi2_lib = _ls(S_full, list(range(p)), p)
    draws = np.zeros((2 * n_pairs, p))
    picked = np.zeros((2 * n_pairs, p), dtype=bool)
    for i in range(n_pairs):
        half = np.zeros(nb, dtype=bool)
        half[rng.permutation(nb)[: nb // 2]] = True
        for k, m in enumerate((half, ~half)):
            sel, c = _forward(_schur(Gb[m].sum(axis=0)), terms, chi2_min / 2.0,
                              min_gain)
            picked[2 * i + k, sel] = True
            draws[2 * i + k, sel] = c
    unit = s[-1] / s[2:2 + p]  # scaled -> SI coefficient (whitening cancels)
    coef = np.zeros(p)
    coef[sel_full] = c_full
    fams = list(dict.fromkeys(t.family for t in terms))
    p_fam = {f: float(np.mean(np.any(picked[:, [t.family == f for t in terms]], axis=1)))
             for f in fams}
    return {"p_term": picked.mean(axis=0), "p_family": p_fam, "coef_full": coef * unit,
            "coef_draws": draws * unit, "picked": picked, "chi2_explained": chi2_lib,
            "n_rows": int(X.shape[0]), "n_blocks": int(nb), "n_dropped": n_dropped}
