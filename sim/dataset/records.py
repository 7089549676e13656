"""Measured records of an isolator-dataset/1 data set: runs, the static test, modal tables.

* :class:`Run` -- one time-series run file (``.csv`` or ``.npz``) with its excitation
  metadata (paper §4-5: random, swept-sine and fixed-sine force excitation of m1).
* :class:`StaticTest` -- ``static.csv``: load-deflection points in load order (paper §3,
  Fig. 3-5(b); fitted by the polynomials of Eq. 3-4).
* :class:`ModalTable` -- ``modal.csv``: effective modal estimates f_n, zeta against the
  r.m.s. force level (paper Tables 2-3).

All arrays are float64, read-only, SI units. Validation happens in ``__post_init__`` and
raises :class:`sim.errors.DatasetFormatError` naming the file and field.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import PurePath
from types import MappingProxyType

import numpy as np

from ..errors import DatasetFormatError
from ..limits import MAX_RATE_HZ
from . import _checks as ck
from . import _periodic

__all__ = ["EXCITATIONS", "T_TOLERANCE", "Run", "StaticTest", "ModalTable"]

#: Allowed ``excitation`` values of a run.
#: ``multisine`` is the isocal extension (periodic runs, :mod:`sim.dataset._periodic`).
EXCITATIONS = ("random", "sweep-up", "sweep-down", "sine", "multisine")

#: A ``t`` column is accepted when every sample lies within T_TOLERANCE / sample_rate_hz
#: of t[0] + k / sample_rate_hz (1 % of a sample interval: catches a dropped sample, a
#: wrong rate or jitter, yet accepts t printed with enough digits).
T_TOLERANCE = 0.01

_SINE_KEYS = ("frequency_hz",)
_SWEEP_KEYS = ("start_hz", "stop_hz", "rate_hz_per_s", "step_hz", "dwell_s")


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@dataclass(frozen=True, eq=False)
class Run:
    """One run: sampled signals of every sensor plus the excitation that produced them.

    Attributes:
        file: run file name relative to the data-set directory (``.csv`` or ``.npz``).
        excitation: one of ``EXCITATIONS``.
        sample_rate_hz: sampling rate f_s (Hz), > 0.
        data: ``{sensor name: samples}``, each a read-only float array of shape (n,) in the
            sensor's SI unit, *raw* (not sign-corrected; see :meth:`plus_x`).
        t_column: the ``t`` column/array as stored in the file (s), shape (n,), or None.
        level_rms_n_declared: the nominal r.m.s. force ``level_rms_n`` (N) from
            dataset.toml, or None (then :attr:`level_rms_n` computes it).
        band_hz: (low, high) excitation band (Hz), or None.
        frequency_hz: sine frequency (Hz); sine runs only.
        start_hz, stop_hz: sweep limits (Hz); sweeps only.
        rate_hz_per_s: continuous sweep rate (Hz/s, > 0; direction from ``excitation``).
        step_hz, dwell_s: stepped sweep: step (Hz, > 0) and dwell per step (s).
        periods, samples_per_period, excited_lines, transient_periods: multisine runs only
            (isocal extension): the record is ``periods`` x ``samples_per_period``
            samples; ``excited_lines`` (tuple of int) are the excited 1-based rfft bins of
            one period; the first ``transient_periods`` (None = 0) are to be discarded.
        extra: columns/arrays of the run file that are not declared sensors, kept as is.
        meta: unknown keys of the ``[[runs]]`` table, kept and written back.
        sensors: the data set's sensors (bound by :class:`Dataset`).
    """

    file: str
    excitation: str
    sample_rate_hz: float
    data: Mapping[str, np.ndarray]
    t_column: np.ndarray | None = None
    level_rms_n_declared: float | None = None
    band_hz: tuple[float, float] | None = None
    frequency_hz: float | None = None
    start_hz: float | None = None
    stop_hz: float | None = None
    rate_hz_per_s: float | None = None
    step_hz: float | None = None
    dwell_s: float | None = None
    periods: int | None = None
    samples_per_period: int | None = None
    excited_lines: tuple[int, ...] | None = None
    transient_periods: int | None = None
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    sensors: tuple = field(default=(), repr=False)

    def __post_init__(self):
        s = object.__setattr__
        where = f'runs["{self.file}"].'
        ck.text(ck.TOML, "runs.file", self.file)
        if not self.file.lower().endswith((".csv", ".npz")):
            raise DatasetFormatError(ck.TOML, where + "file", "a .csv or .npz file name",
                                     self.file)
        if PurePath(self.file).is_absolute() or ".." in PurePath(self.file).parts:
            raise DatasetFormatError(ck.TOML, where + "file", "a path relative to the "
                                     "data-set directory, inside it", self.file)
        ck.choice(ck.TOML, where + "excitation", self.excitation, EXCITATIONS)
        fs = ck.number(ck.TOML, where + "sample_rate_hz", self.sample_rate_hz, unit="Hz")
        ck.plausible(ck.TOML, where + "sample_rate_hz", fs, hi=MAX_RATE_HZ, unit="Hz")
        s(self, "sample_rate_hz", fs)
        self._check_excitation(where, fs)
        data, n0, first = {}, None, None
        for group in ("data", "extra"):
            arrays = {}
            for name, arr in dict(getattr(self, group)).items():
                a = ck.finite_1d(self.file, name, arr)
                if n0 is None:
                    n0, first = a.size, name
                elif a.size != n0:
                    raise DatasetFormatError(self.file, name,
                                             f"{n0} samples, the length of '{first}'", a.size)
                if name in data:
                    raise DatasetFormatError(self.file, name, "a name used once")
                arrays[name] = a
            data.update(arrays)
            s(self, group, MappingProxyType(arrays))
        if n0 == 0:
            raise DatasetFormatError(self.file, first, "at least one sample", 0)
        if self.t_column is not None:
            t = ck.finite_1d(self.file, "t", self.t_column)
            if n0 is not None and t.size != n0:
                raise DatasetFormatError(self.file, "t", f"{n0} samples, the length of "
                                         f"'{first}'", t.size)
            _check_time(self.file, t, fs)
            s(self, "t_column", t)
        if not isinstance(self.meta, dict):
            raise DatasetFormatError(ck.TOML, where + "meta", "a table", self.meta)
        _periodic.check_run(self, where)

    def _check_excitation(self, where: str, fs: float) -> None:
        s = object.__setattr__
        nyq = fs / 2.0
        for k in ("level_rms_n_declared",) + _SINE_KEYS + _SWEEP_KEYS:
            key = "level_rms_n" if k == "level_rms_n_declared" else k
            unit = {"level_rms_n": "N", "rate_hz_per_s": "Hz/s", "dwell_s": "s"}.get(key, "Hz")
            s(self, k, ck.opt_number(ck.TOML, where + key, getattr(self, k), unit=unit))
        if self.band_hz is not None:
            b = self.band_hz
            if not isinstance(b, list | tuple) or len(b) != 2:
                raise DatasetFormatError(ck.TOML, where + "band_hz", "[low, high] in Hz", b)
            lo = ck.number(ck.TOML, where + "band_hz", b[0], unit="Hz", allow_zero=True)
            hi = ck.number(ck.TOML, where + "band_hz", b[1], unit="Hz")
            if not lo < hi <= nyq * (1 + 1e-12):
                raise DatasetFormatError(ck.TOML, where + "band_hz",
                                         f"0 <= low < high <= sample_rate_hz/2 = {nyq} Hz",
                                         list(b))
            s(self, "band_hz", (lo, hi))
        exc = self.excitation
        allowed = {"random": (), "multisine": (), "sine": _SINE_KEYS}.get(exc, _SWEEP_KEYS)
        for k in _SINE_KEYS + _SWEEP_KEYS:
            if getattr(self, k) is not None and k not in allowed:
                raise DatasetFormatError(ck.TOML, where + k,
                                         f"no '{k}' for a {exc} run (it belongs to "
                                         f"{'sine' if k in _SINE_KEYS else 'sweep'} runs)",
                                         getattr(self, k))
        for k in {"sine": _SINE_KEYS, "random": (), "multisine": ()}.get(exc, ("start_hz",
                                                                               "stop_hz")):
            v = getattr(self, k)
            if v is None:
                raise DatasetFormatError(ck.TOML, where + k, f"this key for a {exc} run")
            if v > nyq:
                raise DatasetFormatError(ck.TOML, where + k,
                                         f"a frequency <= sample_rate_hz/2 = {nyq} Hz", v)
        if exc.startswith("sweep"):
            up = exc == "sweep-up"
            if (self.stop_hz > self.start_hz) != up or self.stop_hz == self.start_hz:
                rel = ">" if up else "<"
                raise DatasetFormatError(ck.TOML, where + "stop_hz",
                                         f"stop_hz {rel} start_hz = {self.start_hz} for {exc}",
                                         self.stop_hz)
            stepped = self.step_hz is not None or self.dwell_s is not None
            if stepped and self.rate_hz_per_s is not None:
                raise DatasetFormatError(ck.TOML, where + "rate_hz_per_s",
                                         "either rate_hz_per_s (continuous sweep) or step_hz "
                                         "+ dwell_s (stepped sweep), not both")
            if not stepped and self.rate_hz_per_s is None:
                raise DatasetFormatError(ck.TOML, where + "rate_hz_per_s",
                                         "rate_hz_per_s, or step_hz and dwell_s, for a sweep")
            for k in ("step_hz", "dwell_s"):
                if stepped and getattr(self, k) is None:
                    raise DatasetFormatError(ck.TOML, where + k,
                                             "both step_hz and dwell_s for a stepped sweep")

    # Access ---------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Number of samples n of every signal of the run."""
        for a in self.data.values():
            return int(a.size)
        for a in self.extra.values():
            return int(a.size)
        return 0 if self.t_column is None else int(self.t_column.size)

    @property
    def duration_s(self) -> float:
        """Record length n / f_s (s)."""
        return self.n_samples / self.sample_rate_hz

    @property
    def t(self) -> np.ndarray:
        """Sample times (s), shape (n,): the file's ``t`` or k / sample_rate_hz, k = 0..n-1."""
        if self.t_column is not None:
            return self.t_column
        return ck.frozen(np.arange(self.n_samples) / self.sample_rate_hz)

    @property
    def force_sensor(self):
        """"The force on m1": the first sensor with quantity force at m1, or None."""
        for sen in self.sensors:
            if sen.quantity == "force" and sen.at == "m1":
                return sen
        return None

    @property
    def level_rms_n(self) -> float | None:
        """r.m.s. force level (N): declared ``level_rms_n``, else sqrt(mean(f^2)) of the force
        on m1 (about zero, not mean-removed; paper Tables 2-3 |f(t)|_rms), else None."""
        if self.level_rms_n_declared is not None:
            return self.level_rms_n_declared
        f = self.force_sensor
        return None if f is None or f.name not in self.data else _rms(self.data[f.name])

    @property
    def level_source(self) -> str | None:
        """``"declared"``, the name of the force sensor it was computed from, or None."""
        if self.level_rms_n_declared is not None:
            return "declared"
        f = self.force_sensor
        return None if f is None else f.name

    def plus_x(self, name: str) -> np.ndarray:
        """Samples of sensor ``name`` in the +x convention: raw data times ``sensor.sign``."""
        for sen in self.sensors:
            if sen.name == name:
                return ck.frozen(sen.sign * self.data[name])
        raise DatasetFormatError(self.file, name, "a sensor declared in dataset.toml")

    def rms(self, name: str) -> float:
        """r.m.s. sqrt(mean(x^2)) of column ``name`` (sensor unit)."""
        src = self.data if name in self.data else self.extra
        return _rms(src[name])

    def __eq__(self, other):
        if not isinstance(other, Run):
            return NotImplemented
        scal = ("file", "excitation", "sample_rate_hz", "level_rms_n_declared", "band_hz",
                "frequency_hz", "start_hz", "stop_hz", "rate_hz_per_s", "step_hz", "dwell_s",
                "meta") + _periodic.KEYS
        if any(getattr(self, k) != getattr(other, k) for k in scal):
            return False
        if (self.t_column is None) != (other.t_column is None):
            return False
        if self.t_column is not None and not np.array_equal(self.t_column, other.t_column):
            return False
        return _maps_equal(self.data, other.data) and _maps_equal(self.extra, other.extra)

    __hash__ = None


