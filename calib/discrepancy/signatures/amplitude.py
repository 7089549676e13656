"""Amplitude and loop-energy signatures (equivalent linearisation; §4).

Part of :mod:`calib.discrepancy.signatures` (the physics of each signature is in
that package's docstring)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.errors import ParameterError
from sim.measure.restoring_force import RestoringForce

from ._common import Z_CRIT, _blocks, _kc, _models, _runs, _Sig, _usable, _wls_slope


@dataclass(frozen=True)
class AmplitudeTrend(_Sig):
    """k_eq, c_eq (misfit if a model was given) per run against amplitude.

    Attributes (per run, shape (n_runs,)): x_rms (m), k_eq (N/m), k_se, c_eq (N s/m),
    c_se; the model's k_model, c_model (zeros without a model). Trends: d k / d ln x_rms
    (N/m) and d c / d ln x_rms (N s/m) of the misfit, with standard errors and z-scores.
    """

    x_rms: np.ndarray
    k_eq: np.ndarray
    k_se: np.ndarray
    c_eq: np.ndarray
    c_se: np.ndarray
    k_model: np.ndarray
    c_model: np.ndarray
    k_slope: float
    k_slope_se: float
    c_slope: float
    c_slope_se: float

    @property
    def z_k(self) -> float:
        return self.k_slope / self.k_slope_se

    @property
    def z_c(self) -> float:
        return self.c_slope / self.c_slope_se


def amplitude_trend(samples, G_model=None, *, n_blocks: int = 8, z_crit: float = Z_CRIT,
                    min_change=(0.005, 0.02), max_noise_ratio: float = 0.05) -> AmplitudeTrend:
    """Amplitude dependence of the effective stiffness and damping (module docstring).

    Args:
        samples: RestoringForce runs at >= 3 levels (random or sine).
        G_model: the calibrated model's force per run (or None: the data themselves).
        n_blocks: blocks per run for the standard errors.
        min_change: smallest physically relevant change of (k_eq, c_eq) between the
            lowest and highest amplitude, relative to the data's mean k_eq, c_eq. Both a
            z-score above z_crit and this size are required: with long records tiny
            biases (e.g. the errors-in-variables attenuation by sensor noise, larger at
            low levels) are statistically significant but physically irrelevant.

    Significance: z of the change between the lowest- and highest-amplitude runs;
    ``k_slope``, ``c_slope`` are the weighted-LS slopes against ln x_rms (information).
    """
    runs, G_model = _usable(_runs(samples), G_model, max_noise_ratio)
    if len(runs) < 3:
        raise ParameterError("samples", "runs at three or more levels for a trend (after "
                             "leaving out noise-dominated runs)", len(runs))
    Gm = _models(runs, G_model)
    rows = []
    for r, gm in zip(runs, Gm, strict=True):
        kb, cb = [], []
        for b in _blocks(r.valid, n_blocks):
            k, c = _kc(r.dx[b], r.dv[b], r.G[b] - gm[b])
            kb.append(k)
            cb.append(c)
        m = r.valid
        k, c = _kc(r.dx[m], r.dv[m], r.G[m] - gm[m])
        km, cm = _kc(r.dx[m], r.dv[m], gm[m]) if G_model is not None else (0.0, 0.0)
        rows.append((r.x_rms, k, np.std(kb, ddof=1) / np.sqrt(len(kb)), c,
                     np.std(cb, ddof=1) / np.sqrt(len(cb)), km, cm))
    x, k, ks, c, cs, km, cm = (np.array(v) for v in zip(*rows, strict=True))
    lx = np.log(x)
    bk, sk = _wls_slope(lx, k, ks)
    bc, sc = _wls_slope(lx, c, cs)
    # significance: change between the lowest and highest amplitude (robust to a
    # non-linear trend, e.g. the 1/amplitude of friction), and its physical size
    lo, hi = int(np.argmin(x)), int(np.argmax(x))
    dk, dc = k[hi] - k[lo], c[hi] - c[lo]
    zk = dk / np.hypot(ks[hi], ks[lo])
    zc = dc / np.hypot(cs[hi], cs[lo])
    k_ref = float(np.mean(np.abs(k + km)))
    c_ref = float(np.mean(np.abs(c + cm)))
    kk = abs(zk) > z_crit and abs(dk) > min_change[0] * k_ref
    cc = abs(zc) > z_crit and abs(dc) > min_change[1] * c_ref
    sig = max(abs(zk) if kk else 0.0, abs(zc) if cc else 0.0, min(abs(zk), abs(zc)))
    if not (kk or cc):
        fam, text = None, "no significant amplitude dependence of stiffness or damping"
    elif cc and not kk and zc > 0:
        fam, text = "nonlinear_damping", ("non-linear damping: equivalent damping rises with "
                                          "amplitude, stiffness unchanged (cubic/quadratic)")
    elif cc and not kk and zc < 0:
        fam, text = "friction", ("friction-type: equivalent damping falls with amplitude "
                                 "(~1/amplitude, Coulomb), stiffness unchanged")
    elif kk and not cc:
        fam = "power_stiffness"
        text = ("softening stiffness (Eq. 8, gamma > 0): stiffness falls with amplitude, "
                "damping unchanged" if zk < 0 else "hardening stiffness: stiffness rises "
                "with amplitude, damping unchanged")
    elif zk < 0:
        fam, text = "hysteresis", (f"hysteretic (Bouc-Wen / Berg friction): stiffness falls "
                                   f"and damping {'falls' if zc < 0 else 'rises'} with "
                                   "amplitude (a saturating hysteretic spring)")
    else:
        fam, text = None, ("stiffness and damping both change with amplitude (stiffness "
                           "rising): no single family")
    return AmplitudeTrend(significance=float(sig), significant=bool(kk or cc), family=fam,
                          reading=text, x_rms=x, k_eq=k, k_se=ks, c_eq=c, c_se=cs,
                          k_model=km, c_model=cm, k_slope=bk, k_slope_se=sk, c_slope=bc,
                          c_slope_se=sc)


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopEnergy(_Sig):
    """Energy per cycle E (J) of sine runs and the fit E ~ X^p f^q.

    Attributes (per run): frequency_hz, amplitude_m (X, fundamental of dx), energy_j,
    energy_se. Exponents p (amplitude), q (frequency) with standard errors, of the misfit
    energy when a model is given (else of E itself).
    """

    frequency_hz: np.ndarray
    amplitude_m: np.ndarray
    energy_j: np.ndarray
    energy_se: np.ndarray
    p: float
    p_se: float
    q: float
    q_se: float


def _cycle_energy(r: RestoringForce, F, n_blocks):
    f0 = r.frequency_hz
    per = r.fs_hz / f0
    idx = np.flatnonzero(r.valid)
    n_cyc = int(idx.size // per)
    if n_cyc < n_blocks:
        raise ParameterError("samples", f"sine runs of at least {n_blocks} cycles in the valid "
                             f"part (run {r.name!r}: {n_cyc})")
    # E = integral of F dv dt over whole cycles (rectangle rule on the spectral dv)
    seg = np.array_split(np.arange(int(round(n_cyc * per))), n_blocks)
    e = [np.sum(F[idx[0] + s] * r.dv[idx[0] + s]) / r.fs_hz / (s.size / per) for s in seg]
    return float(np.mean(e)), float(np.std(e, ddof=1) / np.sqrt(len(e)))


def loop_energy(samples, G_model=None, *, n_blocks: int = 4,
                z_crit: float = Z_CRIT) -> LoopEnergy:
    """Energy dissipated per cycle against amplitude and frequency (sine runs).

    Needs >= 3 runs with ``frequency_hz`` set, spanning two or more frequencies and
    amplitudes for both exponents. Significance: how far q is from the viscous value 1
    (|q - 1| / se); readings name rate-independent dissipation (q ~ 0: friction,
    hysteresis) or velocity-power damping (q > 1.5).
    """
    runs = [r for r in _runs(samples) if r.frequency_hz]
    if len(runs) < 3:
        raise ParameterError("samples", "three or more sine runs (frequency_hz set)", len(runs))
    Gm = _models(runs, None if G_model is None else
                 [g for g, r in zip(G_model, _runs(samples), strict=True) if r.frequency_hz])
    fr, X, E, Es = [], [], [], []
    from sim.measure import sine_phasors

    for r, gm in zip(runs, Gm, strict=True):
        e, s = _cycle_energy(r, r.G - gm, n_blocks)
        fr.append(r.frequency_hz)
        X.append(float(np.abs(sine_phasors(r.dx[r.valid], r.fs_hz, [r.frequency_hz])[0])))
        E.append(e)
        Es.append(s)
    fr, X, E, Es = (np.array(v) for v in (fr, X, E, Es))
    ok = E > 2 * Es
    if ok.sum() < 3:
        return LoopEnergy(significance=0.0, significant=False, family=None,
                          reading="no significant dissipation misfit in the sine runs",
                          frequency_hz=fr, amplitude_m=X, energy_j=E, energy_se=Es,
                          p=np.nan, p_se=np.nan, q=np.nan, q_se=np.nan)
    A = np.column_stack([np.ones(ok.sum()), np.log(X[ok]), np.log(fr[ok])])
    w = (E[ok] / Es[ok]) ** 2  # var(ln E) = (se/E)^2
    cov = np.linalg.pinv(A.T @ (A * w[:, None]))
    beta = cov @ (A.T @ (w * np.log(E[ok])))
    dof = max(1, int(ok.sum()) - 3)
    chi2 = max(1.0, float(np.sum(w * (np.log(E[ok]) - A @ beta) ** 2)) / dof)
    se = np.sqrt(np.diag(cov) * chi2)
    p, q = float(beta[1]), float(beta[2])
    zq = (q - 1.0) / se[2]
    if abs(zq) <= z_crit:
        fam, text = None, "dissipation grows with frequency like viscous damping (q ~ 1)"
    elif q < 0.5:
        fam = "friction" if p < 1.5 else "hysteresis"
        text = (f"rate-independent dissipation (q = {q:.2f}, p = {p:.2f}): "
                + ("Coulomb friction (E ~ X)" if p < 1.5 else "hysteresis (Bouc-Wen/Berg)"))
    elif q > 1.5:
        fam, text = "nonlinear_damping", (f"dissipation grows faster than viscous (q = {q:.2f},"
                                          f" p = {p:.2f}): velocity-power damping")
    else:
        fam, text = None, f"dissipation exponent q = {q:.2f} between regimes"
    return LoopEnergy(significance=float(abs(zq)), significant=bool(abs(zq) > z_crit),
                      family=fam, reading=text, frequency_hz=fr, amplitude_m=X, energy_j=E,
                      energy_se=Es, p=p, p_se=float(se[1]), q=q, q_se=float(se[2]))
