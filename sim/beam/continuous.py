"""Quasi-linear continuous model of the m.d.o.f. rig (paper Eq. 1-2, 5-6), exact.

The rig (:class:`sim.rigs.MdofRig`): a uniform Euler-Bernoulli beam (EI, rhoA) on end
supports k_t0, k_r0 (y = 0), k_tL, k_rL (y = L) -- each 0 (free), finite, or inf (rigid) --
carrying the rigid mass m2 with rotary inertia I2 at y = a2, and the isolator (dynamic
stiffness k_d, loss factor eta, viscous c) at y = a joining the beam to m1. a and a2 are
anywhere in [0, L]. The paper's Eq. (5)-(6) is the case a = a2 = L/2, clamped-clamped.

Method: the exact (transcendental) dynamic stiffness matrix D(omega) of the beam segments
between the nodes {0, a, a2, L, response points} is assembled (:mod:`sim.beam._assembly`);
no discretisation error. Natural frequencies are the omega where D is singular, found with
the Wittrick-Williams algorithm: the number of natural frequencies below omega is

    J(omega) = J0(omega) + s{D(omega)}

(J0: clamped-clamped frequencies of the segments below omega, s: negative eigenvalues of D
by Sylvester's inertia of an LDL^T factorisation), so no root can be missed, however close
two roots are. Each root is isolated by vectorised bisection on J, then refined by the
Chandrupatla method (bracketing inverse-quadratic interpolation,
scipy.optimize.elementwise.find_root) on the pole-free function
det D(omega) * prod_segments(delta_s), to 1e-12 relative. The count and det of all
(parameter set, frequency) pairs are evaluated by one compiled kernel (:mod:`sim.beam._fast`);
FRFs and modes use batched numpy linear algebra. Nodes closer than 1e-9 L are merged.

Input validation: the rig validates its parameters (ParameterError naming them); the
functions here validate frequencies, points, n_modes and quantity the same way.

Damping for FRFs: beam E (1 + 2 i zeta_beam) (hysteretic: zeta_beam is the modal damping
ratio at resonance), isolator k* = k_d (1 + i eta) + i omega c. Natural frequencies and mode
shapes are undamped (real k_d, real E).

Rigid-body modes (unrestrained beam, e.g. free-free) are reported at exactly 0 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import elementwise as _elementwise

from ..errors import ParameterError
from ._assembly import (
    assemble,
    flat_params,
    interior_field,
    layouts,
    ldl_inertia,
    n_rigid_modes,
    subset,
)
from ._fast import count_and_det

__all__ = ["natural_frequencies", "count_below", "mode_shapes", "ModeShapes", "frf"]

_TWO_PI = 2.0 * np.pi
_RTOL = 1e-12  # relative tolerance of the refined roots
_MAX_DOUBLINGS = 200


def _check_freqs(name, f_hz) -> np.ndarray:
    try:
        f = np.asarray(f_hz, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, "real frequencies in Hz", f_hz) from None
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ParameterError(name, "finite, non-negative frequencies in Hz", f_hz)
    return f


def _count(lay, P, sel, w) -> np.ndarray:
    """J(omega) for group rows ``sel`` at omega ``w`` (both (M,)) -> (M,) int (compiled)."""
    return count_and_det(lay, P, sel, w)[0]


def _gfun(lay, P, sel, w) -> np.ndarray:
    """Pole-free characteristic function det D(omega) * prod delta_s, (M,) (compiled)."""
    return count_and_det(lay, P, sel, w, want_count=False)[1]


def _count_np(lay, P, sel, w) -> np.ndarray:
    """Reference numpy path of :func:`_count` (same numbers; used in tests)."""
    D, j0, _ = assemble(lay.take(sel), subset(P, sel), (w * w)[:, None])
    neg, _ = ldl_inertia(D)
    return (j0 + neg)[:, 0]


def _gfun_np(lay, P, sel, w) -> np.ndarray:
    """Reference numpy path of :func:`_gfun`."""
    D, _, dh = assemble(lay.take(sel), subset(P, sel), (w * w)[:, None], with_j0=False)
    _, det = ldl_inertia(D)
    return (det * dh)[:, 0]


def _scale(P) -> np.ndarray:
    """A frequency scale (rad/s): first pinned-pinned bending frequency of the bare beam."""
    return (np.pi / P["L"]) ** 2 * np.sqrt(P["EI"] / P["rhoA"])


def _roots_group(lay, P, n_modes: int | None, w_max: float | None) -> np.ndarray:
    """Natural frequencies (rad/s) of one layout group, shape (G, n_out), NaN-padded."""
    G = lay.idx.size
    allr = np.arange(G)
    nrig = n_rigid_modes(P)
    if w_max is None:
        hi = np.maximum(_scale(P) * (n_modes + 1) ** 2, 2.0 * np.sqrt(P["k_d"] / P["m1"]))
        chi = _count(lay, P, allr, hi)
        for _ in range(_MAX_DOUBLINGS):
            short = np.nonzero(chi < n_modes)[0]
            if short.size == 0:
                break
            hi[short] *= 2.0
            chi[short] = _count(lay, P, short, hi[short])
        n_out = n_modes
    else:
        hi = np.full(G, float(w_max))
        chi = _count(lay, P, allr, hi)
        n_out = int(chi.max()) if n_modes is None else n_modes
    roots = np.full((G, max(n_out, 0)), np.nan)
    if n_out <= 0:
        return roots
    # one bracket (lo, hi] per (set, mode); J(lo) = clo, J(hi) = chi
    gi, mi = np.meshgrid(allr, np.arange(1, n_out + 1), indexing="ij")
    gi, mi = gi.ravel(), mi.ravel()
    keep = mi <= chi[gi]
    rig = mi <= nrig[gi]
    roots[gi[keep & rig], mi[keep & rig] - 1] = 0.0
    keep &= ~rig
    gi, mi = gi[keep], mi[keep]
    lo = np.zeros(gi.size)
    clo = nrig[gi].copy()
    bhi = hi[gi].copy()
    cbh = chi[gi].copy()
    done = np.zeros(gi.size, dtype=bool)
    # --- isolate each root by bisection on the count ---------------------------------
    for _ in range(200):
        iso = (clo == mi - 1) & (cbh == mi) & ((lo > 0) | (nrig[gi] == 0))
        tight = (bhi - lo) <= _RTOL * bhi
        roots[gi[tight & ~done], mi[tight & ~done] - 1] = 0.5 * (lo + bhi)[tight & ~done]
        done |= tight
        act = np.nonzero(~iso & ~done)[0]
        if act.size == 0:
            break
        mid = 0.5 * (lo[act] + bhi[act])
        c = _count(lay, P, gi[act], mid)
        up = c >= mi[act]
        a_up, a_lo = act[up], act[~up]
        bhi[a_up], cbh[a_up] = mid[up], c[up]
        lo[a_lo], clo[a_lo] = mid[~up], c[~up]
    # --- refine isolated roots: Chandrupatla on the pole-free determinant -------------
    act = np.nonzero(~done)[0]
    if act.size:
        a, b = lo[act], bhi[act]
        fa = _gfun(lay, P, gi[act], a)
        fb = _gfun(lay, P, gi[act], b)
        w = np.where(fa == 0.0, a, 0.5 * (a + b))
        w = np.where(fb == 0.0, b, w)
        bad = (np.sign(fa) == np.sign(fb)) & (fa != 0.0) & (fb != 0.0)
        run = np.nonzero(~bad & (fa != 0.0) & (fb != 0.0))[0]
        if run.size:
            rows = gi[act[run]]

            def fun(x, k):
                return _gfun(lay, P, rows[k.astype(np.int64)], x)

            res = _elementwise.find_root(
                fun, (a[run], b[run]), args=(np.arange(run.size, dtype=float),),
                tolerances={"xrtol": _RTOL, "xatol": 0.0, "fatol": 0.0, "frtol": 0.0},
                maxiter=100)
            w[run] = res.x
            bad[run[res.status < 0]] = True
        # sign-less brackets (not expected for simple roots): finish by count bisection
        for _ in range(60):
            rb = np.nonzero(bad & ((b - a) > _RTOL * b))[0]
            if rb.size == 0:
                break
            mid = 0.5 * (a[rb] + b[rb])
            c = _count(lay, P, gi[act[rb]], mid)
            up = c >= mi[act[rb]]
            b[rb[up]] = mid[up]
            a[rb[~up]] = mid[~up]
        w = np.where(bad, 0.5 * (a + b), w)
        roots[gi[act], mi[act] - 1] = w
    return roots


def _natural_flat(P, n_modes, w_max):
    N = P["L"].shape[0]
    groups = layouts(P)
    parts = [(lay, _roots_group(lay, subset(P, lay.idx), n_modes, w_max)) for lay in groups]
    width = max(r.shape[1] for _, r in parts)
    out = np.full((N, width), np.nan)
    for lay, r in parts:
        out[lay.idx, : r.shape[1]] = r
    return out


def natural_frequencies(rig, n_modes: int | None = 3, *, f_max_hz: float | None = None
                        ) -> np.ndarray:
    """Undamped natural frequencies (Hz) of the rig, ascending (Wittrick-Williams, exact).

    Args:
        rig: :class:`sim.rigs.MdofRig` (any batch shape B; k_d real, damping ignored).
        n_modes: number of lowest modes. With ``f_max_hz``, at most ``n_modes`` of the
            roots below f_max; ``None`` means all roots below f_max (``f_max_hz`` required).
        f_max_hz: if given, only natural frequencies below it (Hz) are returned.

    Returns:
        ndarray, Hz. Without f_max: shape B + (n_modes,). With f_max: unbatched, the 1-D
        array of the roots found (possibly empty); batched, shape B + (n,) with
        n = n_modes (or the largest count in the batch if n_modes is None), padded with
        NaN where a parameter set has fewer roots below f_max. Rigid-body modes are 0.0.
        Multiple (coincident) natural frequencies are repeated.
    """
    if n_modes is not None and (isinstance(n_modes, bool) or int(n_modes) != n_modes
                                or n_modes < 1):
        raise ParameterError("n_modes", "a positive integer (or None with f_max_hz)", n_modes)
    if f_max_hz is None and n_modes is None:
        raise ParameterError("n_modes", "a positive integer when f_max_hz is not given")
    w_max = None
    if f_max_hz is not None:
        fm = _check_freqs("f_max_hz", f_max_hz)
        if fm.ndim != 0 or fm <= 0:
            raise ParameterError("f_max_hz", "one positive frequency in Hz", f_max_hz)
        w_max = _TWO_PI * float(fm)
    B, P = flat_params(rig)
    out = _natural_flat(P, None if n_modes is None else int(n_modes), w_max) / _TWO_PI
    if w_max is not None and not B:
        return out[0][np.isfinite(out[0])]
    return out.reshape(B + (out.shape[1],))


def count_below(rig, f_hz) -> np.ndarray:
    """Wittrick-Williams count: number of natural frequencies below ``f_hz``.

    Args:
        rig: :class:`sim.rigs.MdofRig`, batch shape B.
        f_hz: frequency or array of frequencies (Hz, >= 0), shape F.

    Returns:
        int64 ndarray of shape B + F (rigid-body modes count for every f > 0).
    """
    f = _check_freqs("f_hz", f_hz)
    B, P = flat_params(rig)
    w = _TWO_PI * f.ravel()
    N = P["L"].shape[0]
    out = np.zeros((N, w.size), dtype=np.int64)
    for lay in layouts(P):
        Pg = subset(P, lay.idx)
        w2 = np.broadcast_to((w * w)[None, :], (lay.idx.size, w.size))
        D, j0, _ = assemble(lay, Pg, w2)
        neg, _ = ldl_inertia(D)
        cnt = j0 + neg
        cnt[:, w == 0.0] = 0
        out[lay.idx] = cnt
    return out.reshape(B + f.shape)


@dataclass(frozen=True)
class ModeShapes:
    """Undamped modes of the rig, normalised to unit modal mass.

    Unit modal mass: int_0^L rhoA phi^2 dy + m1 Phi^2 + m2 phi(a2)^2 + I2 phi'(a2)^2 = 1 kg
    (shapes in kg^-1/2), so that modes are mass-orthonormal. Sign: Phi (m1) >= 0, or, when
    |Phi| < 1e-9 max|phi|, the largest |phi| at the points y is positive.

    Attributes:
        frequencies_hz: B + (n_modes,) natural frequencies (Hz).
        y: (n_y,) or B + (n_y,) beam points (m).
        beam: B + (n_modes, n_y) beam displacement phi(y) (kg^-1/2).
        slope: B + (n_modes, n_y) dphi/dy (rad m^-1 kg^-1/2).
        m1: B + (n_modes,) amplitude Phi of m1 (kg^-1/2).
    """

    frequencies_hz: np.ndarray
    y: np.ndarray
    beam: np.ndarray
    slope: np.ndarray
    m1: np.ndarray


def _points(name, y, P) -> np.ndarray:
    """Absolute positions (N, m) of user points (m); validated against every L."""
    try:
        arr = np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, "beam positions in m", y) from None
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < 0) or \
            np.any(arr.max() > P["L"] * (1 + 1e-12)):
        raise ParameterError(name, f"positions on the beam, 0 <= y <= L = {P['L'].min()} m",
                             y)
    return np.broadcast_to(np.minimum(arr.ravel()[None, :], P["L"][:, None]),
                           (P["L"].size, arr.size))


def mode_shapes(rig, n_modes: int = 3, y=None) -> ModeShapes:
    """Exact undamped mode shapes at beam points ``y`` (default 101 points over [0, L]).

    The nodal mode (displacement and slope at 0, a, a2, L, and Phi of m1) is the null
    vector of D(omega_n) (paper Eq. 2a,b with 5-6); the field at any y inside a segment
    follows exactly from condensing an unloaded node at y (no interpolation error). The
    modal mass is q^T (-dD/d omega^2) q, exact for the exact shape functions (it equals the
    kinetic-energy integral), evaluated by a central difference in omega^2. Coincident
    natural frequencies get mass-orthonormal shapes spanning their eigenspace.

    Args:
        rig: :class:`sim.rigs.MdofRig`, batch shape B.
        n_modes: number of lowest modes.
        y: (n_y,) beam positions (m), each in [0, L]; default ``linspace(0, L, 101)``.
    """
    B, P = flat_params(rig)
    N = P["L"].size
    freqs = natural_frequencies(rig, n_modes).reshape(N, n_modes)
    if y is None:
        ext = np.linspace(0.0, 1.0, 101)[None, :] * P["L"][:, None]
        y_out = ext.reshape(B + (101,)) if B else ext[0]
    else:
        ext = _points("y", y, P)
        y_out = np.asarray(y, dtype=float).ravel()
    ny = ext.shape[1]
    beam = np.zeros((N, n_modes, ny))
    slope = np.zeros((N, n_modes, ny))
    m1 = np.zeros((N, n_modes))
    for lay in layouts(P):
        Pg = subset(P, lay.idx)
        G = lay.idx.size
        w2 = (_TWO_PI * freqs[lay.idx]) ** 2  # (G, n_modes)
        q = _nodal_modes(lay, Pg, w2, freqs[lay.idx])  # (G, n_modes, n_kept)
        full = np.zeros((G, n_modes, 2 * lay.n_nodes + 1))
        full[..., np.nonzero(lay.kmap >= 0)[0]] = q
        # field at the points: locate each point's segment
        npos = np.concatenate([np.zeros((G, 1)), np.cumsum(lay.seg_len, axis=1)], axis=1)
        yp = ext[lay.idx]  # (G, ny)
        seg = np.clip(np.sum(yp[:, :, None] >= npos[:, None, 1:-1], axis=2), 0,
                      lay.n_nodes - 2)
        y0 = np.take_along_axis(npos, seg, 1)
        l1 = yp - y0
        l2 = np.take_along_axis(npos, seg + 1, 1) - yp
        tol = 1e-9 * Pg["L"][:, None]
        at0, at1 = l1 <= tol, (l2 <= tol) & ~(l1 <= tol)
        inner = ~(at0 | at1)
        qn = full[..., : 2 * lay.n_nodes].reshape(G, n_modes, lay.n_nodes, 2)
        segm = np.broadcast_to(seg[:, None, :], (G, n_modes, ny))
        qL = np.take_along_axis(qn, segm[..., None], 2)
        qR = np.take_along_axis(qn, segm[..., None] + 1, 2)
        val = np.where(at0[:, None, :, None], qL, qR)
        if np.any(inner):
            gi, pi = np.nonzero(inner)
            v = interior_field(Pg["EI"][gi][:, None], Pg["rhoA"][gi][:, None],
                               w2[gi], l1[gi, pi][:, None], l2[gi, pi][:, None],
                               qL[gi, :, pi], qR[gi, :, pi])
            val[gi, :, pi] = v
        wv, tv = val[..., 0], val[..., 1]
        pm1 = full[..., 2 * lay.n_nodes]
        big = np.take_along_axis(wv, np.argmax(np.abs(wv), axis=-1)[..., None], -1)[..., 0]
        ref = np.where(np.abs(pm1) >= 1e-9 * np.abs(wv).max(axis=-1), pm1, big)
        sg = np.where(ref < 0, -1.0, 1.0)
        beam[lay.idx] = wv * sg[..., None]
        slope[lay.idx] = tv * sg[..., None]
        m1[lay.idx] = pm1 * sg
    return ModeShapes(freqs.reshape(B + (n_modes,)), y_out,
                      beam.reshape(B + (n_modes, ny)), slope.reshape(B + (n_modes, ny)),
                      m1.reshape(B + (n_modes,)))


def _nodal_modes(lay, Pg, w2, f):
    """Mass-normalised null vectors of D(omega_n), (G, n_modes, n_kept)."""
    G, n_modes = w2.shape
    D, _, _ = assemble(lay, Pg, w2, with_j0=False)
    scale2 = _scale(Pg)[:, None] ** 2
    h = 1e-5 * np.where(w2 > 0, w2, scale2)
    Dp, _, _ = assemble(lay, Pg, w2 + h, with_j0=False)
    Dm, _, _ = assemble(lay, Pg, w2 - h, with_j0=False)
    Mdyn = -(Dp - Dm) / (2.0 * h)[..., None, None]
    lam, vec = np.linalg.eigh(D)
    order = np.argsort(np.abs(lam), axis=-1)
    q = np.zeros(D.shape[:-1])
    fs = np.maximum(f, 1e-300)
    for n in range(n_modes):
        # rank of this root among previous equal roots -> next null vector
        same = [np.abs(f[:, j] - f[:, n]) <= 1e-9 * fs[:, n] for j in range(n)]
        r = np.sum(same, axis=0).astype(np.int64) if same else np.zeros(G, dtype=np.int64)
        pick = np.take_along_axis(order[:, n, :], r[:, None], axis=1)[:, 0]
        v = np.take_along_axis(vec[:, n], pick[:, None, None], axis=2)[:, :, 0]
        for j in range(n):
            if np.any(same[j]):
                proj = np.einsum("gi,gij,gj->g", q[:, j], Mdyn[:, n], v)
                v = v - np.where(same[j], proj, 0.0)[:, None] * q[:, j]
        mm = np.einsum("gi,gij,gj->g", v, Mdyn[:, n], v)
        q[:, n] = v / np.sqrt(mm)[:, None]
    return q


_QUANTITIES = ("compliance", "mobility", "accelerance")


def _where(name, v, P):
    if isinstance(v, str):
        if v != "m1":
            raise ParameterError(name, "'m1' or a beam position y in m (float)", v)
        return None
    if np.ndim(v) != 0:
        raise ParameterError(name, "'m1' or one beam position y in m (float)", v)
    return _points(name, v, P)[:, 0]


def frf(rig, f_hz, *, response="m1", drive="m1", quantity: str = "compliance"
        ) -> np.ndarray:
    """Exact frequency response H(omega) = X_response / F_drive of the damped rig.

    Solves D(omega) x = e_drive with the complex dynamic stiffness (beam EI
    (1 + 2 i zeta_beam), isolator k_d (1 + i eta) + i omega c); response and drive points
    are nodes of the model, so the result is exact. D is complex symmetric, hence
    H_ij = H_ji (reciprocity).

    Args:
        rig: :class:`sim.rigs.MdofRig`, batch shape B.
        f_hz: (n_f,) frequencies (Hz, >= 0).
        response, drive: ``"m1"`` or a beam position y (m, float in [0, L]); beam response
            is the transverse displacement, beam drive a transverse point force.
        quantity: ``"compliance"`` (m/N), ``"mobility"`` (m/(N s)) or ``"accelerance"``
            (1/kg).

    Returns:
        complex ndarray B + (n_f,) (B + () for scalar f_hz). Where D is singular (f = 0
        with an unrestrained beam) the entry is NaN.
    """
    if quantity not in _QUANTITIES:
        raise ParameterError("quantity", "one of " + ", ".join(_QUANTITIES), quantity)
    f = _check_freqs("f_hz", f_hz)
    B, P = flat_params(rig)
    yr, yd = _where("response", response, P), _where("drive", drive, P)
    pts = [p for p in (yr, yd) if p is not None]
    ext = np.column_stack(pts) if pts else None
    w = _TWO_PI * f.ravel()
    N = P["L"].size
    out = np.zeros((N, w.size), dtype=complex)
    for lay in layouts(P, ext):
        Pg = subset(P, lay.idx)
        G = lay.idx.size
        wg = np.broadcast_to(w[None, :], (G, w.size))
        D, _, _ = assemble(lay, Pg, wg * wg, omega=wg, damped=True)
        k = 0
        dofs = []
        for p in (yr, yd):
            if p is None:
                dofs.append(lay.m1_dof)
            else:
                dofs.append(lay.w_dof(lay.node_extra[k]))
                k += 1
        ir, idr = dofs
        if ir < 0 or idr < 0:  # a rigidly supported point does not move / absorbs force
            continue
        rhs = np.zeros(D.shape[:-1] + (1,), dtype=complex)
        rhs[..., idr, 0] = 1.0
        try:
            x = np.linalg.solve(D, rhs)[..., ir, 0]
        except np.linalg.LinAlgError:
            x = np.full((G, w.size), np.nan + 0j)
            for g in range(G):
                for i in range(w.size):
                    try:
                        x[g, i] = np.linalg.solve(D[g, i], rhs[g, i])[ir, 0]
                    except np.linalg.LinAlgError:
                        pass
        x[(n_rigid_modes(Pg) > 0)[:, None] & (w == 0.0)[None, :]] = np.nan
        out[lay.idx] = x
    if quantity == "mobility":
        out = out * (1j * w)
    elif quantity == "accelerance":
        out = out * (-(w**2))
    return out.reshape(B + f.shape)
