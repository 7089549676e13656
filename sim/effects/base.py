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
Kernels are compiled with ``error_model="numpy"``: parameters outside their bounds give
inf/NaN, never an exception inside a compiled loop -- samplers screen theta with
``validate_theta`` (a status) first.

Elements with memory of discrete events (Berg friction: the force at the last velocity
reversal) also have an *event kernel*, called by integrators after every accepted step
with the end-of-step motion; it updates z in place and returns True when it changed it:

    ev(theta, dx, dv, z) -> bool

Elements without events return the shared no-op ``no_events`` (always False), so an
integrator may call ``isolator.event_kernel()`` unconditionally (or skip it when
``isolator.has_events`` is False).

Optional capability, *path kernel* (``Element.path_kernel()``, None by default): a
rate-independent element whose states are a function of the path of dx alone (Berg
friction) may give its force under an imposed motion in closed form, without integrating
its states. The motion is handed over as its monotone pieces: nodes in time order (the
samples and the velocity reversals between them, of the interpolant the integrator uses)
at displacements ``px`` (m), ``pdir`` the sign of dv on the piece that starts at the node
(+1, -1, 0 at rest or after the last sample), ``pk`` the sample index of a sample node
(-1 at a reversal):

    path(theta, px, pdir, pk, z, F, KT, Z, store) -> None

It *adds* its force at sample k to F[k] (N) and its static tangent dG/d(dx) (frozen
states, dv = 0, as ``tangent_kernel``) to KT[k] (N/m), starts from its states z (updated
in place to the final ones) and, if ``store``, writes its states at sample k to Z[k, :].
The composite calls it on the element's slices of theta, z and Z (elements of an
Isolator act in parallel: each one's states depend only on (dx, dv) and its own states,
see ``sim.effects.composite``), so a component-test integrator may use it for this
element and integrate only the others (``sim.integrate.component``).

