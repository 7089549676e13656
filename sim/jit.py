"""Compile once: numba kernels cached on disk across processes, generated ones included.

* ``cached_njit(**options)``: ``numba.njit(cache=True, **options)`` that still works where
  numba finds no writable cache location (it then compiles in memory, once per process).
* ``cached_closure(stem, **options)``: the decorator for a kernel built inside a factory (a
  closure over other kernels and constants, which numba cannot cache): its source is
  regenerated as a module whose globals are the closure's values (``load_generated``).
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

import ast
import dis
import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
import textwrap
import threading
import types
from pathlib import Path

import numba
import numpy as np
from numba.core.dispatcher import Dispatcher

_LOCK = threading.RLock()  # one import per generated module, also from threads

__all__ = ["cached_njit", "cached_closure", "caching_enabled", "kernel_cache_dir",
           "fingerprint", "load_generated"]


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
        h.update(b"D")
        return _feed(h, dict(obj.targetoptions), seen) and _feed_function(h, obj.py_func,
                                                                          seen)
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
    if isinstance(obj, dict):
        items = sorted(obj.items(), key=lambda kv: repr(kv[0]))
        h.update(f"dict{len(items)}(".encode())
        return all(_feed(h, k, seen) and _feed(h, v, seen) for k, v in items)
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
    h.update(f"F{fn.__module__}.{fn.__qualname__};".encode())
    if id(fn) in seen:  # recursion: the name suffices
        return True
    seen.add(id(fn))
    _feed_code(h, fn.__code__)
    for cell in fn.__closure__ or ():
        if not _feed(h, cell.cell_contents, seen):
            return False
    g = fn.__globals__
    attrs = set(_all_names(fn.__code__))
    for name in sorted(_global_names(fn.__code__)):
        if name not in g:
            continue  # a builtin
        v = g[name]
        h.update(f"G{name}=".encode())
        if not _feed(h, v, seen):
            return False
        if isinstance(v, types.ModuleType):  # mod.kernel(...): the kernels it names
            for a in sorted(attrs):
                w = getattr(v, a, None)
                if isinstance(w, Dispatcher) and not _feed(h, w, seen):
                    return False
    return True


def _feed_code(h, code) -> None:
    h.update(code.co_code)
    h.update(repr((code.co_argcount, code.co_kwonlyargcount, code.co_flags, code.co_names,
                   code.co_varnames, code.co_freevars)).encode())
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            _feed_code(h, c)
        elif isinstance(c, frozenset):
            h.update(("fs:" + ",".join(sorted(repr(v) for v in c))).encode())
        else:
            h.update(f"{type(c).__name__}:{c!r};".encode())


def _global_names(code) -> set[str]:
    """Names the code (and nested code) loads as globals."""
    out = {i.argval for i in dis.get_instructions(code)
           if i.opname in ("LOAD_GLOBAL", "LOAD_NAME")}
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            out |= _global_names(c)
    return {n for n in out if isinstance(n, str)}


def _all_names(code) -> list[str]:
    out = list(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            out.extend(_all_names(c))
    return out


def cached_closure(stem: str, **options):
    """Decorator: ``numba.njit(**options)`` of a function defined inside a factory, cached
    on disk.

    numba cannot cache a closure over kernels (its cache key pickles them with a
    per-process id). The function's source (decorators removed) is written as a module
    whose globals are the closure's values and the globals its code loads, through
    ``load_generated``; kernels it calls are compiled into it, so a later process loads
    the machine code without compiling them. Without a source file (exec'd code), or
    with a value that cannot be fingerprinted, it compiles in memory as numba would."""

    def deco(fn):
        try:
            refs = dict(zip(fn.__code__.co_freevars,
                            (c.cell_contents for c in fn.__closure__ or ()), strict=True))
        except ValueError:  # a cell still empty (bound after the definition)
            return numba.njit(cache=False, **options)(fn)
        g = fn.__globals__
        for name in _global_names(fn.__code__):
            if name in g and name not in refs:
                refs[name] = g[name]
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
        except (OSError, TypeError, SyntaxError):
            return numba.njit(cache=False, **options)(fn)
        node = tree.body[0]
        if not isinstance(node, ast.FunctionDef) or node.name != fn.__name__:
            return numba.njit(cache=False, **options)(fn)
        node.decorator_list = []
        refs["_isocal_options"] = options
        src = ("from sim.jit import cached_njit as _isocal_cached_njit\n\n\n"
               + ast.unparse(node) + "\n\n\n"
               + f"{fn.__name__} = _isocal_cached_njit(**_isocal_options)({fn.__name__})\n")
        return getattr(load_generated(stem, src, refs), fn.__name__)

    return deco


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
    with _LOCK:
        if modname in sys.modules:
            return sys.modules[modname]
        path = d / f"{modname}.py"
        if not path.exists() and not _write_atomic(d, path, text):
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


def _write_atomic(d: Path, path: Path, text: str) -> bool:
    """Write ``text`` to ``path`` through a temp file + os.replace (readers never see a
    partial file; concurrent writers of the same name write the same text)."""
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide it from other users
        os.replace(tmp, path)
        return True
    except OSError:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        return False


def _in_memory(stem: str, source: str, refs: dict) -> types.ModuleType:
    mod = types.ModuleType(f"_isocal_{stem}")
    mod.__dict__.update(refs)
    exec(compile(source, f"<isocal {stem}>", "exec"), mod.__dict__)  # noqa: S102
    return mod
