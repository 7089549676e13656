"""Result of the Gaussian equivalent linearisation: status codes, :class:`EquivalentLinear`."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

__all__ = ["LinStatus", "LIN_STATUS_MESSAGES", "EquivalentLinear"]


class LinStatus(IntEnum):
    """Outcome per (parameter set, level); integer codes a sampler can read."""

    OK = 0
    NOT_CONVERGED = 1
    NON_PHYSICAL = 2
    MULTIVALUED = 3
    INVALID_THETA = 4


LIN_STATUS_MESSAGES = {
    LinStatus.OK: "ok",
    LinStatus.NOT_CONVERGED: "the fixed-point iteration did not reach tol in max_iter "
    "(outputs are the last iterate)",
    LinStatus.NON_PHYSICAL: "non-physical linearised system: isolator static stiffness "
    "k_eq <= 0, an unstable (Re lambda >= 0) or non-finite system; sigma, f_n, zeta are 0",
    LinStatus.MULTIVALUED: "converged, but the elastic law's tangent dG/d(dx) <= 0 within "
    "multivalued_sigmas standard deviations of dx (Eq. 8 beyond |gamma|_m: a time "
    "simulation would fail)",
    LinStatus.INVALID_THETA: "theta outside the isolator's parameter bounds or NaN "
    "(isolator.validate_theta); outputs are 0",
}


@dataclass(frozen=True)
class EquivalentLinear:
    """Result of :func:`equivalent_linearization`; batch shape B = B_sets + B_levels.

    Attributes:
        k_eq: (B) memoryless isolator stiffness (N/m): LinearSpring k_d plus
            E[dx G_nl] / sigma_dx^2 of the stateless non-linear elements.
        c_eq: (B) memoryless isolator damping (N s/m), likewise with dv.
        k_static: (B) static isolator stiffness (N/m): k_eq plus the static stiffness of
            the linear elements with states (Maxwell: 0, fractional KV: k_f + ...).
        sigma_dx: (B) r.m.s. relative displacement across the isolator (m).
        sigma_dv: (B) r.m.s. relative velocity (m/s).
        f_n: (B + (n_modes,)) effective natural frequencies |lambda| / 2 pi (Hz).
        zeta: (B + (n_modes,)) effective damping ratios -Re lambda / |lambda|.
        residual_ratio: (B) r.m.s. of the linearisation residual G_nl - k_nl dx - c_nl dv
            over the r.m.s. of the equivalent isolator force k_eq dx + c_eq dv, under the
            Gaussian measure (0 for a linear isolator; a weak-non-linearity indicator).
        status: (B) int8 :class:`LinStatus`; iterations: (B) fixed-point iterations.
        level_rms_n: the force levels (N r.m.s.), shape B_levels; band_hz: (f_lo, f_hi).
        bw_k: (B + (n_h,)) k_bw (N/m) of each Bouc-Wen element (n_h of them, 0 for an
            isolator without); bw_c_e (1), bw_k_e (1/s): Wen's coefficients of its
            linearised state equation q' = C_e dv + K_e q (package doc). The element acts
            as the complex stiffness k_bw C_e i w / (i w - K_e)
            (:meth:`hysteretic_stiffness`), not included in k_eq / c_eq / k_static.
            Sets that are NON_PHYSICAL or INVALID_THETA have C_e = 0, K_e = -1 (no force).
    """

    k_eq: np.ndarray
    c_eq: np.ndarray
    k_static: np.ndarray
    sigma_dx: np.ndarray
    sigma_dv: np.ndarray
    f_n: np.ndarray
    zeta: np.ndarray
    residual_ratio: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    level_rms_n: np.ndarray
    band_hz: tuple[float, float]
    bw_k: np.ndarray | None = None
    bw_c_e: np.ndarray | None = None
    bw_k_e: np.ndarray | None = None

    @property
    def ok(self) -> np.ndarray:
        """True where status is OK."""
        return self.status == LinStatus.OK

    @property
    def converged(self) -> np.ndarray:
        """True where the iteration converged (OK or MULTIVALUED)."""
        return (self.status == LinStatus.OK) | (self.status == LinStatus.MULTIVALUED)

    def reliable(self, max_residual_ratio: float = 0.1) -> np.ndarray:
        """Converged sets whose Gaussian linearisation residual is small (package doc,
        limit 1): ``converged & (residual_ratio < max_residual_ratio)``, shape B."""
        return self.converged & (self.residual_ratio < max_residual_ratio)

    def status_names(self) -> np.ndarray:
        """The status names as a string array of shape B."""
        names = np.array([s.name for s in LinStatus])
        return names[self.status.astype(int)]

    def hysteretic_stiffness(self, f_hz) -> np.ndarray:
        """Complex stiffness (N/m) of the linearised Bouc-Wen elements, B + (n_f,).

        sum_h k_bw,h C_e,h i w / (i w - K_e,h) at w = 2 pi f_hz (Wen's method: the
        state z of q' = C_e dv + K_e q driven by dv = i w dx). Zero without Bouc-Wen.
        """
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        B = np.shape(self.k_eq)
        out = np.zeros(B + f.shape, dtype=complex)
        if self.bw_k is None or self.bw_k.shape[-1] == 0:
            return out
        iw = 2j * np.pi * f
        for h in range(self.bw_k.shape[-1]):
            kb, ce, ke = (a[..., h, None] for a in (self.bw_k, self.bw_c_e, self.bw_k_e))
            out = out + kb * ce * iw / (iw - ke)
        return out
