"""Model-against-data curves of a diagnosis, for its report (what each plot shows).

:func:`model_curves` re-builds the loop's likelihood on the data set and evaluates it at
the fitted models (baseline and selected; MAP, and posterior draws where the
:class:`~calib.discrepancy.loop.Diagnosis` holds them): per run the measured and model
observable with the residual normalised by the noise model's sd, and per level the
effective (best linear) natural frequency and damping ratio.

* restoring-force likelihood: the band-passed isolator force, displacement and velocity
  in the time domain (inverse DFT of the likelihood's own bins over the flat part of its
  taper: what the likelihood compares), the residual (G - G_model) / sd_noise (the noise
  sd from the likelihood's bin variances S_k); effective k and c per level by weighted
  least squares G_k ~ k X_k + c V_k over the bins (weights 1 / S_k), the same fit on the
  model force; f_n = sqrt(k / m1) / 2 pi, zeta = c / (2 sqrt(k m1)) (s.d.o.f.). The
  measured motion's noise biases the measured values (errors in variables; ~0.1 % of
  zeta at 2 N on hidden-maxwell, a few of their sd), as it biases the likelihood: a
  fitted model absorbs it, a model at the true parameters sits that far off.
* spectral likelihood: measured H1 and model FRF per run and channel, (H1 - H) / s;
  spectral and modal-table: the models' first-mode f_n / zeta per level by equivalent
  linearisation (``ModalPredictor``), against the data set's modal table if it has one.
Residual spectra: |z|^2 per bin (1 under a correct model) for band means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.errors import ParameterError

__all__ = ["RunCurves", "LevelTrend", "ModelCurves", "model_curves", "band_excess"]


@dataclass(frozen=True)
class RunCurves:
    """One run's (or one spectral channel's) measured vs model curves, SI units.

    ``kind`` "restoring-force": ``t_s``, ``dx_m``, ``dv_m_s``, ``g_n`` (measured force)
    and ``model[m]`` (model force, N) over the taper's flat span, ``resid[m]`` =
    (g - model) / ``noise_sd[m]`` (N). "spectral": ``f_hz``, complex ``h`` (measured
    H1) and ``model[m]``, ``resid[m]`` = (H1 - H) / s, ``unit`` of H. Both: ``f_bins``
    (Hz) and ``z2[m]`` = |z_k|^2 per bin of the likelihood. ``m`` is "baseline" or
    "selected". Restoring force: ``kstar`` {"f_hz", "measured", m}: the dynamic stiffness
    sum(G X*) / sum(|X|^2) (N/m, complex) per frequency block of the likelihood.
    """

    label: str
    level_rms_n: float
    kind: str
    f_bins: np.ndarray
    z2: dict
    model: dict
    resid: dict
    t_s: np.ndarray | None = None
    dx_m: np.ndarray | None = None
    dv_m_s: np.ndarray | None = None
    g_n: np.ndarray | None = None
    noise_sd: dict = field(default_factory=dict)
    f_hz: np.ndarray | None = None
    h: np.ndarray | None = None
    unit: str = ""
    kstar: dict = field(default_factory=dict)


@dataclass(frozen=True)
class LevelTrend:
    """Effective f_n (Hz) and zeta (-) against level (N r.m.s.).

    ``measured``: {"f_n", "f_sd", "zeta", "zeta_sd"} arrays (L,) (None when the data
    give no per-level estimate); ``model[m]``: {"f_n", "zeta"} at the MAP (L,) and, with
    posterior draws, "f_lo", "f_hi", "zeta_lo", "zeta_hi" (5 % / 95 % quantiles).
    ``quantity``: "f_n/zeta" (s.d.o.f.) or "k/c" (component tests: f_n holds k_eq N/m,
    zeta c_eq N s/m).
    """

    levels: np.ndarray
    measured: dict | None
    model: dict
    quantity: str = "f_n/zeta"


@dataclass(frozen=True)
class ModelCurves:
    """Everything :func:`model_curves` computes: ``models`` {m: spec name}."""

    likelihood: str
    models: dict
    runs: list
    trend: LevelTrend | None
    notes: list = field(default_factory=list)


def _fits(diagnosis, model):
    """{m: (spec, theta_map, draws or None)} of the baseline and the selected model."""
    from .builder import strip_model_error
    from .candidates import add_effect, as_candidate

    if isinstance(diagnosis, dict):
        spec = strip_model_error(diagnosis["baseline"] if model is None else model)
        out = {"baseline": (spec, diagnosis.get("baseline_params") or {}, None)}
        if diagnosis.get("selected"):
            s2 = spec
            for e in diagnosis["selected"]:
                s2 = add_effect(s2, as_candidate(e))
            out["selected"] = (s2, diagnosis.get("final_params") or {}, None)
        return out
    b, f = diagnosis.baseline_fit, diagnosis.final_fit
    out = {"baseline": (b.spec, b.theta_map, b.draws)}
    if diagnosis.selected:
        out["selected"] = (f.spec, f.theta_map, f.draws)
    return out


def _full(lik, space, rows):
    """(N, n_free) rows in ``space.names`` order -> theta_full in lik.param_names order."""
    full = space.full_theta(np.atleast_2d(np.asarray(rows, float)))
    perm = [space.order.index(n) for n in lik.param_names]
    return full[:, perm]


def _map_row(space, theta_map):
    missing = [n for n in space.names if n not in theta_map or theta_map[n] is None]
    if missing:
        raise ParameterError("diagnosis", f"fitted values of {missing}",
                             sorted(theta_map))
    return np.array([[theta_map[n] for n in space.names]])


def _draw_rows(draws, n_draws, rng):
    if draws is None or len(draws) == 0 or n_draws <= 0:
        return None
    g = np.random.default_rng(rng)
    k = min(int(n_draws), len(draws))
    return np.asarray(draws)[np.sort(g.choice(len(draws), k, replace=False))]


def _time_signal(p, X):
    """Inverse DFT of bins X (at p.bins) over the valid span; the flat taper part."""
    full = np.zeros(p.nv // 2 + 1, complex)
    full[p.bins] = X
    return np.fft.irfft(full, p.nv)


def _ls_kc(G, X, V, S):
    """Weighted least squares G ~ k X + c V (complex bins, var S each): k, c, cov (2, 2)."""
    s = np.sqrt(S / 2.0)
    A = np.concatenate([np.stack([X.real, V.real], -1), np.stack([X.imag, V.imag], -1)])
    A = A / np.concatenate([s, s])[:, None]
    b = np.concatenate([G.real, G.imag]) / np.concatenate([s, s])
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    return sol[0], sol[1], cov


def _fz(k, c, m1):
    """f_n (Hz), zeta of k (N/m), c (N s/m) on mass m1 (kg)."""
    k = np.asarray(k, float)
    with np.errstate(invalid="ignore"):
        return np.sqrt(k / m1) / (2 * math.pi), np.asarray(c) / (2 * np.sqrt(k * m1))


def _rf_curves(builder, fits, n_draws, rng):
    out_runs, per_model = [], {}
    lik0 = None
    for m, (spec, tmap, draws) in fits.items():
        lik, space = builder(spec)
        lik0 = lik0 or lik
        th = _full(lik, space, _map_row(space, tmap))
        Gm, ok = lik.model_force(th)
        S = lik.noise_variance(th)
        rows = _draw_rows(draws, n_draws, rng)
        Gd = lik.model_force(_full(lik, space, rows))[0] if rows is not None else None
        per_model[m] = (lik, Gm, S, Gd)
    # data are the same for every model: the first model's likelihood's prepared runs
    meas = {"f_n": [], "f_sd": [], "zeta": [], "zeta_sd": []}
    model_tr = {m: {"f_n": [], "zeta": [], "f_lo": [], "f_hi": [], "zeta_lo": [],
                    "zeta_hi": []} for m in fits}
    levels = []
    component = any(r.kind == "component" for r in lik0.runs)
    for run, p in zip(lik0.runs, lik0.prepared_runs, strict=True):
        name = f"G_{run.label}"
        flat = np.flatnonzero(p.w >= 1.0 - 1e-12)
        if flat.size < 8:
            flat = np.flatnonzero(p.w >= 0.5)
        t = (p.i0 + flat) / p.fs
        g = _time_signal(p, p.G)[flat]
        dx = _time_signal(p, p.XW)[flat]
        dv = _time_signal(p, p.VW)[flat]
        model, resid, sd, z2 = {}, {}, {}, {}
        S_ref = None
        for m, (_, Gm, S, _) in per_model.items():
            Sk = S[name][0]
            S_ref = Sk if S_ref is None else S_ref
            gm = _time_signal(p, Gm[name][0])[flat]
            sd[m] = math.sqrt(2.0 * float(np.sum(Sk)) / (p.nv * p.sw2))
            model[m] = gm
            resid[m] = (g - gm) / sd[m]
            z2[m] = np.abs(p.G - Gm[name][0]) ** 2 / Sk
        level = float(run.rf.level_rms_n) if getattr(run.rf, "level_rms_n", None) \
            is not None else _level_of(builder, run.label)
        levels.append(level)
        xx = p.block_sum(np.abs(p.XW) ** 2)
        ks = {"f_hz": p.f_block.copy(), "measured": p.block_sum(p.G * p.XW.conj()) / xx}
        for m, (_, Gm, _, _) in per_model.items():
            ks[m] = p.block_sum(Gm[name][0] * p.XW.conj()) / xx
        out_runs.append(RunCurves(run.label, level, "restoring-force", p.f.copy(), z2,
                                  model, resid, t_s=t, dx_m=dx, dv_m_s=dv, g_n=g,
                                  noise_sd=sd, kstar=ks))
        # effective k, c: measured with the first model's noise variances
        k, c, cov = _ls_kc(p.G, p.XW, p.VW, S_ref)
        if component:
            meas["f_n"].append(k)
            meas["zeta"].append(c)
            meas["f_sd"].append(math.sqrt(cov[0, 0]))
            meas["zeta_sd"].append(math.sqrt(cov[1, 1]))
        else:
            f, z = _fz(k, c, run.m1)
            # delta method: df/dk = f / 2k; dz/dk = -z / 2k, dz/dc = z / c
            J = np.array([[f / (2 * k), 0.0], [-z / (2 * k), 1.0 / (2 * math.sqrt(k * run.m1))]])
            C = J @ cov @ J.T
            meas["f_n"].append(f)
            meas["zeta"].append(z)
            meas["f_sd"].append(math.sqrt(C[0, 0]))
            meas["zeta_sd"].append(math.sqrt(C[1, 1]))
        for m, (_, Gm, _, Gd) in per_model.items():
            km, cm, _ = _ls_kc(Gm[name][0], p.XW, p.VW, S_ref)
            fm, zm = (km, cm) if component else _fz(km, cm, run.m1)
            model_tr[m]["f_n"].append(float(fm))
            model_tr[m]["zeta"].append(float(zm))
            if Gd is not None:
                kc = [_ls_kc(gd, p.XW, p.VW, S_ref)[:2] for gd in Gd[name]
                      if np.all(np.isfinite(gd))]
                kd, cd = np.array(kc).T
                fd, zd = (kd, cd) if component else _fz(kd, cd, run.m1)
                for key, v in (("f", fd), ("zeta", zd)):
                    lo, hi = np.nanquantile(v, [0.05, 0.95])
                    model_tr[m][f"{key}_lo"].append(float(lo))
                    model_tr[m][f"{key}_hi"].append(float(hi))
    order = np.argsort(levels, kind="stable")
    runs = [out_runs[i] for i in order]

    def arr(d):
        return {k: np.asarray(v, float)[order] for k, v in d.items() if len(v) == len(order)}

    trend = LevelTrend(np.asarray(levels)[order], arr(meas),
                       {m: arr(v) for m, v in model_tr.items()},
                       quantity="k/c" if component else "f_n/zeta")
    return runs, trend


def _level_of(builder, label):
    for i, r in enumerate(builder.dataset.runs):
        if r.file == label or r.file.rsplit(".", 1)[0] == label or str(i) == label:
            return float(r.level_rms_n)
    return float("nan")


def _spectral_curves(builder, fits):
    per_model = {}
    lik0 = None
    for m, (spec, tmap, _) in fits.items():
        lik, space = builder(spec)
        lik0 = lik0 or lik
        th = _full(lik, space, _map_row(space, tmap))
        per_model[m] = (lik.predict_frf(th)[0], lik.residuals(th))
    runs = []
    for r, (run, sp) in enumerate(zip(lik0.runs, lik0.spectra, strict=True)):
        for c, ch in enumerate(lik0.channels):
            name = lik0.observable_names[r][c]
            model = {m: H[name][0] for m, (H, _) in per_model.items()}
            resid = {m: z[name][0] for m, (_, z) in per_model.items()}
            z2 = {m: np.abs(v) ** 2 for m, v in resid.items()}
            unit = {0: "m/N", 1: "m/(N s)", 2: "(m/s²)/N"}.get(ch.order, "")
            runs.append(RunCurves(f"{run.label} {ch.name}", float(run.level_rms_n),
                                  "spectral", sp.f_hz.copy(), z2, model, resid,
                                  f_hz=sp.f_hz.copy(), h=sp.h1[c].copy(), unit=unit))
    runs.sort(key=lambda rc: rc.level_rms_n)
    return runs


def _modal_trend(builder, fits, n_draws, rng):
    """First-mode f_n / zeta per level of each model (equivalent linearisation,
    :class:`calib.likelihood.modal_predict.ModalPredictor`; bands over posterior draws),
    measured: the data set's modal table (mode 1, with its sd) when it has one."""
    from ..likelihood.modal_predict import ModalPredictor, power_law_names

    lv = np.asarray(builder.levels, float)
    band = tuple(builder.options.get("band_hz_excitation", (0.0, 1024.0)))
    r0 = next((r for r in builder.dataset.runs if r.excitation == "random"), None)
    if r0 is not None and r0.band_hz is not None:
        band = tuple(r0.band_hz)
    model = {}
    for m, (spec, tmap, draws) in fits.items():
        iso_names, _ = power_law_names(spec.isolator, getattr(spec, "gamma_ref_m", None))
        names = tuple(iso_names) + tuple(spec.rig_free)
        pr = ModalPredictor(builder.rig(spec), spec.isolator, names, spec.rig_free,
                            levels=lv, band_hz=band, n_modes=1,
                            gamma_ref_m=getattr(spec, "gamma_ref_m", None))
        base = {**dict(spec.fixed_isolator), **tmap}
        rows = [[base[n] for n in names]]
        sub = _draw_rows(draws, n_draws, rng)
        free = list(tmap)
        for row in [] if sub is None else sub:
            v = {**base, **dict(zip(free, row, strict=True))}
            rows.append([v[n] for n in names])
        f, z, ok = pr(np.asarray(rows, float))
        f, z = np.where(ok, f[..., 0], np.nan), np.where(ok, z[..., 0], np.nan)
        d = {"f_n": f[0], "zeta": z[0]}
        if len(rows) > 2 and np.all(np.any(np.isfinite(f[1:]), axis=0)):
            d["f_lo"], d["f_hi"] = np.nanquantile(f[1:], [0.05, 0.95], axis=0)
            d["zeta_lo"], d["zeta_hi"] = np.nanquantile(z[1:], [0.05, 0.95], axis=0)
        model[m] = d
    meas = None
    t = builder.dataset.modal
    if t is not None:
        lvl = np.asarray(t.level_rms_n, float)
        mode = np.asarray(t.mode)
        rows = [np.flatnonzero((mode == 1) & np.isclose(lvl, x, rtol=1e-9)) for x in lv]
        if all(r.size == 1 for r in rows):
            i = np.array([r[0] for r in rows])

            def col(name):
                v = getattr(t, name)
                return np.full(lv.size, np.nan) if v is None else np.asarray(v, float)[i]
            meas = {"f_n": col("frequency_hz"), "f_sd": col("frequency_sd_hz"),
                    "zeta": col("damping_ratio"), "zeta_sd": col("damping_ratio_sd")}
    return LevelTrend(lv, meas, model)


