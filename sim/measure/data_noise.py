"""Every sensor's noise of a data set, from the data when it is not declared.

One data-set level rule (issue 17, item 1): a declared ``noise_rms`` is kept; else the
between-period estimate of the multisine runs (Pintelon & Schoukens: the periodic signal
and its non-linear distortion cancel from the variance over steady periods, so it sees
noise only; :mod:`sim.measure.periodic`), else the random-run estimator
(:func:`sim.measure.noise_estimate.estimate_noise`: quiet segment, LPM, out-of-band).
Either may find none (rms None and the reason). :func:`with_data_noise` returns the data
set with the estimates filled in as the sensors' ``noise_rms`` (each filled sensor's
``meta["noise_method"]`` says how) and the estimates in ``dataset.meta["noise"]``, so
every likelihood reads one noise model and every output can say where it came from.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .noise_estimate import NoiseEstimate, estimate_noise
from .periodic import period_spectra

__all__ = ["periodic_noise", "dataset_noise", "with_data_noise", "apply_noise", "noise_report",
           "NOISE_META_KEY"]

#: ``Dataset.meta`` key holding {sensor: NoiseEstimate.to_dict()} after :func:`with_data_noise`
NOISE_META_KEY = "noise"


def _run_periodic(run, name) -> NoiseEstimate:
    """Between-period estimate of one sensor of one multisine run."""
    P, N, tr = run.periods, run.samples_per_period, run.transient_periods or 0
    fs = run.sample_rate_hz
    if P is None or N is None or P - tr < 2:
        return NoiseEstimate(name, None, None, 0.0, None, f"run {run.file}: fewer than 2 "
                             "steady periods (no between-period variance)")
    x = np.asarray(run.data[name], dtype=float)[: P * N]
    sp = period_spectra(x, N, fs, tr)
    # each complex bin's s2 has 2 (P - 1) chi-square dof (DC and Nyquist: P - 1); summed
    # over the N two-sided bins (N/2 - 1 independent pairs) ~ N (P - 1) in all
    dof = float(N * (sp.periods - 1))
    return NoiseEstimate(name, float(sp.noise_rms), "between-period", dof, (0.0, fs / 2.0),
                         f"between-period variance over {sp.periods} steady periods of "
                         f"{N} samples ({run.file})")


def _pool_periodic(name, per, levels) -> NoiseEstimate:
    """Pool one sensor's per-run between-period estimates: the dof-weighted mean variance.

    Distortion does not enter a between-period variance, so a level trend is not a reason
    to drop runs (unlike :func:`~sim.measure.noise_estimate.pool_estimates`); runs whose
    values differ beyond their scatter (a noise that changes between runs) are named in
    the note with the spread, and the pooled value is their mean noise power.
    """
    good = [(lv, e) for lv, e in zip(levels, per, strict=True) if e.rms is not None]
    if not good:
        return NoiseEstimate(name, None, None, 0.0, None, "; ".join(e.note for e in per))
    d = sum(e.dof for _, e in good)
    var = sum(e.dof * e.rms**2 for _, e in good) / d
    note = (f"between-period variance of {len(good)} multisine run(s) (steady periods; "
            "periodic signal and distortion cancel)")
    rel = [e.rms**2 / var - 1.0 for _, e in good]
    if any(abs(x) > 3.0 * np.sqrt(2.0 / e.dof) + 0.05 for x, (_, e) in zip(rel, good,
                                                                           strict=True)):
        lo, hi = min(e.rms for _, e in good), max(e.rms for _, e in good)
        note += (f"; the runs differ beyond their scatter (rms {lo:.3g}-{hi:.3g} over "
                 "levels " + ", ".join(f"{lv:.3g}" for lv, _ in good)
                 + "): a noise that changes between runs; their mean power is used")
    bad = [e.note for e in per if e.rms is None]
    if bad:
        note += "; not used: " + "; ".join(bad)
    return NoiseEstimate(name, float(np.sqrt(var)), "between-period", float(d),
                         good[0][1].band_hz, note)


def periodic_noise(dataset) -> dict[str, NoiseEstimate]:
    """{sensor: NoiseEstimate} from the data set's multisine runs, every sensor (declared
    or not), pooled over the runs (:func:`_pool_periodic`); empty when there is no
    multisine run."""
    runs = [r for r in dataset.runs if r.excitation == "multisine"]
    if not runs:
        return {}
    inp = next((s.name for s in dataset.sensors if s.quantity == "force"), None)
    levels = [float(np.std(r.data[inp])) if inp else float(i) for i, r in enumerate(runs)]
    return {s.name: _pool_periodic(s.name, [_run_periodic(r, s.name) for r in runs], levels)
            for s in dataset.sensors}


def dataset_noise(dataset, **options) -> dict[str, NoiseEstimate]:
    """Every sensor's noise: declared kept, else the multisine runs' between-period
    estimate, else the random runs' (``options`` go to :func:`~sim.measure.
    noise_estimate.estimate_noise`); an estimate may be None with its reason.

    Returns:
        {sensor name: NoiseEstimate} for every sensor, in the data set's order.
    """
    need = [s for s in dataset.sensors if s.noise_rms is None]
    per = periodic_noise(dataset) if need else {}
    rnd = {}
    if any(per.get(s.name) is None or per[s.name].rms is None for s in need) and any(
            r.excitation == "random" for r in dataset.runs):
        rnd = estimate_noise(dataset, **options)
    out = {}
    for s in dataset.sensors:
        if s.noise_rms is not None:
            out[s.name] = NoiseEstimate(s.name, float(s.noise_rms), "declared", np.inf, None,
                                        "noise_rms declared in dataset.toml")
            continue
        p, r = per.get(s.name), rnd.get(s.name)
        if p is not None and p.rms is not None:
            out[s.name] = p
        elif r is not None and r.rms is not None:
            out[s.name] = r if p is None else dataclasses.replace(
                r, note=r.note + "; between-period: " + p.note)
        else:
            why = [e.note for e in (p, r) if e is not None] or [
                "no multisine or random run to estimate it from"]
            ups = [e.upper_rms for e in (p, r) if e is not None and e.upper_rms is not None]
            out[s.name] = NoiseEstimate(s.name, None, None, 0.0, None, "; ".join(why),
                                        upper_rms=min(ups) if ups else None)
    return out


def with_data_noise(dataset, **options):
    """The data set with every undeclared sensor noise estimated (:func:`dataset_noise`).

    Returns a copy (nothing is written): the sensors with an estimate carry it as
    ``noise_rms`` and ``meta["noise_method"]``; ``meta["noise"]`` holds every sensor's
    ``NoiseEstimate.to_dict()`` (declared ones too). A data set already passed through
    (``meta["noise"]`` present) is returned as it is.
    """
    if NOISE_META_KEY in dataset.meta:
        return dataset
    est = dataset_noise(dataset, **options)
    return apply_noise(dataset, {k: e.to_dict() for k, e in est.items()})


def apply_noise(dataset, record: dict):
    """The data set with a :func:`with_data_noise` record ({sensor: NoiseEstimate dict})
    applied: undeclared sensors with an rms get it (e.g. re-reading a data set in a
    worker process without estimating again)."""
    sens = tuple(
        s if s.noise_rms is not None or (record.get(s.name) or {}).get("rms") is None
        else dataclasses.replace(s, noise_rms=float(record[s.name]["rms"]),
                                 meta={**s.meta, "noise_method": record[s.name]["method"]})
        for s in dataset.sensors)
    return dataclasses.replace(dataset, sensors=sens,
                               meta={**dataset.meta, NOISE_META_KEY: dict(record)})


def noise_report(dataset) -> dict:
    """The ``noise`` section of summary.json / diagnosis.json: {sensor: {rms, method, dof,
    band_hz, note}} from :func:`with_data_noise`'s record (computed if absent)."""
    rec = with_data_noise(dataset).meta[NOISE_META_KEY]
    return {k: {f: v.get(f) for f in ("rms", "method", "dof", "band_hz", "note")}
            for k, v in rec.items()}
