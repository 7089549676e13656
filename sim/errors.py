"""The exception tree of isocal.

Every error names *where* the problem is (file, field or parameter) and *what was
expected*, so that a user with a rig can fix the input without reading our code.
"""

from __future__ import annotations

import reprlib

__all__ = [
    "quote_user_text",
    "show_value",
    "IsocalError",
    "DatasetFormatError",
    "ParameterError",
    "IntegrationError",
]


def quote_user_text(s: object, limit: int = 80) -> str:
    """``s`` safe to print: control characters escaped (``\\x1b``, ``\\n``), at most
    ``limit`` characters shown, then a note of how many were cut. Why: a field name or
    value read from a file must neither drive the terminal nor dump the file."""
    s = s if isinstance(s, str) else str(s)
    head = s[:limit]
    out = "".join(c if c.isprintable() else repr(c)[1:-1] for c in head)
    if len(s) > limit:
        out += f"... ({len(s) - limit} more characters)"
    return out


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 8, 8, 8
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 80, 80, 40


def show_value(v: object, limit: int = 80) -> str:
    """A bounded ``repr`` of an offending value for an error message: strings quoted
    and escaped (at most ``limit`` characters shown), long lists, deep nestings and
    400-digit integers abbreviated (``...``)."""
    if isinstance(v, str):
        if len(v) <= limit:
            return repr(v)
        return repr(v[:limit]) + f"... ({len(v) - limit} more characters)"
    try:
        return quote_user_text(_REPR.repr(v), 4 * limit)
    except (RecursionError, ValueError):
        return f"<{type(v).__name__}>"


class IsocalError(Exception):
    """Base class of every error raised on purpose by isocal."""


class DatasetFormatError(IsocalError, ValueError):
    """A data set does not follow ``isolator-dataset/1``.

    Args:
        file: the file (path or name inside the data set) that is wrong.
        field: the key, column or array that is wrong (``None`` for the whole file).
        expected: what the format requires there.
        got: what was found (optional).
    """

    def __init__(self, file: str, field: str | None, expected: str, got: object = None):
        self.file = str(file)
        self.field = field
        self.expected = expected
        self.got = got
        file_, fld = quote_user_text(self.file, 300), quote_user_text(field, 200)
        where = file_ if field is None else f"{file_}: field '{fld}'"
        msg = f"{where}: expected {expected}"
        if got is not None:
            msg += f", got {show_value(got)}"
        super().__init__(msg)


class ParameterError(IsocalError, ValueError):
    """A physical or numerical parameter is invalid (non-positive mass, unknown name...).

    Args:
        name: the parameter's name as the user gave it.
        expected: what is required of it.
        got: the offending value (optional).
    """

    def __init__(self, name: str, expected: str, got: object = None):
        self.name = name
        self.expected = expected
        self.got = got
        msg = f"parameter '{quote_user_text(name, 300)}': expected {expected}"
        if got is not None:
            msg += f", got {show_value(got)}"
        super().__init__(msg)


class IntegrationError(IsocalError, RuntimeError):
    """A time integration failed; carries the partial result in ``.partial``."""

    def __init__(self, message: str, partial: object = None):
        self.partial = partial
        super().__init__(message)
