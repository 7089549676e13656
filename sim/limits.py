"""Resource and plausibility limits on what isocal reads, each with an override.

Bad input must fail fast with a message, never by exhausting memory or producing
numbers without physical sense. Every limit has a default here, an environment variable,
a global ``isocal`` flag (before the command: ``isocal --max-run-samples 2e8 data check
DS``) and, in code, :func:`use_limits`. Errors that hit a limit name it and its override.
The table of limits is in docs/dataset-decisions.md ("Limits").
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from dataclasses import dataclass, fields, replace

from .errors import ParameterError

__all__ = ["Limits", "current_limits", "use_limits", "override_hint", "ENV"]


@dataclass(frozen=True)
class Limits:
    """Limits on input (all overridable; see module doc).

    Attributes:
        max_run_samples: samples per channel of one run (data-set run files, plan runs).
        max_run_bytes: decompressed bytes of one run file (.npz members, from headers).
        max_oversample: ``[simulation] oversample`` and ``substeps`` of a rig plan.
        max_text_chars: characters of user text (a description) printed; the rest is cut
            with a note.
        allow_unphysical: accept values outside physical sense (m1_kg, m2 mass_kg <= 1e-9
            or >= 1e6 kg; sample_rate_hz >= 1e7 Hz).
    """

    max_run_samples: int = 10**8
    max_run_bytes: int = 2**31
    max_oversample: int = 256
    max_text_chars: int = 2000
    allow_unphysical: bool = False


#: environment variable of each limit
ENV = {
    "max_run_samples": "ISOCAL_MAX_RUN_SAMPLES",
    "max_run_bytes": "ISOCAL_MAX_RUN_BYTES",
    "max_oversample": "ISOCAL_MAX_OVERSAMPLE",
    "max_text_chars": "ISOCAL_MAX_TEXT_CHARS",
    "allow_unphysical": "ISOCAL_ALLOW_UNPHYSICAL",
}
#: the ``isocal`` flag of each limit
FLAGS = {k: "--" + k.replace("_", "-") for k in ENV}

#: physical-sense bounds (refused unless ``allow_unphysical``)
MASS_RANGE_KG = (1e-9, 1e6)
MAX_RATE_HZ = 1e7

_OVERRIDE: contextvars.ContextVar[tuple] = contextvars.ContextVar("isocal_limits", default=())


def _parse(name: str, text: str):
    if name == "allow_unphysical":
        v = text.strip().lower()
        if v in ("1", "true", "yes"):
            return True
        if v in ("", "0", "false", "no"):
            return False
        raise ParameterError(ENV[name], "1/true/yes or 0/false/no", text)
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(ENV[name], "a positive integer", text) from None
    if not (v >= 1 and v == int(v) and v < 2**63):
        raise ParameterError(ENV[name], "a positive integer", text)
    return int(v)


def current_limits() -> Limits:
    """The limits in force: defaults, then environment variables, then :func:`use_limits`."""
    kw = {}
    for f in fields(Limits):
        env = os.environ.get(ENV[f.name])
        if env is not None:
            kw[f.name] = _parse(f.name, env)
    kw.update(dict(_OVERRIDE.get()))
    return replace(Limits(), **kw)


@contextlib.contextmanager
def use_limits(**kw):
    """Context in which the given limits (``Limits`` field names) replace the current ones."""
    for k, v in kw.items():
        if k not in ENV:
            raise ParameterError(k, "a limit name: one of " + ", ".join(ENV))
        if k != "allow_unphysical" and (isinstance(v, bool) or not isinstance(v, int)
                                        or v < 1):
            raise ParameterError(FLAGS[k], "a positive integer", v)
    token = _OVERRIDE.set(tuple({**dict(_OVERRIDE.get()), **kw}.items()))
    try:
        yield current_limits()
    finally:
        _OVERRIDE.reset(token)


def override_hint(name: str) -> str:
    """" (limit NAME; override: --flag or ENV)" for an error message."""
    how = "pass" if name == "allow_unphysical" else "raise it with"
    return f" (limit {name}; {how} isocal {FLAGS[name]} or {ENV[name]})"
