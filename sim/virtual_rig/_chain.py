"""The plan's ``[chain]``: imperfections of a real measurement chain (docs/rig-plan.md).

Parsed into :class:`ChainPlan` (errors name ``chain.KEY`` / ``chain.sensors.NAME.KEY``)
and applied by :func:`apply_sensor_chain` to each decimated record, after the physics and
before writing, for every run type. All off by default: a plan without ``[chain]`` gives
the same bytes as before. Per-sensor draws (gain, offset) are seeded by
SeedSequence([plan seed, 3, crc32(sensor)]), per-run draws (drift walk, hum phases) by
SeedSequence([run seed, crc32(file), 2, crc32(sensor)]); coloured noise uses the sensor's
noise seed. The preset "realistic" is a plausible mix (module constant :data:`REALISTIC`).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..measure.imperfections import NOISE_SHAPES, adc, coloured_noise, drift, mains_hum, range_125
from ._checks import _err, _int, _num, _only, _table

__all__ = ["SensorChain", "ChainPlan", "parse_chain", "apply_sensor_chain", "REALISTIC",
           "HUM_BAND_FRACTION"]

_GLOBAL = ("preset", "declare_noise", "declare_m1", "mains_hz", "adc_bits", "sensors")
_PER = ("offset", "offset_sd", "gain_error", "gain_error_sd", "drift_per_s",
        "drift_per_sqrt_s", "hum", "full_scale", "headroom", "noise_shape",
        "noise_corner_hz", "noise_exponent")
#: hum lines at or above this fraction of fs/2 are removed (the anti-alias pass band edge)
HUM_BAND_FRACTION = 0.8
MAX_HARMONICS = 64

#: preset "realistic": globals, and per-sensor values as multiples of the sensor's
#: noise_rms (sigma) where the value has the sensor's unit (see docs/rig-plan.md)
REALISTIC = {
    "declare_noise": False, "declare_m1": True, "mains_hz": 50.0, "adc_bits": 24,
    "sensor": {"gain_error_sd": 0.01, "offset_sd_sigma": 5.0, "drift_per_sqrt_s_sigma": 0.2,
               "hum_sigma": (2.0, 0.5, 1.0), "full_scale": "auto", "headroom": 2.0,
               "noise_shape": "flicker", "noise_corner_hz": 2.0, "noise_exponent": 1.0},
}


@dataclass(frozen=True)
class SensorChain:
    """One sensor's imperfections (units: the sensor's, s, Hz; relative ones are 1).

    recorded = clip/quantise(sign (g x + noise) + offset + drift(t) + hum(t)), with
    g = 1 + gain_error + N(0, gain_error_sd^2) and offset = offset + N(0, offset_sd^2)
    drawn once per sensor; ``hum`` peak amplitudes of harmonics 1, 2, ... of mains_hz;
    ``full_scale`` a number, "auto" (per run: the 1-2-5 range >= headroom x peak) or None.
    """

    offset: float = 0.0
    offset_sd: float = 0.0
    gain_error: float = 0.0
    gain_error_sd: float = 0.0
    drift_per_s: float = 0.0
    drift_per_sqrt_s: float = 0.0
    hum: tuple = ()
    full_scale: float | str | None = None
    headroom: float = 2.0
    noise_shape: str = "white"
    noise_corner_hz: float = 1.0
    noise_exponent: float = 1.0


@dataclass(frozen=True)
class ChainPlan:
    """``[chain]``: globals and {sensor name: :class:`SensorChain`}."""

    preset: str | None = None
    declare_noise: bool = True
    declare_m1: bool = True
    mains_hz: float = 50.0
    adc_bits: int | None = None
    sensors: dict = field(default_factory=dict)

    def truth(self, plan) -> dict:
        """The settings, the drawn per-sensor gain and offset, and the hidden true values."""
        out = {"preset": self.preset, "declare_noise": self.declare_noise,
               "declare_m1": self.declare_m1, "mains_hz": self.mains_hz,
               "adc_bits": self.adc_bits, "m1_kg": plan.rig.m1_kg, "sensors": {}}
        for s in plan.sensors:
            sc = self.sensors[s.name]
            g, off = sensor_draws(plan.seed, s.name, sc)
            d = asdict(sc)
            d.update(hum=list(sc.hum), gain=g, offset_value=off, noise_rms=s.noise_rms,
                     unit=s.unit)
            out["sensors"][s.name] = d
        return out


def sensor_draws(seed: int, name: str, sc: SensorChain) -> tuple[float, float]:
    """(gain g, offset) of a sensor, drawn once per data set (module doc)."""
    g = np.random.default_rng(np.random.SeedSequence([seed, 3, zlib.crc32(name.encode())]))
    z = g.standard_normal(2)
    return (1.0 + sc.gain_error + sc.gain_error_sd * float(z[0]),
            sc.offset + sc.offset_sd * float(z[1]))


def parse_chain(f: str, d, sensors) -> ChainPlan | None:
    """The ``[chain]`` table (None if absent) for the plan's sensors."""
    if d is None:
        return None
    _table(f, "chain", d)
    _only(f, "chain.", d, _GLOBAL)
    preset = d.get("preset")
    if preset not in (None, "realistic"):
        raise _err(f, "chain.preset", '"realistic" (or no preset)', preset)
    kw: dict = {}
    base = {s.name: SensorChain() for s in sensors}
    if preset == "realistic":
        kw.update({k: v for k, v in REALISTIC.items() if k != "sensor"})
        p = REALISTIC["sensor"]
        for s in sensors:
            sig = s.noise_rms or 0.0
            base[s.name] = SensorChain(
                gain_error_sd=p["gain_error_sd"], offset_sd=p["offset_sd_sigma"] * sig,
                drift_per_sqrt_s=p["drift_per_sqrt_s_sigma"] * sig,
                hum=tuple(a * sig for a in p["hum_sigma"]), full_scale=p["full_scale"],
                headroom=p["headroom"], noise_shape=p["noise_shape"],
                noise_corner_hz=p["noise_corner_hz"], noise_exponent=p["noise_exponent"])
    for k in ("declare_noise", "declare_m1"):
        if k in d:
            if not isinstance(d[k], bool):
                raise _err(f, "chain." + k, "true or false", d[k])
            kw[k] = d[k]
    if "mains_hz" in d:
        kw["mains_hz"] = _num(f, "chain.mains_hz", d["mains_hz"], unit="Hz")
    if "adc_bits" in d:
        kw["adc_bits"] = None if d["adc_bits"] == 0 else _int(f, "chain.adc_bits",
                                                               d["adc_bits"], 2)
        if kw["adc_bits"] is not None and kw["adc_bits"] > 32:
            raise _err(f, "chain.adc_bits", "an integer 2..32 (0: no quantisation)",
                       d["adc_bits"])
    per = _table(f, "chain.sensors", d.get("sensors", {}))
    names = [s.name for s in sensors]
    for name, t in per.items():
        w = f"chain.sensors.{name}"
        if name not in names:
            raise _err(f, w, "a sensor name of [[sensors]]: one of " + ", ".join(names), name)
        _table(f, w, t)
        _only(f, w + ".", t, _PER)
        base[name] = replace(base[name], **_sensor_keys(f, w + ".", t))
    cp = ChainPlan(preset=preset, sensors=base, **kw)
    for s in sensors:
        if cp.adc_bits is not None and base[s.name].full_scale is None:
            raise _err(f, f"chain.sensors.{s.name}.full_scale", "the ADC range (a number "
                       f'in {s.unit}, or "auto") when chain.adc_bits is set')
    return cp


