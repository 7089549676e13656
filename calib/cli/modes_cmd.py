"""``isocal modes``: natural frequencies and mode shapes of a data set's quasi-linear model."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("modes", help="natural frequencies of the rig's quasi-linear model")
    p.add_argument("dataset")
    p.set_defaults(func=lambda args: (_ for _ in ()).throw(NotImplementedError("modes")))
