"""Mode-selective misfit on the m.d.o.f. rig: isolator or boundary (§6).

Part of :mod:`calib.discrepancy.signatures` (the physics of each signature is in
that package's docstring)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from sim.errors import ParameterError

from ._common import Z_CRIT, _Sig


@dataclass(frozen=True)
class ModeSelectiveMisfit(_Sig):
    """Per-mode frequency misfit of the m.d.o.f. rig and its isolator-explained part.

    Attributes (shape (n_levels, n_modes)): misfit (f_meas / f_model - 1), misfit_se;
    isolator_energy (e_r); dk_rel (n_levels,): the best isolator stiffness correction
    dk/k per level; unexplained: misfit - e_r dk_rel / 2; chi2, dof of the unexplained
    part; worst_mode: the mode with the largest unexplained |z| (0-based).
    """

    misfit: np.ndarray
    misfit_se: np.ndarray
    isolator_energy: np.ndarray
    dk_rel: np.ndarray
    unexplained: np.ndarray
    chi2: float
    dof: int
    worst_mode: int


def isolator_energy_fractions(structure, k_d: float, c: float = 0.0,
                              n_modes: int = 3) -> np.ndarray:
    """Share e_r of modal strain energy in the isolator, k_d (a.phi_r)^2 / phi_r^T K phi_r,
    of the first n_modes undamped modes of the rig with a linear isolator, shape (n_modes,)
    (so that d(omega_r^2) / omega_r^2 = e_r dk/k for a small change of k_d)."""
    from sim.beam.fe import with_linear_isolator

    M, _, K = with_linear_isolator(structure, k_d, c)
    lam, phi = scipy.linalg.eigh(K, M)
    a = structure.isolator_vector()
    e = k_d * (a @ phi[:, :n_modes]) ** 2 / np.einsum("ir,ij,jr->r", phi[:, :n_modes], K,
                                                       phi[:, :n_modes])
    return e


def mode_selective_misfit(f_meas, f_meas_se, f_model, isolator_energy, *,
                          z_crit: float = Z_CRIT) -> ModeSelectiveMisfit:
    """Mode-selective misfit signature (module docstring).

    Args:
        f_meas: measured natural frequencies, shape (n_levels, n_modes) (or (n_modes,)), Hz
            (e.g. ``ModalFit.frequencies_hz`` per level).
        f_meas_se: their standard errors (``ModalFit.frequency_sd_hz``), same shape, Hz.
        f_model: the calibrated model's frequencies, same shape, Hz.
        isolator_energy: e_r per mode, (n_modes,) or (n_levels, n_modes)
            (:func:`isolator_energy_fractions` of the model).

    The isolator-explained part per level is the weighted LS fit misfit_r ~ e_r s / 2
    (s = dk/k); the chi-square of what remains tests whether any isolator stiffness could
    explain the misfit pattern across modes.
    """
    fm = np.atleast_2d(np.asarray(f_meas, dtype=float))
    se = np.atleast_2d(np.asarray(f_meas_se, dtype=float))
    fp = np.atleast_2d(np.asarray(f_model, dtype=float))
    if fm.shape != fp.shape or se.shape != fm.shape:
        raise ParameterError("f_model", f"arrays of the shape of f_meas {fm.shape}",
                             (se.shape, fp.shape))
    if np.any(~(se > 0)):
        raise ParameterError("f_meas_se", "positive standard errors (Hz)")
    e = np.broadcast_to(np.asarray(isolator_energy, dtype=float), fm.shape)
    mis = fm / fp - 1.0
    mse = se / fp
    w = 1.0 / mse**2
    s = np.sum(w * e * mis, axis=1) / np.maximum(np.sum(w * e * e, axis=1), 1e-300) * 2.0
    un = mis - e * s[:, None] / 2.0
    z = un / mse
    chi2 = float(np.sum(z**2))
    dof = int(fm.size - fm.shape[0])
    worst = int(np.unravel_index(np.argmax(np.abs(z)), z.shape)[1])
    zmax = float(np.max(np.abs(z)))
    sig = zmax > z_crit and dof > 0
    if sig:
        text = (f"mode-selective misfit: mode {worst + 1} is off by "
                f"{100 * np.mean(un[:, worst]):+.2f} % beyond any isolator stiffness change "
                f"(isolator energy share {np.mean(e[:, worst]):.2f}): boundary / rig effect "
                "(clamp compliance), not the isolator")
        fam = "boundary"
    else:
        text = ("mode misfits follow the isolator's energy shares: an isolator stiffness "
                f"error (dk/k = {np.mean(s):+.3f}), no boundary signature")
        fam = None
    return ModeSelectiveMisfit(significance=zmax, significant=bool(sig), family=fam,
                               reading=text, misfit=mis, misfit_se=mse, isolator_energy=e,
                               dk_rel=s, unexplained=un, chi2=chi2, dof=dof,
                               worst_mode=worst)