def _sensor_keys(f, w, t) -> dict:
    kw: dict = {}
    for k in ("offset", "gain_error", "drift_per_s"):
        if k in t:
            kw[k] = _num(f, w + k, t[k], positive=False)
    if "gain_error" in kw and not kw["gain_error"] > -1:
        raise _err(f, w + "gain_error", "a relative error > -1 (gain 1 + gain_error > 0)",
                   kw["gain_error"])
    for k in ("offset_sd", "gain_error_sd", "drift_per_sqrt_s"):
        if k in t:
            kw[k] = _num(f, w + k, t[k], allow_zero=True)
    if "hum" in t:
        h = t["hum"]
        if not isinstance(h, list):
            raise _err(f, w + "hum", "a list of peak amplitudes (>= 0) of the mains "
                       "harmonics 1, 2, ...", h)
        if len(h) > MAX_HARMONICS:
            raise _err(f, w + "hum", f"at most {MAX_HARMONICS} harmonics", len(h))
        kw["hum"] = tuple(_num(f, f"{w}hum[{i}]", a, allow_zero=True)
                          for i, a in enumerate(h, start=1))
    if "full_scale" in t:
        v = t["full_scale"]
        kw["full_scale"] = "auto" if v == "auto" else _num(f, w + "full_scale", v)
    if "headroom" in t:
        kw["headroom"] = _num(f, w + "headroom", t["headroom"])
    if "noise_shape" in t:
        if t["noise_shape"] not in NOISE_SHAPES:
            raise _err(f, w + "noise_shape", "one of " + ", ".join(NOISE_SHAPES),
                       t["noise_shape"])
        kw["noise_shape"] = t["noise_shape"]
    for k in ("noise_corner_hz", "noise_exponent"):
        if k in t:
            kw[k] = _num(f, w + k, t[k], unit="Hz" if k.endswith("hz") else "")
    return kw


