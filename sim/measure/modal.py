"""Modal parameter extraction from measured FRFs: LSCF poles, stabilisation, LSFD shapes.

What the paper's "modal analysis software" [30] does to its accelerance (§4, Table 2) and
compliance (§5, Table 3) spectra, written out:

1. **Poles** by the least-squares complex-frequency-domain (LSCF) estimator (Guillaume,
   Verboven, Vanlanduit, Van der Auweraer & Peeters, IMAC 2003): a common-denominator
   rational model H_o(w) = B_o(z) / A(z), z = exp(i w dt), dt = 1 / (2 f_hi), with real
   polynomial coefficients, fitted in linear least squares (the numerators eliminated by
   the reduced normal equations) for every model order p = 2 .. max_order. Poles
   lambda = ln(z_r) / dt.
2. **Stabilisation diagram**: a pole of order p is *stable* when order p - 1 has one
   within ``tol_frequency`` (relative, natural frequency) and ``tol_damping`` (relative,
   damping ratio). Stable poles are clustered across orders (distance |d lambda| /
   |lambda| < tol_frequency); clusters stable over many orders are the physical modes
   (the n_modes most persistent if ``n_modes`` is given; otherwise those stable in at
   least ``min_stable_fraction`` of the orders whose peak response is at least
   ``min_participation`` of the strongest mode's).
3. **Residues and mode shapes** by least-squares frequency-domain (LSFD) fit of the
   pole-residue model with lower and upper residuals, in the quantity of the data
   (d = 0, 1, 2 for compliance, mobility, accelerance):

       H_o(w) = (i w)^d [ sum_r ( R_or / (i w - lambda_r) + conj(R_or) / (i w - conj
                lambda_r) ) + UR_o + LR_o / (i w)^2 ]

   UR (m/N) accounts for modes above the band, LR (1/kg) for modes below it.
4. **Refinement** (``refine=True``): the poles are then adjusted by non-linear (weighted)
   least squares on the LSFD residual -- variable projection, the residues being linear
   -- which removes the equation-error bias of LSCF on noisy data.

Poles, frequencies and damping: lambda_r = -zeta_r w_r + i w_r sqrt(1 - zeta_r^2);
``frequencies_hz`` are the undamped natural frequencies |lambda| / 2 pi (the f_n of the
paper's Table 2) and ``damping_ratios`` zeta = -Re lambda / |lambda| (viscous equivalent).
Modal constants A_or = 2 i Im(lambda_r) R_or = phi_or phi_pr for a mass-normalised,
proportionally damped system driven at point p; with ``drive_index`` (the driving-point
response) the returned mode shapes are mass-normalised, phi_o = A_o / sqrt(A_p)
(1/sqrt(kg)); otherwise they are scaled to 1 at their largest component.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..errors import ParameterError

__all__ = ["QUANTITY_ORDER", "StabilisationOrder", "ModalFit", "fit_modes", "mac"]

#: power of (i omega) relating each FRF quantity to compliance (receptance)
QUANTITY_ORDER = {"compliance": 0, "mobility": 1, "accelerance": 2}


@dataclass(frozen=True)
class StabilisationOrder:
    """Physical poles (in band, Re < 0, zeta < max_damping) of one LSCF model order.

    frequency_hz, damping_ratio: shape (n_poles,); stable_frequency, stable: bool flags
    vs the previous order (frequency only / frequency and damping).
    """

    order: int
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    stable_frequency: np.ndarray
    stable: np.ndarray


@dataclass(frozen=True)
class ModalFit:
    """Result of :func:`fit_modes` (n_out responses, n_modes modes, SI units).

    Attributes:
        poles: lambda_r, shape (n_modes,), rad/s, sorted by frequency.
        residues: R_or (compliance residues, m/N/s), shape (n_out, n_modes).
        lower_residual: LR_o (1/kg), upper_residual: UR_o (m/N), shape (n_out,).
        drive_index: index of the driving-point response, or None.
        quantity: the FRF quantity fitted ("accelerance", "mobility", "compliance").
        band_hz: (f_lo, f_hi) of the fit.
        normalised_residual: ||W (H - H_fit)|| / ||W H|| over the band.
        n_stable_orders: number of model orders in which each mode was stable.
        stabilisation: the stabilisation diagram, one entry per model order.
        refined: whether the non-linear pole refinement was accepted.
        frequency_sd_hz, damping_ratio_sd: standard errors of f_n (Hz) and zeta, shape
            (n_modes,), from the refinement's Jacobian with each output's noise variance
            estimated from its residual (NaN without refinement). They are the random
            error only -- no leakage bias, no non-linearity -- and assume independent
            errors between frequency lines (true for H1 at 50 % Hann overlap, nearly).
    """

    poles: np.ndarray
    residues: np.ndarray
    lower_residual: np.ndarray
    upper_residual: np.ndarray
    drive_index: int | None
    quantity: str
    band_hz: tuple[float, float]
    normalised_residual: float
    n_stable_orders: np.ndarray
    stabilisation: tuple[StabilisationOrder, ...]
    refined: bool
    frequency_sd_hz: np.ndarray
    damping_ratio_sd: np.ndarray

    @property
    def n_modes(self) -> int:
        return int(self.poles.size)

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies |lambda| / 2 pi, shape (n_modes,), Hz."""
        return np.abs(self.poles) / (2 * np.pi)

    @property
    def damped_frequencies_hz(self) -> np.ndarray:
        return self.poles.imag / (2 * np.pi)

    @property
    def damping_ratios(self) -> np.ndarray:
        """Viscous damping ratios -Re lambda / |lambda|, shape (n_modes,)."""
        return -self.poles.real / np.abs(self.poles)

    @property
    def modal_constants(self) -> np.ndarray:
        """A_or = 2 i Im(lambda_r) R_or (= phi_or phi_pr, 1/kg), shape (n_out, n_modes)."""
        return 2j * self.poles.imag * self.residues

    @property
    def mode_shapes(self) -> np.ndarray:
        """Complex mode shapes at the measured points, shape (n_out, n_modes).

        Mass-normalised (1/sqrt(kg)) when ``drive_index`` is set, else 1 at the largest
        component of each mode.
        """
        A = self.modal_constants
        if A.size == 0:
            return A
        if self.drive_index is not None:
            return A / np.sqrt(A[self.drive_index])
        k = np.argmax(np.abs(A), axis=0)
        return A / A[k, np.arange(A.shape[1])]

    def synthesize(self, f_hz, quantity: str | None = None) -> np.ndarray:
        """The fitted FRF at f_hz (n_f,) Hz (f > 0), shape (n_out, n_f), in ``quantity``."""
        q = self.quantity if quantity is None else quantity
        if q not in QUANTITY_ORDER:
            raise ParameterError("quantity", "one of " + ", ".join(QUANTITY_ORDER), q)
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        cols = _basis(s, self.poles, 0)
        coef = np.concatenate([self.residues.real, self.residues.imag,
                               self.upper_residual[:, None], self.lower_residual[:, None]],
                              axis=1)
        return (coef @ cols.T) * s ** QUANTITY_ORDER[q]


