"""The ``isocal`` command line (also ``python -m calib``).

Each command group lives in its own module exposing ``register(subparsers)``; the module
adds its parser(s) and sets ``func`` (``args -> int`` exit status) with ``set_defaults``.
Adding a command touches its module and the ``_COMMANDS`` tuple only.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from sim import __version__
from sim.errors import IsocalError

__all__ = ["main", "build_parser"]

# module names under calib.cli, in the order they appear in --help
_COMMANDS = ("data_cmd", "modes_cmd", "effects_cmd", "modal_cmd", "rig_cmd", "calibrate_cmd",
             "diagnose_cmd")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="isocal",
        description="Probabilistic calibration of rubber vibration-isolator models.",
    )
    parser.add_argument("--version", action="version", version=f"isocal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMANDS:
        importlib.import_module(f"calib.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except IsocalError as exc:
        print(f"isocal {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # output piped into e.g. `head`: the reader has gone, which is not an error of ours
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - silence the final flush
        return 0