The tangent is the pair of *partial* derivatives of G at frozen internal state z (the
kernel's own arguments): e.g. a Maxwell element G = k_m (dx - q) has tangent (k_m, 0) and
a Berg friction element, whose force is its state, has (0, 0).

Besides force elements (:class:`Element`) there are *rig effects* (:class:`RigEffect`):
physics that changes the structure rather than adding an isolator force (e.g. clamp
compliance of the m.d.o.f. rig). Both share the parameter machinery of :class:`Effect`.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..jit import cached_njit

__all__ = [
    "Prior",
    "Param",
    "Effect",
    "Element",
    "RigEffect",
    "THETA_OK",
    "THETA_NONFINITE",
    "THETA_OUT_OF_BOUNDS",
    "THETA_CONSTRAINT",
    "THETA_STATUS_NAMES",
    "no_events",
]

#: ``validate_theta`` status codes (an answer for samplers, never an exception).
THETA_OK = 0
THETA_NONFINITE = 1
THETA_OUT_OF_BOUNDS = 2
THETA_CONSTRAINT = 3
THETA_STATUS_NAMES = {
    THETA_OK: "OK",
    THETA_NONFINITE: "NONFINITE",
    THETA_OUT_OF_BOUNDS: "OUT_OF_BOUNDS",
    THETA_CONSTRAINT: "CONSTRAINT",
}



@cached_njit(error_model="numpy")
def no_events(theta, dx, dv, z):
    """The event kernel of elements without discrete events: never changes z."""
    return False




@dataclass(frozen=True)
class Prior:
    """A prior distribution: kind in {"uniform", "log-uniform", "normal", "truncnormal",
    "halfnormal"}; args are (lo, hi), (lo, hi), (mu, sd), (mu, sd, lo, hi), (sd,).

    A plain value: ``calib.priors.make_prior`` validates it (and accepts spellings such
    as "gaussian") when a distribution is built."""

    kind: str
    args: tuple[float, ...]

    def __str__(self) -> str:
        return f"{self.kind}({', '.join(f'{a:g}' for a in self.args)})"


@dataclass(frozen=True)
class Param:
    """One named parameter of an element.

    Attributes:
        name: flat name (``k_d``, ``c``, ``alpha``, ``gamma`` ...).
        unit: SI unit string (``N/m``, ``N/m^alpha`` ...).
        doc: one line of meaning.
        default: a typical value (SI), used when the user fixes nothing.
        bounds: physically admissible interval (lo, hi); inf allowed; closed unless
            ``strict`` says an end is excluded.
        prior: the default prior a user can accept.
        strict: (lo excluded, hi excluded), e.g. (True, False) for alpha > 1.
        allow_inf: whether +-inf is an admissible value (e.g. a rigid clamp k_r = inf);
            otherwise an infinite bound means "unbounded" and the value must be finite.
    """

    name: str
    unit: str
    doc: str
    default: float
    bounds: tuple[float, float]
    prior: Prior
    strict: tuple[bool, bool] = (False, False)
    allow_inf: bool = False

    def renamed(self, name: str) -> Param:
        return dataclasses.replace(self, name=name)

    def bounds_text(self) -> str:
        lo, hi = self.bounds
        open_lo = self.strict[0] or (math.isinf(lo) and not self.allow_inf)
        open_hi = self.strict[1] or (math.isinf(hi) and not self.allow_inf)
        return f"{'(' if open_lo else '['}{lo:g}, {hi:g}{')' if open_hi else ']'}"

    def inside(self, value) -> np.ndarray:
        """Boolean array: value inside the admissible interval (NaN, and inf unless
        ``allow_inf``, -> False)."""
        v = np.asarray(value, dtype=float)
        lo, hi = self.bounds
        ok_lo = v > lo if self.strict[0] else v >= lo
        ok_hi = v < hi if self.strict[1] else v <= hi
        ok = ok_lo & ok_hi
        return ok if self.allow_inf else ok & np.isfinite(v)


class Effect(abc.ABC):  # noqa: B024 (abstract hooks live in the subclasses)
    """Shared parameter machinery of force elements and rig effects.

    Subclasses set ``name`` (registry key), ``params`` (class attribute, or instance
    attribute for configurable effects such as a Prony series of n branches) and
    ``equation`` (where the law comes from).
    """

    name: str = ""
    params: tuple[Param, ...] = ()
    equation: str = ""
    kind: str = "element"

    # parameter helpers ---------------------------------------------------------------
    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    @property
    def n_params(self) -> int:
        return len(self.params)

    def scaled_prior(self, name: str, scales) -> Prior | None:
        """The default prior of parameter ``name`` centred on the data's scales
        (``scales``: ``sim.measure.linear_scales.DataScales``; rules in
        :mod:`sim.effects.scaling`), or None to keep the library prior ``Param.prior``.
        An element family overrides this hook to scale its own parameters."""
        from .scaling import scaled_prior

        digits = "".join(ch for ch in name if ch.isdigit())
        n_br = sum(1 for p in self.params if p.name.startswith("tau_p"))
        idx = int(digits) - 1 if name.startswith("tau_p") and digits else 0
        return scaled_prior(self.name, name, scales, index=idx, n_branches=max(n_br, 1))

    def default_theta(self) -> np.ndarray:
        """The default parameter vector, shape (n_params,) (SI units)."""
        return np.array([p.default for p in self.params], dtype=float)

    def theta_from(self, values: dict, *, fill_defaults: bool = False) -> np.ndarray:
        """Parameter vector from ``{name: value}``; values may be arrays (a batch).

        Returns shape B + (n_params,). Raises ``ParameterError`` naming unknown names,
        missing names (unless ``fill_defaults``) and out-of-bounds values.
        """
        names = self.param_names
        for k in values:
            if k not in names:
                raise ParameterError(k, f"a parameter of {self.describe_name()}: one of "
                                     + ", ".join(names))
        missing = [n for n in names if n not in values]
        if missing and not fill_defaults:
            raise ParameterError(missing[0], f"a value (missing parameters: "
                                 f"{', '.join(missing)}; or pass fill_defaults=True)")
        cols = [np.asarray(values.get(p.name, p.default), dtype=float) for p in self.params]
        shape = np.broadcast_shapes(*(c.shape for c in cols))
        theta = np.stack([np.broadcast_to(c, shape) for c in cols], axis=-1)
        self.check_theta(theta)
        return theta

    def with_defaults(self, **values):
        """A copy whose parameter defaults are ``values`` (e.g. ``LinearSpring()
        .with_defaults(k_d=63.5e3)``); names and bounds are checked (ParameterError)."""
        import copy

        names = self.param_names
        params = list(self.params)
        for k, v in values.items():
            if k not in names:
                raise ParameterError(k, f"a parameter of {self.describe_name()}: one of "
                                     + ", ".join(names))
            p = params[names.index(k)]
            v = float(v)
            if not p.inside(v):
                raise ParameterError(k, f"a value in {p.bounds_text()} {p.unit}", v)
            params[names.index(k)] = dataclasses.replace(p, default=v)
        new = copy.copy(self)
        new.params = tuple(params)
        return new

    def as_dict(self, theta) -> dict[str, float | np.ndarray]:
        """``{name: theta[..., i]}`` (scalars for a single set)."""
        t = self._theta(theta)
        return {n: (float(t[..., i]) if t.ndim == 1 else t[..., i])
                for i, n in enumerate(self.param_names)}

    def validate_theta(self, theta) -> np.ndarray:
        """Status of each parameter set (never raises on values): theta B + (n_params,).

        Returns an int8 array of shape B: THETA_OK, THETA_NONFINITE (NaN anywhere),
        THETA_OUT_OF_BOUNDS (a parameter outside ``Param.bounds``) or THETA_CONSTRAINT
        (a joint constraint of the element fails, see ``_constraint``).
        """
        t = self._theta(theta)
        status = np.zeros(t.shape[:-1], dtype=np.int8)
        inb = np.ones(t.shape[:-1], dtype=bool)
        for i, p in enumerate(self.params):
            inb &= p.inside(t[..., i])
        cons = self._constraint_ok(t)
        status[~cons] = THETA_CONSTRAINT
        status[~inb] = THETA_OUT_OF_BOUNDS
        fin = np.zeros(t.shape[:-1], dtype=bool)
        for i, p in enumerate(self.params):
            v = t[..., i]
            fin |= np.isnan(v) | (np.isinf(v) & (not p.allow_inf))
        status[fin] = THETA_NONFINITE
        return status

    def check_theta(self, theta) -> None:
        """Raise ``ParameterError`` naming the first offending parameter (for boundaries)."""
        t = self._theta(theta)
        for i, p in enumerate(self.params):
            v = t[..., i]
            if np.any(np.isnan(v)):
                raise ParameterError(p.name, f"a real number in {p.unit}, not NaN")
            if not p.allow_inf and np.any(np.isinf(v)):
                raise ParameterError(p.name, f"a finite number in {p.unit}", "inf")
            bad = ~p.inside(v)
            if np.any(bad):
                shown = v[bad][:3].tolist() if v.ndim else float(v)
                raise ParameterError(p.name, f"a value in {p.bounds_text()} {p.unit} "
                                     f"({p.doc})", shown)
        cons = self._constraint_ok(t)
        if not np.all(cons):
            raise ParameterError(self._constraint_param(), self._constraint_text())

    def _constraint_ok(self, theta: np.ndarray) -> np.ndarray:
        """Joint constraints beyond per-parameter bounds (bool, shape B); default none."""
        return np.ones(theta.shape[:-1], dtype=bool)

    def _constraint_param(self) -> str:
        return self.param_names[0] if self.params else self.name

    def _constraint_text(self) -> str:
        return "parameters satisfying the element's joint constraint"

    def _theta(self, theta) -> np.ndarray:
        t = np.asarray(theta, dtype=float)
        if t.ndim == 0 or t.shape[-1] != self.n_params:
            raise ParameterError("theta", f"an array with last axis of length "
                                 f"{self.n_params} ({', '.join(self.param_names)}) for "
                                 f"{self.describe_name()}", t.shape)
        return t

    def _cols(self, theta) -> list[np.ndarray]:
        t = self._theta(theta)
        return [t[..., i] for i in range(self.n_params)]

    def describe_name(self) -> str:
        return self.name or type(self).__name__

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Element(Effect):
    """Base class of a restoring-force element (see module docstring).

    Subclasses set the class attributes ``name`` (registry key), ``params``,
    ``n_states`` and ``equation`` (where the law comes from, e.g. "Richards & Singh Eq. 8"),
    ``dissipative`` (does it dissipate energy under cyclic motion) and ``linear`` (is G
    linear in (dx, dv, z) with linear state equations: then ``complex_stiffness`` exists),
    and implement the abstract hooks.
    """

    n_states: int = 0
    has_events: bool = False
    dissipative: bool = False
    linear: bool = False
    #: names of the internal states (length n_states) with units, for docs and outputs
    state_names: tuple[str, ...] = ()

    @abc.abstractmethod
    def force(self, theta, dx, dv, z=None):
        """G (N): theta (..., n_params) broadcast with dx, dv; z (..., n_states)."""

    def state_rate(self, theta, dx, dv, z):
        """dz/dt, shape (..., n_states); stateless elements need not override."""
        raise NotImplementedError(f"{type(self).__name__} has no internal state")

    @abc.abstractmethod
    def tangent(self, theta, dx, dv, z=None):
        """(dG/d(dx) N/m, dG/d(dv) N s/m) at the given point (partials at frozen z)."""

    @abc.abstractmethod
    def kernel(self):
        """The scalar @njit force kernel (signature in the module docstring)."""

    @abc.abstractmethod
    def tangent_kernel(self):
        """The scalar @njit tangent kernel."""

    def initial_state(self) -> np.ndarray:
        """z at rest (shape (n_states,)); zeros unless an element needs otherwise."""
        return np.zeros(self.n_states)

    def event_kernel(self):
        """The compiled event kernel ``ev(theta, dx, dv, z) -> bool`` (module docstring)."""
        return no_events

    def path_kernel(self):
        """The compiled closed-form force along an imposed motion (module docstring), or
        None (the default: integrators carry the states)."""
        return None

    def apply_events(self, theta, dx, dv, z):
        """numpy face of the event kernel: the updated copy of z (..., n_states)."""
        return None if z is None else np.array(z, dtype=float)

    def complex_stiffness(self, theta, f_hz):
        """Harmonic (complex) stiffness k* = k' + i k'' (N/m), shape B + (n_freq,).

        Only linear elements define it; theta (..., n_params), f_hz (n_freq,) in Hz.
        """
        raise ParameterError(self.describe_name(), "a linear element (complex stiffness "
                             "is defined only for LinearSpring, ViscousDamper, Maxwell, "
                             "PronySeries, FractionalKelvinVoigt)")

    def _state(self, z, shape_hint=()):
        if self.n_states == 0:
            return None
        if z is None:
            return np.zeros(tuple(shape_hint) + (self.n_states,))
        z = np.asarray(z, dtype=float)
        if z.ndim == 0 or z.shape[-1] != self.n_states:
            raise ParameterError("z", f"an array with last axis of length {self.n_states} "
                                 f"for {self.describe_name()}", z.shape)
        return z

    def __add__(self, other):
        from .composite import Isolator

        return Isolator(self, other)

    def __radd__(self, other):
        from .composite import Isolator

        if other == 0:  # sum([...]) starts from 0
            return Isolator(self)
        return Isolator(other, self)


class RigEffect(Effect):
    """An effect that changes the linear structure (rig) rather than the isolator force.

    Subclasses implement ``apply(rig, theta) -> rig``.
    """

    kind = "rig"

    @abc.abstractmethod
    def apply(self, rig, theta=None):
        """Return a modified copy of ``rig`` (theta (..., n_params); None: defaults)."""


def _freq_omega(f_hz) -> np.ndarray:
    """omega (rad/s) from f (Hz), validated 1-D non-negative."""
    f = np.asarray(f_hz, dtype=float)
    if f.ndim > 1 or np.any(~np.isfinite(f)) or np.any(f < 0):
        raise ParameterError("f_hz", "a 1-D array of finite non-negative frequencies in Hz",
                             f.shape if f.ndim > 1 else None)
    return 2.0 * np.pi * np.atleast_1d(f)
