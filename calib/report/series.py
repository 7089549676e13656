"""Report figures of spectral and time-domain calibrations (posterior predictive checks).

* :func:`frf_figure` (spectral): per observable ``H_<sensor>_<run>`` (one run = one force
  level) the magnitude and phase of the measured H1 over the 50 % and 90 % bands and the
  median of the posterior predictive H1 (replicated FRFs: model FRF + the likelihood's
  noise, ``posterior_predictive`` group of posterior.nc; quantiles of |H| and of the phase
  per bin).
* :func:`timeseries_figure` (time-domain): a short window (the first ``window_s`` of the
  first compared block) of every ``y_<channel>_<run>_series``: measured samples over the
  50 % / 90 % bands and median of the replicated records (simulation + N(0, sigma^2)).
* :func:`modal_vs_level_figure`: posterior f_n and zeta of the calibrated model against
  force level (bands), with the data set's modal table as points when it has one.
* :func:`series_residuals_figure`: standardised residuals (observed - predictive median)
  / predictive sd -- per FRF bin (real and imaginary parts) against frequency, or per
  block r.m.s. against time.
"""

from __future__ import annotations

import numpy as np

__all__ = ["likelihood_kind", "frf_figure", "timeseries_figure", "series_residuals_figure",
           "modal_vs_level_figure", "force_psd_figure"]


def likelihood_kind(idata) -> str:
    """``"modal-table"``, ``"spectral"``, ``"time-domain"`` or ``"restoring-force"`` from
    the observables."""
    names = list(idata.observed_data.data_vars)
    if any(n.endswith("_series") for n in names):
        return "time-domain"
    if names and all(n.startswith("G_") for n in names):
        return "restoring-force"
    if names and all(n.startswith("H_") for n in names):
        return "spectral"
    return "modal-table"


def _plt():
    from . import _mpl
    return _mpl()