def model_curves(diagnosis, dataset=None, *, model=None, likelihood=None, n_draws=60,
                 rng=0, **options) -> ModelCurves:
    """Curves of the baseline and the selected model against the data (module doc).

    Args:
        diagnosis: a :class:`~calib.discrepancy.loop.Diagnosis` (MAP and posterior draws:
            model bands) or its ``diagnosis.json`` dict (MAP only).
        dataset: the data set (path, bundled name, Dataset); default
            ``settings["dataset_path"]`` or ``settings["dataset"]``.
        model: the baseline spec when ``diagnosis`` is a dict whose baseline is not a
            built-in name (a TOML spec path / ModelSpec).
        likelihood: default ``settings["likelihood"]``; options: the likelihood options
            of the diagnosis (default ``settings["likelihood_options"]``).
        n_draws: posterior draws for the model bands; rng: their selection's seed.
    """
    from .builder import LikelihoodBuilder

    d = diagnosis if isinstance(diagnosis, dict) else None
    s = (d or {}).get("settings") if d is not None else diagnosis.settings
    s = s or {}
    dataset = dataset or s.get("dataset_path") or s.get("dataset")
    if dataset is None:
        raise ParameterError("dataset", "the diagnosis's data set (path or bundled name)")
    kind = likelihood or s.get("likelihood")
    opts = {**(s.get("likelihood_options") or {}), **options}
    builder = LikelihoodBuilder(dataset, kind, **opts)
    fits = _fits(diagnosis, model)
    names = {m: v[0].name for m, v in fits.items()}
    notes = []
    if builder.kind == "restoring-force":
        runs, trend = _rf_curves(builder, fits, n_draws, rng)
    else:
        runs = _spectral_curves(builder, fits) if builder.kind == "spectral" else []
        if builder.kind != "spectral":
            notes.append("modal-table data: no records to plot against the model")
        try:
            trend = _modal_trend(builder, fits, n_draws, rng)
        except Exception as e:  # noqa: BLE001 - the other curves stand without it
            trend = None
            notes.append(f"f_n / zeta per level not computed: {type(e).__name__}: {e}")
        if trend is not None and trend.measured is None:
            notes.append("first-mode f_n / zeta per level: the models' only (no modal "
                         "table with these levels to compare with)")
    return ModelCurves(builder.kind, names, runs, trend, notes)


