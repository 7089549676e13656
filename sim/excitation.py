"""Excitation forces of the Richards & Singh tests (paper §4-5), all seeded and SI.

* :func:`random_force` -- band-limited white random force (the paper's "white noise evenly
  distributed over 0-1024 Hz", sampled at 2048 Hz): FFT-shaped Gaussian noise or a
  random-phase multisine, periodic over the record, exact r.m.s., a flat spectrum inside
  the band and *no* energy outside it.
* :func:`stepped_sine` -- the paper's "swept-sine ... between 5 and 105 Hz in 1 Hz steps"
  with positive and negative sweep rates: a phase-continuous stepped sine that returns its
  step schedule, so the analysis can use the steady part of each dwell
  (:func:`sim.measure.stepped_sine_frf`).
* :func:`swept_sine` -- a continuous linear or logarithmic sweep (chirp) with an exact
  instantaneous frequency.
* :func:`fixed_sine` -- a sine at one frequency (the paper's fixed-sine harmonic tests).
* :func:`multisine` / :func:`multisine_lines` -- a periodic random-phase multisine on chosen
  DFT lines of one period (full, odd or random-odd line sets with detection lines; flat
  or shaped amplitudes), repeated over whole periods (isocal's periodic runs).

Every generator returns an :class:`Excitation`: ``t`` (s, shape (n,)), ``f`` (N, shape
(n,)), the instantaneous drive frequency ``frequency_hz`` (Hz, shape (n,); NaN for
random) and the parameters that made it. Amplitudes of sines are *peak* amplitudes (N);
the r.m.s. of a sine is amplitude / sqrt(2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._validate import as_param
from .errors import ParameterError

__all__ = [
    "Excitation",
    "StepSchedule",
    "random_force",
    "step_schedule",
    "stepped_sine",
    "swept_sine",
    "fixed_sine",
    "MULTISINE_LINE_SETS",
    "multisine_lines",
    "multisine",
]


@dataclass(frozen=True)
class StepSchedule:
    """Where each frequency step of a stepped sine sits in the sampled record.

    Attributes:
        frequency_hz: drive frequency of each step, shape (n_steps,), Hz, in drive order.
        start: first sample index of each step, shape (n_steps,).
        steady_start: first sample of the steady part (after ``settle_s``), (n_steps,).
        stop: one past the last sample of each step, shape (n_steps,).
    """

    frequency_hz: np.ndarray
    start: np.ndarray
    steady_start: np.ndarray
    stop: np.ndarray

    def __len__(self) -> int:
        return int(np.size(self.frequency_hz))


@dataclass(frozen=True)
class Excitation:
    """A sampled excitation force.

    Attributes:
        kind: "random", "stepped-sine", "swept-sine" or "fixed-sine".
        parameters: the arguments that generated it (SI units, JSON-friendly).
        t: sample times, shape (n,), s, t[0] = 0.
        f: force, shape (n,), N.
        frequency_hz: instantaneous drive frequency, shape (n,), Hz (NaN for random).
        schedule: the step schedule of a stepped sine, else None.
    """

    kind: str
    parameters: dict
    t: np.ndarray
    f: np.ndarray
    frequency_hz: np.ndarray
    schedule: StepSchedule | None = field(default=None, repr=False)

    @property
    def sample_rate_hz(self) -> float:
        return float(self.parameters["fs_hz"])

    @property
    def rms_n(self) -> float:
        """r.m.s. of the force over the record (N)."""
        return float(np.sqrt(np.mean(self.f**2)))


def _rng(rng) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _n_samples(duration_s: float, fs_hz: float, name: str = "duration_s") -> int:
    n = int(round(duration_s * fs_hz))
    if n < 2:
        raise ParameterError(name, f"at least two samples at fs_hz = {fs_hz} Hz", duration_s)
    return n


def _check_direction(direction: str, start_hz: float, stop_hz: float) -> None:
    if direction not in ("up", "down"):
        raise ParameterError("direction", "'up' or 'down'", direction)
    if direction == "up" and not start_hz < stop_hz:
        raise ParameterError("stop_hz", f"stop_hz > start_hz = {start_hz} Hz for an up sweep",
                             stop_hz)
    if direction == "down" and not start_hz > stop_hz:
        raise ParameterError("stop_hz", f"stop_hz < start_hz = {start_hz} Hz for a down sweep",
                             stop_hz)


def _check_below_nyquist(freq_hz: float, fs_hz: float, name: str) -> None:
    if not freq_hz < fs_hz / 2.0:
        raise ParameterError("fs_hz", f"more than twice {name} = {freq_hz} Hz "
                             f"(Nyquist), i.e. > {2.0 * freq_hz} Hz", fs_hz)


def random_force(
    duration_s: float,
    fs_hz: float,
    level_rms_n: float,
    band_hz: tuple[float, float] | None = None,
    rng: np.random.Generator | int | None = None,
    *,
    amplitudes: str = "gaussian",
) -> Excitation:
    """Band-limited white random force with an exact r.m.s. level (paper §4).

    The force is built in the frequency domain over the whole record (period
    T = n / fs): every DFT bin with band_hz[0] <= f_k <= band_hz[1] gets a random phase and
    either a Rayleigh amplitude (``amplitudes="gaussian"``: complex Gaussian bins, so the
    samples are Gaussian, as a noise generator's are) or a constant amplitude
    (``"flat"``: a random-phase multisine, flat periodogram exactly); all other bins, the
    DC bin and the Nyquist bin are zero. The record is then scaled to r.m.s. =
    ``level_rms_n`` exactly. Being periodic in T, it has no leakage when analysed over
    the whole record; Welch-averaged analysis sees a flat PSD of level
    level_rms_n^2 / (band width) in N^2/Hz.

    Args:
        duration_s: record length T (s); n = round(T fs) samples.
        fs_hz: sample rate (Hz); must exceed 2 band_hz[1].
        level_rms_n: r.m.s. force (N), > 0.
        band_hz: (f_lo, f_hi) in Hz, 0 <= f_lo < f_hi <= fs/2; default (0, fs/2), the
            paper's 0-1024 Hz at 2048 Hz.
        rng: seed or Generator.
        amplitudes: "gaussian" or "flat" (see above).

    Returns:
        Excitation of kind "random".
    """
    T = as_param("duration_s", duration_s, unit="s")
    fs = as_param("fs_hz", fs_hz, unit="Hz")
    level = as_param("level_rms_n", level_rms_n, unit="N")
    if band_hz is None:
        band_hz = (0.0, fs / 2.0)
    try:
        lo, hi = (float(b) for b in band_hz)
    except (TypeError, ValueError):
        raise ParameterError("band_hz", "a pair (f_lo, f_hi) in Hz", band_hz) from None
    if not 0.0 <= lo < hi:
        raise ParameterError("band_hz", "0 <= f_lo < f_hi (Hz)", band_hz)
    if hi > fs / 2.0:
        raise ParameterError("fs_hz", f"at least twice the band's upper edge, >= {2 * hi} Hz",
                             fs)
    if amplitudes not in ("gaussian", "flat"):
        raise ParameterError("amplitudes", "'gaussian' or 'flat'", amplitudes)
    n = _n_samples(T, fs)
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    inband = (freqs >= lo) & (freqs <= hi) & (freqs > 0.0)
    if n % 2 == 0:
        inband[-1] = False  # the Nyquist bin of a real signal cannot carry a random phase
    k = int(np.count_nonzero(inband))
    if k == 0:
        raise ParameterError("band_hz", f"a band containing at least one DFT bin "
                             f"(resolution {fs / n} Hz)", band_hz)
    g = _rng(rng)
    spec = np.zeros(freqs.size, dtype=complex)
    if amplitudes == "gaussian":
        spec[inband] = g.standard_normal(k) + 1j * g.standard_normal(k)
    else:
        spec[inband] = np.exp(2j * np.pi * g.random(k))
    f = np.fft.irfft(spec, n)
    f *= level / np.sqrt(np.mean(f**2))
    t = np.arange(n) / fs
    params = {"duration_s": n / fs, "fs_hz": fs, "level_rms_n": level,
              "band_hz": [lo, hi], "amplitudes": amplitudes}
    return Excitation("random", params, t, f, np.full(n, np.nan))


def fixed_sine(
    frequency_hz: float,
    duration_s: float,
    fs_hz: float,
    amplitude_n: float,
    phase_rad: float = 0.0,
) -> Excitation:
    """f(t) = amplitude_n sin(2 pi frequency_hz t + phase_rad), shape (n,), N (paper §4)."""
    f0 = as_param("frequency_hz", frequency_hz, unit="Hz")
    T = as_param("duration_s", duration_s, unit="s")
    fs = as_param("fs_hz", fs_hz, unit="Hz")
    amp = as_param("amplitude_n", amplitude_n, unit="N")
    ph = as_param("phase_rad", phase_rad, unit="rad", positive=False)
    _check_below_nyquist(f0, fs, "frequency_hz")
    n = _n_samples(T, fs)
    t = np.arange(n) / fs
    params = {"frequency_hz": f0, "duration_s": n / fs, "fs_hz": fs, "amplitude_n": amp,
              "phase_rad": ph}
    return Excitation("fixed-sine", params, t, amp * np.sin(2 * np.pi * f0 * t + ph),
                      np.full(n, f0))


def step_schedule(start_hz: float, stop_hz: float, step_hz: float, dwell_s: float,
                  fs_hz: float, direction: str = "up",
                  settle_s: float | None = None) -> StepSchedule:
    """The step schedule of :func:`stepped_sine` (also for measured runs of a data set).

    Steps start_hz, start_hz +/- step_hz, ... through stop_hz (within step_hz / 1000),
    each round(dwell_s fs_hz) samples long, the first round(settle_s fs_hz) of which are
    the transient (default settle_s = dwell_s / 2).
    """
    f_a = as_param("start_hz", start_hz, unit="Hz")
    f_b = as_param("stop_hz", stop_hz, unit="Hz")
    df = as_param("step_hz", step_hz, unit="Hz")
    dwell = as_param("dwell_s", dwell_s, unit="s")
    fs = as_param("fs_hz", fs_hz, unit="Hz")
    _check_direction(direction, f_a, f_b)
    settle = dwell / 2.0 if settle_s is None else as_param("settle_s", settle_s, unit="s",
                                                           allow_zero=True)
    if not settle < dwell:
        raise ParameterError("settle_s", f"less than dwell_s = {dwell} s", settle)
    n_dwell = _n_samples(dwell, fs, "dwell_s")
    n_settle = int(round(settle * fs))
    if n_dwell - n_settle < 2:
        raise ParameterError("settle_s", "to leave at least two steady samples per dwell",
                             settle)
    n_steps = int(math.floor(abs(f_b - f_a) / df + 1e-3)) + 1
    sign = 1.0 if direction == "up" else -1.0
    freqs = f_a + sign * df * np.arange(n_steps)
    start = np.arange(n_steps) * n_dwell
    return StepSchedule(frequency_hz=freqs, start=start, steady_start=start + n_settle,
                        stop=start + n_dwell)


def stepped_sine(
    start_hz: float,
    stop_hz: float,
    step_hz: float,
    dwell_s: float,
    fs_hz: float,
    amplitude_n: float,
    direction: str = "up",
    settle_s: float | None = None,
) -> Excitation:
    """Phase-continuous stepped sine: the paper's 5-105 Hz "in 1 Hz steps" sweeps (§4-5).

    The drive frequency takes the values start_hz, start_hz +/- step_hz, ... up to and
    including stop_hz (within step_hz / 1000), dwelling ``dwell_s`` at each. The phase is
    the integral of the piecewise-constant frequency, so the force has no jump between
    steps (no broadband click that would excite the structure). The first ``settle_s`` of
    each dwell is the transient after the step; the rest is the steady part the analysis
    uses. Choose settle_s >~ 4 / (zeta 2 pi f_n) (four time constants of the slowest
    mode): the default is dwell_s / 2.

    Args:
        start_hz, stop_hz: first and last drive frequency (Hz); start < stop for
            direction "up", start > stop for "down".
        step_hz: frequency step (Hz), > 0.
        dwell_s: time at each frequency (s).
        fs_hz: sample rate (Hz), > 2 max(start_hz, stop_hz).
        amplitude_n: peak force (N).
        direction: "up" (positive sweep rate) or "down" (negative).
        settle_s: transient part of each dwell (s), 0 <= settle_s < dwell_s.

    Returns:
        Excitation of kind "stepped-sine" with ``schedule`` set.
    """
    schedule = step_schedule(start_hz, stop_hz, step_hz, dwell_s, fs_hz, direction, settle_s)
    fs = float(fs_hz)
    df = float(step_hz)
    amp = as_param("amplitude_n", amplitude_n, unit="N")
    _check_below_nyquist(float(np.max(schedule.frequency_hz)), fs, "max(start_hz, stop_hz)")
    n_dwell = int(schedule.stop[0] - schedule.start[0])
    f_inst = np.repeat(schedule.frequency_hz, n_dwell)
    n = f_inst.size
    # phase at sample j = 2 pi sum_{i<j} f_i / fs: exact integral of the step function
    phase = 2 * np.pi * np.concatenate(([0.0], np.cumsum(f_inst[:-1]) / fs))
    t = np.arange(n) / fs
    freqs = schedule.frequency_hz
    n_settle = int(schedule.steady_start[0] - schedule.start[0])
    params = {"start_hz": float(freqs[0]), "stop_hz": float(freqs[-1]), "step_hz": df,
              "dwell_s": n_dwell / fs, "settle_s": n_settle / fs, "fs_hz": fs,
              "amplitude_n": amp, "direction": direction}
    return Excitation("stepped-sine", params, t, amp * np.sin(phase), f_inst, schedule)


def swept_sine(
    start_hz: float,
    stop_hz: float,
    rate_hz_per_s: float,
    fs_hz: float,
    amplitude_n: float,
    direction: str = "up",
    law: str = "linear",
) -> Excitation:
    """Continuous sweep f(t) = amplitude_n sin(phi(t)) with exact instantaneous frequency.

    Duration T = |stop_hz - start_hz| / rate_hz_per_s (the *mean* sweep rate, also for
    the log law). With f_a = start_hz, f_b = stop_hz:

    * linear: f_i(t) = f_a + (f_b - f_a) t / T, phi = 2 pi (f_a t + (f_b - f_a) t^2 / 2T);
    * log:    f_i(t) = f_a (f_b/f_a)^(t/T),   phi = 2 pi f_a T (r^(t/T) - 1) / ln r,
      r = f_b / f_a (constant octaves per second).

    ``frequency_hz`` holds f_i(t) = phi'(t) / 2 pi exactly.

    Args:
        start_hz, stop_hz: frequency at t = 0 and t = T (Hz); start < stop for "up".
        rate_hz_per_s: mean sweep rate |f_b - f_a| / T (Hz/s), > 0.
        fs_hz: sample rate (Hz), > 2 max(start_hz, stop_hz).
        amplitude_n: peak force (N).
        direction: "up" or "down" (must agree with start/stop).
        law: "linear" or "log".
    """
    f_a = as_param("start_hz", start_hz, unit="Hz")
    f_b = as_param("stop_hz", stop_hz, unit="Hz")
    rate = as_param("rate_hz_per_s", rate_hz_per_s, unit="Hz/s")
    fs = as_param("fs_hz", fs_hz, unit="Hz")
    amp = as_param("amplitude_n", amplitude_n, unit="N")
    _check_direction(direction, f_a, f_b)
    _check_below_nyquist(max(f_a, f_b), fs, "max(start_hz, stop_hz)")
    if law not in ("linear", "log"):
        raise ParameterError("law", "'linear' or 'log'", law)
    T = abs(f_b - f_a) / rate
    n = _n_samples(T, fs, "rate_hz_per_s")
    t = np.arange(n) / fs
    if law == "linear":
        f_inst = f_a + (f_b - f_a) * t / T
        phase = 2 * np.pi * (f_a * t + 0.5 * (f_b - f_a) * t**2 / T)
    else:
        r = f_b / f_a
        f_inst = f_a * r ** (t / T)
        phase = 2 * np.pi * f_a * T * np.expm1(np.log(r) * t / T) / np.log(r)
    params = {"start_hz": f_a, "stop_hz": f_b, "rate_hz_per_s": rate, "fs_hz": fs,
              "amplitude_n": amp, "direction": direction, "law": law, "duration_s": T}
    return Excitation("swept-sine", params, t, amp * np.sin(phase), f_inst)


#: line sets of :func:`multisine_lines`
MULTISINE_LINE_SETS = ("full", "odd", "random-odd")


def multisine_lines(
    samples_per_period: int,
    fs_hz: float,
    band_hz: tuple[float, float] | None = None,
    kind: str = "full",
    *,
    group: int = 4,
    rng: np.random.Generator | int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Excited and detection lines of a multisine period (1-based rfft bins of one period).

    Line k is at k fs / N Hz (N = samples_per_period); the candidates are the lines with
    1 <= k < N / 2 (no DC, no Nyquist line) inside ``band_hz`` (inclusive). ``kind``:

    * "full": every candidate line is excited; no detection line.
    * "odd": the odd lines are excited; the even lines are detection lines (even
      non-linearities put power there, odd ones do not: Pintelon & Schoukens 2012).
    * "random-odd": the odd lines, minus one line chosen at random (``rng``) from each
      block of ``group`` consecutive odd lines; the even lines and the omitted odd lines
      are detection lines (the omitted odd lines see odd non-linear distortion).

    Returns:
        (excited, detection): increasing int arrays of line numbers.
    """
    N = samples_per_period
    if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 4:
        raise ParameterError("samples_per_period", "an integer >= 4", N)
    fs = as_param("fs_hz", fs_hz, unit="Hz")
    if kind not in MULTISINE_LINE_SETS:
        raise ParameterError("kind", "one of " + ", ".join(MULTISINE_LINE_SETS), kind)
    lo, hi = (0.0, fs / 2.0) if band_hz is None else (float(b) for b in band_hz)
    if not 0.0 <= lo < hi <= fs / 2.0:
        raise ParameterError("band_hz", f"0 <= f_lo < f_hi <= fs_hz/2 = {fs / 2} Hz", band_hz)
    k = np.arange(1, (N - 1) // 2 + 1)
    f = k * fs / N
    k = k[(f >= lo) & (f <= hi)]
    if k.size == 0:
        raise ParameterError("band_hz", f"a band holding at least one line (spacing "
                             f"{fs / N} Hz)", band_hz)
    if kind == "full":
        return k, k[:0]
    odd, even = k[k % 2 == 1], k[k % 2 == 0]
    if kind == "odd":
        if odd.size == 0:
            raise ParameterError("band_hz", "a band holding at least one odd line", band_hz)
        return odd, even
    if isinstance(group, bool) or not isinstance(group, int) or group < 2:
        raise ParameterError("group", "an integer >= 2 (odd lines per block)", group)
    g = _rng(rng)
    drop = np.zeros(odd.size, dtype=bool)
    for b in range(0, odd.size - group + 1, group):  # an incomplete last block keeps all
        drop[b + int(g.integers(group))] = True
    if not (~drop).any():
        raise ParameterError("band_hz", "a band holding more odd lines than one block", band_hz)
    return odd[~drop], np.sort(np.concatenate([even, odd[drop]]))


def multisine(
    samples_per_period: int,
    fs_hz: float,
    level_rms_n: float,
    lines,
    periods: int = 1,
    rng: np.random.Generator | int | None = None,
    *,
    amplitudes=None,
) -> Excitation:
    """Random-phase multisine: one period of N samples on ``lines``, repeated ``periods``.

    f(t) = sum_k A_k cos(2 pi k fs t / N + phi_k), phi_k uniform on [0, 2 pi) (seeded),
    scaled to r.m.s. = ``level_rms_n`` exactly. Every line falls on a DFT bin of each
    period: a steady-state response has no leakage over any whole number of periods.

    Args:
        samples_per_period: N (>= 4).
        fs_hz: sample rate (Hz).
        level_rms_n: r.m.s. force (N), > 0.
        lines: excited lines, 1-based rfft bins of one period, 1 <= k < N/2, unique
            (e.g. from :func:`multisine_lines`).
        periods: P >= 1 repetitions; n = P N samples.
        rng: seed or Generator of the phases.
        amplitudes: None (flat amplitude spectrum), an array of relative A_k (>= 0, one
            per line) or a callable A(frequency_hz) (shaped spectrum).

    Returns:
        Excitation of kind "multisine"; ``parameters`` hold samples_per_period, periods,
        excited_lines (list of int), fs_hz, level_rms_n, duration_s.
    """
    N = samples_per_period
    if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 4:
        raise ParameterError("samples_per_period", "an integer >= 4", N)
    N = int(N)
    if isinstance(periods, bool) or not isinstance(periods, int | np.integer) or periods < 1:
        raise ParameterError("periods", "an integer >= 1", periods)
    fs = as_param("fs_hz", fs_hz, unit="Hz")
    level = as_param("level_rms_n", level_rms_n, unit="N")
    k = np.asarray(lines)
    if k.ndim != 1 or k.size == 0 or k.dtype.kind not in "iu":
        raise ParameterError("lines", "a non-empty 1-D array of integer line numbers", lines)
    if np.any(np.diff(np.sort(k)) == 0) or k.min() < 1 or k.max() > (N - 1) // 2:
        raise ParameterError("lines", f"unique lines 1 <= k <= {(N - 1) // 2} (below N/2)",
                             lines)
    if amplitudes is None:
        a = np.ones(k.size)
    elif callable(amplitudes):
        a = np.asarray(amplitudes(k * fs / N), dtype=float)
    else:
        a = np.asarray(amplitudes, dtype=float)
    if a.shape != k.shape or not np.all(np.isfinite(a)) or np.any(a < 0) or not a.any():
        raise ParameterError("amplitudes", f"{k.size} finite amplitudes >= 0, not all zero",
                             amplitudes if not callable(amplitudes) else "callable output")
    phi = 2.0 * np.pi * _rng(rng).random(k.size)
    spec = np.zeros(N // 2 + 1, dtype=complex)
    spec[k] = a * np.exp(1j * phi)
    one = np.fft.irfft(spec, N)
    one *= level / np.sqrt(np.mean(one**2))
    f = np.tile(one, int(periods))
    params = {"samples_per_period": N, "periods": int(periods), "fs_hz": fs,
              "level_rms_n": level, "excited_lines": [int(x) for x in np.sort(k)],
              "duration_s": f.size / fs, "amplitudes": "flat" if amplitudes is None else "shaped"}
    return Excitation("multisine", params, np.arange(f.size) / fs, f, np.full(f.size, np.nan))
