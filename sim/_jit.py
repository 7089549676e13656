"""Compile once: numba kernels cached on disk across processes, generated ones included.

* ``cached_njit(**options)``: ``numba.njit(cache=True, **options)`` that still works where
  numba finds no writable cache location (it then compiles in memory, once per process).
* ``load_generated(stem, source, refs)``: a generated kernel module (composite isolators,
  integrator drivers) written to ``kernel_cache_dir()`` under a name that is the hash of its
  text, the numba and Python versions and the deep fingerprints of the objects it is given
  (``refs``: the element kernels it calls, constant arrays), then imported, so numba's
  ``cache=True`` applies to it. numba only checks a cached function's own source file; the
  fingerprint (``fingerprint``: byte code, constants, closure values and referenced globals,
  recursively through called kernels) is what keeps a changed callee from reusing stale
  machine code. Anything it cannot fingerprint is compiled in memory instead (no cache).
* ``ISOCAL_KERNEL_CACHE=0`` turns all of it off (in-memory compilation, as numba's default).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
import types
from pathlib import Path

import numba
import numpy as np
from numba.core.dispatcher import Dispatcher

__all__ = ["cached_njit", "caching_enabled", "kernel_cache_dir", "fingerprint",
           "load_generated"]


def caching_enabled() -> bool:
    """False when the environment sets ``ISOCAL_KERNEL_CACHE=0`` (or off/false/no)."""
    return os.environ.get("ISOCAL_KERNEL_CACHE", "1").strip().lower() not in (
        "0", "off", "false", "no")


def cached_njit(fn=None, **options):
    """``numba.njit(cache=True, **options)``; in memory (cache=False) when caching is
    disabled or numba has no writable location for this function's cache."""

    def deco(f):
        if caching_enabled():
            try:
                return numba.njit(cache=True, **options)(f)
            except RuntimeError as exc:  # numba: "cannot cache ...: no locator available"
                if "cannot cache" not in str(exc):
                    raise
        return numba.njit(cache=False, **options)(f)

    return deco(fn) if fn is not None else deco


def kernel_cache_dir() -> Path | None:
    """Writable folder of the generated kernel modules, or None (no caching).

    ``$NUMBA_CACHE_DIR/isocal-kernels`` if NUMBA_CACHE_DIR is set, else
    ``$XDG_CACHE_HOME/isocal/kernels`` (default ``~/.cache/isocal/kernels``)."""
    if not caching_enabled():
        return None
    if os.environ.get("NUMBA_CACHE_DIR"):
        d = Path(os.environ["NUMBA_CACHE_DIR"]) / "isocal-kernels"
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(
            os.path.expanduser("~"), ".cache")
        d = Path(base) / "isocal" / "kernels"
    try:
        d.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=d).close()
    except OSError:
        return None
    return d


# ---------------------------------------------------------------------------------------
def fingerprint(obj) -> str | None:
    """sha256 hex of what a compiled call of ``obj`` depends on, or None if unknown.

    Dispatchers and Python functions: target options, byte code, constants (nested code
    recursively), closure values and the module globals the code names (kernels
    recursively, numbers, strings, tuples, arrays by content, modules and classes by
    name). Deterministic across processes (no ids, no hash-seed dependent order)."""
    h = hashlib.sha256()
    return h.hexdigest() if _feed(h, obj, set()) else None


def _feed(h, obj, seen: set) -> bool:
    if isinstance(obj, Dispatcher):
        h.update(b"D" + repr(sorted(obj.targetoptions.items(), key=str)).encode())
        return _feed_function(h, obj.py_func, seen)
    if isinstance(obj, types.FunctionType):
        return _feed_function(h, obj, seen)
    if obj is None or isinstance(obj, (bool, int, float, complex, str, bytes, np.generic)):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
        return True
    if isinstance(obj, (tuple, list)):
        h.update(f"{type(obj).__name__}{len(obj)}(".encode())
        return all(_feed(h, v, seen) for v in obj)
    if isinstance(obj, (set, frozenset)):
        h.update(("set:" + ",".join(sorted(repr(v) for v in obj))).encode())
        return True
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        h.update(f"A{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
        return True
    if isinstance(obj, types.ModuleType):
        h.update(f"M{obj.__name__};".encode())
        return True
    if isinstance(obj, (type, types.BuiltinFunctionType)):
        h.update(f"T{getattr(obj, '__module__', '')}.{obj.__qualname__};".encode())
        return True
    return False


def _feed_function(h, fn, seen: set) -> bool:
    tag = f"F{fn.__module__}.{fn.__qualname__};"
    h.update(tag.encode())
    if id(fn) in seen:  # recursion: the name suffices
        return True
    seen.add(id(fn))
    names: list[str] = []
    _feed_code(h, fn.__code__, names)
    for cell in fn.__closure__ or ():
        if not _feed(h, cell.cell_contents, seen):
            return False
    g = fn.__globals__
    for name in sorted(set(names)):
        if name in g:
            h.update(f"G{name}=".encode())
            if not _feed(h, g[name], seen):
                return False
    return True


def _feed_code(h, code, names: list) -> None:
    h.update(code.co_code)
    h.update(repr((code.co_argcount, code.co_kwonlyargcount, code.co_flags, code.co_names,
                   code.co_varnames, code.co_freevars)).encode())
    names.extend(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            _feed_code(h, c, names)
        elif isinstance(c, frozenset):
            h.update(("fs:" + ",".join(sorted(repr(v) for v in c))).encode())
        else:
            h.update(f"{type(c).__name__}:{c!r};".encode())


# ---------------------------------------------------------------------------------------
def load_generated(stem: str, source: str, refs: dict) -> types.ModuleType:
    """Import generated kernel ``source`` (a module text) with globals ``refs``.

    Kernels in ``source`` are decorated ``@cached_njit(...)``. With a writable
    ``kernel_cache_dir()`` and every ref fingerprinted, the text is written (atomically:
    temp file + os.replace) to ``<dir>/_isocal_<stem>_<hash>.py`` and imported, so numba
    caches its kernels; otherwise it is executed in memory (compiled once per process)."""
    fps = {k: fingerprint(v) for k, v in sorted(refs.items())}
    d = kernel_cache_dir()
    if d is None or any(v is None for v in fps.values()):
        return _in_memory(stem, source, refs)
    text = (f'"""Generated by isocal ({stem}); the file name is the hash of this text."""\n'
            + "".join(f"# {k}: {v}\n" for k, v in fps.items())
            + f"# numba {numba.__version__}, python {sys.version.split()[0]}\n" + source)
    digest = hashlib.sha256(text.encode()).hexdigest()[:32]
    modname = f"_isocal_{stem}_{digest}"
    if modname in sys.modules:
        return sys.modules[modname]
    path = d / f"{modname}.py"
    try:
        if not path.exists():
            fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            os.replace(tmp, path)
    except OSError:
        return _in_memory(stem, source, refs)
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    mod.__dict__.update(refs)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(modname, None)
        raise
    return mod


def _in_memory(stem: str, source: str, refs: dict) -> types.ModuleType:
    mod = types.ModuleType(f"_isocal_{stem}")
    mod.__dict__.update(refs)
    exec(compile(source, f"<isocal {stem}>", "exec"), mod.__dict__)  # noqa: S102
    return mod
