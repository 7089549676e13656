"""Term search: which physically named force term is missing from a calibrated model?

Given reconstructed restoring forces (:mod:`sim.measure.restoring_force`) of one or
more runs and a calibrated model (an ``Isolator`` + theta, or its force G_model along the
measured motion), the *residual force*

    r = G - W[G_model]                                     (W: the runs' band window)

is regressed on a library of candidate terms, one or more per family of
``sim.effects.EFFECTS`` (the physical reading of each term is the effect it comes from):

=======================  ==============================  ==================================
term                     family                          effect (parameter from coef xi)
=======================  ==============================  ==================================
dx|dx|^(alpha-1)         power_stiffness (odd, Eq. 8)    power_law_stiffness (gamma = -xi)
  alpha = 1.5, 2, 3
dx^2                     asymmetric_stiffness            polynomial_stiffness (k2 = xi)
dv|dv|                   nonlinear_damping               quadratic_damping (c2 = xi)
dv^3                     nonlinear_damping               cubic_damping (c3 = xi)
tanh(dv / v_eps)         friction (Coulomb)              coulomb_friction (F_c = xi)
  v_eps = 0.02, 0.2 v_s
z_bw(z_max)              hysteresis                      bouc_wen (k_bw = xi, n = 1,
  z_max = 0.3, 1 x_s                                       beta = gamma_bw = 1/(2 z_max))
dx - q_tau               viscoelastic (Maxwell branch)   maxwell (k_m = xi, c_m = xi tau)
  f_c = 1/(2 pi tau) =
  f_ref x (1/4 .. 4)
=======================  ==============================  ==================================

x_s, v_s are the pooled r.m.s. of dx and dv, f_ref = v_s / (2 pi x_s) the r.m.s. frequency
of the motion. State-carrying terms are computed along the measured motion: the Maxwell
branch dx - q, dq/dt = (dx - q)/tau, as the first-order high-pass filter
i w tau / (1 + i w tau) of dx (exact on the band-limited record); the hysteretic proxy z_bw
by integrating the Bouc-Wen ODE (A = 1, n = 1, beta = gamma_bw) at those nominal
parameters along (dx, dv) (:func:`sim.integrate.simulate_component`, RK4).

Regression. Every non-linear feature is passed through the same band window W as G and
restricted to the valid samples, so both sides see the same band (the Maxwell branch, a
linear filter of dx = W x, commutes with W and is not windowed again). The linear terms
dx, dv are always in the model (the calibrated k_d, c re-adjust when a term is added): by
the Frisch-Waugh-Lovell theorem the features and r are projected onto the orthogonal
complement of span(dx, dv) (pooled over runs) and the sparse regression runs on the
projections, which gives the same coefficients as the joint regression with dx, dv free.
Scaling: each projected feature is divided by its r.m.s. and r by the r.m.s. of the
measured G, so a scaled coefficient is the share of the isolator's force r.m.s. that the
term carries and one threshold (``threshold``, default 0.3 %) serves terms that differ by
orders of magnitude in SI units. Sparse fit: sequentially thresholded least squares,
``pysindy.STLSQ`` (unbiased refit on the support).

Default method: ``method="stability"`` -- stability selection on the whitened
frequency-domain equation error (:mod:`.term_stability`, docs/term-search.md); the
time-domain STLSQ + block bootstrap described below is ``method="bootstrap"``.

Bootstrap probabilities. Residual forces are autocorrelated, so the ensemble is a *moving
block bootstrap* over blocks of ``block_s`` seconds (default 8 periods of f_ref), with a
seeded ``numpy.random.Generator`` -- ``pysindy.EnsembleOptimizer``'s bagging resamples
single samples (i.i.d.) with the global NumPy RNG, which would overstate the evidence for
autocorrelated records and break reproducibility. The inclusion probability of a term is
the fraction of resamples in which it is selected; of a family, the fraction in which any
of its terms is. Terms are ranked by inclusion probability, then by |scaled coefficient|.
A term is *selected* when its probability is >= ``inclusion_threshold`` (default 0.8).
Coefficients (SI) are from the fit on all data.

Limits. Terms of different families can be near-collinear for some motions (e.g. the
Bouc-Wen proxy with small z_max and Coulomb friction: as z_max -> 0 the hysteresis *is*
friction); the reading then names both families with their probabilities.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from sim.errors import ParameterError
from sim.jit import cached_njit
from sim.measure.restoring_force import RestoringForce
from sim.measure.restoring_force import as_runs as _runs

__all__ = [
    "FAMILY_EFFECTS",
    "FAMILY_READINGS",
    "CandidateTerm",
    "TermResult",
    "TermSearch",
    "candidate_terms",
    "fit_linear_baseline",
    "model_force",
    "term_search",
]

#: family -> registry names of sim.effects.EFFECTS that produce such a term.
FAMILY_EFFECTS: dict[str, tuple[str, ...]] = {
    "power_stiffness": ("power_law_stiffness", "polynomial_stiffness"),
    "asymmetric_stiffness": ("polynomial_stiffness",),
    "nonlinear_damping": ("cubic_damping", "quadratic_damping", "power_damping"),
    "friction": ("coulomb_friction", "berg_friction"),
    "hysteresis": ("bouc_wen", "berg_friction"),
    "viscoelastic": ("maxwell", "prony_series", "fractional_kelvin_voigt"),
}

#: family -> one-line physical reading.
FAMILY_READINGS: dict[str, str] = {
    "power_stiffness": "symmetric non-linear elastic force (Eq. 8 power law / cubic)",
    "asymmetric_stiffness": "tension/compression asymmetric stiffness (quadratic term)",
    "nonlinear_damping": "non-linear (velocity-power) damping: cubic or quadratic",
    "friction": "Coulomb-type friction: a force of constant magnitude opposing the velocity",
    "hysteresis": "rate-independent hysteresis (Bouc-Wen / Berg friction)",
    "viscoelastic": "frequency-dependent stiffness (Maxwell branch, viscoelastic relaxation)",
}


@dataclass(frozen=True)
class CandidateTerm:
    """One library term.

    Attributes:
        name: short formula, e.g. "dx|dx|^1" or "maxwell(tau=2.1 ms)".
        family: key of ``FAMILY_EFFECTS``.
        effect: the registry effect the coefficient parameterises.
        config: settings of the term (alpha, v_eps m/s, z_max m, tau s).
    """

    name: str
    family: str
    effect: str
    config: dict = field(default_factory=dict)

    def parameters(self, xi: float) -> dict[str, float]:
        """Initial parameter values of ``effect`` for a coefficient xi (SI)."""
        c = self.config
        if self.effect == "power_law_stiffness":
            return {"alpha": c["alpha"], "gamma": -xi}
        if self.effect == "polynomial_stiffness":
            return {"k2": xi}
        if self.effect == "quadratic_damping":
            return {"c2": xi}
        if self.effect == "cubic_damping":
            return {"c3": xi}
        if self.effect == "coulomb_friction":
            return {"F_c": xi}
        if self.effect == "bouc_wen":
            b = 1.0 / (2.0 * c["z_max"])
            return {"k_bw": xi, "beta": b, "gamma_bw": b, "n": 1.0}
        if self.effect == "maxwell":
            return {"k_m": xi, "c_m": xi * c["tau"]}
        return {}

    def admissible(self, xi: float) -> bool:
        """Whether the sign of xi is physical for the effect (passive, bounded)."""
        if self.effect in ("quadratic_damping", "cubic_damping", "coulomb_friction",
                           "bouc_wen", "maxwell"):
            return xi > 0
        return True


@dataclass(frozen=True)
class TermResult:
    """One ranked term: inclusion probability, coefficient (SI) and scaled share."""

    term: CandidateTerm
    inclusion_probability: float
    family_probability: float
    coefficient: float
    scaled_coefficient: float
    coefficient_interval: tuple[float, float]

    @property
    def family(self) -> str:
        return self.term.family

    @property
    def effects(self) -> tuple[str, ...]:
        return FAMILY_EFFECTS[self.term.family]

    @property
    def parameters(self) -> dict[str, float]:
        return self.term.parameters(self.coefficient)

    @property
    def admissible(self) -> bool:
        return self.term.admissible(self.coefficient)


@dataclass(frozen=True)
class TermSearch:
    """Result of :func:`term_search`.

    Attributes:
        ranked: TermResult per library term, best first.
        families: {family: inclusion probability}, best first.
        selected: the ranked terms with probability >= inclusion_threshold.
        threshold: STLSQ threshold (share of the force r.m.s.).
        inclusion_threshold: probability above which a term is selected.
        residual_share: r.m.s. of the residual force / r.m.s. of G (before the search).
        explained_share: fraction of the residual's variance the selected terms explain.
        linear_correction: (dk N/m, dc N s/m) of the full-data fit (the re-adjusted linear
            part that accompanies the selected terms).
        n_samples, n_bootstrap, block_s: data and ensemble sizes.
        excluded: names of runs left out as noise-dominated (``max_noise_ratio``).
        method: "stability" (default: :mod:`.term_stability`) or "bootstrap" (STLSQ on
            the time samples with a moving-block bootstrap, this module's doc).
        block_hz: stability: width of a whitening/resampling block of DFT lines (Hz).
    """

    ranked: tuple[TermResult, ...]
    families: dict[str, float]
    selected: tuple[TermResult, ...]
    threshold: float
    inclusion_threshold: float
    residual_share: float
    explained_share: float
    linear_correction: tuple[float, float]
    n_samples: int
    n_bootstrap: int
    block_s: float
    excluded: tuple[str, ...] = ()
    method: str = "bootstrap"
    block_hz: float | None = None

    @property
    def best(self) -> TermResult | None:
        return self.selected[0] if self.selected else None

    @property
    def reading(self) -> str:
        """One line: the missing physics the data point to (or that none is found)."""
        if not self.selected:
            return (f"no missing term: no candidate above the {self.inclusion_threshold:.0%} "
                    f"inclusion threshold (residual {self.residual_share:.2%} of the force)")
        b = self.selected[0]
        fams = [f for f, p in self.families.items() if p >= self.inclusion_threshold]
        others = [f for f in fams if f != b.family]
        more = "" if not others else " (also: " + ", ".join(others) + ")"
        return (f"{b.family}: {FAMILY_READINGS[b.family]} -- term {b.term.name}, "
                f"P = {b.inclusion_probability:.2f}, carries {abs(b.scaled_coefficient):.2%}"
                f" of the force; effects {', '.join(b.effects)}{more}")


# ---------------------------------------------------------------------------------------


def _pooled(runs):
    dx = np.concatenate([r.dx[r.valid] for r in runs])
    dv = np.concatenate([r.dv[r.valid] for r in runs])
    return dx, dv


def fit_linear_baseline(samples) -> tuple[float, float]:
    """Least-squares (k N/m, c N s/m) of G = k dx + c dv over the valid samples of all runs.

    The quasi-linear model of §4-6 "calibrated" directly on the restoring force.
    """
    runs = _runs(samples)
    dx, dv = _pooled(runs)
    G = np.concatenate([r.G[r.valid] for r in runs])
    (k, c), *_ = np.linalg.lstsq(np.column_stack([dx, dv]), G, rcond=None)
    return float(k), float(c)


def model_force(samples, isolator, theta) -> list[np.ndarray]:
    """The model's force along each run's measured motion, comparable with G, each (n,).

    The measured G is the band window W of the true force, and dx = W x. The model's
    linear part k_lin dx + c_lin dv (``Isolator.linear_coefficients``) is therefore used as
    is (W k x = k dx), while its non-linear remainder -- whose out-of-band content W removes
    from the measured force too -- is band-windowed: G_model = k_lin dx + c_lin dv +
    W[G(dx, dv, z) - k_lin dx - c_lin dv] (windowing the linear part again would apply W
    twice). Stateless isolators are evaluated directly; stateful ones integrate their states
    along (dx, dv) with :func:`sim.integrate.simulate_component` (RK4, 8 substeps).
    """
    from sim.effects import Element, Isolator

    iso = isolator if isinstance(isolator, Isolator) else None
    if iso is None and isinstance(isolator, Element):
        iso = Isolator(isolator)
    if iso is None:
        raise ParameterError("isolator", "a sim.effects Element or Isolator",
                             type(isolator).__name__)
    theta = np.asarray(theta, dtype=float)
    iso.check_theta(theta)
    k_lin, c_lin = (float(v) for v in iso.linear_coefficients(theta))
    out = []
    for r in _runs(samples):
        if iso.n_states == 0:
            G = iso.force(theta, r.dx, r.dv)
        else:
            from sim.integrate import simulate_component

            sim = simulate_component(iso, theta, r.dx, r.fs_hz, dv=r.dv, substeps=8)
            if not sim.ok:
                raise ParameterError("theta", f"a model whose states integrate along run "
                                     f"{r.name!r} ({sim.message})")
            G = sim.G
        lin = k_lin * r.dx + c_lin * r.dv
        out.append(lin + r.band(np.asarray(G, dtype=float) - lin))
    return out


def candidate_terms(x_s: float, v_s: float, *, alphas=(1.5, 2.0, 3.0),
                    v_eps_factors=(0.02, 0.2), z_max_factors=(0.3, 1.0),
                    corner_factors=(0.25, 0.5, 1.0, 2.0, 4.0)) -> tuple[CandidateTerm, ...]:
    """The default library for motion scales x_s (m) and v_s (m/s) (module table)."""
    f_ref = v_s / (2 * np.pi * x_s)
    terms = [CandidateTerm(f"dx|dx|^{a - 1:g}" if a != 3 else "dx^3", "power_stiffness",
                           "power_law_stiffness", {"alpha": float(a)}) for a in alphas]
    terms.append(CandidateTerm("dx^2", "asymmetric_stiffness", "polynomial_stiffness",
                               {"orders": (2,)}))
    terms.append(CandidateTerm("dv|dv|", "nonlinear_damping", "quadratic_damping"))
    terms.append(CandidateTerm("dv^3", "nonlinear_damping", "cubic_damping"))
    for e in v_eps_factors:
        terms.append(CandidateTerm(f"tanh(dv/{e * v_s:.3g})", "friction", "coulomb_friction",
                                   {"v_eps": float(e * v_s)}))
    for zf in z_max_factors:
        terms.append(CandidateTerm(f"bouc_wen(z_max={zf * x_s:.3g})", "hysteresis",
                                   "bouc_wen", {"z_max": float(zf * x_s)}))
    for cf in corner_factors:
        tau = 1.0 / (2 * np.pi * cf * f_ref)
        terms.append(CandidateTerm(f"maxwell(tau={tau * 1e3:.3g} ms)", "viscoelastic",
                                   "maxwell", {"tau": float(tau)}))
    return tuple(terms)


def _feature(term: CandidateTerm, r: RestoringForce) -> np.ndarray:
    dx, dv = r.dx, r.dv
    c = term.config
    if term.effect == "power_law_stiffness":
        a = c["alpha"]
        return dx**3 if a == 3 else dx * np.abs(dx) ** (a - 1.0)
    if term.effect == "polynomial_stiffness":
        return dx**2
    if term.effect == "quadratic_damping":
        return dv * np.abs(dv)
    if term.effect == "cubic_damping":
        return dv**3
    if term.effect == "coulomb_friction":
        return np.tanh(dv / c["v_eps"])
    if term.effect == "maxwell":
        f = np.fft.rfftfreq(dx.size, 1.0 / r.fs_hz)
        iwt = 2j * np.pi * f * c["tau"]
        return np.fft.irfft(np.fft.rfft(dx) * iwt / (1.0 + iwt), dx.size)
    if term.effect == "bouc_wen":
        b = 1.0 / (2.0 * c["z_max"])
        return _bouc_wen_state(np.ascontiguousarray(dv, dtype=float), 1.0 / r.fs_hz, b, b, 8)
    raise ParameterError("term", "a term of candidate_terms()", term.name)


@cached_njit
def _bouc_wen_state(dv, h, beta, gam, m):
    """z of dz/dt = dv - beta |dv| z - gam dv |z| (A = 1, n = 1), z(0) = 0, along dv
    linearly interpolated between samples; classical RK4 with m steps per sample."""
    n = dv.size
    z = np.zeros(n)
    zz = 0.0
    hs = h / m
    for k in range(n - 1):
        v0 = dv[k]
        dvk = dv[k + 1] - v0
        for j in range(m):
            s0 = j / m
            va = v0 + dvk * s0
            vb = v0 + dvk * (s0 + 0.5 / m)
            vc = v0 + dvk * (s0 + 1.0 / m)
            k1 = va - beta * abs(va) * zz - gam * va * abs(zz)
            z2 = zz + 0.5 * hs * k1
            k2 = vb - beta * abs(vb) * z2 - gam * vb * abs(z2)
            z3 = zz + 0.5 * hs * k2
            k3 = vb - beta * abs(vb) * z3 - gam * vb * abs(z3)
            z4 = zz + hs * k3
            k4 = vc - beta * abs(vc) * z4 - gam * vc * abs(z4)
            zz = zz + hs * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        z[k + 1] = zz
    return z


def _banded_feature(term: CandidateTerm, r: RestoringForce) -> np.ndarray:
    """The feature as the measurement sees it: W[phi(dx, dv)] for non-linear terms; the
    Maxwell branch is a linear filter of dx = W x and commutes with W, so it is not
    windowed again (W is not a projector: its ramps would act twice)."""
    f = _feature(term, r)
    return f if term.effect == "maxwell" else r.band(f)


def _stlsq_gram(XtX, Xty, threshold):
    """:func:`_stlsq` from the normal equations: any (R, c) with R^T R = X^T X and
    R^T c = X^T y gives ||c - R xi||^2 = ||y - X xi||^2 - const, so STLSQ on (R, c)
    runs the same thresholded least-squares iterates as on (X, y) (Cholesky R; an
    eigen-factor when X^T X is singular, e.g. a feature that is zero on the sample)."""
    import pysindy as ps

    try:
        R = np.linalg.cholesky(XtX).T
        c = np.linalg.solve(R.T, Xty)
    except np.linalg.LinAlgError:
        lam, V = np.linalg.eigh(XtX)
        ok = lam > lam.max() * 1e-13
        R = np.sqrt(lam[ok])[:, None] * V[:, ok].T
        c = (V[:, ok].T @ Xty) / np.sqrt(lam[ok])
    opt = ps.STLSQ(threshold=threshold, alpha=1e-8, max_iter=30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        opt.fit(R, c[:, None])
    return np.asarray(opt.coef_, dtype=float).reshape(-1)


def _project(F, Z):
    """Residual of each column of F after least squares on Z (via QR of Z)."""
    Qz, _ = np.linalg.qr(Z)
    return F - Qz @ (Qz.T @ F)


def term_search(samples, *, isolator=None, theta=None, G_model=None, terms=None,
                threshold: float = 0.003, inclusion_threshold: float = 0.8,
                n_bootstrap: int = 40, block_s: float | None = None,
                max_noise_ratio: float | None = None, method: str = "stability",
                n_pairs: int = 25, block_lines: int = 16, chi2_min: float = 25.0,
                min_gain: float = 0.1,
                rng: np.random.Generator | int | None = 0) -> TermSearch:
    """Rank candidate terms for the force the calibrated model is missing (module doc).

    Args:
        samples: a :class:`RestoringForce` or a sequence of them (runs of one isolator).
        isolator, theta: the calibrated model (``sim.effects`` Isolator and its parameter
            vector), or
        G_model: its force along each run's motion, comparable with G (linear part on dx,
            dv; non-linear part band-windowed, as :func:`model_force` returns), a
            sequence of (n,) arrays (N), or
            None with isolator None: the model is the least-squares linear baseline
            (:func:`fit_linear_baseline`) -- equivalent to searching G itself, since dx, dv
            are always free.
        terms: the library (default :func:`candidate_terms` at the data's scales).
        threshold: STLSQ threshold on scaled coefficients (share of the force r.m.s.).
        inclusion_threshold: probability above which a term is selected.
        n_bootstrap: block-bootstrap resamples (>= 10).
        block_s: bootstrap block length (s); default 8 / f_ref.
        max_noise_ratio: runs whose displacement noise sigma_dx / x_rms exceeds this are
            left out (errors in dx bias every coefficient by ~ -(sigma_dx/x_rms)^2, a
            different amount per level, which mimics non-linear terms); their names are
            in ``TermSearch.excluded``. Runs of unknown noise are kept. Default None:
            0.05 for "bootstrap"; no limit for "stability", whose coherence screen drops
            the noise-dominated blocks and keeps a noisy run's good lines.
        method: "stability" (default): stability selection on the whitened
            frequency-domain equation error (:mod:`.term_stability`; ``n_pairs``,
            ``block_lines``, ``chi2_min``, ``min_gain`` are its settings, ``threshold``,
            ``n_bootstrap``, ``block_s`` are not used); "bootstrap": the STLSQ +
            moving-block bootstrap of this module's doc (kept for comparison: on long,
            high-SNR records it gives P ~ 1 to nearly every term).
        rng: seed or Generator.

    Returns:
        :class:`TermSearch`.
    """
    runs = _runs(samples)
    if max_noise_ratio is None:  # the stability search drops incoherent blocks itself
        max_noise_ratio = math.inf if method == "stability" else 0.05
    excluded = tuple(r.name or f"run {i}" for i, r in enumerate(runs)
                     if r.noise_ratio > max_noise_ratio)
    keep = [i for i, r in enumerate(runs) if not r.noise_ratio > max_noise_ratio]
    if not keep:
        raise ParameterError("samples", f"at least one run with sigma_dx / x_rms <= "
                             f"{max_noise_ratio} (all runs' displacements are noise-dominated:"
                             " quieter accelerometers, higher levels or a higher f_lo)")
    if G_model is not None:
        G_model = list(G_model)
        if len(G_model) == len(runs):
            G_model = [G_model[i] for i in keep]
    runs = [runs[i] for i in keep]
    if isolator is not None and G_model is not None:
        raise ParameterError("G_model", "None when isolator/theta give the model")
    if isolator is not None:
        if theta is None:
            raise ParameterError("theta", "the calibrated parameter vector of the isolator")
        G_model = model_force(runs, isolator, theta)
    elif G_model is not None:
        G_model = [np.asarray(g, dtype=float) for g in G_model]
        if len(G_model) != len(runs) or any(g.shape != r.G.shape
                                            for g, r in zip(G_model, runs, strict=True)):
            raise ParameterError("G_model", "one (n,) array per run, each of the run's length")
    else:
        k, c = fit_linear_baseline(runs)
        G_model = [k * r.dx + c * r.dv for r in runs]
    if not (0.0 < float(threshold) < 1.0):
        raise ParameterError("threshold", "a share of the force r.m.s. in (0, 1)", threshold)
    if not (0.0 < float(inclusion_threshold) <= 1.0):
        raise ParameterError("inclusion_threshold", "a probability in (0, 1]",
                             inclusion_threshold)
    if int(n_bootstrap) != n_bootstrap or n_bootstrap < 10:
        raise ParameterError("n_bootstrap", "an integer >= 10", n_bootstrap)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    if method not in ("stability", "bootstrap"):
        raise ParameterError("method", '"stability" or "bootstrap"', method)

    dx, dv = _pooled(runs)
    x_s, v_s = float(np.sqrt(np.mean(dx**2))), float(np.sqrt(np.mean(dv**2)))
    if not (x_s > 0 and v_s > 0):
        raise ParameterError("samples", "runs with non-zero motion dx, dv")
    f_ref = v_s / (2 * np.pi * x_s)
    terms = candidate_terms(x_s, v_s) if terms is None else tuple(terms)
    feats = [np.column_stack([_banded_feature(t, r) for t in terms]) for r in runs]
    F = np.vstack([f[r.valid] for f, r in zip(feats, runs, strict=True)])
    G = np.concatenate([r.G[r.valid] for r in runs])
    res = np.concatenate([(r.G - g)[r.valid] for r, g in zip(runs, G_model, strict=True)])
    s_G = float(np.sqrt(np.mean(G**2)))
    Z = np.column_stack([dx, dv])
    fs = runs[0].fs_hz
    blk = max(8, int(round((8.0 / f_ref if block_s is None else float(block_s)) * fs)))

    # Each fit (full data, every bootstrap resample) needs only the Gram matrix of the
    # resampled rows of [dx, dv, features, residual]: the projection off span(dx, dv) is
    # its Schur complement and STLSQ runs on the normal equations (_stlsq_gram) -- the
    # same least-squares problems as QR on the (n, p) rows, at one weighted product
    # per resample (n = 655,360 samples: ~40x faster). Columns are scaled to unit r.m.s.
    # first (no change to the solutions; keeps the Gram matrix well conditioned).
    if method == "stability":
        return _stability_result(runs, G_model, terms, feats, res, G, F, Z, s_G, excluded,
                                 gen,
                                 inclusion_threshold, dict(
                                     n_pairs=int(n_pairs), block_lines=int(block_lines),
                                     chi2_min=float(chi2_min), min_gain=float(min_gain)))
    A = np.column_stack([Z, F, res])
    s_A = np.sqrt(np.mean(A**2, axis=0))
    s_A[s_A == 0] = 1.0
    A = A / s_A
    nt = F.shape[1]

    def fit(w):
        M = (A * w[:, None]).T @ A
        m = float(np.sum(w))
        Mz = M[:2, :2]
        B = np.linalg.solve(Mz, M[:2, 2:])          # (2, nt + 1)
        S = M[2:, 2:] - M[2:, :2] @ B                # Schur complement: projected Gram
        sc_s = np.sqrt(np.clip(np.diag(S)[:nt], 0.0, None) / m)
        zero = sc_s == 0
        sc_s[zero] = 1.0
        XtX = S[:nt, :nt] / np.outer(sc_s, sc_s)
        Xty = S[:nt, nt] / sc_s * (s_A[-1] / s_G)
        xi = _stlsq_gram(XtX, Xty, threshold)
        sc = sc_s * s_A[2:2 + nt]
        sc[zero] = 1.0
        return xi, sc

    n = G.size
    xi_full, sc_full = fit(np.ones(n))
    # full-data physical coefficients and linear correction (joint regression on support)
    coef = xi_full * s_G / sc_full
    lin, *_ = np.linalg.lstsq(Z, res - F @ coef, rcond=None)
    fitted = F @ coef + Z @ lin
    den = float(np.sum(_project(res[:, None], Z) ** 2))
    explained = 0.0 if den == 0 else 1.0 - float(np.sum((res - fitted) ** 2)) / den

    n_blocks = max(1, int(math.ceil(n / blk)))
    starts_max = max(1, n - blk + 1)
    fam_names = list(dict.fromkeys(t.family for t in terms))
    sel = np.zeros((n_bootstrap, len(terms)), dtype=bool)
    xis = np.zeros((n_bootstrap, len(terms)))
    for b in range(n_bootstrap):
        st = gen.integers(0, starts_max, n_blocks)
        idx = (st[:, None] + np.arange(blk)[None, :]).reshape(-1)[:n]
        idx = idx[idx < n]
        xi_b, sc_b = fit(np.bincount(idx, minlength=n).astype(float))
        sel[b] = xi_b != 0
        xis[b] = xi_b * s_G / sc_b
    p_term = sel.mean(axis=0)
    p_fam = {f: float(np.mean(np.any(sel[:, [t.family == f for t in terms]], axis=1)))
             for f in fam_names}
    results = []
    for j, t in enumerate(terms):
        lo, hi = (np.quantile(xis[:, j], [0.05, 0.95]) if np.any(sel[:, j])
                  else (0.0, 0.0))
        results.append(TermResult(term=t, inclusion_probability=float(p_term[j]),
                                  family_probability=p_fam[t.family],
                                  coefficient=float(coef[j]),
                                  scaled_coefficient=float(xi_full[j]),
                                  coefficient_interval=(float(lo), float(hi))))
    med = np.median(np.abs(xis * sc_full / s_G), axis=0)
    order = sorted(range(len(terms)), key=lambda j: (-p_term[j], -med[j]))
    ranked = tuple(results[j] for j in order)
    fams = dict(sorted(p_fam.items(), key=lambda kv: -kv[1]))
    selected = tuple(r for r in ranked if r.inclusion_probability >= inclusion_threshold)
    return TermSearch(ranked=ranked, families=fams, selected=selected,
                      threshold=float(threshold), inclusion_threshold=float(inclusion_threshold),
                      residual_share=float(np.sqrt(np.mean(res**2)) / s_G),
                      explained_share=float(explained),
                      linear_correction=(float(lin[0]), float(lin[1])), n_samples=int(n),
                      n_bootstrap=int(n_bootstrap), block_s=blk / fs, excluded=excluded)


def _stability_result(runs, G_model, terms, feats, res, G, F, Z, s_G, excluded, gen, p_sel,
                      kw):
    """:class:`TermSearch` from :func:`.term_stability.stability_fit`."""
    from .term_stability import stability_fit

    out = stability_fit(runs, [r.G - g for r, g in zip(runs, G_model, strict=True)], terms,
                        feats=feats, rng=gen, **kw)
    p_term, p_fam, coef = out["p_term"], out["p_family"], out["coef_full"]
    sc_f = np.sqrt(np.mean(_project(F, Z) ** 2, axis=0))
    lin, *_ = np.linalg.lstsq(Z, res - F @ coef, rcond=None)
    den = float(np.sum(_project(res[:, None], Z) ** 2))
    fitted = F @ coef + Z @ lin
    explained = 0.0 if den == 0 else 1.0 - float(np.sum((res - fitted) ** 2)) / den
    results, size = [], []
    for j, t in enumerate(terms):
        d = out["coef_draws"][out["picked"][:, j], j]
        lo, hi = (np.quantile(d, [0.05, 0.95]) if d.size else (0.0, 0.0))
        results.append(TermResult(term=t, inclusion_probability=float(p_term[j]),
                                  family_probability=p_fam[t.family],
                                  coefficient=float(coef[j]),
                                  scaled_coefficient=float(coef[j] * sc_f[j] / s_G),
                                  coefficient_interval=(float(lo), float(hi))))
        size.append(abs(float(np.median(out["coef_draws"][:, j]))) * sc_f[j])
    order = sorted(range(len(terms)), key=lambda j: (-p_term[j], -size[j]))
    ranked = tuple(results[j] for j in order)
    fams = dict(sorted(p_fam.items(), key=lambda kv: -kv[1]))
    r0 = runs[0]
    return TermSearch(ranked=ranked, families=fams,
                      selected=tuple(r for r in ranked if r.inclusion_probability >= p_sel),
                      threshold=kw["min_gain"], inclusion_threshold=float(p_sel),
                      residual_share=float(np.sqrt(np.mean(res**2)) / s_G),
                      explained_share=float(explained),
                      linear_correction=(float(lin[0]), float(lin[1])),
                      n_samples=int(G.size), n_bootstrap=2 * kw["n_pairs"], block_s=0.0,
                      excluded=excluded, method="stability",
                      block_hz=kw["block_lines"] * r0.fs_hz / int(r0.valid.sum()))