def _maps_equal(a, b) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def _check_time(file: str, t: np.ndarray, fs: float) -> None:
    """``t`` must be t[0] + k / fs within T_TOLERANCE / fs for every sample k."""
    n = t.size
    if n < 2:
        return
    dt = 1.0 / fs
    k = np.arange(n, dtype=float)
    dev = t - t[0] - k * dt
    if np.max(np.abs(dev)) <= T_TOLERANCE * dt:
        return
    km, tm = k.mean(), t.mean()
    slope = float(np.sum((k - km) * (t - tm)) / np.sum((k - km) ** 2))
    resid = t - (tm + slope * (k - km))
    if slope > 0 and np.max(np.abs(resid)) <= T_TOLERANCE * dt:
        raise DatasetFormatError(file, "t", f"a time column at sample_rate_hz = {fs} Hz "
                                 f"(spacing {dt:.6g} s)",
                                 f"spacing {slope:.6g} s, i.e. {1.0 / slope:.6g} Hz")
    i = int(np.argmax(np.abs(dev)))
    raise DatasetFormatError(file, "t", f"a uniformly spaced time column, t[k] = t[0] + k/"
                             f"{fs} within {T_TOLERANCE:g}/sample_rate_hz",
                             f"t[{i}] = {float(t[i])!r}, off by {dev[i] / dt:.3g} sample intervals")