def mac(phi_a, phi_b) -> np.ndarray:
    """Modal assurance criterion |phi_a^H phi_b|^2 / (|phi_a|^2 |phi_b|^2).

    phi_a (n, m_a), phi_b (n, m_b) (columns are modes) -> (m_a, m_b) in [0, 1].
    """
    a = np.asarray(phi_a, dtype=complex).reshape(np.shape(phi_a)[0], -1)
    b = np.asarray(phi_b, dtype=complex).reshape(np.shape(phi_b)[0], -1)
    num = np.abs(a.conj().T @ b) ** 2
    return num / np.outer(np.sum(np.abs(a) ** 2, 0), np.sum(np.abs(b) ** 2, 0))


# --- kernels --------------------------------------------------------------------------------

def _basis(s, poles, d):
    """Real-coefficient LSFD basis (n_f, 2 n_modes + 2): Re R, Im R, UR, LR columns."""
    s = s[:, None]
    lam = np.asarray(poles)[None, :]
    phi = 1.0 / (s - lam)
    psi = 1.0 / (s - np.conj(lam))
    q = s ** d
    return np.concatenate([(phi + psi) * q, 1j * (phi - psi) * q, q, q / s**2], axis=1)


def _lsfd(s, H, W, poles, d):
    """Weighted LSFD: coefficients (n_out, 2m + 2) and weighted residual (n_out, n_f)."""
    cols = _basis(s, poles, d)
    n_out = H.shape[0]
    coef = np.empty((n_out, cols.shape[1]))
    res = np.empty(H.shape, dtype=complex)
    for o in range(n_out):
        A = W[o][:, None] * cols
        b = W[o] * H[o]
        A_r = np.concatenate([A.real, A.imag])
        b_r = np.concatenate([b.real, b.imag])
        scale = np.linalg.norm(A_r, axis=0)
        scale[scale == 0] = 1.0
        c, *_ = np.linalg.lstsq(A_r / scale, b_r, rcond=None)
        coef[o] = c / scale
        res[o] = b - A @ coef[o]
    return coef, res