def _run_rng(seed, file, name):
    return np.random.default_rng(np.random.SeedSequence(
        [seed, zlib.crc32(file.encode()), 2, zlib.crc32(name.encode())]))


def apply_sensor_chain(cp: ChainPlan, plan_seed: int, run_seed: int, run_file: str, s,
                       x, fs: float, noise_seed: int):
    """(raw record as written, info dict for truth.json) of sensor ``s`` with clean x."""
    sc = cp.sensors[s.name]
    n = x.size
    g, off = sensor_draws(plan_seed, s.name, sc)
    info: dict = {}
    if g != 1.0:
        x = g * x
    if sc.noise_shape != "white":
        x = x + coloured_noise(n, fs, s.noise_rms, sc.noise_shape, sc.noise_corner_hz,
                               sc.noise_exponent, rng=noise_seed)
    else:
        from ..measure.noise import add_sensor_noise

        x = add_sensor_noise(x, s.noise_rms, noise_seed)
    x = s.sign * x
    if off:
        x = x + off
    rng = _run_rng(run_seed, run_file, s.name)
    if sc.drift_per_s or sc.drift_per_sqrt_s:
        x = x + drift(n, fs, sc.drift_per_s, sc.drift_per_sqrt_s, rng=rng)
    if any(sc.hum):
        ks = [k for k in range(1, len(sc.hum) + 1)
              if k * cp.mains_hz < HUM_BAND_FRACTION * fs / 2]
        ph = rng.uniform(0.0, 2 * math.pi, len(sc.hum))
        amp = [sc.hum[k - 1] if k in ks else 0.0 for k in range(1, len(sc.hum) + 1)]
        x = x + mains_hum(n, fs, cp.mains_hz, amp, ph)
        info.update(hum_lines_hz=[k * cp.mains_hz for k in ks],
                    hum_phases_rad=[float(p) for p in ph])
    if sc.full_scale is not None:
        fsc = sc.full_scale
        if fsc == "auto":
            fsc = range_125(sc.headroom * float(np.max(np.abs(x))))
        x, n_clip = adc(x, fsc, cp.adc_bits)
        info.update(full_scale=fsc, n_clipped=n_clip,
                    quantisation_step=None if cp.adc_bits is None else
                    2.0 * fsc / 2.0**cp.adc_bits)
    return x, info
