"""Signatures of missing physics: what the data (and a calibrated model's misfit) point to.

Each function returns a small frozen dataclass with the numbers, a *significance* (a
z-score: an estimate over its standard error, |z| > ``z_crit`` = 3 by default means
significant), a ``family`` (a key of :data:`calib.discrepancy.term_search.FAMILY_EFFECTS`,
``"boundary"`` for a rig effect, or None) and a one-line physical ``reading``.

Standard errors of per-run quantities come from a *bootstrap over blocks*: each run is cut
into ``n_blocks`` contiguous blocks, the quantity is computed per block and its standard
error is std / sqrt(n_blocks) (blocks much longer than the correlation time are nearly
independent). With a calibrated model (``G_model``: its force along each run's measured
motion, comparable with G -- linear part on dx, dv, non-linear part band-windowed, as
:func:`calib.discrepancy.term_search.model_force` returns it), signatures are of the
*misfit* measured - model; without one, of the data themselves.

Noise-dominated runs. Errors in the reconstructed dx (accelerometer noise integrated
twice) bias the apparent stiffness, more at low levels and near the band edges; the
signatures that regress on dx (amplitude trend, asymmetry, frequency dependence) leave out
runs with ``RestoringForce.noise_ratio`` = sigma_dx / x_rms above ``max_noise_ratio``
(default 5 %, as the term search) -- reconstruct with ``band_hz="auto"`` to keep more.

Signatures and their physics:

* :func:`amplitude_trend` -- k_eq, c_eq (per-run least squares of G on dx, dv) against the
  r.m.s. amplitude (§4, Table 2: f_n falls with level). Equivalent (statistical)
  linearisation: cubic damping c3 v^3 -> c_eq = c + 3 c3 sigma_v^2 (rises); Coulomb
  friction F_c sign(v) -> c_eq = c + sqrt(2/pi) F_c / sigma_v (falls, stiffness unchanged);
  softening Eq. 8 -> k_eq falls, c_eq flat; rate-independent hysteresis (Bouc-Wen, Berg)
  -> k_eq falls (the hysteretic spring saturates) while the added damping falls too.
* :func:`loop_energy` -- energy dissipated per cycle E = closed integral of G dx of sine
  runs, fitted as E ~ X^p f^q: viscous p = 2, q = 1; Coulomb friction p = 1, q = 0;
  structural/hysteretic q = 0; cubic damping p = 4, q = 3.
* :func:`harmonic_content` -- harmonics 2..n of the (residual) force of sine runs: odd
  orders from symmetric non-linearities, even orders only from asymmetric ones.
* :func:`sweep_jump` -- up/down stepped-sine FRFs (§4-5): a peak displaced between the
  sweep directions (jump) means softening (down peak lower) or hardening.
* :func:`asymmetry` -- tension/compression asymmetry: the even part of G(dx), as the
  coefficient of dx^2 in the misfit.
* :func:`frequency_dependence` -- the complex stiffness misfit dk*(f) = H1(dx -> r) from
  random runs: k' rising with frequency is the Maxwell (viscoelastic) signature; k''
  falling relative to the model's c w is rate-independent damping.
* :func:`mode_selective_misfit` -- m.d.o.f.: per-mode frequency misfits; an isolator error
  shifts every mode in proportion to the isolator's share of its modal strain energy
  (2 df_r / f_r = e_r dk/k), so a misfit that this one-parameter law cannot explain -- one
  mode off while the others fit, independent of level -- is a boundary (rig) effect such as
  clamp compliance (§6), not the isolator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from sim.errors import ParameterError

from .restoring_force import RestoringForce

__all__ = [
    "Z_CRIT",
    "AmplitudeTrend",
    "LoopEnergy",
    "HarmonicContent",
    "SweepJump",
    "Asymmetry",
    "FrequencyDependence",
    "ModeSelectiveMisfit",
    "amplitude_trend",
    "loop_energy",
    "harmonic_content",
    "sweep_jump",
    "asymmetry",
    "frequency_dependence",
    "mode_selective_misfit",
    "isolator_energy_fractions",
    "summarize",
]

#: default significance threshold (|z|).
Z_CRIT = 3.0


def _runs(samples) -> list[RestoringForce]:
    if isinstance(samples, RestoringForce):
        samples = [samples]
    out = list(samples)
    if not out or not all(isinstance(s, RestoringForce) for s in out):
        raise ParameterError("samples", "a RestoringForce or a non-empty sequence of them")
    return out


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


# ---------------------------------------------------------------------------------------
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


def _kc(dx, dv, G):
    (k, c), *_ = np.linalg.lstsq(np.column_stack([dx, dv]), G, rcond=None)
    return k, c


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


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HarmonicContent(_Sig):
    """Harmonics of the (residual) force of sine runs, relative to the force fundamental.

    Attributes: orders (n_h,), relative (n_runs, n_h) |F_k| / |G_1|, z (n_runs, n_h)
    |F_k| / se; z_odd, z_even: the largest z of odd (>= 3) and even orders over runs.
    """

    orders: np.ndarray
    relative: np.ndarray
    z: np.ndarray
    z_odd: float
    z_even: float


def harmonic_content(samples, G_model=None, *, n: int = 5,
                     z_crit: float = Z_CRIT) -> HarmonicContent:
    """Harmonic content of sine runs (module docstring). The standard error of each phasor
    is from the least-squares residual of the harmonic fit (white-noise approximation)."""
    all_runs = _runs(samples)
    Gm = _models(all_runs, G_model)
    pairs = [(r, g) for r, g in zip(all_runs, Gm, strict=True) if r.frequency_hz]
    if not pairs:
        raise ParameterError("samples", "at least one sine run (frequency_hz set)")
    orders = np.arange(1, int(n) + 1)
    rel, zz = [], []
    for r, gm in pairs:
        m = r.valid
        t = r.t[m]
        fk = orders * r.frequency_hz
        if fk[-1] >= r.band_hz[1]:
            raise ParameterError("n", f"orders below the band edge {r.band_hz[1]} Hz "
                                 f"(n f0 = {fk[-1]} Hz)", n)
        arg = 2 * np.pi * fk[None, :] * t[:, None]
        A = np.column_stack([np.ones(t.size), np.cos(arg), np.sin(arg)])
        y = np.column_stack([r.G[m], r.G[m] - gm[m]])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        resid = y[:, 1] - A @ coef[:, 1]
        s = np.sqrt(np.sum(resid**2) / (t.size - A.shape[1]))
        se = s * np.sqrt(2.0 / t.size)
        amp = np.hypot(coef[1:1 + orders.size], coef[1 + orders.size:])
        rel.append(amp[:, 1] / amp[0, 0])
        zz.append(amp[:, 1] / se)
    rel, zz = np.array(rel), np.array(zz)
    hz = zz[:, orders >= 2]
    horders = orders[orders >= 2]
    z_odd = float(np.max(hz[:, horders % 2 == 1])) if np.any(horders % 2 == 1) else 0.0
    z_even = float(np.max(hz[:, horders % 2 == 0])) if np.any(horders % 2 == 0) else 0.0
    if z_even > z_crit:
        fam, text = "asymmetric_stiffness", ("even harmonics: an asymmetric non-linearity "
                                             "(tension/compression asymmetry, dx^2)")
    elif z_odd > z_crit:
        fam, text = "power_stiffness", ("odd harmonics only: a symmetric non-linearity "
                                        "(power-law stiffness, friction, hysteresis)")
    else:
        fam, text = None, "no significant harmonics: linear under sine excitation (§4)"
    return HarmonicContent(significance=max(z_odd, z_even),
                           significant=bool(max(z_odd, z_even) > z_crit), family=fam,
                           reading=text, orders=orders, relative=rel, z=zz, z_odd=z_odd,
                           z_even=z_even)


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepJump(_Sig):
    """Up/down sweep comparison: sim.measure.SweepDifference plus significance."""

    difference: object
    peak_shift_hz: float


def sweep_jump(frf_up, frf_down, *, rel_noise: float = 0.01,
               z_crit: float = Z_CRIT) -> SweepJump:
    """Sweep-direction signature (§4-5) of the driving-point FRFs (f_hz, H (n_f,)).

    Args:
        frf_up, frf_down: SineFRF (or (f_hz, H) pairs) of the up and down sweeps.
        rel_noise: relative standard error of |H| per frequency step (e.g. from the
            steady-part noise of the stepped sine), > 0.
    """
    from sim.measure import sweep_difference

    if not (rel_noise > 0):
        raise ParameterError("rel_noise", "a positive relative standard error of |H|",
                             rel_noise)
    d = sweep_difference(frf_up, frf_down)
    mrd = float(np.max(np.atleast_1d(d.max_relative_difference)))
    shift = float(np.atleast_1d(d.peak_shift_hz)[0])
    z = mrd / (np.sqrt(2.0) * rel_noise)
    if z <= z_crit:
        fam, text = None, "up and down sweeps agree: no jump (linear or heavily damped)"
    elif shift < 0:
        fam, text = "power_stiffness", (f"softening: the down-sweep peak is {-shift:.2f} Hz "
                                        "lower (jump phenomenon, low damping)")
    else:
        fam, text = "power_stiffness", (f"hardening: the down-sweep peak is {shift:.2f} Hz "
                                        "higher (jump phenomenon, low damping)")
    return SweepJump(significance=float(z), significant=bool(z > z_crit), family=fam,
                     reading=text, difference=d, peak_shift_hz=shift)


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Asymmetry(_Sig):
    """Even part of the (misfit) force against dx.

    Attributes: k2 (N/m^2) coefficient of dx^2 in misfit ~ dk dx + dc dv + k2 dx^2, k2_se;
    stiffness_ratio: tension/compression secant-stiffness ratio (k + k2 X)/(k - k2 X) at
    X = 2 x_rms with k the data's k_eq; bin_dx (n_bins,), even_part (n_bins,) N: the even
    part (g(d) + g(-d))/2 of the binned misfit after the linear fit, for plots.
    """

    k2: float
    k2_se: float
    stiffness_ratio: float
    bin_dx: np.ndarray
    even_part: np.ndarray


def asymmetry(samples, G_model=None, *, n_blocks: int = 8, n_bins: int = 12,
              z_crit: float = Z_CRIT, max_noise_ratio: float = 0.05) -> Asymmetry:
    """Tension/compression asymmetry of the restoring force (module docstring)."""
    runs, G_model = _usable(_runs(samples), G_model, max_noise_ratio)
    Gm = _models(runs, G_model)
    # the dx^2 feature sees the same band window as G (its low-frequency envelope is not
    # in the band-limited force); pooled fit, SE from the scatter of per-block fits
    q2 = [r.band(r.dx**2) for r in runs]
    dx = np.concatenate([r.dx[r.valid] for r in runs])
    dv = np.concatenate([r.dv[r.valid] for r in runs])
    x2 = np.concatenate([q[r.valid] for q, r in zip(q2, runs, strict=True)])
    res = np.concatenate([(r.G - g)[r.valid] for r, g in zip(runs, Gm, strict=True)])
    G = np.concatenate([r.G[r.valid] for r in runs])
    A = np.column_stack([dx, dv, x2, np.ones(dx.size)])
    coef, *_ = np.linalg.lstsq(A, res, rcond=None)
    blocks = []
    for r, gm, q in zip(runs, Gm, q2, strict=True):
        for b in _blocks(r.valid, n_blocks):
            Ab = np.column_stack([r.dx[b], r.dv[b], q[b], np.ones(b.size)])
            cb, *_ = np.linalg.lstsq(Ab, r.G[b] - gm[b], rcond=None)
            blocks.append(cb[2])
    k2 = float(coef[2])
    # blocks differ in amplitude: weight ~ their information sum(x^4); use plain scatter
    k2_se = float(np.std(blocks, ddof=1) / np.sqrt(len(blocks)))
    k_eq, _ = _kc(dx, dv, G)
    X = 2.0 * float(np.sqrt(np.mean(dx**2)))
    ratio = float((k_eq + k2 * X) / (k_eq - k2 * X))
    lin = res - A[:, [0, 1, 3]] @ np.linalg.lstsq(A[:, [0, 1, 3]], res, rcond=None)[0]
    edges = np.linspace(0, np.quantile(np.abs(dx), 0.98), n_bins + 1)
    bd, ev = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        p = (dx >= lo) & (dx < hi)
        q = (dx <= -lo) & (dx > -hi)
        if p.sum() > 5 and q.sum() > 5:
            bd.append(0.5 * (lo + hi))
            ev.append(0.5 * (np.mean(lin[p]) + np.mean(lin[q])))
    z = abs(k2) / k2_se
    sig = z > z_crit
    text = (f"asymmetric stiffness: tension/compression secant stiffness ratio "
            f"{ratio:.3f} at 2 x_rms (dx^2 term k2 = {k2:.3g} N/m^2)" if sig else
            "no significant tension/compression asymmetry")
    return Asymmetry(significance=float(z), significant=bool(sig),
                     family="asymmetric_stiffness" if sig else None, reading=text, k2=k2,
                     k2_se=k2_se, stiffness_ratio=ratio, bin_dx=np.array(bd),
                     even_part=np.array(ev))


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrequencyDependence(_Sig):
    """Complex-stiffness misfit dk*(f) = H1(dx -> G - G_model) of random runs, pooled.

    Attributes: f_hz (n_f,), dk (n_f,) complex N/m, dk_se (n_f,) N/m (per component);
    storage_slope (N/m per Hz) of Re dk and loss_slope of Im dk over the fitted bins,
    with standard errors; fit_band_hz.
    """

    f_hz: np.ndarray
    dk: np.ndarray
    dk_se: np.ndarray
    storage_slope: float
    storage_slope_se: float
    loss_slope: float
    loss_slope_se: float
    fit_band_hz: tuple[float, float]


def frequency_dependence(samples, G_model=None, *, nperseg: int | None = None,
                         fit_band_hz=None, z_crit: float = Z_CRIT,
                         min_change: float = 0.003,
                         max_noise_ratio: float = 0.05) -> FrequencyDependence:
    """Frequency dependence of the stiffness misfit (module docstring).

    Welch H1 from dx to the misfit force per run (Hann, 50 % overlap; default segment:
    the largest power of two <= a quarter of the valid samples -- leakage bias of H1 near
    the sharp resonance of S_xx grows with the bin width), pooled over runs
    by inverse variance; the per-bin standard error is the Bendat-Piersol random error of
    H1 (``sim.measure.h1_std``), inflated by sqrt(1.5) for the correlation of adjacent Hann
    bins. The slopes are weighted least squares over ``fit_band_hz`` (default: the bins
    where the motion's PSD is above 5 % of its peak). A slope is significant when its z
    exceeds z_crit *and* the change over the fit band exceeds ``min_change`` times the
    data's |k*| there (sensor noise on dx biases H1 by -k S_nn/S_xx, which varies across
    the band: statistically visible in long records, physically small).

    Only the storage slope has a family (Maxwell: k' rising); the loss slope is reported
    but is not specific (cubic damping and friction both change k'' near resonance).
    """
    from sim.measure import frf_estimate

    runs, G_model = _usable(_runs(samples), G_model, max_noise_ratio)
    bb = [i for i, r in enumerate(runs) if not r.frequency_hz]
    if not bb:
        raise ParameterError("samples", "at least one broadband (random) run")
    Gm = _models([runs[i] for i in bb], None if G_model is None else
                 [G_model[i] for i in bb])
    runs = [runs[i] for i in bb]
    num = den = 0.0
    sxx_sum = kdat = 0.0
    f = None
    for r, gm in zip(runs, Gm, strict=True):
        m = r.valid
        nps = nperseg or int(2 ** np.floor(np.log2(max(64, m.sum() // 4))))
        e = frf_estimate(r.dx[m], r.G[m] - gm[m], r.fs_hz, nperseg=nps)
        f = e.f_hz
        h = e.h1
        with np.errstate(divide="ignore", invalid="ignore"):
            var = e.syy * np.clip(1 - e.coherence, 1e-12, 1) / (e.sxx * 2 * e.n_effective)
        var = np.where(np.isfinite(var) & (var > 0), var, np.inf)
        num = num + h / var
        den = den + 1.0 / var
        sxx_sum = sxx_sum + e.sxx
        kd = frf_estimate(r.dx[m], r.G[m], r.fs_hz, nperseg=nps).h1
        kdat = kdat + np.abs(kd) / len(runs)
    dk = num / den
    se = np.sqrt(1.5 / den)
    if fit_band_hz is None:
        sel = sxx_sum >= 0.05 * np.max(sxx_sum)
        lo, hi = float(f[sel].min()), float(f[sel].max())
    else:
        lo, hi = (float(b) for b in fit_band_hz)
    sel = (f >= lo) & (f <= hi) & np.isfinite(se)
    if sel.sum() < 4:
        raise ParameterError("fit_band_hz", "a band with at least 4 frequency bins", (lo, hi))
    bs, ss = _wls_slope(f[sel], dk.real[sel], se[sel])
    bl, sl = _wls_slope(f[sel], dk.imag[sel], se[sel])
    zs, zl = bs / ss, bl / sl
    k_ref = float(np.mean(np.abs(kdat[sel])))
    big = abs(bs) * (hi - lo) > min_change * k_ref
    if zs > z_crit and big:
        fam, text = "viscoelastic", ("Maxwell-type: the storage stiffness k' rises with "
                                     "frequency (viscoelastic relaxation)")
        sig = zs
    else:
        fam = None
        text = "no significant frequency dependence of the storage stiffness misfit"
        if abs(zl) > z_crit and abs(bl) * (hi - lo) > min_change * k_ref:
            text += (f"; the loss stiffness misfit {'falls' if bl < 0 else 'rises'} with "
                     "frequency (amplitude-dependent or rate-independent damping)")
        sig = abs(zs) if big else 0.0
    return FrequencyDependence(significance=float(sig), significant=fam is not None,
                               family=fam, reading=text, f_hz=f, dk=dk, dk_se=se,
                               storage_slope=bs, storage_slope_se=ss, loss_slope=bl,
                               loss_slope_se=sl, fit_band_hz=(lo, hi))


# ---------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------
def summarize(signatures) -> list[str]:
    """Readings of the significant signatures, most significant first (one line each)."""
    sig = [s for s in signatures if s.significant]
    sig.sort(key=lambda s: -s.significance)
    return [f"[{type(s).__name__}, z = {s.significance:.1f}] {s.reading}" for s in sig]