def _grid(n, ncol=3):
    ncol = min(ncol, n)
    return ncol, -(-n // ncol)


def _pp(idata, n):
    v = np.asarray(idata.posterior_predictive[n].values)
    return v.reshape((-1,) + v.shape[2:])


def frf_figure(idata) -> str:
    """Base64 PNG: measured H1 vs posterior predictive bands, magnitude and phase."""
    from . import _png
    plt = _plt()
    names = [n for n in idata.observed_data.data_vars if n.startswith("H_")]
    ncol, nrow = _grid(len(names))
    fig, ax = plt.subplots(2 * nrow, ncol, figsize=(4.6 * ncol, 5.2 * nrow), squeeze=False,
                           sharex="col")
    cd = idata.constant_data
    for i, n in enumerate(names):
        r, c = divmod(i, ncol)
        am, ap = ax[2 * r, c], ax[2 * r + 1, c]
        obs = idata.observed_data[n]
        f = np.asarray(obs.coords[obs.dims[0]].values, float)
        y = np.asarray(obs.values)
        h = y[..., 0] + 1j * y[..., 1]
        pp = _pp(idata, n)
        hp = pp[..., 0] + 1j * pp[..., 1]
        run = obs.dims[0][len("freq_"):]
        mag = np.nanquantile(np.abs(hp), [0.05, 0.25, 0.5, 0.75, 0.95], axis=0)
        ref = np.unwrap(np.angle(np.nanmedian(hp.real, 0) + 1j * np.nanmedian(hp.imag, 0)))
        ph = np.degrees(np.angle(hp * np.exp(-1j * ref)) + ref)  # unwrapped about the median
        phq = np.nanquantile(ph, [0.05, 0.25, 0.5, 0.75, 0.95], axis=0)
        for a, q, meas in ((am, mag, np.abs(h)),
                           (ap, phq, np.degrees(np.angle(h * np.exp(-1j * ref)) + ref))):
            a.fill_between(f, q[0], q[4], color="C1", alpha=0.2, lw=0, label="90 %")
            a.fill_between(f, q[1], q[3], color="C1", alpha=0.45, lw=0, label="50 %")
            a.plot(f, q[2], "-", color="C1", lw=1, label="predictive median")
            a.plot(f, meas, ".", color="k", ms=2.5, label="measured H1")
        am.set_yscale("log")
        lv = cd.get(f"level_rms_n_{run}")
        lvt = f", {float(lv.values):.3g} N r.m.s." if lv is not None else ""
        am.set_title(f"{n[2:]}{lvt}", fontsize=9)
        am.set_ylabel("|H| (sensor unit / N)")
        ap.set_ylabel("phase (deg)")
        ap.set_xlabel("frequency (Hz)")
        if i == 0:
            am.legend(fontsize=7)
    for j in range(len(names), nrow * ncol):
        r, c = divmod(j, ncol)
        ax[2 * r, c].axis("off")
        ax[2 * r + 1, c].axis("off")
    fig.suptitle("posterior predictive FRFs per run (level): median, 50 % and 90 % bands")
    fig.tight_layout()
    return _png(fig)


def force_psd_figure(idata) -> str:
    """Base64 PNG (restoring force): per run the measured isolator force's block PSD
    against the posterior predictive (replicated force: model + noise) median and 90 %
    band, N^2/Hz."""
    from . import _png
    plt = _plt()
    names = [n for n in idata.observed_data.data_vars if n.startswith("G_")]
    ncol, nrow = _grid(len(names))
    fig, ax = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.4 * nrow), squeeze=False)
    for i, n in enumerate(names):
        a = ax[i // ncol][i % ncol]
        obs = idata.observed_data[n]
        f = np.asarray(obs.coords[obs.dims[0]].values, float)
        pp = _pp(idata, n)
        lo, md, hi = np.nanquantile(pp, [0.05, 0.5, 0.95], axis=0)
        a.fill_between(f, lo, hi, color="C0", alpha=0.3, lw=0, label="predictive 90 %")
        a.plot(f, md, color="C0", lw=1, label="predictive median")
        a.plot(f, np.asarray(obs.values), ".", ms=2, color="k", label="measured")
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_title(n[2:], fontsize=9)
        a.set_xlabel("frequency (Hz)")
        a.set_ylabel("force PSD (N^2/Hz)")
    for j in range(len(names), nrow * ncol):
        ax[j // ncol][j % ncol].axis("off")
    ax[0][0].legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def timeseries_figure(idata, window_s: float = 0.25) -> str:
    """Base64 PNG: measured vs replicated records over the first ``window_s`` seconds."""
    from . import _png
    plt = _plt()
    names = [n for n in idata.observed_data.data_vars if n.endswith("_series")]
    ncol, nrow = _grid(len(names))
    fig, ax = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.2 * nrow), squeeze=False)
    for i, n in enumerate(names):
        a = ax[divmod(i, ncol)]
        obs = idata.observed_data[n]
        bdim, sdim = obs.dims
        t0 = float(obs.coords[bdim].values[0])
        ts = np.asarray(obs.coords[sdim].values, float)
        k = max(2, int(np.searchsorted(ts, window_s)))
        t = t0 + ts[:k]
        y = np.asarray(obs.values)[0, :k]
        q = np.nanquantile(_pp(idata, n)[:, 0, :k], [0.05, 0.25, 0.5, 0.75, 0.95], axis=0)
        a.fill_between(t, q[0], q[4], color="C1", alpha=0.2, lw=0, label="90 %")
        a.fill_between(t, q[1], q[3], color="C1", alpha=0.45, lw=0, label="50 %")
        a.plot(t, q[2], "-", color="C1", lw=1, label="predictive median")
        a.plot(t, y, "-", color="k", lw=0.7, label="measured")
        run = bdim[len("block_"):]
        lv = idata.constant_data.get(f"level_rms_n_{run}")
        lvt = f", {float(lv.values):.3g} N r.m.s." if lv is not None else ""
        a.set_title(n[2:-len("_series")] + lvt, fontsize=9)
        a.set_xlabel("time (s)")
        a.set_ylabel("response (sensor unit)")
        if i == 0:
            a.legend(fontsize=7)
    for j in range(len(names), nrow * ncol):
        ax[divmod(j, ncol)].axis("off")
    fig.suptitle(f"posterior predictive records (first {window_s:g} s of the first block)")
    fig.tight_layout()
    return _png(fig)


def series_residuals_figure(idata) -> str:
    """Base64 PNG: standardised residuals per FRF bin or per block r.m.s."""
    from . import _png
    plt = _plt()
    kind = likelihood_kind(idata)
    names = [n for n in idata.observed_data.data_vars
             if (n.startswith("H_") if kind == "spectral" else not n.endswith("_series"))]
    fig, a = plt.subplots(1, 1, figsize=(10, 3.5))
    a.axhspan(-2, 2, color="0.9")
    for i, n in enumerate(names):
        obs = idata.observed_data[n]
        x = np.asarray(obs.coords[obs.dims[0]].values, float)
        y = np.asarray(obs.values)
        pp = _pp(idata, n)
        r = (y - np.nanmedian(pp, 0)) / np.nanstd(pp, 0)
        if kind == "spectral":
            a.plot(x, r[..., 0], ".", ms=2, color=f"C{i % 10}", label=f"{n[2:]} (re, im)")
            a.plot(x, r[..., 1], ".", ms=2, color=f"C{i % 10}")
        else:
            a.plot(x, r, "o-", ms=3, color=f"C{i % 10}", label=n[2:])
    a.axhline(0, color="k", lw=0.5)
    a.set_xlabel("block start (s)" if kind == "time-domain" else "frequency (Hz)")
    a.set_ylabel("standardised residual")
    a.set_title("(observed - predictive median) / predictive sd")
    a.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    return _png(fig)