@dataclass(frozen=True, eq=False)
class StaticTest:
    """``static.csv``: static load-deflection points, rows in load order (paper §3).

    Attributes:
        displacement_m: static displacement x_s (m), shape (n,).
        force_n: static force f_s (N), shape (n,); positive is tension.
        file: name inside the data set.
    """

    displacement_m: np.ndarray
    force_n: np.ndarray
    file: str = "static.csv"

    def __post_init__(self):
        x = ck.finite_1d(self.file, "displacement_m", self.displacement_m)
        f = ck.finite_1d(self.file, "force_n", self.force_n)
        if x.size == 0:
            raise DatasetFormatError(self.file, "displacement_m", "at least one row", 0)
        if f.size != x.size:
            raise DatasetFormatError(self.file, "force_n", f"{x.size} rows like "
                                     "displacement_m", f.size)
        object.__setattr__(self, "displacement_m", x)
        object.__setattr__(self, "force_n", f)

    @property
    def n_points(self) -> int:
        return int(self.displacement_m.size)

    def __eq__(self, other):
        if not isinstance(other, StaticTest):
            return NotImplemented
        return (np.array_equal(self.displacement_m, other.displacement_m)
                and np.array_equal(self.force_n, other.force_n))

    __hash__ = None


MODAL_REQUIRED = ("level_rms_n", "mode", "frequency_hz", "damping_ratio")
MODAL_OPTIONAL = ("frequency_sd_hz", "damping_ratio_sd")


