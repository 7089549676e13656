"""``[[runs]]`` of a virtual-rig plan: :class:`RunPlan` and the run-table parser.

Part of :mod:`sim.virtual_rig.plan` (split for size); errors as there: a
:class:`sim.errors.DatasetFormatError` with the plan file and the field ``runs[i].key``
(i: 1-based position of the ``[[runs]]`` entry).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import PurePosixPath

from ..limits import MAX_RATE_HZ, current_limits, override_hint
from ._checks import _err, _int, _need, _num, _only, _table

__all__ = ["EXCITATION_TYPES", "PASSBAND_FRACTION", "RunPlan", "parse_runs"]

EXCITATION_TYPES = ("random", "sweep-up", "sweep-down", "sine", "multisine")
#: sine and sweep drive frequencies must lie in the flat pass band of the virtual
#: anti-alias filter, 0 .. PASSBAND_FRACTION * sample_rate_hz / 2 (see runner)
PASSBAND_FRACTION = 0.8

_RUN_COMMON = ("file", "type", "excitation", "level", "levels", "sample_rate_hz", "seed",
               "preroll_s")
_RUN_KEYS = {
    "random": ("duration_s", "band_hz", "amplitudes", "periods"),
    "sine": ("duration_s", "frequency_hz"),
    "multisine": ("periods", "samples_per_period", "band_hz", "lines", "group",
                  "transient_periods"),
    "sweep": ("start_hz", "stop_hz", "rate_hz_per_s", "law", "step_hz", "dwell_s",
              "settle_s"),
}


@dataclass(frozen=True)
class RunPlan:
    """One planned run (after ``levels`` expansion), SI units.

    ``level``: r.m.s. force (N) of a random run, peak force (N) of a sine or sweep; for
    a ``component`` rig the imposed displacement's r.m.s. / peak (m). ``source`` is the
    1-based position of the ``[[runs]]`` entry it came from. ``periods`` (random): the
    record is ``periods`` repetitions of one random period (periodic "pseudo-random"
    excitation; 1 = one period over the whole record). multisine: ``periods`` x
    ``samples_per_period`` samples (``duration_s`` derived), a flat random-phase multisine
    on the ``lines`` set ("full", "odd", "random-odd" with blocks of ``group`` odd lines)
    of ``band_hz``; ``transient_periods`` is written to the data set (to discard).
    """

    file: str
    excitation: str
    level: float
    sample_rate_hz: float
    source: int
    duration_s: float | None = None
    band_hz: tuple[float, float] | None = None
    amplitudes: str = "gaussian"
    periods: int = 1
    frequency_hz: float | None = None
    start_hz: float | None = None
    stop_hz: float | None = None
    rate_hz_per_s: float | None = None
    law: str = "linear"
    step_hz: float | None = None
    dwell_s: float | None = None
    settle_s: float | None = None
    samples_per_period: int | None = None
    lines: str = "full"
    group: int = 4
    transient_periods: int = 0
    seed: int | None = None
    preroll_s: float | None = None

    @property
    def where(self) -> str:
        return f"runs[{self.source}]."

    @property
    def stepped(self) -> bool:
        return self.step_hz is not None



def parse_runs(f, lst, kind, fmt):
    if not isinstance(lst, list):
        raise _err(f, "runs", "an array of tables [[runs]]", lst)
    out = []
    for i, d in enumerate(lst, start=1):
        out.extend(_run(f, i, _table(f, f"runs[{i}]", d), kind, fmt, len(out)))
    return tuple(out)


def _run(f, i, d, kind, fmt, n_before):
    w = f"runs[{i}]."
    if "type" in d and "excitation" in d:
        raise _err(f, w + "excitation", "either type or excitation (the same key), not both")
    exc = d.get("type", d.get("excitation"))
    if exc is None:
        raise _err(f, w + "type", "this required key: one of " + ", ".join(EXCITATION_TYPES))
    if exc not in EXCITATION_TYPES:
        raise _err(f, w + "type", "one of " + ", ".join(EXCITATION_TYPES), exc)
    family = "sweep" if exc.startswith("sweep") else exc
    _only(f, w, d, _RUN_COMMON + _RUN_KEYS[family])
    unit = "m" if kind == "component" else "N"
    if ("level" in d) == ("levels" in d):
        raise _err(f, w + "level", f"exactly one of level ({unit}) or levels = [...]")
    if "levels" in d:
        lv = d["levels"]
        if not isinstance(lv, list) or not lv:
            raise _err(f, w + "levels", f"a non-empty list of levels in {unit}", lv)
        levels = [_num(f, f"{w}levels[{j}]", v, unit=unit) for j, v in enumerate(lv, 1)]
        if "file" in d:
            raise _err(f, w + "file", "no file name with levels = [...] (one run per level: "
                       "names are generated)")
    else:
        levels = [_num(f, w + "level", d["level"], unit=unit)]
    fs = _num(f, w + "sample_rate_hz", _need(f, w, d, "sample_rate_hz"), unit="Hz")
    if fs >= MAX_RATE_HZ and not current_limits().allow_unphysical:
        raise _err(f, w + "sample_rate_hz", f"a rate of physical sense, < {MAX_RATE_HZ:g} Hz"
                   + override_hint("allow_unphysical"), fs)
    nyq = fs / 2.0
    kw = {"excitation": exc, "sample_rate_hz": fs, "source": i}
    if "seed" in d:
        kw["seed"] = _int(f, w + "seed", d["seed"], 0)
    if "preroll_s" in d:
        kw["preroll_s"] = _num(f, w + "preroll_s", d["preroll_s"], unit="s", allow_zero=True)
    if family in ("random", "sine"):
        kw["duration_s"] = _num(f, w + "duration_s", _need(f, w, d, "duration_s"), unit="s")
        if kw["duration_s"] * fs < 16:
            raise _err(f, w + "duration_s", "a record of at least 16 samples",
                       kw["duration_s"])
    if family == "multisine":
        per = _int(f, w + "periods", _need(f, w, d, "periods"), 2)
        spp = _int(f, w + "samples_per_period", _need(f, w, d, "samples_per_period"), 16)
        tr = _int(f, w + "transient_periods", d.get("transient_periods", 0), 0)
        if per - tr < 2:
            raise _err(f, w + "transient_periods", f"at most periods - 2 = {per - 2} (two "
                       "steady periods are needed for a noise estimate)", tr)
        lines = d.get("lines", "full")
        if lines not in ("full", "odd", "random-odd"):
            raise _err(f, w + "lines", '"full", "odd" or "random-odd"', lines)
        kw.update(periods=per, samples_per_period=spp, transient_periods=tr, lines=lines,
                  duration_s=per * spp / fs, group=_int(f, w + "group", d.get("group", 4), 2))
    if family in ("random", "multisine"):
        band = d.get("band_hz", [0.0, nyq])
        if not isinstance(band, list) or len(band) != 2:
            raise _err(f, w + "band_hz", "[low, high] in Hz", band)
        lo = _num(f, w + "band_hz", band[0], unit="Hz", allow_zero=True)
        hi = _num(f, w + "band_hz", band[1], unit="Hz")
        if not lo < hi:
            raise _err(f, w + "band_hz", "low < high (Hz)", band)
        if hi > nyq:
            raise _err(f, w + "sample_rate_hz", f"at least twice the band's upper edge "
                       f"band_hz[1] = {hi} Hz (Nyquist), i.e. >= {2 * hi} Hz", fs)
        kw["band_hz"] = (lo, hi)
    if family == "random":
        amp = d.get("amplitudes", "gaussian")
        if amp not in ("gaussian", "flat"):
            raise _err(f, w + "amplitudes", '"gaussian" or "flat"', amp)
        kw["amplitudes"] = amp
        if "periods" in d:
            per = _int(f, w + "periods", d["periods"], 1)
            ns = kw["duration_s"] * fs / per
            if abs(ns - round(ns)) > 1e-6 or round(ns) < 16:
                raise _err(f, w + "periods", "a divisor of the record's sample count "
                           f"duration_s * sample_rate_hz = {kw['duration_s'] * fs:g} leaving "
                           ">= 16 samples per period", per)
            kw["periods"] = per
    elif family == "sine":
        fr = _num(f, w + "frequency_hz", _need(f, w, d, "frequency_hz"), unit="Hz")
        _passband(f, w, "frequency_hz", fr, fs)
        kw["frequency_hz"] = fr
    elif family == "sweep":
        a = _num(f, w + "start_hz", _need(f, w, d, "start_hz"), unit="Hz")
        b = _num(f, w + "stop_hz", _need(f, w, d, "stop_hz"), unit="Hz")
        up = exc == "sweep-up"
        if (b > a) != up or a == b:
            raise _err(f, w + "stop_hz", f"stop_hz {'>' if up else '<'} start_hz = {a} Hz "
                       f"for {exc}", b)
        for k, v in (("start_hz", a), ("stop_hz", b)):
            _passband(f, w, k, v, fs)
        kw.update(start_hz=a, stop_hz=b)
        stepped = "step_hz" in d or "dwell_s" in d
        if stepped == ("rate_hz_per_s" in d):
            raise _err(f, w + "rate_hz_per_s", "either rate_hz_per_s (continuous sweep) or "
                       "step_hz + dwell_s (stepped sweep)")
        if stepped:
            kw["step_hz"] = _num(f, w + "step_hz", _need(f, w, d, "step_hz"), unit="Hz")
            dwell = _num(f, w + "dwell_s", _need(f, w, d, "dwell_s"), unit="s")
            if abs(dwell * fs - round(dwell * fs)) > 1e-6 or round(dwell * fs) < 4:
                raise _err(f, w + "dwell_s", "a whole number (>= 4) of sample intervals "
                           f"1/sample_rate_hz = {1 / fs} s", dwell)
            kw["dwell_s"] = dwell
            if "settle_s" in d:
                st = _num(f, w + "settle_s", d["settle_s"], unit="s", allow_zero=True)
                if not st < dwell:
                    raise _err(f, w + "settle_s", f"less than dwell_s = {dwell} s", st)
                kw["settle_s"] = st
            if "law" in d:
                raise _err(f, w + "law", "no law for a stepped sweep (it is for "
                           "rate_hz_per_s sweeps)")
        else:
            if "settle_s" in d:
                raise _err(f, w + "settle_s", "no settle_s for a continuous sweep")
            kw["rate_hz_per_s"] = _num(f, w + "rate_hz_per_s", d["rate_hz_per_s"],
                                       unit="Hz/s")
            law = d.get("law", "linear")
            if law not in ("linear", "log"):
                raise _err(f, w + "law", '"linear" or "log"', law)
            kw["law"] = law
    _check_samples(f, w, kw, fs)
    runs = []
    for j, lev in enumerate(levels):
        name = d.get("file") or _run_name(n_before + j + 1, exc, lev, kind, fmt)
        if not isinstance(name, str) or not name.lower().endswith((".csv", ".npz")):
            raise _err(f, w + "file", "a run file name ending in .csv or .npz", name)
        if PurePosixPath(name).is_absolute() or ".." in PurePosixPath(name).parts:
            raise _err(f, w + "file", "a path relative to the data-set directory, inside it",
                       name)
        runs.append(RunPlan(file=name, level=lev, **kw))
    return runs


def _check_samples(f, w, kw, fs):
    """The record's sample count (duration x rate; sweeps: from the sweep) within the
    limit max_run_samples, before anything is allocated."""
    if "duration_s" in kw:
        key, T = "duration_s", kw["duration_s"]
    elif "rate_hz_per_s" in kw:
        key, T = "rate_hz_per_s", abs(kw["stop_hz"] - kw["start_hz"]) / kw["rate_hz_per_s"]
    elif "step_hz" in kw and "dwell_s" in kw:
        steps = abs(kw["stop_hz"] - kw["start_hz"]) / kw["step_hz"] + 1
        key, T = "step_hz", steps * kw["dwell_s"]
    else:  # an excitation whose length is not known here
        key, T = "preroll_s", 0.0
    lim = current_limits().max_run_samples
    if "preroll_s" in kw and not kw["preroll_s"] * fs <= lim:
        key, T = "preroll_s", kw["preroll_s"]
    n = T * fs
    if not n <= lim:
        raise _err(f, w + key, f"a record of at most {lim} samples (duration x "
                   f"sample_rate_hz){override_hint('max_run_samples')}",
                   f"{n:.4g} samples ({T:.4g} s at {fs:g} Hz)")


def _passband(f, w, key, v, fs):
    lim = PASSBAND_FRACTION * fs / 2.0
    if v > lim:
        raise _err(f, w + key, f"a drive frequency <= {PASSBAND_FRACTION} x sample_rate_hz/2 "
                   f"= {lim} Hz (flat pass band of the virtual anti-alias filter; raise "
                   "sample_rate_hz)", v)


def _run_name(k, exc, level, kind, fmt):
    if kind == "component":
        lev = f"{level * 1e3:.6g}mm"
    else:
        lev = f"{level * 1e3:.6g}mN"
    return f"{k:02d}_{exc}_{lev}.{fmt}"
