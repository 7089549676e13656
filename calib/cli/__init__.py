"""The ``isocal`` command line (also ``python -m calib``).

Each command group lives in its own module exposing ``register(subparsers)``; the module
adds its parser(s) and sets ``func`` (``args -> int`` exit status) with ``set_defaults``.
Adding a command touches its module and the ``_COMMANDS`` tuple only.

:func:`main` is the one place that turns failures into messages: an ``IsocalError`` or an
``OSError`` prints one line ``isocal CMD: error: ...`` (control characters escaped) and
exits 1; Ctrl-C prints one line and exits 130; ``--out`` that is a file or lies under one
is refused before any work. Global limit flags (``--max-run-samples`` ...; ``sim.limits``)
come before the command.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from pathlib import Path

from sim import __version__
from sim.errors import IsocalError, ParameterError
from sim.limits import ENV, FLAGS, Limits, use_limits

__all__ = ["main", "build_parser", "check_out_dir"]

# module names under calib.cli, in the order they appear in --help
_COMMANDS = ("data_cmd", "modes_cmd", "effects_cmd", "modal_cmd", "rig_cmd", "calibrate_cmd",
             "diagnose_cmd")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="isocal",
        description="Probabilistic calibration of rubber vibration-isolator models.",
    )
    parser.add_argument("--version", action="version", version=f"isocal {__version__}")
    d = Limits()
    for name, help_ in (
            ("max_run_samples", f"samples per channel of one run (default {d.max_run_samples:g})"),
            ("max_run_bytes", f"decompressed bytes of one .npz run file (default "
                              f"{d.max_run_bytes})"),
            ("max_oversample", f"plan oversample / substeps (default {d.max_oversample})"),
            ("max_text_chars", f"characters of a description printed (default "
                               f"{d.max_text_chars})")):
        parser.add_argument(FLAGS[name], type=_count(FLAGS[name]), default=None,
                            metavar="N", help=f"limit: {help_}; env {ENV[name]}")
    parser.add_argument(FLAGS["allow_unphysical"], action="store_true", default=None,
                        help="accept m1_kg / m2 mass_kg <= 1e-9 or >= 1e6 kg and rates >= "
                        f"1e7 Hz; env {ENV['allow_unphysical']}=1")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMANDS:
        importlib.import_module(f"calib.cli.{name}").register(sub)
    return parser


def _count(flag):
    def parse(text: str) -> int:
        try:
            v = float(text)
        except ValueError:
            v = 0.0
        if not (1 <= v < 2**63 and v == int(v)):
            raise argparse.ArgumentTypeError(f"{flag}: expected a positive integer, got "
                                             f"{text!r}")
        return int(v)
    return parse


def _limits(args) -> dict:
    return {k: getattr(args, k) for k in ENV if getattr(args, k, None) is not None}


def check_out_dir(path) -> None:
    """``--out DIR`` must be a directory or creatable as one: not an existing file, not
    under a file. Checked before any work (a calibration must not fail after minutes)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ParameterError("--out", "a directory (or a path to create one)",
                             f"{p} is an existing file")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ParameterError("--out", "a path under a directory",
                                     f"{parent} is a file")
            break


def _printable(msg: str) -> str:
    """Control characters escaped (newlines and tabs kept): terminal escapes read from a
    file are shown, not executed."""
    return "".join(c if c.isprintable() or c in "\n\t" else repr(c)[1:-1] for c in msg)


def _os_message(exc: OSError) -> str:
    """One line: the OS error and its file; an HDF5 driver error (several lines with
    buffer addresses) reduced to its ``error message`` and ``filename``."""
    what = exc.strerror or str(exc) or type(exc).__name__
    where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
    m = re.search(r"error message = '([^']*)'", what)
    if m:
        f = re.search(r"filename = '([^']*)'", what)
        what, where = m.group(1), f" ({f.group(1)})" if f else where
    return " ".join((what + where).split())


def _hdf5_failed(exc: BaseException) -> bool:
    """Whether the error came out of h5py (HDF5 writes: the checkpoint, netCDF-4)."""
    tb = exc.__traceback__
    while tb is not None:
        if "h5py" in tb.tb_frame.f_code.co_filename:
            return True
        tb = tb.tb_next
    return "errno = " in str(exc)


def _who(cmd: str) -> str:
    return f"isocal {cmd}" if cmd else "isocal"


def main(argv: list[str] | None = None) -> int:
    cmd = ""
    try:
        args = build_parser().parse_args(argv)
        cmd = args.command
        if getattr(args, "out", None) is not None:
            check_out_dir(args.out)
        with use_limits(**_limits(args)):
            return int(args.func(args) or 0)
    except IsocalError as exc:
        print(f"{_who(cmd)}: error: {_printable(str(exc))}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # output piped into e.g. `head`: the reader has gone, which is not an error of ours
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - silence the final flush
        return 0
    except OSError as exc:  # a disk full, a permission, a path that is not a directory
        print(f"{_who(cmd)}: error: {_printable(_os_message(exc))}", file=sys.stderr)
        if argv is None and _hdf5_failed(exc):
            # a failed HDF5 write leaves the library in a state in which its exit
            # handler crashes (SIGSEGV): the process ends here, its outputs are safe
            # (calib.outputs: the previous set untouched)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(1)
        return 1
    except MemoryError:
        print(f"{_who(cmd)}: error: out of memory (see the limits in isocal --help)",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:  # a command may say what it kept (args[0])
        note = f"; {_printable(str(exc.args[0]))}" if exc.args else ""
        print(f"{_who(cmd)}: interrupted{note}", file=sys.stderr)
        return 130
