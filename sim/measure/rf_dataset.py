"""Restoring force of one run of an ``isolator-dataset/1`` data set: which sensors, which
signs (re-exported by :mod:`sim.measure.restoring_force`).

Component tests (``rig.kind = "component"``: the isolator alone between a driven base and
a force cell, displacement in, force out). G and dx are those of the rigs (§4, Eq. 7):
dx = x_m1 - x_base is the isolator's extension and G(dx, dv, z) its tension, the force
with which it pulls the m1 side towards the base (static.csv: positive force is tension).
Every sensor reads in +x, the direction of a positive force on m1, i.e. from the base
towards m1. So:

* dx = x_m1 - x_base from the displacement sensors at "m1" and "base"; a side without a
  displacement sensor is blocked (0). The usual machine (base driven, m1 side on a fixed
  force cell) has dx = -x_base: moving the base up (+x, towards m1) compresses the
  isolator.
* A force cell reads the force the isolator passes to the part it is mounted on (the
  transmitted force), in +x. The isolator pushes the m1 side in +x with -G, and pulls the
  base side in +x with +G, so G = -f for a cell at "m1" and G = +f for a cell at "base".
  On the usual machine a compressed isolator pushes the cell up: f and x_base are both
  positive, f / x_base is the stiffness, as the machine shows it.
* Fixture masses are neglected (massless interfaces; non-resonant test).

The virtual rig (``sim.virtual_rig``) writes a component test as base displacement = dx
and force cell = G(dx). With the signs above this reads back as dx' = -dx and
G' = -G(dx), which is the simulated law exactly when G is odd (G(-d) = -G(d): springs,
dampers, power laws x|x|^(alpha-1), friction, Maxwell, Bouc-Wen). An even part, such as
the quadratic term of an asymmetric stiffness, would come back with its sign flipped.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from sim.errors import DatasetFormatError, ParameterError

from .motion import motion_estimate

if TYPE_CHECKING:
    from .restoring_force import RestoringForce

__all__ = ["ComponentSignals", "component_signals", "component_edge_s", "lowest_drive_hz",
           "drive_range_hz", "restoring_force_from_run", "sensor_noise", "motion_sensor",
           "steady_run", "MOTION"]

#: the motion quantities that fix a position, in order of preference (an accelerometer
#: first: the restoring force needs m1 a1, and the rig's usual sensor)
MOTION = ("acceleration", "velocity", "displacement")


def motion_sensor(dataset, at: str = "m1"):
    """The first sensor at ``at`` measuring motion, in the order of :data:`MOTION`
    (acceleration, velocity, displacement), or None."""
    for q in MOTION:
        s = _first(dataset, q, at)
        if s is not None:
            return s
    return None


def steady_run(run):
    """A multisine run cut to its steady periods (``transient_periods`` dropped; a view,
    nothing copied): whole periods, so that the plain DFT has exact lines. Other runs are
    returned as they are."""
    if run.excitation != "multisine" or not run.samples_per_period:
        return run
    N, tr = int(run.samples_per_period), int(run.transient_periods or 0)
    P = int(run.periods or run.n_samples // N)
    a, b = tr * N, P * N
    if a == 0 and b == run.n_samples:
        return run
    return replace(run, data={k: v[a:b] for k, v in run.data.items()},
                   extra={k: v[a:b] for k, v in run.extra.items()},
                   t_column=None if run.t_column is None else run.t_column[a:b],
                   periods=P - tr, transient_periods=0, meta=dict(run.meta))


@dataclass(frozen=True)
class ComponentSignals:
    """A component test's isolator force and relative displacement, in the signs of the
    module docstring (SI units, n samples).

    Attributes:
        G: (n,) isolator force G (N, tension positive), from the force cell.
        dx: (n,) relative displacement x_m1 - x_base (m).
        noise_force: the force cell's noise r.m.s. (N) or None (unknown).
        noise_dx: noise r.m.s. of dx (m): the displacement sensors' in quadrature; None
            if one of them is unknown.
        force_sensor: name of the force cell used; force_sign: G = force_sign x its +x data.
        dx_sensors: {"m1": name or None, "base": name or None}.
    """

    G: np.ndarray
    dx: np.ndarray
    noise_force: float | None
    noise_dx: float | None
    force_sensor: str
    force_sign: float
    dx_sensors: dict


def _first(dataset, quantity, at):
    return next((s for s in dataset.sensors if s.quantity == quantity and s.at == at), None)


def _have(dataset) -> str:
    return ", ".join(f"'{s.name}' ({s.quantity} at '{s.at}')" for s in dataset.sensors) \
        or "no sensors"


def sensor_noise(dataset, noise_rms=None):
    """The noise r.m.s. of a data set's sensors: declared, unless overridden.

    Parameters
    ----------
    dataset : sim.dataset.Dataset
    noise_rms : dict or None
        {sensor name: r.m.s. (the sensor's unit)} overriding the declared ``noise_rms``.

    Returns
    -------
    callable
        ``sensor -> float | None``: the override, else the sensor's declared noise r.m.s.
        (None when it declares none).

    Raises
    ------
    ParameterError
        an override names no sensor of the data set.
    """
    over = dict(noise_rms or {})
    names = {s.name for s in dataset.sensors}
    for k in over:
        if k not in names:
            raise ParameterError("noise_rms", "sensor names of the data set ("
                                 + ", ".join(sorted(names)) + ")", k)
    return lambda s: over.get(s.name, s.noise_rms)


def component_signals(dataset, run, *, noise_rms=None) -> ComponentSignals:
    """G and dx = x_m1 - x_base of one component-test run (module docstring for signs).

    Uses the first displacement sensor at "m1" and the first at "base" (either may be
    absent: that side is blocked) and the first force sensor at "m1" (G = -f) or else at
    "base" (G = +f). ``noise_rms``: {sensor name: r.m.s.} overriding declared noise.

    Raises:
        DatasetFormatError: no displacement sensor at "m1" or "base", or no force sensor
            at either (the message names the run file and lists the sensors there are).
    """
    xm, xb = _first(dataset, "displacement", "m1"), _first(dataset, "displacement", "base")
    if xm is None and xb is None:
        raise DatasetFormatError(run.file, "sensors", "a displacement sensor at 'base' (the "
                                 "imposed motion) or at 'm1' for the component test's "
                                 "relative displacement dx = x_m1 - x_base", _have(dataset))
    noise_of = sensor_noise(dataset, noise_rms)
    fm, fb = _first(dataset, "force", "m1"), _first(dataset, "force", "base")
    fsen, sign = (fm, -1.0) if fm is not None else (fb, 1.0)
    if fsen is None:
        raise DatasetFormatError(run.file, "sensors", "a force sensor (force cell) at 'm1' "
                                 "or 'base' for the component test's isolator force",
                                 _have(dataset))
    dx = 0.0
    noise = []
    for s, sg in ((xm, 1.0), (xb, -1.0)):
        if s is not None:
            dx = dx + sg * np.asarray(run.plus_x(s.name), dtype=float)
            noise.append(noise_of(s))
    noise_dx = None if any(v is None for v in noise) else float(np.hypot.reduce(noise))
    return ComponentSignals(
        G=sign * np.asarray(run.plus_x(fsen.name), dtype=float), dx=np.asarray(dx),
        noise_force=noise_of(fsen), noise_dx=noise_dx, force_sensor=fsen.name,
        force_sign=sign, dx_sensors={"m1": xm and xm.name, "base": xb and xb.name})


def _sensor(dataset, run, quantity, at, *, required=True):
    s = _first(dataset, quantity, at)
    if s is None and required:
        raise DatasetFormatError(run.file, "sensors", f"a sensor with quantity '{quantity}' "
                                 f"at '{at}' for the restoring force", _have(dataset))
    return s


#: lowest drive frequency (Hz) assumed when a run declares none (a random run without a
#: band, or with band_hz = [0, ...]): the s.d.o.f. default f_lo, so that the default
#: component edge, 2 / 2 Hz = 1 s, stays within the old 4 / f_lo = 2 s
_F_DRIVE_UNKNOWN_HZ = 2.0


def _tones_hz(run) -> list:
    """A sine's ``frequency_hz`` and a sweep's ``start_hz`` and ``stop_hz`` (Hz)."""
    vals = [getattr(run, k, None) for k in ("frequency_hz", "start_hz", "stop_hz")]
    return [float(c) for c in vals if c is not None]


def lowest_drive_hz(run) -> float:
    """The slowest frequency a run's excitation declares (Hz): a sine's ``frequency_hz``,
    a sweep's lower end, a random run's lower band edge; when none is declared (or it is
    0), :data:`_F_DRIVE_UNKNOWN_HZ`."""
    band = getattr(run, "band_hz", None)
    cands = _tones_hz(run) + ([] if band is None else [float(band[0])])
    cands = [c for c in cands if c > 0]
    return min(cands) if cands else _F_DRIVE_UNKNOWN_HZ


def drive_range_hz(run):
    """(lowest, highest) frequency (Hz) a run's excitation declares -- a sine's
    ``frequency_hz`` (both ends), a sweep's limits, a random run's ``band_hz`` -- or None
    when it declares none."""
    band = getattr(run, "band_hz", None)
    vals = _tones_hz(run) + ([] if band is None else [float(b) for b in band])
    return (min(vals), max(vals)) if vals else None


def component_edge_s(run, band) -> float:
    """Default discarded ends (s) of a component-test run: two periods of its slowest
    drive (:func:`lowest_drive_hz`) -- a model's states (Maxwell, Bouc-Wen, friction) are
    integrated from rest at the record's start and settle onto the steady response within
    a cycle or two -- or the band window's own edge transient if longer."""
    from .restoring_force import edge_transient_s
    return max(2.0 / lowest_drive_hz(run), edge_transient_s(run.sample_rate_hz, band))


def restoring_force_from_run(dataset, run, *, m1=None, band_hz="auto", beam_at="nearest",
                             edge_s=None, noise_rms=None,
                             denoise_displacement=True) -> RestoringForce:
    """Reconstruct G, dx, dv of one run of an ``isolator-dataset/1`` data set.

    Sensors used (sign-corrected to +x): sdof -- force at m1 and the motion of m1
    (:func:`motion_sensor`: acceleration, else velocity, else displacement; minus a base
    acceleration if one is declared, accelerometers only); multisine runs are cut to
    their steady periods (:func:`steady_run`: exact DFT lines, no edge discarded);
    mdof -- force and acceleration at m1, every beam acceleration (``beam_at`` selects
    among them); component -- :func:`component_signals` (dx = x_m1 - x_base, G from the
    force cell; module docstring). Noise r.m.s. values are
    the sensors' ``noise_rms`` (None -> NaN uncertainty). ``meta["sensors"]`` names the
    sensors used.

    Args:
        dataset: a :class:`sim.dataset.Dataset`; run: one of its runs.
        m1: isolated mass (kg); default ``dataset.rig.m1_kg`` (not used by component tests).
        band_hz: (f_lo, f_hi) Hz, or "auto" (default; :func:`auto_band` on m1's
            acceleration when its ``noise_rms`` is declared, else -- or when no band
            qualifies, a noise-dominated run -- the default band; check
            ``RestoringForce.noise_ratio``). Component tests: "auto" is
            :func:`component_restoring_force`'s default band (0, 0.8 f_s / 2): the mean
            removed only.
        edge_s: discarded ends (s); default 4 / f_lo, component tests
            :func:`component_edge_s`.
        noise_rms: {sensor name: r.m.s. (sensor unit)} overriding the declared noise.
        denoise_displacement: component tests with a declared displacement noise: dx is
            the displacement's Wiener motion estimate
            (:func:`sim.measure.motion.motion_gain`, as the restoring-force
            likelihood), not the record itself -- where the record is noise only, its
            noise through the model's stiffness would look like a rate-dependent force
            (``sigma_dx`` stays the sensor's, an upper bound).
    """
    # imported here: restoring_force re-exports this module's names (no import cycle)
    from .restoring_force import (
        _band,
        auto_band,
        band_integrate,
        component_band,
        component_restoring_force,
        mdof_restoring_force,
        sdof_restoring_force,
    )

    kind = dataset.rig.kind
    fs = run.sample_rate_hz
    info = dict(excitation=run.excitation, frequency_hz=run.frequency_hz,
                level_rms_n=run.level_rms_n, name=run.file)
    noise_of = sensor_noise(dataset, noise_rms)
    if kind == "component":
        cs = component_signals(dataset, run, noise_rms=noise_rms)
        band = component_band(fs, None if isinstance(band_hz, str) else band_hz)
        dx = cs.dx
        if denoise_displacement and cs.noise_dx:
            dx, _ = motion_estimate(cs.dx, fs, cs.noise_dx)
        return component_restoring_force(
            cs.G, dx, fs, band_hz=band,
            edge_s=component_edge_s(run, band) if edge_s is None else edge_s,
            noise_force=cs.noise_force, noise_displacement=cs.noise_dx,
            meta={"sensors": {"force": cs.force_sensor, "force_sign": cs.force_sign,
                              "dx": cs.dx_sensors}}, **info)
    run = steady_run(run)
    periodic = run.excitation == "multisine"
    fsen = _sensor(dataset, run, "force", "m1")
    asen = (_sensor(dataset, run, "acceleration", "m1") if kind == "mdof"
            else motion_sensor(dataset, "m1"))
    if asen is None:
        raise DatasetFormatError(run.file, "sensors", "a motion sensor (acceleration, "
                                 "velocity or displacement) at 'm1' for the restoring "
                                 "force", _have(dataset))
    if isinstance(band_hz, str) and band_hz == "auto":
        if noise_of(asen) is None:
            band_hz = None
        else:
            try:
                scale = np.sqrt(2.0) if kind == "mdof" else 1.0
                band_hz = auto_band(run.plus_x(asen.name), fs, scale * noise_of(asen))
            except ParameterError:
                band_hz = None  # noise-dominated run: default band, large noise_ratio
    mass = dataset.rig.m1_kg if m1 is None else m1
    if mass is None:
        raise DatasetFormatError("dataset.toml", "rig.m1_kg", "the isolated mass m1 (kg) "
                                 "for G = f1 - m1 a1 (or pass m1=)")
    f = run.plus_x(fsen.name)
    a1 = run.plus_x(asen.name)
    meta = {"sensors": {"force": fsen.name, "accel_m1": asen.name,
                        "motion_quantity": asen.quantity}}
    if kind == "sdof":
        base = _sensor(dataset, run, "acceleration", "base", required=False)
        if base is not None:  # relative motion over a moving base; G still from m1's row
            if asen.quantity != "acceleration":
                raise DatasetFormatError(run.file, "sensors", "an acceleration sensor at "
                                         "'m1' with a base accelerometer (the relative "
                                         "motion of both)", _have(dataset))
            meta["sensors"]["accel_base"] = base.name
            # the band ("auto" above: from m1's acceleration) is shared by G and dx
            x, v, _ = band_integrate(a1 - run.plus_x(base.name), fs, _band(fs, band_hz))
            out = sdof_restoring_force(f, a1, fs, mass, band_hz=band_hz, edge_s=edge_s,
                                       noise_force=noise_of(fsen),
                                       noise_accel=noise_of(asen), meta=meta, **info)
            return replace(out, dx=x, dv=v, sigma_dx=out.sigma_dx * np.sqrt(2),
                           sigma_dv=out.sigma_dv * np.sqrt(2))
        return sdof_restoring_force(f, a1, fs, mass, band_hz=band_hz, edge_s=edge_s,
                                    noise_force=noise_of(fsen), noise_accel=noise_of(asen),
                                    quantity=asen.quantity, periodic=periodic,
                                    meta=meta, **info)
    beams = [s for s in dataset.sensors if s.quantity == "acceleration" and s.at == "beam"]
    if not beams:
        raise DatasetFormatError(run.file, None, "at least one acceleration sensor at 'beam' "
                                 "for the m.d.o.f. relative displacement")
    meta["sensors"]["accel_beam"] = [s.name for s in beams]
    ab = np.stack([run.plus_x(s.name) for s in beams])
    return mdof_restoring_force(f, a1, ab, [s.location_m for s in beams],
                                dataset.rig.isolator.location_m, fs, mass, band_hz=band_hz,
                                beam_at=beam_at, noise_force=noise_of(fsen),
                                noise_accel=noise_of(asen), edge_s=edge_s, meta=meta, **info)

