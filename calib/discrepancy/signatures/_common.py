"""Shared pieces of the signatures: input checks, block bootstrap, weighted slope."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.errors import ParameterError
from sim.measure.restoring_force import as_runs as _runs  # noqa: F401 (the signatures import it)

#: default significance threshold (|z|).
Z_CRIT = 3.0


def _models(runs, G_model):
    if G_model is None:
        return [np.zeros_like(r.G) for r in runs]
    G_model = [np.asarray(g, dtype=float) for g in G_model]
    if len(G_model) != len(runs) or any(g.shape != r.G.shape
                                        for g, r in zip(G_model, runs, strict=True)):
        raise ParameterError("G_model", "one (n,) array per run, each of the run's length")
    return G_model


def _usable(runs, G_model, max_noise_ratio):
    """Runs (and their model forces) with sigma_dx / x_rms <= max_noise_ratio (unknown
    noise: kept)."""
    keep = [i for i, r in enumerate(runs) if not r.noise_ratio > max_noise_ratio]
    if not keep:
        raise ParameterError("samples", f"at least one run with sigma_dx / x_rms <= "
                             f"{max_noise_ratio} (displacements noise-dominated)")
    if G_model is not None:
        G_model = list(G_model)
        if len(G_model) == len(runs):  # else: _models reports the mismatch
            G_model = [G_model[i] for i in keep]
    return [runs[i] for i in keep], G_model


def _blocks(mask: np.ndarray, n_blocks: int) -> list[np.ndarray]:
    if int(n_blocks) != n_blocks or n_blocks < 4:
        raise ParameterError("n_blocks", "an integer >= 4", n_blocks)
    idx = np.flatnonzero(mask)
    return np.array_split(idx, int(n_blocks))


def _wls_slope(x, y, se):
    """Weighted LS y = a + b x; returns (b, se_b) (se scaled by sqrt(chi2/dof) if > 1)."""
    x, y, se = (np.asarray(v, dtype=float) for v in (x, y, se))
    w = 1.0 / np.maximum(se, 1e-300) ** 2
    A = np.column_stack([np.ones_like(x), x])
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    beta = cov @ (A.T @ (w * y))
    dof = max(1, x.size - 2)
    chi2 = float(np.sum(w * (y - A @ beta) ** 2)) / dof
    return float(beta[1]), float(np.sqrt(cov[1, 1] * max(1.0, chi2)))


@dataclass(frozen=True)
class _Sig:
    significance: float
    significant: bool
    family: str | None
    reading: str


def _kc(dx, dv, G):
    (k, c), *_ = np.linalg.lstsq(np.column_stack([dx, dv]), G, rcond=None)
    return k, c