def _lscf_poles(omega, H, W, max_order, dt):
    """LSCF poles (rad/s) for orders 1..max_order: list of complex arrays."""
    z = np.exp(1j * omega * dt)
    Xb = z[:, None] ** np.arange(max_order + 1)[None, :]
    P = max_order + 1
    R = np.zeros((H.shape[0], P, P))
    S = np.zeros((H.shape[0], P, P))
    T = np.zeros((H.shape[0], P, P))
    for o in range(H.shape[0]):
        X = W[o][:, None] * Xb
        Y = -(H[o][:, None]) * X
        R[o] = (X.conj().T @ X).real
        S[o] = (X.conj().T @ Y).real
        T[o] = (Y.conj().T @ Y).real
    out = []
    for p in range(1, max_order + 1):
        M = np.zeros((p + 1, p + 1))
        for o in range(H.shape[0]):
            Ro, So = R[o, : p + 1, : p + 1], S[o, : p + 1, : p + 1]
            M += T[o, : p + 1, : p + 1] - So.T @ np.linalg.solve(Ro, So)
        try:
            alpha = np.linalg.solve(M[:p, :p], -M[:p, p])
        except np.linalg.LinAlgError:
            out.append(np.zeros(0, dtype=complex))
            continue
        roots = np.roots(np.concatenate(([1.0], alpha[::-1])))
        roots = roots[np.abs(roots) > 0]
        out.append(np.log(roots.astype(complex)) / dt)
    return out


def _physical(lam, f_lo, f_hi, max_damping):
    fn = np.abs(lam) / (2 * np.pi)
    zeta = -lam.real / np.maximum(np.abs(lam), np.finfo(float).tiny)
    keep = (lam.imag > 0) & (zeta > 0) & (zeta < max_damping) & (fn >= f_lo) & (fn <= f_hi)
    lam = lam[keep]
    return lam[np.argsort(np.abs(lam))]


def _stabilisation(pole_sets, orders, tol_f, tol_z):
    diagram = []
    prev = np.zeros(0, dtype=complex)
    for p, lam in zip(orders, pole_sets, strict=True):
        fn = np.abs(lam) / (2 * np.pi)
        zeta = -lam.real / np.abs(lam)
        st_f = np.zeros(lam.size, bool)
        st = np.zeros(lam.size, bool)
        if prev.size and lam.size:
            fp = np.abs(prev) / (2 * np.pi)
            zp = -prev.real / np.abs(prev)
            j = np.argmin(np.abs(fn[:, None] - fp[None, :]), axis=1)
            st_f = np.abs(fn - fp[j]) / fn < tol_f
            st = st_f & (np.abs(zeta - zp[j]) / zeta < tol_z)
        diagram.append(StabilisationOrder(p, fn, zeta, st_f, st))
        prev = lam
    return tuple(diagram)


