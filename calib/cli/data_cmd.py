"""``isocal data ...``: check, show and import data sets."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("data", help="check, show and import data sets")
    p.set_defaults(func=lambda args: (_ for _ in ()).throw(NotImplementedError("data")))