def band_excess(f_bins, z2, n_bands: int = 40, p: float = 1e-3):
    """Band means of |z|^2 and where they exceed the noise.

    The bins are grouped into ``n_bands`` equal-width frequency bands; under a correct
    model each |z_k|^2 ~ Exp(1) (complex Gaussian residual), so a band mean of n bins is
    Gamma(n, 1/n): it exceeds the noise when above that law's 1 - ``p`` quantile.
    Returns (band centres Hz, band means, thresholds, exceeds bool), each (n_bands',)
    (empty bands dropped)."""
    from scipy.stats import gamma

    f = np.asarray(f_bins, float)
    v = np.asarray(z2, float)
    ok = np.isfinite(v)
    f, v = f[ok], v[ok]
    if f.size == 0:
        e = np.array([])
        return e, e, e, e.astype(bool)
    edges = np.linspace(f.min(), f.max() * (1 + 1e-12), int(n_bands) + 1)
    idx = np.clip(np.searchsorted(edges, f, side="right") - 1, 0, int(n_bands) - 1)
    n = np.bincount(idx, minlength=int(n_bands)).astype(float)
    tot = np.bincount(idx, weights=v, minlength=int(n_bands))
    fc = np.bincount(idx, weights=f, minlength=int(n_bands))
    keep = n > 0
    n, tot, fc = n[keep], tot[keep], fc[keep]
    mean = tot / n
    thr = gamma.ppf(1.0 - p, n, scale=1.0 / n)
    return fc / n, mean, thr, mean > thr
