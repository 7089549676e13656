"""The linear s.d.o.f. rig of paper §4 (Fig. 2(c, d)): m1 on the isolator over a rigid base.

Equation of motion with the isolator's complex stiffness (``sim.rigs.SdofRig``):

.. math::  m_1 \\ddot x_1 + c \\dot x_1 + k_d (1 + i\\eta) x_1 = f_1

so the receptances are, with omega = 2 pi f (rad/s),

* compliance  H_c = X/F = 1 / (k_d (1 + i eta) - omega^2 m1 + i omega c)      (m/N)
* mobility    H_v = i omega H_c                                              (m/(N s))
* accelerance H_a = -omega^2 H_c  (the paper's H_11 of Fig. 6)               (1/kg)

The paper's effective physical properties (Table 2) follow from the effective modal
parameters f_n (Hz), zeta and the dynamic mass m_d (kg) read from the accelerance's mass
line: k_d = m_d (2 pi f_n)^2 and, in SI, c = 2 zeta m_d (2 pi f_n). (Table 2's printed c
column equals 2 zeta m_d f_n with f_n in Hz, a factor 2 pi below the SI coefficient; see
docs/paper-data.md.) beta = k_d / k_s is the dynamic-to-static stiffness ratio (§4).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from ._validate import as_param
from .errors import ParameterError
from .rigs import SdofRig

__all__ = [
    "QUANTITIES",
    "frf",
    "natural_frequency_hz",
    "damping_ratio",
    "effective_stiffness",
    "damping_coefficient",
    "dynamic_to_static_ratio",
    "dynamic_mass_from_accelerance",
    "asymptote_bias",
]

#: FRF quantity -> power p of (i omega) multiplying the compliance X/F.
QUANTITIES: dict[str, int] = {"compliance": 0, "mobility": 1, "accelerance": 2}

_TWO_PI = 2.0 * np.pi


def _rig(rig) -> SdofRig:
    if not isinstance(rig, SdofRig):
        raise ParameterError("rig", "an SdofRig (m1 on the isolator over a rigid base)",
                             type(rig).__name__)
    return rig


def _freq(f_hz, name="f_hz") -> np.ndarray:
    f = np.asarray(f_hz, dtype=float)
    if f.ndim > 1:
        raise ParameterError(name, "a scalar or 1-D array of frequencies in Hz", f.shape)
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ParameterError(name, "finite, non-negative frequencies in Hz")
    return f


def frf(rig: SdofRig, f_hz, quantity: str = "accelerance") -> np.ndarray:
    """Frequency response of m1 to the force f1 on m1 (paper §4, H_11).

    Args:
        rig: the s.d.o.f. rig; its parameters may be batches of shape B.
        f_hz: frequencies (Hz), shape (n_freq,) (or a scalar).
        quantity: "accelerance" (1/kg, X''/F), "mobility" (m/(N s), X'/F) or
            "compliance" (m/N, X/F).

    Returns:
        complex array of shape B + (n_freq,) (B + () for a scalar frequency).
    """
    rig = _rig(rig)
    if quantity not in QUANTITIES:
        raise ParameterError("quantity", "one of " + ", ".join(QUANTITIES), quantity)
    f = _freq(f_hz)
    w = _TWO_PI * f
    m = np.asarray(rig.m1, dtype=float)[..., None]
    k = np.asarray(rig.k_d, dtype=float)[..., None]
    c = np.asarray(rig.c, dtype=float)[..., None]
    eta = np.asarray(rig.eta, dtype=float)[..., None]
    wv = np.atleast_1d(w)
    dyn = k * (1.0 + 1j * eta) - wv**2 * m + 1j * wv * c
    H = (1j * wv) ** QUANTITIES[quantity] / dyn
    return H[..., 0] if f.ndim == 0 else H


def natural_frequency_hz(rig: SdofRig) -> float | np.ndarray:
    """Undamped natural frequency f_n = sqrt(k_d / m1) / (2 pi) (Hz), shape B."""
    rig = _rig(rig)
    return np.sqrt(np.asarray(rig.k_d) / np.asarray(rig.m1)) / _TWO_PI * 1.0


def damping_ratio(rig: SdofRig) -> float | np.ndarray:
    """Equivalent viscous damping ratio zeta = c / (2 sqrt(k_d m1)) + eta / 2, shape B.

    The viscous part is exact; the hysteretic part eta/2 is the viscous ratio with the
    same dissipation per cycle at resonance (the usual equivalence, exact at omega_n).
    """
    rig = _rig(rig)
    m, k = np.asarray(rig.m1), np.asarray(rig.k_d)
    return np.asarray(rig.c) / (2.0 * np.sqrt(k * m)) + 0.5 * np.asarray(rig.eta) * 1.0


def effective_stiffness(m_d, f_n_hz):
    """k_d = m_d (2 pi f_n)^2 (N/m): the effective dynamic stiffness of Table 2 (§4).

    Args:
        m_d: dynamic mass (kg), from the mass line of the accelerance.
        f_n_hz: effective natural frequency (Hz). Both broadcast (batch B).
    """
    m = as_param("m_d", m_d, unit="kg")
    f = as_param("f_n_hz", f_n_hz, unit="Hz")
    return m * (_TWO_PI * f) ** 2


def damping_coefficient(m_d, f_n_hz, zeta):
    """SI viscous damping coefficient c = 2 zeta m_d (2 pi f_n) (N s/m).

    Note: Table 2's printed c column is 2 zeta m_d f_n with f_n in Hz, i.e. this value
    divided by 2 pi (docs/paper-data.md).
    """
    m = as_param("m_d", m_d, unit="kg")
    f = as_param("f_n_hz", f_n_hz, unit="Hz")
    z = as_param("zeta", zeta, allow_zero=True)
    return 2.0 * z * m * (_TWO_PI * f)


def dynamic_to_static_ratio(k_d, k_s):
    """beta = k_d / k_s (1): dynamic over static stiffness (§4, Fig. 7).

    k_s is the slope k_1 of the line through the origin Xi_{1,1} (``sim.static``).
    """
    return as_param("k_d", k_d, unit="N/m") / as_param("k_s", k_s, unit="N/m")


def asymptote_bias(f_hz, f_n_hz, zeta) -> float:
    """Leading-order relative bias of the asymptote (mass-line) estimate of m_d.

    The apparent mass of the s.d.o.f. accelerance is exactly
    1/H_a = m - k/omega^2 - i c/omega, so |1/H_a| = m |1 - r^-2 - 2 i zeta r^-1| with
    r = f / f_n, and averaging |1/H_a| over a band well above resonance gives

        E[m_asym] / m - 1 = -(1 - 2 zeta^2) < r^-2 > + O(r^-4)  (an underestimate).

    Args:
        f_hz: the frequencies averaged (Hz), shape (n_freq,).
        f_n_hz: natural frequency (Hz); zeta: damping ratio.
    """
    f = _freq(f_hz)
    fn = as_param("f_n_hz", f_n_hz, unit="Hz")
    z = as_param("zeta", zeta, allow_zero=True)
    return float(-(1.0 - 2.0 * z**2) * np.mean((fn / f) ** 2))


def dynamic_mass_from_accelerance(f_hz, H, f_min_hz, method: str = "fit"):
    """Dynamic mass m_d (kg) from the mass line of an accelerance (paper §4).

    Well above resonance the s.d.o.f. accelerance tends to 1/m. Two estimators on the
    band f >= f_min_hz:

    * ``"fit"`` (default): least-squares fit of the complete s.d.o.f. model
      H_a = -omega^2 / (k - omega^2 m + i omega c) to the band -- first the weighted
      linear solve of the exactly linear apparent-mass form
      1/H_a = m - k/omega^2 - i c/omega (weights |H|^2, so that residuals are those of
      H_a to first order), then a Gauss-Newton refinement on H_a itself. Unbiased for
      s.d.o.f. data: noise-free data return m to rounding. Needs complex H; for
      magnitude-only data (real H >= 0) the model |H_a| is fitted instead.
    * ``"asymptote"``: m = mean(1 / |H|) over the band. Biased low by
      (1 - 2 zeta^2) <(f_n / f)^2> to leading order (:func:`asymptote_bias`): for
      f_n = 39 Hz and a 300-1000 Hz band about -0.5 %.

    Args:
        f_hz: frequencies (Hz), shape (n_freq,).
        H: accelerance (1/kg), shape B + (n_freq,), complex (or real magnitudes).
        f_min_hz: lower edge of the mass-line band (Hz); choose it several times f_n.
        method: "fit" or "asymptote".

    Returns:
        m_d (kg), shape B.
    """
    if method not in ("fit", "asymptote"):
        raise ParameterError("method", "'fit' or 'asymptote'", method)
    f = _freq(f_hz)
    if f.ndim != 1:
        raise ParameterError("f_hz", "a 1-D array of frequencies in Hz", f.shape)
    H = np.asarray(H)
    if H.shape[-1:] != f.shape:
        raise ParameterError("H", f"an accelerance of shape B + ({f.size},)", H.shape)
    if not np.all(np.isfinite(H)):
        raise ParameterError("H", "finite accelerance values (1/kg)")
    fmin = as_param("f_min_hz", f_min_hz, unit="Hz")
    band = f >= fmin
    if np.count_nonzero(band) < 4:
        raise ParameterError("f_min_hz", f"a band f >= f_min_hz with at least 4 of the "
                             f"given frequencies (max {f.max()} Hz)", fmin)
    w = _TWO_PI * f[band]
    Hb = H[..., band]
    magnitude_only = not np.iscomplexobj(Hb)
    if magnitude_only and np.any(Hb <= 0):
        raise ParameterError("H", "complex accelerance, or positive magnitudes |H|")
    flat = Hb.reshape(-1, Hb.shape[-1])
    if method == "asymptote":
        out = np.mean(1.0 / np.abs(flat), axis=-1)
    else:
        out = np.array([_fit_one(w, h, magnitude_only) for h in flat])
    out = out.reshape(Hb.shape[:-1])
    return float(out) if out.ndim == 0 else out


def _fit_one(w: np.ndarray, h: np.ndarray, magnitude_only: bool) -> float:
    """Least-squares s.d.o.f. accelerance fit on one band; returns m (kg)."""
    if magnitude_only:
        # linear start from |1/H|^2 = (m - k/w^2)^2 + (c/w)^2 ~ m^2 - 2 m k / w^2 + ...
        m0 = float(np.mean(1.0 / h))
        k0 = max(float(np.median((m0 - 1.0 / h) * w**2)), 0.0)
        p0 = np.array([m0, k0, 0.0])

        def resid(p):
            m, k, c = p
            return (w**2 / np.hypot(k - w**2 * m, w * c) - h) * m0
    else:
        # weighted linear LS on the apparent mass 1/H = m - k/w^2 - i c/w
        g = 1.0 / h
        wt = np.abs(h)
        A = np.concatenate([
            np.column_stack([np.ones_like(w), -1.0 / w**2, np.zeros_like(w)]),
            np.column_stack([np.zeros_like(w), np.zeros_like(w), -1.0 / w]),
        ]) * np.concatenate([wt, wt])[:, None] ** 2
        rhs = np.concatenate([g.real, g.imag]) * np.concatenate([wt, wt]) ** 2
        p0 = np.linalg.lstsq(A, rhs, rcond=None)[0]
        m0 = p0[0]

        def resid(p):
            m, k, c = p
            r = -(w**2) / (k - w**2 * m + 1j * w * c) - h
            return np.concatenate([r.real, r.imag]) * m0
    scale = np.array([abs(p0[0]), max(abs(p0[1]), 1.0), max(abs(p0[2]), 1e-3)])
    sol = least_squares(resid, p0, x_scale=scale, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    return float(sol.x[0])
