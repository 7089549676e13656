"""The ``multisine`` run fields of isolator-dataset/1 (isocal extension, docs/dataset-format.md).

A multisine run is ``periods`` repetitions of one period of ``samples_per_period`` samples;
``excited_lines`` are the excited DFT lines of *one period* (1-based bins k of
``rfft(one period)``, frequency k * sample_rate_hz / samples_per_period, 0 < k <
samples_per_period / 2); the first ``transient_periods`` periods are to be discarded.

In dataset.toml ``excited_lines`` is a list of integers or the range form
``{first = 1, last = 1007, step = 1}`` (inclusive; ``step`` defaults to 1). In memory it is
always a tuple of increasing ints; the writer uses the range form when the lines are an
arithmetic progression. These keys are only *known* on multisine runs: on other runs they
stay metadata, so files written before the extension (the virtual rig's ``periods`` on
random runs) keep reading as before.
"""

from __future__ import annotations

import numbers

import numpy as np

from ..errors import DatasetFormatError
from . import _checks as ck

__all__: list[str] = []

#: the run keys of a multisine run
KEYS = ("periods", "samples_per_period", "excited_lines", "transient_periods")
REQUIRED = ("periods", "samples_per_period", "excited_lines")


def _int(where, key, v, lo):
    if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Integral) or v < lo:
        raise DatasetFormatError(ck.TOML, where + key, f"an integer >= {lo}", v)
    return int(v)


def parse_lines(where: str, v) -> tuple[int, ...]:
    """``excited_lines`` as given in TOML (list or range table) -> tuple of ints."""
    key = where + "excited_lines"
    if isinstance(v, np.ndarray):
        v = v.tolist() if v.ndim == 1 else v
    if isinstance(v, dict):
        unknown = [k for k in v if k not in ("first", "last", "step")]
        if unknown or "first" not in v or "last" not in v:
            raise DatasetFormatError(ck.TOML, key, "a list of line numbers or a range "
                                     "{first = k1, last = k2, step = s} (step optional)", v)
        a = _int(where, "excited_lines.first", v["first"], 1)
        b = _int(where, "excited_lines.last", v["last"], a)
        s = _int(where, "excited_lines.step", v.get("step", 1), 1)
        return tuple(range(a, b + 1, s))
    if not isinstance(v, list | tuple) or not v:
        raise DatasetFormatError(ck.TOML, key, "a non-empty list of line numbers (1-based "
                                 "rfft bins of one period) or a range {first, last, step}", v)
    out = []
    for j, k in enumerate(v):
        if isinstance(k, bool | np.bool_) or not isinstance(k, numbers.Integral):
            raise DatasetFormatError(ck.TOML, key, "integer line numbers",
                                     f"{k!r} at position {j + 1}")
        out.append(int(k))
    return tuple(out)


def lines_to_toml(lines: tuple[int, ...]):
    """The compact TOML value of ``excited_lines``: a range table when possible."""
    if len(lines) >= 3:
        s = lines[1] - lines[0]
        if s > 0 and all(b - a == s for a, b in zip(lines, lines[1:], strict=False)):
            out = {"first": lines[0], "last": lines[-1]}
            if s != 1:
                out["step"] = s
            return out
    return list(lines)


def check_run(run, where: str) -> None:
    """Validate (and normalise) the multisine fields of ``run`` against its excitation and
    record length. Called by :class:`~sim.dataset.records.Run` after its data are checked."""
    s = object.__setattr__
    if run.excitation != "multisine":
        for k in KEYS:
            if getattr(run, k) is not None:
                raise DatasetFormatError(ck.TOML, where + k, f"no '{k}' for a {run.excitation}"
                                         " run (it belongs to multisine runs)", getattr(run, k))
        return
    for k in REQUIRED:
        if getattr(run, k) is None:
            raise DatasetFormatError(ck.TOML, where + k, "this key for a multisine run")
    P = _int(where, "periods", run.periods, 1)
    N = _int(where, "samples_per_period", run.samples_per_period, 2)
    tr = 0 if run.transient_periods is None else _int(where, "transient_periods",
                                                       run.transient_periods, 0)
    if tr >= P:
        raise DatasetFormatError(ck.TOML, where + "transient_periods", f"fewer than periods "
                                 f"= {P} (at least one steady period must remain)", tr)
    lines = parse_lines(where, run.excited_lines)
    key = where + "excited_lines"
    if any(b <= a for a, b in zip(lines, lines[1:], strict=False)):
        raise DatasetFormatError(ck.TOML, key, "strictly increasing line numbers (each once)",
                                 list(lines[:8]))
    top = (N - 1) // 2
    if lines[0] < 1 or lines[-1] > top:
        bad = lines[0] if lines[0] < 1 else lines[-1]
        raise DatasetFormatError(ck.TOML, key, f"lines 1 <= k < samples_per_period/2, i.e. "
                                 f"<= {top} (DC and the Nyquist line cannot carry a random "
                                 f"phase; line k is k * sample_rate_hz / {N} Hz)", bad)
    n = run.n_samples
    if n != P * N:
        raise DatasetFormatError(run.file, None, f"periods x samples_per_period = {P} x {N} "
                                 f"= {P * N} samples (runs[\"{run.file}\"])", n)
    s(run, "periods", P)
    s(run, "samples_per_period", N)
    s(run, "transient_periods", run.transient_periods if run.transient_periods is None else tr)
    s(run, "excited_lines", lines)
