"""Read a TOML file the user gave (dataset.toml, a rig plan, a model spec) or fail cleanly.

Every way a file can be wrong ends in :class:`sim.errors.DatasetFormatError` naming the
file (and the key, where there is one): not a regular file (a folder, a device), not
UTF-8, not TOML, nested too deeply (Python's recursion limit), or an integer outside
TOML's 64-bit range (TOML 1.0: "an error must be thrown"; Python would read 400 digits
and fail later in ``float()``).
"""

from __future__ import annotations

import os
import re
import stat
import tomllib

from .errors import DatasetFormatError

__all__ = ["read_toml", "check_regular_file"]

_I64 = 2**63


def check_regular_file(path, file: str | None = None, what: str = "a file") -> None:
    """Raise DatasetFormatError unless ``path`` (after symlinks) is an existing regular file."""
    file = str(path) if file is None else file
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise DatasetFormatError(file, None, what, "no such file") from None
    except OSError as e:
        raise DatasetFormatError(file, None, what, e.strerror or type(e).__name__) from None
    if stat.S_ISDIR(mode):
        raise DatasetFormatError(file, None, what, "a directory")
    if not stat.S_ISREG(mode):
        raise DatasetFormatError(file, None, what + " (a regular file)", "a special file")


def read_toml(path, file: str | None = None) -> dict:
    """Parse the TOML file ``path``; ``file`` is the name used in errors (default: path)."""
    file = str(path) if file is None else file
    check_regular_file(path, file, "a TOML file")
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as e:
        raise DatasetFormatError(file, None, "a readable TOML file",
                                 e.strerror or type(e).__name__) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise DatasetFormatError(file, None, "UTF-8 text",
                                 f"an invalid byte at offset {e.start}") from None
    del raw
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise DatasetFormatError(file, None, "valid TOML", str(e)) from None
    except ValueError as e:  # e.g. an integer beyond Python's 4300-digit conversion limit
        raise DatasetFormatError(file, None, "valid TOML", str(e)[:200]) from None
    except RecursionError:
        m = re.search(r"(?:[\[{][ \t]*){100}", text)
        line = None if m is None else f"line {text.count(chr(10), 0, m.start()) + 1}"
        raise DatasetFormatError(file, line, "valid TOML nested at most a few hundred "
                                 "levels deep", "deeper nesting") from None
    _check_ints(file, doc)
    return doc


def _check_ints(file: str, doc: dict) -> None:
    """Every integer within TOML's signed 64-bit range (iterative: no recursion). The
    field is the key path, arrays by 1-based position: ``runs[1].sample_rate_hz``."""
    stack: list[tuple[str, object]] = [("", doc)]
    while stack:
        where, v = stack.pop()
        if isinstance(v, dict):
            stack.extend(((f"{where}.{k}" if where else str(k)), x) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend((f"{where}[{i}]", x) for i, x in enumerate(v, start=1))
        elif isinstance(v, int) and not isinstance(v, bool) and not -_I64 <= v < _I64:
            raise DatasetFormatError(file, where, "a TOML integer within the signed 64-bit "
                                     "range (write large values as floats, e.g. 1e30)",
                                     f"an integer of {_digits(v)} digits")


def _digits(v: int) -> str:
    return f"about {int(v.bit_length() * 0.30103) + 1}"
