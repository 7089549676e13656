"""Linear solutions of a LinearStructure with a linear isolator (paper Eq. 7, a_j y_j = 0).

Generic over :class:`sim.structure.LinearStructure` (the FE model of the m.d.o.f. rig, the
s.d.o.f. rig...), vectorised over the batch shape B of the matrices and of k_d, c, eta.
Re-exported by :mod:`sim.beam.fe`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .._validate import as_param
from ..errors import ParameterError
from ..structure import LinearStructure

__all__ = ["with_linear_isolator", "natural_frequencies", "mode_shapes", "frf"]

_QUANTITIES = {"receptance": 0, "displacement": 0, "mobility": 1, "velocity": 1,
               "accelerance": 2, "acceleration": 2}


def with_linear_isolator(structure: LinearStructure, k_d, c=0.0):
    """Full M, C, K (shape B + (n, n)) of the rig with the linear isolator (Eq. 7, a_j = 0).

    K + k_d a a^T and C + c a a^T with a the isolator vector (+1 at m1, -1 at the beam
    DOF at a); k_d (N/m) and c (N s/m) broadcast against the structure's batch shape.
    """
    k = np.asarray(as_param("k_d", k_d, unit="N/m", allow_zero=True))
    cc = np.asarray(as_param("c", c, unit="N s/m", allow_zero=True))
    v = structure.isolator_vector()
    aa = np.outer(v, v)
    n = structure.n_dof
    B = np.broadcast_shapes(structure.batch_shape, k.shape, cc.shape)
    M = np.broadcast_to(structure.M, B + (n, n)).copy()
    K = np.broadcast_to(structure.K + k[..., None, None] * aa, B + (n, n)).copy()
    C = np.broadcast_to(structure.C + cc[..., None, None] * aa, B + (n, n)).copy()
    return M, C, K


def _n_modes(n_modes, n):
    if n_modes is None:
        return n
    if not isinstance(n_modes, int | np.integer) or not 1 <= n_modes <= n:
        raise ParameterError("n_modes", f"an integer in [1, {n}] (the model's DOF count)",
                             n_modes)
    return int(n_modes)


def natural_frequencies(structure: LinearStructure, k_d, n_modes: int | None = None):
    """Undamped natural frequencies (Hz) of the rig with a linear isolator k_d (N/m).

    Solves the generalized symmetric eigenproblem K x = w^2 M x (scipy.linalg.eigh, batched)
    for the lowest ``n_modes`` (default all). Returns shape B + (n_modes,), ascending;
    rigid-body modes give 0.
    """
    M, _, K = with_linear_isolator(structure, k_d)
    m = _n_modes(n_modes, structure.n_dof)
    lam = scipy.linalg.eigh(K, M, eigvals_only=True, subset_by_index=[0, m - 1])
    return np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi)


def mode_shapes(structure: LinearStructure, k_d, n_modes: int | None = None):
    """Natural frequencies (Hz, B + (m,)) and mass-normalised mode shapes (B + (n, m)).

    Phi^T M Phi = I; each column's largest-magnitude entry is positive (deterministic sign).
    """
    M, _, K = with_linear_isolator(structure, k_d)
    m = _n_modes(n_modes, structure.n_dof)
    lam, phi = scipy.linalg.eigh(K, M, subset_by_index=[0, m - 1])
    idx = np.argmax(np.abs(phi), axis=-2)[..., None, :]
    phi = phi * np.sign(np.take_along_axis(phi, idx, axis=-2))
    return np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi), phi


def _dof_index(structure, dof, name):
    if isinstance(dof, str):
        if dof not in structure.dofs:
            raise ParameterError(name, "a DOF name of the structure (" +
                                 ", ".join(structure.dofs[:4]) + ", ...)", dof)
        return structure.dofs.index(dof)
    if isinstance(dof, int | np.integer) and 0 <= dof < structure.n_dof:
        return int(dof)
    raise ParameterError(name, f"a DOF name or an index in [0, {structure.n_dof})", dof)


def frf(structure: LinearStructure, k_d, c, f_hz, response_dof, drive_dof=None, *,
        quantity: str = "receptance", eta=0.0, max_elements: int = 2**18):
    """Frequency response of the rig with a linear isolator, by direct solution.

    For each frequency f (Hz), w = 2 pi f, solves
    (K + k_d (1 + i eta) a a^T - w^2 M + i w (C + c a a^T)) x = e_drive and returns the
    response entry: receptance x (m/N, the paper's dynamic compliance), mobility i w x
    (m/(N s)) or accelerance -w^2 x (m/(N s^2)).

    Args:
        structure: LinearStructure (e.g. from :func:`mdof_structure`).
        k_d, c, eta: isolator stiffness (N/m), viscous damping (N s/m), loss factor (1);
            broadcast with the structure's batch shape.
        f_hz: frequencies (Hz), shape (n_freq,).
        response_dof: DOF name or index, or a sequence of them.
        drive_dof: DOF name or index of the force (default ``structure.drive``, m1).
        quantity: ``"receptance"``, ``"mobility"`` or ``"accelerance"``.
        max_elements: memory cap on the batched dynamic-stiffness array (frequency chunks).

    Returns:
        complex array B + (n_freq,), or B + (n_resp, n_freq) for a sequence of responses.
    """
    if quantity not in _QUANTITIES:
        raise ParameterError("quantity", "one of " + ", ".join(_QUANTITIES), quantity)
    f = np.asarray(f_hz, dtype=float)
    if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ParameterError("f_hz", "a 1-D array of non-negative frequencies in Hz", f_hz)
    single = isinstance(response_dof, str | int | np.integer)
    resp = [_dof_index(structure, r, "response_dof")
            for r in ([response_dof] if single else response_dof)]
    d = structure.drive if drive_dof is None else _dof_index(structure, drive_dof, "drive_dof")
    e = np.asarray(as_param("eta", eta, allow_zero=True))
    M, C, K = with_linear_isolator(structure, k_d, c)
    v = structure.isolator_vector()
    kh = np.asarray(k_d, dtype=float) * e
    Kc = K + 1j * kh[..., None, None] * np.outer(v, v)
    B = np.broadcast_shapes(M.shape[:-2], Kc.shape[:-2])
    n = structure.n_dof
    M, C, Kc = (np.broadcast_to(A, B + (n, n)) for A in (M, C, Kc))
    w = 2 * np.pi * f
    rhs = np.zeros((n, 1))
    rhs[d, 0] = 1.0
    chunk = max(1, int(max_elements // max(1, int(np.prod(B)) * n * n)))
    out = np.empty(B + (len(resp), f.size), dtype=complex)
    for s in range(0, f.size, chunk):
        ws = w[s:s + chunk]
        Z = (Kc[..., None, :, :] - (ws**2)[:, None, None] * M[..., None, :, :]
             + 1j * ws[:, None, None] * C[..., None, :, :])
        try:
            x = np.linalg.solve(Z, np.broadcast_to(rhs, Z.shape[:-1] + (1,)))[..., 0]
        except np.linalg.LinAlgError:
            raise ParameterError("f_hz", "frequencies where the dynamic stiffness is "
                                 "non-singular (a free rig at 0 Hz, or an undamped rig "
                                 "exactly at resonance, is singular)") from None
        out[..., s:s + chunk] = np.moveaxis(x[..., resp], -1, -2) * (1j * ws) ** \
            _QUANTITIES[quantity]
    return out[..., 0, :] if single else out