def modal_vs_level_figure(idata, problem, max_draws: int = 200, seed: int = 0):
    """Base64 PNG of the posterior f_n and zeta of the calibrated model against force
    level (median, 50 % and 90 % bands over ``max_draws`` posterior draws): the effective
    modes of rig + isolator at each run's r.m.s. force over its band
    (:class:`calib.likelihood.modal_predict.ModalPredictor`: exact linear modes, or the
    Gaussian equivalent linearisation of a non-linear isolator, paper §5-7). With a modal
    table in the data set its f_n / zeta are drawn as points. None when the modes cannot
    be computed (the reason is returned second)."""
    from sim.errors import IsocalError

    from ..likelihood.modal_predict import ModalPredictor
    from . import _png
    lik = problem.inner
    levels = np.array([r.level_rms_n for r in lik.runs])
    o = np.argsort(levels)
    M = 1 if problem.dataset.rig.kind == "sdof" else 2
    space, pr = problem.space, problem.predictor
    try:
        mp = ModalPredictor(problem.rig, problem.spec.isolator, pr.param_names,
                            problem.spec.rig_free, levels=levels[o],
                            band_hz=lik.runs[0].band_hz, n_modes=M,
                            n_elements=int(problem.options.get("n_elements", 4)),
                            gamma_ref_m=problem.spec.gamma_ref_m)
        post = idata.posterior
        X = np.stack([post[n].values.ravel() for n in space.names], axis=-1)
        rng = np.random.default_rng(seed)
        if X.shape[0] > max_draws:
            X = X[rng.choice(X.shape[0], max_draws, replace=False)]
        full = space.full_theta(X)
        cols = [space.order.index(n) for n in pr.param_names]
        f, z, ok = mp(full[:, cols])
    except IsocalError as e:
        return None, str(e)
    f = np.where(ok[..., None], f, np.nan)
    z = np.where(ok[..., None], z, np.nan) * 100.0
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4), squeeze=False)
    x = levels[o]
    tab = getattr(problem.dataset, "modal", None)
    for a, y, lab in ((ax[0, 0], f, "f_n (Hz)"), (ax[0, 1], z, "zeta (%)")):
        for m in range(M):
            q = np.nanquantile(y[..., m], [0.05, 0.25, 0.5, 0.75, 0.95], axis=0)
            col = f"C{m}"
            a.fill_between(x, q[0], q[4], color=col, alpha=0.15, lw=0)
            a.fill_between(x, q[1], q[3], color=col, alpha=0.3, lw=0)
            a.plot(x, q[2], "o-", color=col, ms=3, label=f"model mode {m + 1}")
        a.set_xscale("log")
        from matplotlib.ticker import NullFormatter
        a.xaxis.set_minor_formatter(NullFormatter())
        a.set_xlabel("force level (N r.m.s.)")
        a.set_ylabel(lab)
        a.legend(fontsize=7)
    _table_points(ax[0], tab)
    fig.suptitle("calibrated model's effective modes against level: median, 50 % and "
                 "90 % posterior bands" + (" (points: data-set modal table)" if tab else ""))
    fig.tight_layout()
    return _png(fig), ""


def _table_points(ax, tab):
    """Overlay the modal table's f_n and zeta (if the data set has one)."""
    if tab is None:
        return
    try:
        from ..likelihood.modal_table import ModalObservations
        obs = ModalObservations.from_table(tab, kind_sdof=False)
    except Exception:  # noqa: BLE001 - an overlay only; the figure stands without it
        return
    kind = np.asarray(obs.kind)
    li = np.asarray(obs.level_index)
    lv = np.where(li >= 0, np.asarray(obs.levels)[np.maximum(li, 0)], np.nan)
    for k, a, sc in (("f", ax[0], 1.0), ("zeta", ax[1], 100.0)):
        sel = (kind == k) & np.isfinite(lv)
        if np.any(sel):
            a.errorbar(lv[sel], np.asarray(obs.value)[sel] * sc,
                       yerr=2 * np.asarray(obs.sd)[sel] * sc, fmt="kx", ms=5,
                       label="modal table (+-2 sd)")
