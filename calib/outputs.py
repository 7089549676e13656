"""Atomic, verified output sets in an output directory (``--out DIR``).

An output set (``posterior.nc``, ``summary.json``, ``report.html`` of calibrate; the files
of diagnose) is written into ``DIR/.isocal-staging/``, then committed: the staging folder
is renamed ``DIR/.isocal-commit/`` (the point of no return), its files are renamed into
``DIR`` (a rename replaces a symlink, it never writes through one) and ``manifest.json``
(names, sizes, sha256, seed, code version, command) is renamed in LAST. A process killed
before the commit leaves the previous set untouched; one killed inside it leaves the
commit folder, which the next writer or reader rolls forward. Readers
(:func:`verify_set`, ``calib.results.load``) refuse a set whose manifest does not match.
``DIR/.lock`` (``fcntl.flock``) refuses a second writer; work files that must survive a
kill (the HDF5 checkpoint) live beside the set, outside it (:meth:`OutputSet.work_path`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import resource
import shutil
import sys
import time
from pathlib import Path

from sim.errors import DatasetFormatError, ParameterError

__all__ = ["OutputSet", "verify_set", "ensure_room", "MANIFEST", "MANIFEST_FORMAT"]

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "isocal-output-set/1"
_STAGING = ".isocal-staging"
_COMMIT = ".isocal-commit"
_LOCK = ".lock"
_REPLACES = ".replaces.json"  # inside the commit folder: the old set's names


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _version() -> str:
    from sim import __version__
    return str(__version__)


def ensure_room(path, n_bytes: float) -> None:
    """Raise the OSError a write of ``n_bytes`` more to ``path`` would meet (the
    process's file-size limit, RLIMIT_FSIZE; the free space of its file system) BEFORE
    writing. Why: HDF5 (h5py, netCDF-4) cannot close a file whose write failed -- the
    process crashes (SIGSEGV) -- so its writers check first; a margin covers metadata."""
    path = Path(path)
    need = int(1.5 * float(n_bytes)) + (1 << 16)
    size = path.stat().st_size if path.exists() else 0
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if soft != resource.RLIM_INFINITY and size + need > soft:
        raise OSError(errno.EFBIG, f"{os.strerror(errno.EFBIG)}: the file-size limit "
                      f"(ulimit -f) is {soft} bytes, writing needs about {size + need}",
                      str(path))
    st = os.statvfs(path.parent if path.parent.exists() else ".")
    if st.f_bavail * st.f_frsize < need:
        raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)}: about {need} bytes "
                      "needed", str(path))


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _no_link(path: Path) -> None:
    """Remove ``path`` if it is a symlink or a file where a folder of ours must be."""
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        path.unlink()


def _roll_forward(out: Path) -> bool:
    """Finish an interrupted commit (``DIR/.isocal-commit``); True if there was one."""
    commit = out / _COMMIT
    _no_link(commit)
    if not commit.is_dir():
        return False
    new = commit / MANIFEST
    if not new.is_file():  # cannot happen (the manifest is staged before the rename)
        shutil.rmtree(commit)
        return False
    names = set(json.loads(new.read_text())["files"])
    rep = commit / _REPLACES
    old = set(json.loads(rep.read_text())) if rep.is_file() else set()
    with contextlib.suppress(FileNotFoundError):
        (out / MANIFEST).unlink()
    for n in sorted(old - names):  # files of the old set the new one does not have
        p = out / n
        if p.is_file() or p.is_symlink():
            p.unlink()
    for n in sorted(names):
        src = commit / n
        if src.exists():
            os.replace(src, out / n)
    os.replace(new, out / MANIFEST)
    _fsync_dir(out)
    shutil.rmtree(commit)
    return True


def _lock(out: Path) -> int:
    """Take ``out/.lock`` (exclusive, non-blocking); the fd. ParameterError if held."""
    lock = out / _LOCK
    if lock.is_symlink():
        lock.unlink()
    fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.read(fd, 64).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise ParameterError("--out", f"a directory no other isocal process is writing "
                             f"({lock}: wait for it or choose another --out)",
                             f"locked by process {holder}") from None
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    return fd


def _unlock(fd: int) -> None:
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)


class OutputSet:
    """Write one output set into ``out_dir`` atomically (module docstring).

    Use::

        with OutputSet(out, seed=3, command="isocal calibrate ...") as s:
            save(idata, s.path("posterior.nc"))      # a path in the staging folder
            s.path("summary.json").write_text(...)
        # committed here; on an exception nothing of the new set is visible

    Args:
        out_dir: the output directory (created).
        seed: recorded in the manifest (the run's seed, or None).
        command: recorded in the manifest (default: the process's argv).
        meta: extra JSON-able fields for the manifest.

    Raises (on enter):
        ParameterError: another process holds ``DIR/.lock`` (names ``--out``).
    """

    def __init__(self, out_dir, *, seed=None, command: str | None = None,
                 meta: dict | None = None):
        self.out = Path(out_dir)
        self.seed = seed
        self.command = command if command is not None else " ".join(sys.argv)
        self.meta = dict(meta or {})
        self._lock_fd: int | None = None
        self.staging = self.out / _STAGING
        self.committed = False

    # -- lock ------------------------------------------------------------------------
    def __enter__(self) -> OutputSet:
        self.out.mkdir(parents=True, exist_ok=True)
        self._lock_fd = _lock(self.out)
        try:
            _roll_forward(self.out)
            _no_link(self.staging)
            if self.staging.exists():  # a killed writer's incomplete set
                shutil.rmtree(self.staging)
            self.staging.mkdir()
        except BaseException:
            self._unlock()
            raise
        return self

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            _unlock(self._lock_fd)
            self._lock_fd = None

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is None:
                self.commit()
        finally:
            if not self.committed:
                shutil.rmtree(self.staging, ignore_errors=True)
            self._unlock()
        return False

    # -- files -----------------------------------------------------------------------
    def path(self, name: str) -> Path:
        """The staging path of the set's file ``name`` (a plain file name)."""
        if not name or "/" in name or name.startswith(".") or name == MANIFEST:
            raise ParameterError("name", "a plain file name (no folder, not hidden, not "
                                 f"{MANIFEST})", name)
        p = self.staging / name
        if p.is_symlink():
            p.unlink()
        return p

    def work_path(self, name: str) -> Path:
        """``DIR/name``: a work file kept across runs (e.g. the HDF5 checkpoint), not part
        of the set; a symlink there is removed, never written through."""
        p = self.out / name
        if p.is_symlink():
            p.unlink()
        return p

    def commit(self) -> dict:
        """Write the manifest and rename the staged files into place; returns the
        manifest. Called by ``__exit__`` on success."""
        files = {}
        for p in sorted(self.staging.iterdir()):
            if p.is_symlink() or not p.is_file():
                raise DatasetFormatError(str(p), None, "a regular file in the output set",
                                         "a symlink or folder")
            files[p.name] = {"size": p.stat().st_size, "sha256": _sha256(p)}
            with open(p, "rb") as f:
                os.fsync(f.fileno())
        man = {"format": MANIFEST_FORMAT, "files": files, "seed": self.seed,
               "code_version": _version(), "command": self.command,
               "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **self.meta}
        mp = self.staging / MANIFEST
        mp.write_text(json.dumps(man, indent=2))
        old = []
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            old = list(json.loads((self.out / MANIFEST).read_text())["files"])
        (self.staging / _REPLACES).write_text(json.dumps(old))
        with open(mp, "rb") as f:
            os.fsync(f.fileno())
        _fsync_dir(self.staging)
        os.rename(self.staging, self.out / _COMMIT)  # point of no return
        self.committed = True
        _roll_forward(self.out)
        return man


def verify_set(out_dir, names=()) -> dict:
    """The manifest of the complete output set in ``out_dir``, after checking every
    file it lists (exists, regular file, size, sha256) and that it lists ``names``.
    An interrupted commit is first rolled forward (when no writer holds the lock).

    Raises:
        DatasetFormatError: no manifest, a file missing, changed or a symlink, the set
            being written by another process.
    """
    out = Path(out_dir)
    mp = out / MANIFEST
    if (out / _COMMIT).exists():
        try:
            fd = _lock(out)
        except ParameterError as e:
            raise DatasetFormatError(str(out), None, "a complete output set", str(e.got)) \
                from None
        try:
            _roll_forward(out)
        finally:
            _unlock(fd)
    if mp.is_symlink() or not mp.is_file():
        raise DatasetFormatError(str(mp), None, "the manifest of a complete output set "
                                 "(written last by isocal)", "no manifest: an incomplete "
                                 "or foreign set")
    try:
        man = json.loads(mp.read_text())
        files = man["files"]
        if man.get("format") != MANIFEST_FORMAT or not isinstance(files, dict):
            raise ValueError
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise DatasetFormatError(str(mp), "format", MANIFEST_FORMAT, "unreadable") from None
    for n in names:
        if n not in files:
            raise DatasetFormatError(str(mp), "files", f"an entry for {n}", sorted(files))
    for n, rec in files.items():
        p = out / n
        if p.is_symlink() or not p.is_file():
            raise DatasetFormatError(str(p), None, "the file listed in the manifest",
                                     "a symlink" if p.is_symlink() else "no file")
        if p.stat().st_size != rec.get("size") or _sha256(p) != rec.get("sha256"):
            raise DatasetFormatError(str(p), None, f"size {rec.get('size')} and the sha256 "
                                     "of the manifest (the set was changed or is a mix of "
                                     "two runs)", f"size {p.stat().st_size}")
    return man
