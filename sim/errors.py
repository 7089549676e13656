"""The exception tree of isocal.

Every error names *where* the problem is (file, field or parameter) and *what was
expected*, so that a user with a rig can fix the input without reading our code.
"""

from __future__ import annotations

__all__ = [
    "IsocalError",
    "DatasetFormatError",
    "ParameterError",
    "IntegrationError",
]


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
        where = self.file if field is None else f"{self.file}: field '{field}'"
        msg = f"{where}: expected {expected}"
        if got is not None:
            msg += f", got {got!r}"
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
        msg = f"parameter '{name}': expected {expected}"
        if got is not None:
            msg += f", got {got!r}"
        super().__init__(msg)


class IntegrationError(IsocalError, RuntimeError):
    """A time integration failed; carries the partial result in ``.partial``."""

    def __init__(self, message: str, partial: object = None):
        self.partial = partial
        super().__init__(message)
