"""The data's own scales: a best linear fit k_d, c (and m1) plus deflection, velocity and
force ranges, from which default priors are centred (``sim.effects.scaling``).

Why: priors taken from one device (the paper's isolator: k_d ~ 1e5 N/m) put a damper at
1e4 N s/m or a circuit in volts on a prior bound. Every quantity here comes from the
data set alone, by standard linear system identification (no model of the device):

* s.d.o.f. (force at m1, any motion sensor at m1): the dynamic stiffness
  D(w) = F / X = k - m w^2 + i c w from the FRF (the averaged H1 of random runs, the best
  linear approximation of multisine runs, ``sim.measure.periodic``; X = Y / (i w)^p for a
  sensor measuring the p-th derivative), fitted by linear least squares in relative
  error over the bins of coherence > 0.5 in the run's band; m is fitted too when
  ``m1`` is not known (the accelerance mass line) and subtracted when it is;
* component tests: D = G / dx (``rf_dataset.component_signals``), k + i c w, no mass;
* deflection and velocity ranges: of the fitted oscillator under the measured force
  (s.d.o.f.), of the measured dx (component tests);
* a table-only s.d.o.f. set: k = m1 (2 pi f_n)^2, c = 2 zeta sqrt(k m1), the lowest level.
Each run gives one fit; the geometric mean over runs is the estimate (levels of a
non-linear device differ; the priors built on it are wide). m.d.o.f. sets: None
(the isolator is not separable from the beam without the model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["DataScales", "data_scales"]

_P = {"displacement": 0, "velocity": 1, "acceleration": 2}


@dataclass(frozen=True)
class DataScales:
    """Linear scales of one data set (SI).

    Attributes:
        k_d: stiffness (N/m, or the data's force/motion units); c: damping (N s/m);
        m1: the mass the fit used (kg; fitted when ``m1_fitted``), None for components.
        x_rms: largest r.m.s. relative deflection over the runs (m), in the fit band;
        v_rms: largest r.m.s. relative velocity (m/s); f_rms: largest r.m.s. isolator
        force scale sqrt((k x)^2 + (c v)^2) (N) (component tests: the measured force).
        band_hz: (lo, hi) of the bins the fits used (Hz).
        method: how they were derived (one line, for summary.json / diagnosis.json).
        runs: per-run fits [{file, k_d, c, m}].
    """

    k_d: float
    c: float
    m1: float | None
    x_rms: float
    v_rms: float
    f_rms: float
    band_hz: tuple[float, float]
    method: str
    m1_fitted: bool = False
    runs: tuple = field(default=(), compare=False)

    def to_dict(self) -> dict:
        return {"k_d": self.k_d, "c": self.c, "m1": self.m1, "m1_fitted": self.m1_fitted,
                "x_rms": self.x_rms, "v_rms": self.v_rms, "f_rms": self.f_rms,
                "band_hz": list(self.band_hz), "method": self.method,
                "runs": [dict(r) for r in self.runs]}


def _first(ds, quantity, at):
    return next((s for s in ds.sensors if s.quantity == quantity and s.at == at), None)


def _motion(ds, at="m1"):
    for q in ("acceleration", "velocity", "displacement"):
        s = _first(ds, q, at)
        if s is not None:
            return s
    return None


def _frf(run, u, y):
    """(f Hz, H complex, ok mask) of y per u: BLA on excited lines, else Welch H1."""
    fs = run.sample_rate_hz
    if run.excitation == "multisine" and run.samples_per_period and run.excited_lines:
        from .periodic import best_linear_approximation
        b = best_linear_approximation(u, y, run.samples_per_period, fs, run.excited_lines,
                                      run.transient_periods or 0)
        snr = np.abs(b.G) ** 2 / np.maximum(b.variance, 1e-300)
        return b.frequency_hz, b.G, (snr > 4.0) if b.periods > 1 else np.ones(b.G.size, bool)
    from .spectra import frf_estimate
    n = u.size
    nper = int(min(8192, max(64, 2 ** int(math.log2(max(n // 8, 64))))))
    e = frf_estimate(u, y, fs, nperseg=min(nper, n))
    H = e.sxy / e.sxx
    with np.errstate(divide="ignore", invalid="ignore"):
        coh = np.abs(e.sxy) ** 2 / (e.sxx * e.syy)
    return e.f_hz, H, np.nan_to_num(coh) > 0.5


def _fit(w, D, m_known):
    """Relative-error least squares of D = k - m w^2 + i c w -> (k, c, m)."""
    a = 1.0 / np.abs(D)
    if m_known is None:
        A = np.zeros((2 * w.size, 3))
        A[: w.size, 0], A[: w.size, 1] = a, -w ** 2 * a
        A[w.size:, 2] = w * a
        b = np.concatenate([D.real * a, D.imag * a])
        k, m, c = np.linalg.lstsq(A, b, rcond=None)[0]
    else:
        m = float(m_known)
        re = D.real + m * w ** 2
        k = float(np.sum(re * a ** 2) / np.sum(a ** 2))
        c = float(np.sum(D.imag * w * a ** 2) / np.sum((w * a) ** 2))
    return float(k), float(c), float(m)


def _run_fit(ds, run, kind, m_known):
    fs = run.sample_rate_hz
    if kind == "component":
        from .rf_dataset import component_signals
        cs = component_signals(ds, run)
        u, y, p = cs.dx - np.mean(cs.dx), cs.G - np.mean(cs.G), 0
        f, H, ok = _frf(run, u, y)  # H = G / dx = D
        f_rms = float(np.std(cs.G))
    else:
        fsen, msen = _first(ds, "force", "m1"), _motion(ds)
        if fsen is None or msen is None:
            return None
        u = np.asarray(run.plus_x(fsen.name), float)
        y = np.asarray(run.plus_x(msen.name), float)
        p = _P[msen.quantity]
        f, H, ok = _frf(run, u - u.mean(), y - y.mean())
        f_rms = None
    w = 2.0 * np.pi * np.asarray(f, float)
    lo, hi = run.band_hz if run.band_hz else (0.0, fs / 2)
    ok = ok & (w > 0) & (f >= lo) & (f <= min(hi, 0.45 * fs)) & (np.abs(H) > 0)
    ok &= np.isfinite(H)
    if np.count_nonzero(ok) < 4:
        return None
    w, H, fk = w[ok], H[ok], np.asarray(f, float)[ok]
    D = H if kind == "component" else (1j * w) ** p / H  # F / X
    k, c, m = _fit(w, D, 0.0 if kind == "component" else m_known)
    if kind != "component":
        # deflection of the fitted linear oscillator under the measured force (in the
        # run's band): integrating a measured acceleration twice is ill-conditioned
        # at low frequency (leakage and the start transient grow as 1 / w^4)
        from .spectra import auto_spectrum
        s = auto_spectrum(u - u.mean(), fs, nperseg=min(4096, u.size))
        sel = (s.f_hz > 0) & (s.f_hz >= lo) & (s.f_hz <= min(hi, 0.45 * fs))
        ws = 2 * np.pi * s.f_hz[sel]
        H2 = 1.0 / np.abs(k - m * ws ** 2 + 1j * c * ws) ** 2
        df = s.f_hz[1] - s.f_hz[0]
        X2 = float(np.sum(s.value[sel] * H2) * df)
        V2 = float(np.sum(s.value[sel] * H2 * ws ** 2) * df)
    else:
        X2 = float(np.mean(u ** 2))
        V2 = float(np.mean((np.gradient(u) * fs) ** 2))
    return dict(file=run.file, k_d=k, c=c, m=m, x_rms=math.sqrt(X2), v_rms=math.sqrt(V2),
                f_rms=f_rms, f_lo=float(fk.min()), f_hi=float(fk.max()))


def data_scales(ds, m1=None) -> DataScales | None:
    """The :class:`DataScales` of data set ``ds``, or None when it has none (m.d.o.f.;
    no usable force/motion pair and no table; every fit non-physical).

    ``m1`` (kg): the isolated mass; default ``ds.rig.m1_kg``; None: fitted (s.d.o.f.).
    """
    kind = ds.rig.kind
    if kind == "mdof":
        return None
    m_known = m1 if m1 is not None else ds.rig.m1_kg
    fits, skipped = [], []
    for run in ds.runs:
        if run.excitation not in ("random", "multisine") and kind != "component":
            continue
        try:
            r = _run_fit(ds, run, kind, None if kind == "component" else m_known)
        except Exception as e:  # noqa: BLE001 - a run that cannot be fitted: said below
            r, why = None, f"{type(e).__name__}: {e}"
        else:
            why = "fewer than 4 usable FRF bins" if r is None else "a non-physical fit"
        if r is not None and r["k_d"] > 0 and r["c"] > 0 and (kind == "component"
                                                              or r["m"] > 0):
            fits.append(r)
        else:
            skipped.append(f"{run.file} ({why})")
    if fits:
        g = lambda key: float(np.exp(np.mean([np.log(r[key]) for r in fits])))  # noqa: E731
        k, c = g("k_d"), g("c")
        m = None if kind == "component" else g("m")
        x = max(r["x_rms"] for r in fits)
        v = max(r["v_rms"] for r in fits)
        F = (max(r["f_rms"] for r in fits) if kind == "component"
             else max(math.hypot(k * r["x_rms"], c * r["v_rms"]) for r in fits))
        band = (min(r["f_lo"] for r in fits), max(r["f_hi"] for r in fits))
        src = ("dynamic stiffness G/dx of the component runs" if kind == "component"
               else "dynamic stiffness F/X of the force and m1 motion (H1 / BLA)")
        how = (f"linear least squares of k - m w^2 + i c w ({src}) per run, geometric "
               f"mean over {len(fits)} runs; m1 "
               + ("not used" if kind == "component" else
                  "given" if m_known is not None else "fitted (accelerance mass line)")
               + ("; runs not used: " + ", ".join(skipped) if skipped else ""))
        runs = tuple({k2: r[k2] for k2 in ("file", "k_d", "c", "m")} for r in fits)
        return DataScales(k, c, m, x, v, F, band, how, kind != "component"
                          and m_known is None, runs)
    t = ds.modal
    if t is None or m_known is None:
        return None
    modes = np.asarray(t.mode)
    lv = np.asarray(t.level_rms_n, float)
    sel = modes == modes.min()
    if not np.any(sel):
        return None
    i = np.flatnonzero(sel)[np.argmin(lv[sel])]
    fn, z = float(np.asarray(t.frequency_hz)[i]), float(np.asarray(t.damping_ratio)[i])
    k = m_known * (2 * math.pi * fn) ** 2
    c = 2 * z * math.sqrt(k * m_known)
    if not (k > 0 and c > 0):
        return None
    # white force over 0..1024 Hz (the modal table's default band): x^2 = G0 / (4 k c)
    G0 = float(np.nanmax(lv)) ** 2 / 1024.0
    x = math.sqrt(G0 / (4 * k * c))
    v = x * 2 * math.pi * fn
    return DataScales(k, c, float(m_known), x, v, math.hypot(k * x, c * v),
                      (fn / 2, 2 * fn), "modal table: k = m1 (2 pi f_n)^2, c = 2 zeta "
                      "sqrt(k m1) at the lowest level; x_rms of a white force over "
                      "0-1024 Hz at the highest level")
