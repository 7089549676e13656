"""Inputs of the spectral and time-domain likelihoods: runs, response channels, rigs.

:class:`RunData` (one measured run at one force level), :class:`ResponseChannel` (a
sensor of the model), :class:`RigStructure` (the rig's linear structure from free rig
parameters), their construction from a :class:`sim.dataset.Dataset`
(:func:`runs_from_dataset`, :func:`channels_from_dataset`, :func:`rig_of_dataset`), the
shared checks (:func:`checked_runs`) and column bookkeeping. Re-exported by
:mod:`calib.likelihood.spectral` (the public import path).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import PurePath

import numpy as np

from sim.effects import Isolator
from sim.errors import DatasetFormatError, ParameterError
from sim.measure import process_paper_chain
from sim.measure.rf_dataset import steady_run
from sim.rigs import MdofRig, SdofRig
from sim.structure import LinearStructure, sdof_structure

__all__ = ["RunData", "ResponseChannel", "RigStructure", "runs_from_dataset",
           "channels_from_dataset", "rig_of_dataset", "checked_runs", "QUANTITY_ORDER"]

#: time-derivative order of each motion quantity (x, v, a)
QUANTITY_ORDER = {"displacement": 0, "velocity": 1, "acceleration": 2}

@dataclass(frozen=True)
class RunData:
    """One measured run (one force level) in the +x sign convention, SI units.

    Attributes:
        label: short name used in observable names (e.g. the run file's stem).
        fs_hz: sample rate (Hz).
        force: f1 on m1, shape (n,), N.
        responses: ``{channel name: (n,)}`` in the channel's unit (m/s^2, m/s, m).
        level_rms_n: r.m.s. force (N); default: computed from ``force``.
        band_hz: (lo, hi) excitation band (Hz); default (0, fs/2).
        periodic: the record is one period of a periodic excitation (the virtual rig's
            random runs, ``sim.excitation.random_force``): the time-domain simulation can
            then pre-roll with the record's own end (exact steady state).
    """

    label: str
    fs_hz: float
    force: np.ndarray
    responses: Mapping[str, np.ndarray]
    level_rms_n: float | None = None
    band_hz: tuple[float, float] | None = None
    periodic: bool = False

    def __post_init__(self):
        s = object.__setattr__
        fs = float(self.fs_hz)
        if not (math.isfinite(fs) and fs > 0):
            raise ParameterError(f"runs[{self.label}].fs_hz", "a sample rate > 0 in Hz",
                                 self.fs_hz)
        s(self, "fs_hz", fs)
        f = np.asarray(self.force, dtype=float)
        if f.ndim != 1 or f.size < 16 or not np.all(np.isfinite(f)):
            raise ParameterError(f"runs[{self.label}].force", "a finite 1-D force record "
                                 "(N) of >= 16 samples", f.shape)
        s(self, "force", f)
        resp = {}
        for k, v in dict(self.responses).items():
            a = np.asarray(v, dtype=float)
            if a.shape != f.shape or not np.all(np.isfinite(a)):
                raise ParameterError(f"runs[{self.label}].responses[{k}]",
                                     f"finite samples of shape {f.shape} like the force",
                                     a.shape)
            resp[k] = a
        if not resp:
            raise ParameterError(f"runs[{self.label}].responses", "at least one response")
        s(self, "responses", resp)
        lv = float(np.sqrt(np.mean(f**2))) if self.level_rms_n is None else \
            float(self.level_rms_n)
        if not lv > 0:
            raise ParameterError(f"runs[{self.label}].level_rms_n", "a force level > 0 N", lv)
        s(self, "level_rms_n", lv)
        b = (0.0, fs / 2.0) if self.band_hz is None else tuple(float(x) for x in self.band_hz)
        if not (len(b) == 2 and 0.0 <= b[0] < b[1] <= fs / 2.0 * (1 + 1e-12)):
            raise ParameterError(f"runs[{self.label}].band_hz", f"0 <= lo < hi <= fs/2 = "
                                 f"{fs / 2} Hz", self.band_hz)
        s(self, "band_hz", b)

    @property
    def n_samples(self) -> int:
        return int(self.force.size)


@dataclass(frozen=True)
class ResponseChannel:
    """A response sensor of the model: where it is and what it measures.

    Attributes:
        name: the key of the channel in :attr:`RunData.responses`.
        quantity: "acceleration" (m/s^2), "velocity" (m/s) or "displacement" (m).
        dof: a DOF name of the structure (``"m1"``, ``"w2"``) -- or
        location_m: a position y (m) on the beam of an FE structure (interpolated with
            the Hermite shape functions, ``sim.beam.fe.deflection``).
    """

    name: str
    quantity: str = "acceleration"
    dof: str | None = "m1"
    location_m: float | None = None

    def __post_init__(self):
        if self.quantity not in QUANTITY_ORDER:
            raise ParameterError(f"channel '{self.name}'.quantity",
                                 "one of " + ", ".join(QUANTITY_ORDER), self.quantity)
        if (self.dof is None) == (self.location_m is None):
            raise ParameterError(f"channel '{self.name}'", "exactly one of dof (a DOF "
                                 "name) and location_m (a beam position in m)")

    @property
    def order(self) -> int:
        return QUANTITY_ORDER[self.quantity]

    def weights(self, structure: LinearStructure) -> np.ndarray:
        """Weights w (B + (n_dof,)) with the sensor's motion = w . (x, v or a)."""
        n = structure.n_dof
        if self.dof is not None:
            if self.dof not in structure.dofs:
                raise ParameterError(f"channel '{self.name}'.dof", "a DOF of the structure "
                                     "(" + ", ".join(structure.dofs[:6]) + ")", self.dof)
            w = np.zeros(n)
            w[structure.dofs.index(self.dof)] = 1.0
            return w
        from sim.beam.fe import deflection
        y = np.array([float(self.location_m)])
        if structure.batch_shape in ((), (1,)):
            return np.asarray(deflection(structure, np.eye(n), y))[..., 0].reshape(n)
        res = deflection(structure, np.eye(n)[:, None, :], y)  # (n, N, 1)
        return np.moveaxis(np.asarray(res)[..., 0], 0, -1)


class RigStructure:
    """Picklable builder of the rig's :class:`LinearStructure` from free rig parameters.

    Args:
        rig: base :class:`SdofRig` or :class:`MdofRig` (fixed values applied).
        rig_params: names of free rig parameters (flat names; ``k_r`` sets k_r0 = k_rL).
        n_elements, reduction, mass: FE options of :func:`sim.beam.fe.mdof_structure`
            (default 4 elements with the paper's rotation reduction, §7).

    ``__call__(values {name: (n_sets,)})`` -> structure of batch shape (n_sets,);
    :meth:`fixed` -> the unbatched structure (no free rig parameters).
    """

    def __init__(self, rig, rig_params=(), *, n_elements: int = 4,
                 reduction: str | None = "rotations", mass: str | None = None):
        if not isinstance(rig, SdofRig | MdofRig):
            raise ParameterError("rig", "an SdofRig or MdofRig", type(rig).__name__)
        self.rig = rig
        self.rig_params = tuple(rig_params)
        self.n_elements, self.reduction, self.mass = int(n_elements), reduction, mass
        self._fixed = None

    def _build(self, rig):
        if isinstance(rig, SdofRig):
            return sdof_structure(rig)
        from sim.beam.fe import mdof_structure
        return mdof_structure(rig, self.n_elements, reduction=self.reduction, mass=self.mass)

    def fixed(self) -> LinearStructure:
        if self._fixed is None:
            self._fixed = self._build(self.rig)
        return self._fixed

    def __call__(self, values: Mapping[str, np.ndarray]) -> LinearStructure:
        if not values:
            return self.fixed()
        over = {}
        for n, v in values.items():
            for t in (("k_r0", "k_rL") if n == "k_r" else (n,)):
                over[t] = np.asarray(v, dtype=float)
        return self._build(self.rig.replace(**over))


def _label(run, i: int) -> str:
    stem = PurePath(run.file).stem if hasattr(run, "file") else f"run{i}"
    return re.sub(r"[^0-9A-Za-z_]", "_", stem) or f"run{i}"


def runs_from_dataset(ds, runs=None, channels=None, periodic=None) -> list[RunData]:
    """:class:`RunData` of the random runs of a data set (+x convention).

    Args:
        ds: :class:`sim.dataset.Dataset`.
        runs: indices or file names of the runs to use (default every random run).
        channels: response sensor names (default every motion sensor).
        periodic: whether each record is one period of a periodic force; default: True
            for the virtual rig's random runs (``meta`` has ``amplitudes``), else False.

    The level of each run is the r.m.s. of its measured force record (what the isolator
    saw), not the nominal ``level_rms_n`` of dataset.toml.
    """
    fsen = ds.force_sensor
    if fsen is None:
        raise DatasetFormatError("dataset.toml", "sensors", 'a force sensor at "m1"')
    names = [s.name for s in ds.sensors if s.quantity in QUANTITY_ORDER and s.at != "base"] \
        if channels is None else list(channels)
    sel = []
    for i, r in enumerate(ds.runs):
        if runs is None:
            if r.excitation in ("random", "multisine"):
                sel.append(i)
        elif i in runs or r.file in runs:
            sel.append(i)
    if not sel:
        raise DatasetFormatError("dataset.toml", "runs",
                                 "at least one random or multisine run (or the runs "
                                 "selected)" if runs is None else f"the runs {runs}")
    out = []
    for i in sel:
        r = steady_run(ds.runs[i])  # multisine: its steady periods (whole periods)
        out.append(RunData(label=_label(r, i), fs_hz=r.sample_rate_hz,
                           force=r.plus_x(fsen.name),
                           responses={n: r.plus_x(n) for n in names},
                           level_rms_n=None, band_hz=r.band_hz,
                           periodic=(r.excitation == "multisine" or (
                               r.excitation == "random" and "amplitudes" in r.meta))
                           if periodic is None else bool(periodic)))
    return out


def rig_of_dataset(ds, overrides=None, *, reduction="rotations"):
    """``sim.dataset.rig_from_dataset(ds, **overrides)``, completed where the value is
    irrelevant: the rig's k_d (owned by the isolator, unused by the structure) defaults to
    1 N/m, and with ``reduction="rotations"`` (no rotational DOF, paper §7) a missing I2
    to 0."""
    from sim.dataset import rig_from_dataset
    over = dict(overrides or {})
    for _ in range(3):
        try:
            return rig_from_dataset(ds, **over)
        except ParameterError as e:
            if e.name == "k_d" and "k_d" not in over:
                over["k_d"] = 1.0
            elif e.name == "I2" and "I2" not in over and reduction == "rotations":
                over["I2"] = 0.0
            else:
                raise
    return rig_from_dataset(ds, **over)


def channels_from_dataset(ds, names=None) -> list[ResponseChannel]:
    """:class:`ResponseChannel` of the motion sensors of a data set (m1 or beam)."""
    out = []
    for s in ds.sensors:
        if s.quantity not in QUANTITY_ORDER or s.at == "base":
            continue
        if names is not None and s.name not in names:
            continue
        if s.at == "m1":
            out.append(ResponseChannel(s.name, s.quantity, dof="m1"))
        else:
            out.append(ResponseChannel(s.name, s.quantity, dof=None, location_m=s.location_m))
    if not out:
        raise DatasetFormatError("dataset.toml", "sensors", "at least one motion sensor at "
                                 '"m1" or "beam"')
    return out


def _as_iso(isolator) -> Isolator:
    return isolator if isinstance(isolator, Isolator) else Isolator(isolator)


class _Columns:
    """Column bookkeeping: isolator params, free rig params, extra (noise) params."""

    def __init__(self, iso: Isolator, rig_params, extra=()):
        self.iso = iso
        self.rig_params = tuple(rig_params)
        self.names = tuple(iso.param_names) + self.rig_params + tuple(extra)
        if len(set(self.names)) != len(self.names):
            raise ParameterError("param_names", "distinct parameter names", self.names)
        self.n_iso = iso.n_params

    def rig_values(self, t):
        return {n: t[:, self.n_iso + j] for j, n in enumerate(self.rig_params)}

    def valid(self, t):
        with np.errstate(all="ignore"):
            ok = np.all(np.isfinite(t), axis=1) & (self.iso.validate_theta(t[:, :self.n_iso])
                                                   == 0)
            if self.rig_params:
                ok &= np.all(t[:, self.n_iso:self.n_iso + len(self.rig_params)] > 0, axis=1)
        return ok


def checked_runs(runs, channels) -> tuple[list, list]:
    """``runs`` and ``channels`` as lists, every run holding a record of every channel."""
    runs = list(runs)
    if not runs or not all(isinstance(r, RunData) for r in runs):
        raise ParameterError("runs", "a non-empty sequence of RunData", runs)
    channels = list(channels)
    for ch in channels:
        for r in runs:
            if ch.name not in r.responses:
                raise ParameterError(f"runs[{r.label}].responses", f"a record of channel "
                                     f"'{ch.name}'", sorted(r.responses))
    return runs, channels


def _apply_chain(run: RunData, chain) -> RunData:
    sig = {"__force__": run.force, **run.responses}
    out, fs = process_paper_chain(sig, run.fs_hz, **dict(chain))
    f = out.pop("__force__")
    hi = min(run.band_hz[1], fs / 2.0)
    return RunData(run.label, fs, f, out, run.level_rms_n, (min(run.band_hz[0], hi * 0.999),
                                                            hi), False)