@dataclass(frozen=True, eq=False)
class ModalTable:
    """``modal.csv``: effective modal estimates against force level (paper Tables 2-3).

    Every attribute is a read-only array of shape (n_rows,); missing values (empty cells)
    are NaN. ``mode`` is an int array, numbered from 1.

    Attributes:
        level_rms_n: r.m.s. force level (N); NaN: a level-independent observation.
        mode: effective mode number (1, 2, ...).
        frequency_hz: effective natural frequency f_n (Hz), or NaN.
        damping_ratio: effective viscous damping ratio zeta (fraction, 0 <= zeta < 1), or NaN.
        frequency_sd_hz, damping_ratio_sd: standard deviations, or None if the column is
            absent (NaN where a cell is empty).
    """

    level_rms_n: np.ndarray
    mode: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    frequency_sd_hz: np.ndarray | None = None
    damping_ratio_sd: np.ndarray | None = None
    file: str = "modal.csv"

    def __post_init__(self):
        s, F = object.__setattr__, self.file
        cols = {}
        for name in MODAL_REQUIRED + MODAL_OPTIONAL:
            v = getattr(self, name)
            if v is None and name in MODAL_OPTIONAL:
                continue
            a = np.array(v, dtype=float)
            if a.ndim != 1:
                raise DatasetFormatError(F, name, "a column (1-D)", f"shape {a.shape}")
            if np.isinf(a).any():
                raise DatasetFormatError(F, name, "finite values or empty cells", "inf")
            cols[name] = a
        n = cols["mode"].size
        if n == 0:
            raise DatasetFormatError(F, None, "at least one row", 0)
        for name, a in cols.items():
            if a.size != n:
                raise DatasetFormatError(F, name, f"{n} rows like 'mode'", a.size)
        mode = cols["mode"]
        if np.isnan(mode).any() or (mode != np.round(mode)).any() or (mode < 1).any():
            raise DatasetFormatError(F, "mode", "an integer mode number >= 1 in every row",
                                     _first_bad(mode, lambda m: ~(m >= 1) | (m != np.round(m))))
        _range(F, "level_rms_n", cols["level_rms_n"], lambda a: a > 0, "a positive level in N")
        _range(F, "frequency_hz", cols["frequency_hz"], lambda a: a > 0,
               "a positive frequency in Hz")
        _range(F, "damping_ratio", cols["damping_ratio"], lambda a: (a >= 0) & (a < 1),
               "a damping ratio as a fraction, 0 <= zeta < 1 (divide percent by 100)")
        both = np.isnan(cols["frequency_hz"]) & np.isnan(cols["damping_ratio"])
        if both.any():
            raise DatasetFormatError(F, "frequency_hz", "frequency_hz or damping_ratio in "
                                     "every row", f"both empty in row {int(np.argmax(both)) + 1}")
        for sd, val in (("frequency_sd_hz", "frequency_hz"), ("damping_ratio_sd",
                                                              "damping_ratio")):
            if sd in cols:
                a = cols[sd]
                _range(F, sd, a, lambda a: a >= 0, "a non-negative standard deviation")
                orphan = ~np.isnan(a) & np.isnan(cols[val])
                if orphan.any():
                    raise DatasetFormatError(F, sd, f"an empty cell where {val} is empty",
                                             f"row {int(np.argmax(orphan)) + 1}")
        for name, a in cols.items():
            a = a.astype(int) if name == "mode" else a
            a.setflags(write=False)
            s(self, name, a)

    @property
    def n_rows(self) -> int:
        return int(self.mode.size)

    @property
    def modes(self) -> tuple[int, ...]:
        """Mode numbers present, ascending."""
        return tuple(int(m) for m in np.unique(self.mode))

    def __eq__(self, other):
        if not isinstance(other, ModalTable):
            return NotImplemented
        for name in MODAL_REQUIRED + MODAL_OPTIONAL:
            a, b = getattr(self, name), getattr(other, name)
            if (a is None) != (b is None):
                return False
            if a is not None and not np.array_equal(a, b, equal_nan=True):
                return False
        return True

    __hash__ = None


def _first_bad(a, bad):
    with np.errstate(invalid="ignore"):
        m = bad(a)
    i = int(np.argmax(m))
    return f"{a[i]} in row {i + 1}"


def _range(file, name, a, ok, expected):
    with np.errstate(invalid="ignore"):
        bad = ~np.isnan(a) & ~ok(a)
    if bad.any():
        i = int(np.argmax(bad))
        raise DatasetFormatError(file, name, expected + " (or an empty cell)",
                                 f"{a[i]} in row {i + 1}")