def _cluster(pole_sets, diagram, tol):
    """Greedy clustering of stable poles across orders -> [(lambda, n_orders)], by count."""
    lam = np.concatenate([ps[d.stable] for ps, d in zip(pole_sets, diagram, strict=True)]
                         + [np.zeros(0, complex)])
    order = np.concatenate([np.full(int(d.stable.sum()), d.order) for d in diagram]
                           + [np.zeros(0, int)])
    if lam.size == 0:
        return []
    dist = np.abs(lam[:, None] - lam[None, :]) / np.abs(lam)[:, None]
    near = dist < tol
    free = np.ones(lam.size, bool)
    clusters = []
    while free.any():
        best, best_members, best_key = None, None, None
        for i in np.flatnonzero(free):
            cand = np.flatnonzero(near[i] & free)
            members = []
            for p in np.unique(order[cand]):
                c = cand[order[cand] == p]
                members.append(c[np.argmin(dist[i, c])])
            members = np.array(members)
            key = (members.size, -float(np.mean(dist[i, members])))
            if best_key is None or key > best_key:
                best, best_members, best_key = i, members, key
        rep = np.median(lam[best_members].real) + 1j * np.median(lam[best_members].imag)
        clusters.append((rep, int(best_members.size)))
        free[np.flatnonzero(near[best] & free)] = False
    clusters.sort(key=lambda c: -c[1])
    return clusters


def _participation(poles, coef, d):
    """Peak FRF of each mode (max over outputs of |A| w^d / (2 zeta w^2)), relative to the
    largest: a mode-selection measure independent of the fit band (n_modes,)."""
    m = poles.size
    A = 2j * poles.imag * (coef[:, :m] + 1j * coef[:, m:2 * m])
    wn = np.abs(poles)
    zeta = -poles.real / wn
    peak = np.max(np.abs(A), axis=0) * wn ** (d - 2) / (2 * zeta)
    return peak / peak.max()


def _refine(s, H, W, poles, d, max_damping):
    wn0 = np.abs(poles)
    z0 = -poles.real / wn0

    def to_poles(x):
        wn = wn0 * np.exp(x[: poles.size])
        z = x[poles.size:]
        return -z * wn + 1j * wn * np.sqrt(1 - z**2)

    def fun(x):
        _, r = _lsfd(s, H, W, to_poles(x), d)
        return np.concatenate([r.real.ravel(), r.imag.ravel()])

    lo = np.concatenate([np.full(poles.size, np.log(0.5)), np.full(poles.size, 1e-7)])
    hi = np.concatenate([np.full(poles.size, np.log(2.0)), np.full(poles.size, max_damping)])
    x0 = np.clip(np.concatenate([np.zeros(poles.size), z0]), lo, hi)
    sol = least_squares(fun, x0, bounds=(lo, hi), x_scale="jac", xtol=1e-12, ftol=1e-12,
                        gtol=1e-12, max_nfev=200 * (poles.size + 1))
    return to_poles(sol.x), _covariance(sol.jac, sol.fun, H.shape, poles.size)


def _covariance(J, r, shape, m):
    """Asymptotic covariance of x = (ln w_n, zeta) from the variable-projection Jacobian.

    The residual is stacked [Re r; Im r] with r of shape (n_out, n_f); each output gets
    its own noise variance s_o^2 = |r_o|^2 / (2 n_f - 2 m - 2) (its linear unknowns
    removed), and cov = (J^T S^-1 J)^-1 (Golub & Pereyra: the projected Jacobian gives
    the marginal covariance of the non-linear parameters).
    """
    n_out, n_f = shape
    rr = r.reshape(2, n_out, n_f)
    dof = max(2 * n_f - 2 * m - 2, 1)
    s2 = np.sum(rr**2, axis=(0, 2)) / dof
    w = 1.0 / np.sqrt(np.maximum(s2, np.finfo(float).tiny))
    Jw = J.reshape(2, n_out, n_f, -1) * w[None, :, None, None]
    Jw = Jw.reshape(-1, J.shape[1])
    return np.linalg.pinv(Jw.T @ Jw)


