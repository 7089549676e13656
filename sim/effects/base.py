"""Interfaces of the physical-effects library (one named effect = one restoring-force element).

An isolator model is a composition of elements (``a + b``); each element has named
parameters (SI units, bounds, a documented default prior), a force law
G(dx, dv, z; theta) on the relative displacement dx (m) and velocity dv (m/s) across the
isolator and, where the physics needs memory, internal states z with rates dz/dt.

Two faces of every element:

* numpy (``force``, ``state_rate``, ``tangent``): vectorised, for analysis, plots,
  equivalent linearisation, SINDy libraries and tests;
* numba (``kernel``, ``tangent_kernel``): scalar ``@njit`` functions that the compiled
  integrators call at every step (signatures below).

Kernel signatures (all arguments float64; arrays C-contiguous float64 1-D):

    kern(theta, dx, dv, z, zdot) -> G          writes dz/dt into zdot[:n_states]
    tan(theta, dx, dv, z) -> (dG/d(dx), dG/d(dv))

``theta`` holds exactly this element's parameters in the order of ``params``; ``z`` and
``zdot`` exactly its states. The composite (``Isolator``) slices them for each element.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

__all__ = ["Prior", "Param", "Element"]


@dataclass(frozen=True)
class Prior:
    """A prior distribution: kind in {"uniform", "log-uniform", "normal", "truncnormal",
    "halfnormal"}; args are (lo, hi), (lo, hi), (mu, sd), (mu, sd, lo, hi), (sd,)."""

    kind: str
    args: tuple[float, ...]


@dataclass(frozen=True)
class Param:
    """One named parameter of an element.

    Attributes:
        name: flat name (``k_d``, ``c``, ``alpha``, ``gamma`` ...).
        unit: SI unit string (``N/m``, ``N/m^alpha`` ...).
        doc: one line of meaning.
        default: a typical value (SI), used when the user fixes nothing.
        bounds: physically admissible closed interval (lo, hi); inf allowed.
        prior: the default prior a user can accept.
    """

    name: str
    unit: str
    doc: str
    default: float
    bounds: tuple[float, float]
    prior: Prior


class Element(abc.ABC):
    """Base class of a restoring-force element (see module docstring).

    Subclasses set the class attributes ``name`` (registry key), ``params``,
    ``n_states`` and ``equation`` (where the law comes from, e.g. "Richards & Singh Eq. 8"),
    and implement the abstract hooks.
    """

    name: str = ""
    params: tuple[Param, ...] = ()
    n_states: int = 0
    equation: str = ""

    @abc.abstractmethod
    def force(self, theta, dx, dv, z=None):
        """G (N): theta (..., n_params) broadcast with dx, dv; z (..., n_states)."""

    def state_rate(self, theta, dx, dv, z):
        """dz/dt, shape (..., n_states); stateless elements need not override."""
        raise NotImplementedError(f"{type(self).__name__} has no internal state")

    @abc.abstractmethod
    def tangent(self, theta, dx, dv, z=None):
        """(dG/d(dx) N/m, dG/d(dv) N s/m) at the given point."""

    @abc.abstractmethod
    def kernel(self):
        """The scalar @njit force kernel (signature in the module docstring)."""

    @abc.abstractmethod
    def tangent_kernel(self):
        """The scalar @njit tangent kernel."""
