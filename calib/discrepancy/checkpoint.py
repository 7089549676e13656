"""The loop never loses work: results stored as they come, partial reports, resume.

:class:`Checkpoint` keeps every finished piece of a :func:`calib.discrepancy.loop.diagnose`
run in ``OUT/diagnose-state/`` (one pickle per fit, written to a temporary file and
``os.replace``-d, so a kill leaves either the old or the new file, never half of one)
and rewrites ``OUT/diagnosis.json`` and ``OUT/report.html`` after every fit, marked
``"complete": false`` until the end. With ``resume=True`` a run with the same settings
(``diagnose-state/settings.json``) reuses every stored fit instead of refitting it: the
fits are deterministic given the seed, so the resumed run makes the same selection as an
uninterrupted one. :class:`Runner` maps a stage's fits over an executor (in completion
order), stores each, and prints one progress line per fit with the elapsed time and an
ETA for the stage (:class:`Progress`).
"""

from __future__ import annotations

import json
import os
import pickle
import re
import shutil
import time
from pathlib import Path

from sim.errors import ParameterError

from ..executors import SerialExecutor, as_executor

__all__ = ["Checkpoint", "Runner", "Progress", "format_seconds", "STATE_DIR"]

#: the folder of stored fits inside the output directory
STATE_DIR = "diagnose-state"
_MISSING = object()


def format_seconds(s: float) -> str:
    """``42 s``, ``3 min 05 s``, ``1 h 02 min`` (s >= 0)."""
    s = max(0.0, float(s))
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        m, r = divmod(int(round(s)), 60)
        return f"{m} min {r:02d} s"
    h, r = divmod(int(round(s)), 3600)
    return f"{h} h {r // 60:02d} min"


class Progress:
    """One line per finished item of a stage: ``label i/n name detail [elapsed, ETA]``.

    The ETA is the stage's mean time per finished item times the items left (with
    parallel workers: the observed throughput, since items finish in completion order).
    ``clock``: a monotonic clock in s (injectable for tests).
    """

    def __init__(self, label: str, total: int, clock=time.monotonic):
        self.label, self.total, self.clock = label, int(total), clock
        self.t0 = clock()
        self.done = 0

    def line(self, name: str, detail: str = "") -> str:
        """Count one finished item and return its progress line."""
        self.done += 1
        el = self.clock() - self.t0
        left = self.total - self.done
        eta = "done" if left <= 0 else f"ETA {format_seconds(el / self.done * left)}"
        w = len(str(self.total))
        return (f"  {self.label} {self.done:{w}d}/{self.total} {name:24s} {detail}"
                f"  [{format_seconds(el)} elapsed, {eta}]").rstrip()


