"""Local identifiability before sampling: Fisher information of the predicted observables.

At a point theta* (the MAP), with predictions mu_i(theta) and total sd s_i (measurement and
model error), the Gaussian likelihood's Fisher information is F = J^T J with the
sensitivity matrix J_ij = (d mu_i / d theta_j) / s_i (central finite differences).
Working in prior-scaled co-ordinates u_j = theta_j / p_j (p_j the prior sd of parameter
j), F_u = D F D, D = diag(p):

* eigen-decomposition F_u = sum_k lambda_k v_k v_k^T: a direction with lambda_k < 1 is
  constrained *less by the data than by the prior* (near-zero information); the numerical
  rank counts lambda_k > 1e-10 lambda_max;
* per parameter: the data/prior information ratio F_u,jj and the relative local posterior
  sd sqrt((F_u + I)^-1)_jj (prior as a unit-precision Gaussian): ~1 means "the prior";
* collinearity: the correlation matrix of (F_u + I)^-1; |r| > ``corr_max`` pairs trade off
  (e.g. alpha and gamma of Eq. 8 on a narrow level range: only the product of gamma and
  sigma^(alpha-1) at the levels tested is seen).

Model-error scales (they change s_i, not mu_i) are not part of J.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

__all__ = ["IdentifiabilityReport", "IsocalIdentifiabilityWarning", "fisher_identifiability"]


class IsocalIdentifiabilityWarning(UserWarning):
    """A parameter or a direction of parameters is (locally) not identified by the data."""


@dataclass
class IdentifiabilityReport:
    """Result of :func:`fisher_identifiability` (see module docstring).

    Attributes:
        names: physics parameters analysed; theta: (n,) the point (SI).
        fisher_scaled: (n, n) prior-scaled Fisher information F_u.
        eigenvalues: (n,) ascending; eigenvectors: (n, n) columns.
        rank: numerical rank; info_ratio: (n,) F_u,jj.
        relative_sd: (n,) local posterior sd / prior sd.
        correlation: (n, n) local posterior correlation.
        weak: names with relative_sd > ``weak_sd`` (data add little to the prior).
        collinear: [(name_a, name_b, r)] pairs with |r| > corr_max.
        weak_directions: [{eigenvalue, vector {name: component}}] with eigenvalue < 1.
        warnings: human-readable messages (also emitted as a warning).
    """

    names: tuple[str, ...]
    theta: np.ndarray
    fisher_scaled: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    rank: int
    info_ratio: np.ndarray
    relative_sd: np.ndarray
    correlation: np.ndarray
    weak: list = field(default_factory=list)
    collinear: list = field(default_factory=list)
    weak_directions: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"parameters": list(self.names),
                "at": {n: float(v) for n, v in zip(self.names, self.theta, strict=True)},
                "rank": int(self.rank), "n_parameters": len(self.names),
                "eigenvalues_prior_scaled": [float(x) for x in self.eigenvalues],
                "info_ratio": {n: float(v) for n, v in zip(self.names, self.info_ratio,
                                                           strict=True)},
                "relative_sd": {n: float(v) for n, v in zip(self.names, self.relative_sd,
                                                            strict=True)},
                "correlation": self.correlation.tolist(),
                "weak": list(self.weak),
                "collinear": [[a, b, float(r)] for a, b, r in self.collinear],
                "weak_directions": self.weak_directions, "warnings": list(self.warnings)}


def fisher_identifiability(likelihood, space, theta, *, names=None, rel_step=1e-4,
                           weak_sd=0.5, corr_max=0.95, warn=True) -> IdentifiabilityReport:
    """Fisher-information identifiability of the free parameters at ``theta``.

    Args:
        likelihood: a likelihood with ``predict_mean(theta_full) -> ({obs: (N, n)}, ok)``
            and ``_sds(theta_full) -> {obs: (N, n)}`` (``ModalTableLikelihood``).
        space: the :class:`calib.space.ParameterSpace`; theta: (n_free,) point (SI).
        names: parameters to analyse (default: free ones that are not ``sigma_*_model``).
        rel_step: finite-difference step relative to max(|theta_j|, 1e-3 prior sd).
        weak_sd: relative_sd above which a parameter is reported weak.
        corr_max: |correlation| above which a pair is reported collinear.
        warn: emit an :class:`IsocalIdentifiabilityWarning` when anything is found.
    """
    theta = np.asarray(theta, float)
    if names is None:
        names = [n for n in space.names if not (n.startswith("sigma_") and
                                                n.endswith("_model"))]
    cols = [space.index(n) for n in names]
    perm = np.array([space.order.index(n) for n in likelihood.param_names])
    psd = np.array([space.priors[j].std for j in cols])
    lo, hi = space.bounds[cols].T
    h = rel_step * np.maximum(np.abs(theta[cols]), 1e-3 * psd)
    pts = [theta]
    for jj, j in enumerate(cols):
        for s in (+1, -1):
            t = theta.copy()
            t[j] = np.clip(theta[j] + s * h[jj], lo[jj], hi[jj])
            pts.append(t)
    P = np.array(pts)
    full = space.full_theta(P)[:, perm]
    mu, ok = likelihood.predict_mean(full)
    sd = likelihood._sds(full[:1])
    y = np.concatenate([mu[k] / sd[k] for k in mu], axis=1)  # (1 + 2n, n_obs)
    n = len(cols)
    J = np.zeros((y.shape[1], n))
    for jj, j in enumerate(cols):
        dp = P[1 + 2 * jj, j] - P[2 + 2 * jj, j]
        J[:, jj] = (y[1 + 2 * jj] - y[2 + 2 * jj]) / dp if dp > 0 else 0.0
    msgs = []
    if not np.all(ok):
        msgs.append("the model is invalid next to the point analysed (a boundary of the "
                    "valid region): sensitivities there are unreliable")
        J = np.nan_to_num(J)
    Fu = (J * psd).T @ (J * psd)
    lam, V = np.linalg.eigh(Fu)
    rank = int(np.sum(lam > 1e-10 * max(lam.max(), 1e-300)))
    cov = np.linalg.inv(Fu + np.eye(n))
    rsd = np.sqrt(np.diag(cov))
    corr = cov / np.outer(rsd, rsd)
    weak = [nm for nm, r in zip(names, rsd, strict=True) if r > weak_sd]
    coll = [(names[a], names[b], float(corr[a, b])) for a in range(n) for b in range(a + 1, n)
            if abs(corr[a, b]) > corr_max]
    wdir = [{"eigenvalue": float(lam[k]),
             "vector": {nm: float(V[i, k]) for i, nm in enumerate(names)}}
            for k in range(n) if lam[k] < 1.0]
    if weak:
        msgs.append("weakly identified (local posterior sd > "
                    f"{weak_sd:g} x prior sd): " + ", ".join(
                        f"{nm} ({r:.2f})" for nm, r in zip(names, rsd, strict=True)
                        if nm in weak))
    if coll:
        msgs.append("collinear (trade off; |corr| > " f"{corr_max:g}): " + ", ".join(
            f"{a}-{b} ({r:+.3f})" for a, b, r in coll))
    if rank < n:
        msgs.append(f"sensitivity rank {rank} < {n} parameters")
    for w in wdir:
        comp = ", ".join(f"{k} {v:+.2f}" for k, v in w["vector"].items() if abs(v) > 0.1)
        msgs.append(f"direction with less information than the prior (eigenvalue "
                    f"{w['eigenvalue']:.3g}): {comp}")
    rep = IdentifiabilityReport(names=tuple(names), theta=theta[cols], fisher_scaled=Fu,
                                eigenvalues=lam, eigenvectors=V, rank=rank,
                                info_ratio=np.diag(Fu).copy(), relative_sd=rsd,
                                correlation=corr, weak=weak, collinear=coll,
                                weak_directions=wdir, warnings=msgs)
    if warn and msgs:
        warnings.warn("identifiability at the MAP:\n  - " + "\n  - ".join(msgs),
                      IsocalIdentifiabilityWarning, stacklevel=2)
    return rep
