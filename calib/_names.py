"""Unknown names: the error lists the valid ones and suggests the closest.

Used wherever a user types a name (candidate effects, models, ``--set`` parameters), so a
typo is refused at once with a fix (``maxwel`` -> "did you mean 'maxwell'?") instead of
after minutes of fitting.
"""

from __future__ import annotations

import difflib

from sim.errors import ParameterError

__all__ = ["close_match", "unknown_name"]


def close_match(name: str, valid) -> str | None:
    """The valid name closest to ``name`` (``difflib``, cutoff 0.6), or None."""
    got = difflib.get_close_matches(str(name), [str(v) for v in valid], n=1, cutoff=0.6)
    return got[0] if got else None


def unknown_name(field: str, name, valid, what: str = "one of") -> ParameterError:
    """A :class:`ParameterError` for ``name`` not in ``valid``: the expected text lists
    the valid names and, when one is close, ``did you mean '...'?``."""
    valid = [str(v) for v in valid]
    expected = f"{what} {', '.join(valid)}"
    hint = close_match(name, valid)
    if hint is not None:
        expected += f" (did you mean '{hint}'?)"
    return ParameterError(field, expected, name)
