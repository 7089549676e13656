"""Excitation waveforms of a planned run on the oversampled integration grid.

The *recorded* excitation of a run is exactly what :mod:`sim.excitation` generates at the
sample rate fs (random_force, fixed_sine, swept_sine, stepped_sine). The integrator needs
the same signal on a grid r times finer (``oversample``), extended before the record
(pre-roll: the rig settles) and after it (post-roll: the anti-alias filter needs data on
both sides of every output sample). This module evaluates that continuous signal u(t) and
its time derivatives u'(t), u''(t) at t_k = k / (r fs), k = -n_pre .. r n + n_post - 1:

* random: the generator's record (or, with ``periods`` > 1, one period of it, repeated) is
  periodic over T = n / fs and band-limited (no energy
  at or above fs/2), so its band-limited interpolation is the zero-padded inverse DFT,
  exact; derivatives are spectral; pre- and post-roll repeat the period (the shaker ran
  before acquisition started, as in a real test).
* multisine: one period of ``sim.excitation.multisine`` (lines from ``multisine_lines``,
  seeded by the same rng) repeated ``periods`` times: periodic, band-limited, as random.
* sine: u = A sin(2 pi f0 t), analytic, for every t (pre-roll included).
* continuous sweep: the generator's phase law (linear or log, ``sim.excitation.swept_sine``)
  for 0 <= t < n / fs, then the final frequency held with continuous phase; u = 0 before
  t = 0 (the rig is at rest when the sweep starts).
* stepped sweep: the generator's phase, the exact integral of the piecewise-constant drive
  frequency (``sim.excitation.stepped_sine``); the last step is held after the record,
  u = 0 before it.

At the record's samples (k = j r) u equals the generator's values to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..excitation import (
    Excitation,
    fixed_sine,
    multisine,
    multisine_lines,
    random_force,
    stepped_sine,
    swept_sine,
)
from .plan import RunPlan

__all__ = ["Waveform", "run_excitation", "fine_waveform"]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Waveform:
    """u (unit of the level), u' and u'' on the fine grid, shape (n_pre + r n + n_post,).

    ``start`` = n_pre is the fine index of the record's first sample; the record's
    samples are at fine indices start + j r, j = 0..n-1. ``periodic``: the record is
    one period of a periodic signal (random runs).
    """

    u: np.ndarray
    du: np.ndarray
    ddu: np.ndarray
    start: int
    n: int
    r: int
    fs_hz: float
    periodic: bool

    @property
    def fs_fine_hz(self) -> float:
        return self.fs_hz * self.r


def run_excitation(run: RunPlan, rng) -> Excitation:
    """The recorded (ideal) excitation of ``run`` at its sample rate, from sim.excitation.

    ``run.level`` is the r.m.s. (random) or peak (sine, sweeps) value; rng: seed or
    Generator of the random phases/amplitudes (unused by deterministic types).
    """
    fs, A = run.sample_rate_hz, run.level
    if run.excitation == "random":
        if run.periods == 1:
            return random_force(run.duration_s, fs, A, run.band_hz, rng,
                                amplitudes=run.amplitudes)
        one = random_force(run.duration_s / run.periods, fs, A, run.band_hz, rng,
                           amplitudes=run.amplitudes)
        f = np.tile(one.f, run.periods)
        params = dict(one.parameters, duration_s=f.size / fs, periods=run.periods)
        return Excitation("random", params, np.arange(f.size) / fs, f,
                          np.full(f.size, np.nan))
    if run.excitation == "multisine":
        g = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        lines, det = multisine_lines(run.samples_per_period, fs, run.band_hz, run.lines,
                                     group=run.group, rng=g)
        exc = multisine(run.samples_per_period, fs, A, lines, run.periods, g)
        exc.parameters.update(line_set=run.lines, detection_lines=[int(k) for k in det])
        return exc
    if run.excitation == "sine":
        return fixed_sine(run.frequency_hz, run.duration_s, fs, A)
    direction = "up" if run.excitation == "sweep-up" else "down"
    if run.stepped:
        return stepped_sine(run.start_hz, run.stop_hz, run.step_hz, run.dwell_s, fs, A,
                            direction, run.settle_s)
    return swept_sine(run.start_hz, run.stop_hz, run.rate_hz_per_s, fs, A, direction,
                      run.law)


def fine_waveform(exc: Excitation, run: RunPlan, r: int, n_pre: int, n_post: int) -> Waveform:
    """Evaluate the excitation ``exc`` of ``run`` on the r-times finer grid (module doc)."""
    fs = exc.sample_rate_hz
    n = exc.f.size
    k = np.arange(-n_pre, r * n + n_post)
    t = k / (r * fs)
    A = run.level
    if run.excitation in ("random", "multisine"):
        F = np.fft.rfft(exc.f)
        nf = r * n
        Fp = np.zeros(nf // 2 + 1, dtype=complex)
        Fp[: F.size] = F * r
        if n % 2 == 0:
            Fp[n // 2] = 0.0  # the generator leaves the Nyquist bin empty; keep it so
        jw = 1j * _TWO_PI * np.fft.rfftfreq(nf, 1.0 / (r * fs))
        idx = np.mod(k, nf)
        u, du, ddu = (np.fft.irfft(Fp * jw**p, nf)[idx] for p in (0, 1, 2))
        return Waveform(u, du, ddu, n_pre, n, r, fs, True)
    if run.excitation == "sine":
        ph = _TWO_PI * run.frequency_hz * t
        w = _TWO_PI * run.frequency_hz
        return Waveform(A * np.sin(ph), A * w * np.cos(ph), -A * w * w * np.sin(ph), n_pre,
                        n, r, fs, False)
    t_end = n / fs
    if run.stepped:
        f_step = np.asarray(exc.frequency_hz, dtype=float)
        ph_c = _TWO_PI * np.concatenate(([0.0], np.cumsum(f_step) / fs))  # (n + 1,)
        j = np.clip(np.floor_divide(k, r), 0, n)
        fj = f_step[np.minimum(j, n - 1)]
        phase = ph_c[j] + _TWO_PI * fj * (k - j * r) / (r * fs)
        finst, fdot = fj, np.zeros_like(t)
    else:
        p = exc.parameters
        fa, fb, T = p["start_hz"], p["stop_hz"], p["duration_s"]
        te = np.clip(t, 0.0, t_end)
        if p["law"] == "linear":
            phase = _TWO_PI * (fa * te + 0.5 * (fb - fa) * te**2 / T)
            finst = fa + (fb - fa) * te / T
            fdot = np.full_like(t, (fb - fa) / T)
        else:
            lr = math.log(fb / fa)
            phase = _TWO_PI * fa * T * np.expm1(lr * te / T) / lr
            finst = fa * np.exp(lr * te / T)
            fdot = finst * lr / T
        after = t > t_end
        phase = phase + _TWO_PI * finst * np.where(after, t - t_end, 0.0)
        fdot = np.where(after, 0.0, fdot)
    w = _TWO_PI * finst
    s, c = np.sin(phase), np.cos(phase)
    u, du, ddu = A * s, A * w * c, A * (_TWO_PI * fdot * c - w * w * s)
    before = t < 0
    for a in (u, du, ddu):
        a[before] = 0.0
    return Waveform(u, du, ddu, n_pre, n, r, fs, False)
