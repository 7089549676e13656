"""The composite isolator: an ordered sum of restoring-force elements, G = sum_e G_e.

``Isolator(a, b, ...)`` (or ``a + b + ...``) is flat: adding isolators concatenates their
elements. Its parameter vector theta is the concatenation of the elements' parameters in
element order; its state vector z the concatenation of their states.

Flat parameter names: each element's parameter keeps its name unless an earlier element
already uses it; the k-th occurrence of a name gets the suffix ``_k`` (``Maxwell() +
Maxwell()`` has ``k_m, c_m, k_m_2, c_m_2``); if that is taken too the suffix grows until the
name is free. The rule depends only on the element order, so it is deterministic.

The compiled composite (``kernel()``, ``tangent_kernel()``) has the same signatures as an
element's (see ``sim.effects.base``). numba cannot loop over a heterogeneous list of
functions, so the source of the composite is generated (one call per element on slices
of theta, z and zdot) and njit-compiled; the result is cached on the tuple of
(element kernel, n_params, n_states), so equal compositions share one compiled function,
and on disk across processes (``sim.jit.load_generated``: the generated module is named
by the hash of its text and of the element kernels' fingerprints).

Elements with discrete events (Berg friction) contribute to ``event_kernel()``
(``ev(theta, dx, dv, z) -> bool``, updates z in place; call after every accepted step);
``has_events`` says whether there are any.

For integrators that treat the linear part of the isolator exactly,
``linear_indices()`` gives the theta indices of the LinearSpring (k_d) and ViscousDamper
(c) parameters and ``remainder_kernel()`` / ``remainder_tangent_kernel()`` the compiled
sum of all the *other* elements, on the full theta and z.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..jit import load_generated
from .base import THETA_OK, Element, Param, RigEffect, no_events

__all__ = ["Isolator"]

_CACHE: dict[tuple, object] = {}


class Isolator(Element):
    """An ordered composition of restoring-force elements (the total isolator force G).

    Args:
        *elements: ``Element`` or ``Isolator`` instances (isolators are flattened).

    Attributes:
        elements: the flat tuple of elements.
        params: flat ``Param`` tuple (names made unique, see module docstring).
        n_states: total number of internal states.
        param_slices, state_slices: per element, its slice of theta and of z.
    """

    name = "isolator"

    def __init__(self, *elements):
        flat: list[Element] = []
        for e in elements:
            if isinstance(e, Isolator):
                flat.extend(e.elements)
            elif isinstance(e, RigEffect):
                raise ParameterError(
                    type(e).__name__, "an isolator force element; rig effects (e.g. "
                    "ClampCompliance) change the structure: use effect.apply(rig, theta)")
            elif isinstance(e, Element):
                flat.append(e)
            else:
                raise ParameterError("elements", "Element instances (e.g. LinearSpring())",
                                     type(e).__name__)
        if not flat:
            raise ParameterError("elements", "at least one element")
        self.elements: tuple[Element, ...] = tuple(flat)
        used: set[str] = set()
        params: list[Param] = []
        pslices, sslices = [], []
        ip = iz = 0
        for e in self.elements:
            for p in e.params:
                params.append(p.renamed(_unique(p.name, used)))
            pslices.append(slice(ip, ip + e.n_params))
            sslices.append(slice(iz, iz + e.n_states))
            ip += e.n_params
            iz += e.n_states
        self.params = tuple(params)
        self.n_states = iz
        self.param_slices = tuple(pslices)
        self.state_slices = tuple(sslices)
        snames: list[str] = []
        used_s: set[str] = set()
        for e in self.elements:
            names = e.state_names or tuple(f"z{i}" for i in range(e.n_states))
            snames.extend(_unique(f"{e.name}.{s}", used_s) for s in names)
        self.state_names = tuple(snames)
        self.dissipative = any(e.dissipative for e in self.elements)
        self.has_events = any(e.has_events for e in self.elements)
        self.linear = all(e.linear for e in self.elements)
        self.equation = "; ".join(f"{e.name}: {e.equation}" for e in self.elements)

    # composition ---------------------------------------------------------------------
    def __add__(self, other):
        return Isolator(self, other)

    def __radd__(self, other):
        if other == 0:
            return self
        return Isolator(other, self)

    def __len__(self) -> int:
        return len(self.elements)

    def __iter__(self):
        return iter(self.elements)

    def __repr__(self) -> str:
        return " + ".join(repr(e) for e in self.elements)

    def with_defaults(self, **values):
        """A copy whose defaults (by flat name) are ``values``; carried by the elements,
        so the defaults survive further composition."""
        names = self.param_names
        per: list[dict] = [{} for _ in self.elements]
        for k, v in values.items():
            if k not in names:
                raise ParameterError(k, "a parameter of this isolator: one of "
                                     + ", ".join(names))
            i = names.index(k)
            j = next(j for j, ps in enumerate(self.param_slices) if ps.start <= i < ps.stop)
            local = self.elements[j].param_names[i - self.param_slices[j].start]
            per[j][local] = v
        return Isolator(*(e.with_defaults(**d) if d else e
                          for e, d in zip(self.elements, per, strict=True)))

    def element_theta(self, theta, k: int) -> np.ndarray:
        """theta[..., slice of element k] (the element's own parameter vector)."""
        return self._theta(theta)[..., self.param_slices[k]]

    # numpy face ------------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        return np.concatenate([e.initial_state() for e in self.elements]) if self.n_states \
            else np.zeros(0)

    def force(self, theta, dx, dv, z=None):
        """Total G (N), the sum of the elements' forces; shapes as ``Element.force``."""
        t = self._theta(theta)
        shape = np.broadcast_shapes(t.shape[:-1], np.shape(dx), np.shape(dv))
        z = self._state(z, shape)
        total = 0.0
        for e, ps, zs in zip(self.elements, self.param_slices, self.state_slices,
                             strict=True):
            ze = None if e.n_states == 0 else z[..., zs]
            total = total + e.force(t[..., ps], dx, dv, ze)
        return np.broadcast_to(np.asarray(total, dtype=float), shape).copy()

    def state_rate(self, theta, dx, dv, z):
        """dz/dt of all states, shape (..., n_states) (empty last axis if stateless)."""
        t = self._theta(theta)
        shape = np.broadcast_shapes(t.shape[:-1], np.shape(dx), np.shape(dv))
        if self.n_states == 0:
            return np.zeros(shape + (0,))
        z = self._state(z, shape)
        shape = np.broadcast_shapes(shape, z.shape[:-1])
        out = np.zeros(shape + (self.n_states,))
        for e, ps, zs in zip(self.elements, self.param_slices, self.state_slices,
                             strict=True):
            if e.n_states:
                out[..., zs] = e.state_rate(t[..., ps], dx, dv, z[..., zs])
        return out

    def apply_events(self, theta, dx, dv, z):
        """numpy event update of all states (see ``Element.apply_events``)."""
        t = self._theta(theta)
        if self.n_states == 0:
            return np.zeros(np.shape(z))
        z = np.array(self._state(z), dtype=float)
        for e, ps, zs in zip(self.elements, self.param_slices, self.state_slices,
                             strict=True):
            if e.has_events:
                z[..., zs] = e.apply_events(t[..., ps], dx, dv, z[..., zs])
        return z

    def tangent(self, theta, dx, dv, z=None):
        """(dG/d(dx), dG/d(dv)) of the sum at frozen z."""
        t = self._theta(theta)
        shape = np.broadcast_shapes(t.shape[:-1], np.shape(dx), np.shape(dv))
        z = self._state(z, shape)
        kx = kv = 0.0
        for e, ps, zs in zip(self.elements, self.param_slices, self.state_slices,
                             strict=True):
            ze = None if e.n_states == 0 else z[..., zs]
            a, b = e.tangent(t[..., ps], dx, dv, ze)
            kx = kx + a
            kv = kv + b
        return (np.broadcast_to(np.asarray(kx, float), shape).copy(),
                np.broadcast_to(np.asarray(kv, float), shape).copy())

    def complex_stiffness(self, theta, f_hz, *, exact: bool = True):
        """Sum of the elements' complex stiffnesses (N/m), shape B + (n_freq,).

        ``exact`` is passed to fractional elements (True: the (i w)^q law; False: the
        Prony approximation their time-domain model realises). Raises
        ``ParameterError`` naming the first non-linear element.
        """
        t = self._theta(theta)
        total = 0.0
        for e, ps in zip(self.elements, self.param_slices, strict=True):
            if not e.linear:
                raise ParameterError(e.describe_name(), "a linear element for "
                                     "complex_stiffness (this one is non-linear; use "
                                     "equivalent linearisation or time simulation)")
            if getattr(e, "_has_exact_option", False):
                total = total + e.complex_stiffness(t[..., ps], f_hz, exact=exact)
            else:
                total = total + e.complex_stiffness(t[..., ps], f_hz)
        return total

    def _constraint_ok(self, theta):
        ok = np.ones(theta.shape[:-1], dtype=bool)
        for e, ps in zip(self.elements, self.param_slices, strict=True):
            ok &= e._constraint_ok(theta[..., ps])
        return ok

    def validate_theta(self, theta):
        """Per-set status (see ``Effect.validate_theta``), vectorised over a batch B."""
        t = self._theta(theta)
        status = np.full(t.shape[:-1], THETA_OK, dtype=np.int8)
        for e, ps in zip(self.elements, self.param_slices, strict=True):
            s = e.validate_theta(t[..., ps])
            status = np.where(status == THETA_OK, s, status).astype(np.int8)
        return status

    def check_theta(self, theta):
        """Raise ``ParameterError`` naming the offending *flat* parameter name."""
        t = self._theta(theta)
        for e, ps in zip(self.elements, self.param_slices, strict=True):
            try:
                e.check_theta(t[..., ps])
            except ParameterError as exc:
                local = list(e.param_names)
                flat = self.param_names[ps]
                name = flat[local.index(exc.name)] if exc.name in local else exc.name
                raise ParameterError(name, exc.expected, exc.got) from None

    # linear part, for integrators ------------------------------------------------------
    def linear_indices(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """(theta indices of LinearSpring k_d's, theta indices of ViscousDamper c's)."""
        from .linear import LinearSpring, ViscousDamper

        ks, cs = [], []
        for e, ps in zip(self.elements, self.param_slices, strict=True):
            if type(e) is LinearSpring:
                ks.append(ps.start)
            elif type(e) is ViscousDamper:
                cs.append(ps.start)
        return tuple(ks), tuple(cs)

    def linear_coefficients(self, theta):
        """(k_lin N/m, c_lin N s/m): the summed LinearSpring and ViscousDamper terms."""
        t = self._theta(theta)
        ks, cs = self.linear_indices()
        k = sum((t[..., i] for i in ks), np.zeros(t.shape[:-1]))
        c = sum((t[..., i] for i in cs), np.zeros(t.shape[:-1]))
        return k, c

    # compiled face ---------------------------------------------------------------------
    def _signature(self, skip_linear: bool):
        skip = set()
        if skip_linear:
            from .linear import LinearSpring, ViscousDamper

            skip = {i for i, e in enumerate(self.elements)
                    if type(e) in (LinearSpring, ViscousDamper)}
        return skip

    def kernel(self):
        """The compiled total force kernel ``kern(theta, dx, dv, z, zdot) -> G``."""
        return self._build("force", skip=set())

    def tangent_kernel(self):
        """The compiled total tangent kernel ``tan(theta, dx, dv, z) -> (kx, kv)``."""
        return self._build("tangent", skip=set())

    def event_kernel(self):
        """The compiled event kernel ``ev(theta, dx, dv, z) -> bool`` of all elements
        with events (the shared no-op ``no_events`` if there are none)."""
        if not self.has_events:
            return no_events
        skip = {i for i, e in enumerate(self.elements) if not e.has_events}
        return self._build("event", skip=skip)

    def remainder_kernel(self):
        """Compiled force of all elements except LinearSpring / ViscousDamper (full theta)."""
        return self._build("force", skip=self._signature(True))

    def remainder_tangent_kernel(self):
        """Compiled tangent of all elements except LinearSpring / ViscousDamper."""
        return self._build("tangent", skip=self._signature(True))

    def _build(self, kind: str, *, skip: set):
        parts = []
        for i, (e, ps, zs) in enumerate(zip(self.elements, self.param_slices,
                                            self.state_slices, strict=True)):
            if i in skip:
                continue
            fn = {"force": e.kernel, "tangent": e.tangent_kernel,
                  "event": e.event_kernel}[kind]()
            parts.append((fn, ps.start, ps.stop, zs.start, zs.stop))
        key = (kind, tuple(parts))
        if key not in _CACHE:
            _CACHE[key] = _generate(parts, kind)
        return _CACHE[key]


def _unique(name: str, used: set[str]) -> str:
    if name not in used:
        used.add(name)
        return name
    k = 2
    while f"{name}_{k}" in used:
        k += 1
    new = f"{name}_{k}"
    used.add(new)
    return new


def _generate(parts, kind: str):
    """Source-generate and njit the composite of ``parts`` (fn, p0, p1, z0, z1).

    The module is written to the kernel cache (``sim.jit.load_generated``: its name is
    the hash of the text and of the element kernels' fingerprints), so numba's on-disk
    cache serves it to later processes."""
    refs = {}
    lines = ["from sim.jit import cached_njit", "", "",
             '@cached_njit(error_model="numpy")']
    if kind == "event":
        lines.append("def _composite_event(theta, dx, dv, z):")
        lines.append("    changed = False")
        for i, (fn, p0, p1, z0, z1) in enumerate(parts):
            refs[f"_f{i}"] = fn
            lines.append(f"    if _f{i}(theta[{p0}:{p1}], dx, dv, z[{z0}:{z1}]):")
            lines.append("        changed = True")
        lines.append("    return changed")
        fname = "_composite_event"
    elif kind == "tangent":
        lines.append("def _composite_tangent(theta, dx, dv, z):")
        lines.append("    kx = 0.0")
        lines.append("    kv = 0.0")
        for i, (fn, p0, p1, z0, z1) in enumerate(parts):
            refs[f"_f{i}"] = fn
            lines.append(f"    a, b = _f{i}(theta[{p0}:{p1}], dx, dv, z[{z0}:{z1}])")
            lines.append("    kx += a")
            lines.append("    kv += b")
        lines.append("    return kx, kv")
        fname = "_composite_tangent"
    else:
        lines.append("def _composite_force(theta, dx, dv, z, zdot):")
        lines.append("    G = 0.0")
        for i, (fn, p0, p1, z0, z1) in enumerate(parts):
            refs[f"_f{i}"] = fn
            lines.append(f"    G += _f{i}(theta[{p0}:{p1}], dx, dv, z[{z0}:{z1}], "
                         f"zdot[{z0}:{z1}])")
        lines.append("    return G")
        fname = "_composite_force"
    src = "\n".join(lines) + "\n"
    fn = getattr(load_generated(f"composite_{kind}", src, refs), fname)
    fn.__isocal_source__ = src
    return fn