def _one_blas_thread():
    """Limit BLAS to one thread while fitting, when threadpoolctl is available.

    The fit makes many small dense products and least-squares solves; multi-threaded
    OpenBLAS spends more time synchronising threads than computing on these, and on a
    loaded machine it is 10-20 times slower. threadpoolctl comes with scikit-learn
    (a pysindy dependency); without it this is a no-op.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional speed-up only
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def fit_modes(
    f_hz,
    H,
    band_hz: tuple[float, float] | None = None,
    n_modes: int | None = None,
    max_order: int = 32,
    quantity: str = "accelerance",
    weights=None,
    drive_index: int | None = None,
    tol_frequency: float = 0.01,
    tol_damping: float = 0.05,
    max_damping: float = 0.3,
    min_stable_fraction: float = 0.25,
    min_participation: float = 0.01,
    refine: bool = True,
) -> ModalFit:
    """Curve-fit modes to FRFs of one drive point (LSCF + stabilisation + LSFD).

    Args:
        f_hz: frequencies, shape (n_f,), Hz.
        H: FRFs, shape (n_f,) or (n_out, n_f), in the unit of ``quantity``
            (accelerance m/s^2/N, mobility m/s/N, compliance m/N).
        band_hz: (f_lo, f_hi) fit band, Hz; default the whole f_hz range above 0.
        n_modes: number of modes to keep (the most persistent stable clusters); None:
            every cluster stable in >= min_stable_fraction of the orders (at least 3).
        max_order: highest LSCF model order (orders 1..max_order are computed).
        quantity: "accelerance", "mobility" or "compliance".
        weights: optional weights, shape (n_f,) or (n_out, n_f), e.g. 1 / h1_std;
            each output is further normalised by its weighted r.m.s.
        drive_index: which output is the driving point (mass-normalised shapes).
        tol_frequency, tol_damping: relative stability tolerances (1 %, 5 %).
        max_damping: poles with zeta >= max_damping are discarded as non-physical.
        min_stable_fraction: see n_modes.
        min_participation: with n_modes None, modes whose peak FRF (|A| w^d /
            (2 zeta w^2), max over outputs) is below this fraction of the largest mode's
            are dropped: they are stable but carry no response (e.g. the ghost one step
            away from a mode that too short a stepped-sine settle time leaves).
        refine: refine the poles by non-linear least squares on the LSFD residual.

    Returns:
        ModalFit (possibly with zero modes, when no pole is stable).
    """
    with _one_blas_thread():
        return _fit_modes(f_hz, H, band_hz, n_modes, max_order, quantity, weights,
                          drive_index, tol_frequency, tol_damping, max_damping,
                          min_stable_fraction, min_participation, refine)


def _fit_modes(f_hz, H, band_hz, n_modes, max_order, quantity, weights, drive_index,
               tol_frequency, tol_damping, max_damping, min_stable_fraction,
               min_participation, refine) -> ModalFit:
    if quantity not in QUANTITY_ORDER:
        raise ParameterError("quantity", "one of " + ", ".join(QUANTITY_ORDER), quantity)
    f = np.asarray(f_hz, dtype=float)
    H = np.asarray(H, dtype=complex)
    H2 = H.reshape(1, -1) if H.ndim == 1 else H
    if f.ndim != 1 or H2.ndim != 2 or H2.shape[1] != f.size:
        raise ParameterError("H", f"an array (n_f,) or (n_out, n_f) with n_f = {f.size}",
                             H.shape)
    try:
        lo, hi = ((float(f[f > 0].min()), float(f.max())) if band_hz is None
                  else (float(band_hz[0]), float(band_hz[1])))
    except (TypeError, ValueError, IndexError):
        raise ParameterError("band_hz", "a pair (f_lo, f_hi) in Hz", band_hz) from None
    if not 0 <= lo < hi:
        raise ParameterError("band_hz", "0 <= f_lo < f_hi (Hz)", band_hz)
    sel = (f >= lo) & (f <= hi) & (f > 0)
    if np.count_nonzero(sel) < 8:
        raise ParameterError("band_hz", "a band holding at least 8 frequency lines",
                             (lo, hi))
    if int(max_order) != max_order or max_order < 2:
        raise ParameterError("max_order", "an integer >= 2", max_order)
    if n_modes is not None and (int(n_modes) != n_modes or n_modes < 1):
        raise ParameterError("n_modes", "a positive integer or None", n_modes)
    if drive_index is not None and not 0 <= drive_index < H2.shape[0]:
        raise ParameterError("drive_index", f"an output index in [0, {H2.shape[0]})",
                             drive_index)
    fb, Hb = f[sel], H2[:, sel]
    if not np.all(np.isfinite(Hb)):
        raise ParameterError("H", f"finite values inside the band {lo}-{hi} Hz")
    if weights is None:
        W = np.ones(Hb.shape)
    else:
        W = np.broadcast_to(np.asarray(weights, dtype=float), H2.shape)[:, sel].copy()
        if not np.all(np.isfinite(W)) or np.any(W < 0):
            raise ParameterError("weights", "finite non-negative values")
    scale = np.sqrt(np.mean(np.abs(W * Hb) ** 2, axis=1, keepdims=True))
    if np.any(scale == 0):
        raise ParameterError("H", "no FRF (row) that is zero, or zero-weighted, over the "
                             "whole band", f"rows {np.flatnonzero(scale[:, 0] == 0).tolist()}")
    W /= scale
    d = QUANTITY_ORDER[quantity]
    omega = 2 * np.pi * fb
    s = 1j * omega
    dt = 1.0 / (2.0 * fb.max())
    orders = list(range(1, int(max_order) + 1))
    raw = _lscf_poles(omega, Hb, W, int(max_order), dt)
    pole_sets = [_physical(p, fb.min(), fb.max(), max_damping) for p in raw]
    diagram = _stabilisation(pole_sets, orders, tol_frequency, tol_damping)
    clusters = _cluster(pole_sets, diagram, tol_frequency)
    if n_modes is None:
        need = max(3, int(np.ceil(min_stable_fraction * len(orders))))
        clusters = [c for c in clusters if c[1] >= need]
    else:
        clusters = clusters[: int(n_modes)]
    poles = np.array([c[0] for c in clusters], dtype=complex)
    counts = np.array([c[1] for c in clusters], dtype=int)
    idx = np.argsort(np.abs(poles))
    poles, counts = poles[idx], counts[idx]

    norm = np.linalg.norm(W * Hb)
    coef, res = _lsfd(s, Hb, W, poles, d)
    if n_modes is None and poles.size > 1 and min_participation > 0:
        keep = _participation(poles, coef, d) >= min_participation
        poles, counts = poles[keep], counts[keep]
        coef, res = _lsfd(s, Hb, W, poles, d)
    nres = float(np.linalg.norm(res) / norm)
    refined = False
    f_sd = z_sd = np.full(poles.size, np.nan)
    if refine and poles.size:
        p2, cov = _refine(s, Hb, W, poles, d, max_damping)
        c2, r2 = _lsfd(s, Hb, W, p2, d)
        n2 = float(np.linalg.norm(r2) / norm)
        sep = np.abs(p2[:, None] - p2[None, :])
        distinct = np.all((sep > 1e-4 * np.abs(p2)[:, None]) | np.eye(p2.size, dtype=bool))
        if n2 <= nres and distinct:
            order_ = np.argsort(np.abs(p2))
            poles, counts, nres, refined = p2[order_], counts[order_], n2, True
            coef, _ = _lsfd(s, Hb, W, poles, d)
            var = np.diag(cov).reshape(2, -1)[:, order_]
            f_sd = np.abs(poles) / (2 * np.pi) * np.sqrt(var[0])
            z_sd = np.sqrt(var[1])
    m = poles.size
    return ModalFit(
        poles=poles,
        residues=coef[:, :m] + 1j * coef[:, m:2 * m],
        lower_residual=coef[:, 2 * m + 1],
        upper_residual=coef[:, 2 * m],
        drive_index=drive_index,
        quantity=quantity,
        band_hz=(float(lo), float(hi)),
        normalised_residual=nres,
        n_stable_orders=counts,
        stabilisation=diagram,
        refined=refined,
        frequency_sd_hz=f_sd,
        damping_ratio_sd=z_sd,
    )