def _fname(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", key.replace("/", "__")) + ".pkl"


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class Checkpoint:
    """Stored fits and partial reports of one ``diagnose`` run in ``out_dir``.

    Args:
        out_dir: the output directory (``diagnosis.json``, ``report.html``,
            ``diagnose-state/``).
        resume: continue the interrupted run stored there (its settings must equal this
            run's: :meth:`start`); False: start afresh (any stored fits are removed).
        report: also rewrite report.html with every diagnosis.json.
        final: a :class:`calib.outputs.OutputSet` open on ``out_dir`` (or None): the
            complete diagnosis goes into it (committed with its manifest when the set is
            closed); partial ones are written in ``out_dir`` directly, marked incomplete.
    """

    def __init__(self, out_dir, *, resume: bool = False, report: bool = True, final=None):
        self.out = Path(out_dir)
        self.final = final
        self.state = self.out / STATE_DIR
        self.resume, self.report = bool(resume), bool(report)
        self.reused: list = []
        self.started = False

    def start(self, settings: dict) -> None:
        """Check (resume) or record (fresh run) the settings the stored fits belong to.

        Raises:
            ParameterError: ``--resume`` without a stored run in ``out_dir``, or with
                settings that differ from the stored run's (the differing keys named).
        """
        settings = json.loads(json.dumps(settings, default=repr))
        path = self.state / "settings.json"
        if self.resume:
            if not path.is_file():
                raise ParameterError("--resume", f"an interrupted diagnosis in {self.out} "
                                     f"({STATE_DIR}/settings.json); run without --resume "
                                     "first", str(self.out))
            old = json.loads(path.read_text())
            diff = sorted(k for k in set(old) | set(settings)
                          if old.get(k) != settings.get(k))
            if diff:
                raise ParameterError("--resume", "the settings of the interrupted run in "
                                     f"{self.out} (these differ: " + ", ".join(
                                         f"{k} was {old.get(k)!r}" for k in diff)
                                     + "); resume with the same options or use another "
                                     "--out", {k: settings.get(k) for k in diff})
        else:
            if self.state.exists():
                shutil.rmtree(self.state)
            self.state.mkdir(parents=True)
            _atomic_write(path, json.dumps(settings, indent=1, sort_keys=True).encode())
        self.started = True

    def get(self, key: str, default=None):
        """The stored result of ``key`` (only when resuming), else ``default``."""
        p = self.state / _fname(key)
        if not (self.resume and p.is_file()):
            return default
        with open(p, "rb") as f:
            v = pickle.load(f)  # noqa: S301 - our own checkpoint, in the user's --out
        self.reused.append(key)
        return v

    def put(self, key: str, value) -> None:
        """Store ``value`` as the result of ``key`` (atomically)."""
        _atomic_write(self.state / _fname(key), pickle.dumps(value, protocol=5))

    def write(self, diagnosis) -> tuple[Path, Path | None]:
        """Write diagnosis.json (and report.html) atomically; a partial one
        (``"complete": false``) gets a banner at the top of the page."""
        from .report import curves_for, write_html, write_json

        d = diagnosis if isinstance(diagnosis, dict) else diagnosis.to_dict()
        self.out.mkdir(parents=True, exist_ok=True)
        complete = d.get("complete") is not False
        if complete and self.final is not None:  # staged; committed with the manifest
            js, page = self.final.path("diagnosis.json"), self.final.path("report.html")
        else:
            js, page = self.out / "diagnosis.json", self.out / "report.html"
            for p in (js, page):
                if p.is_symlink():  # replaced, never written through
                    p.unlink()
        write_json(d, js.with_name(js.name + ".tmp"))
        os.replace(js.with_name(js.name + ".tmp"), js)
        if not self.report:
            return js, None
        tmp = page.with_name(page.name + ".tmp")
        if d.get("complete") is False:  # the model curves (5-30 s) only in the final page
            write_html(d, tmp)
        else:
            write_html(d, tmp, *curves_for(diagnosis))
        if d.get("complete") is False:
            p = d.get("progress") or {}
            banner = ('<p style="background:#fff3cd;padding:6px;border:1px solid #e0c36a">'
                      "<b>Incomplete:</b> the diagnosis is still running or was interrupted "
                      f"({p.get('stage', '')}); continue it with <code>isocal diagnose ... "
                      "--resume</code>.</p>")
            txt = tmp.read_text()
            i = txt.find("<body>")
            if i >= 0:
                tmp.write_text(txt[:i + 6] + banner + txt[i + 6:])
        os.replace(tmp, page)
        return js, page


class _Null:
    """No checkpoint: nothing stored, nothing reused."""

    resume, reused = False, []

    def start(self, settings):
        return None

    def get(self, key, default=None):
        return default

    def put(self, key, value):
        return None

    def write(self, diagnosis):
        return None


class _Timed:
    """Picklable: ``fn(x)`` with its wall and CPU time in the process that ran it."""

    def __init__(self, fn):
        self.fn = fn

    def __call__(self, x):
        t0, c0 = time.perf_counter(), time.process_time()
        r = self.fn(x)
        return r, time.perf_counter() - t0, time.process_time() - c0


class Runner:
    """Runs the loop's fits: stored ones reused, new ones stored as each finishes.

    Args:
        executor: anything :func:`calib.executors.as_executor` takes; used for a stage
            with at least two fits to do when it has more than one worker (else the fits
            run in this process, one after the other).
        checkpoint: a :class:`Checkpoint` or None.
        say: callable(str) for progress lines (or None).
        clock: monotonic clock (s) of the progress lines.
    """

    def __init__(self, executor=None, checkpoint=None, say=None, clock=time.monotonic):
        self.executor = as_executor(executor)
        self.ck = checkpoint if checkpoint is not None else _Null()
        self.say = say or (lambda s: None)
        self.clock = clock
        #: {key: (wall s, CPU s)} of every fit run here (not the reused ones), as timed
        #: in the process that ran it (``benchmarks/bench_diagnose.py``)
        self.timings: dict = {}

    def once(self, key: str, fn):
        """``fn()``, or its stored result."""
        v = self.ck.get(key, _MISSING)
        if v is not _MISSING:
            self.say(f"{key}: reused from the checkpoint")
            return v
        v, wall, cpu = _Timed(lambda _: fn())(None)
        self.timings[key] = (wall, cpu)
        self.ck.put(key, v)
        return v

    def map(self, key: str, fn, items, names, describe=None, on_result=None) -> list:
        """``[fn(x) for x in items]`` in item order; ``key/name`` stores each result.

        ``describe(result) -> str``: the detail of its progress line; ``on_result(done)``:
        called after each new result with the finished results so far (any order)."""
        items, names = list(items), [str(n) for n in names]
        out = [_MISSING] * len(items)
        for i, n in enumerate(names):
            out[i] = self.ck.get(f"{key}/{n}", _MISSING)
        todo = [i for i, v in enumerate(out) if v is _MISSING]
        if len(todo) < len(items):
            self.say(f"  {key}: {len(items) - len(todo)} of {len(items)} fits reused from "
                     "the checkpoint")
        ex = self.executor if (self.executor.n_workers > 1 and len(todo) > 1) \
            else SerialExecutor()
        prog = Progress(key, len(todo), self.clock)
        for j, (r, wall, cpu) in ex.imap_unordered(_Timed(fn), [items[i] for i in todo]):
            i = todo[j]
            out[i] = r
            self.timings[f"{key}/{names[i]}"] = (wall, cpu)
            self.ck.put(f"{key}/{names[i]}", r)
            if on_result is not None:
                on_result([v for v in out if v is not _MISSING])
            self.say(prog.line(names[i], describe(r) if describe else ""))
        return out
