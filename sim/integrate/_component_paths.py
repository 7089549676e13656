"""Path kernels in the component integrators (``sim.integrate.component``): the split of
an Isolator into elements with a closed-form path kernel (``sim.effects.base``; Berg
friction) and the rest (RK4), the generated sum of the path kernels, and the motion as
monotone pieces between the velocity reversals of its cubic Hermite interpolant.

Elements of a standard Isolator act in parallel -- each element kernel sees (dx, dv) and
its own slices of theta and z only (``sim.effects.composite``) -- so an element's states
can be evaluated apart from the others'. A subclass of Isolator (a composition this
module cannot vouch for) integrates everything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..jit import cached_njit, load_generated

__all__: list[str] = []


@cached_njit(error_model="numpy")
def _segments(a, b, c, dt, bnd):
    """Split [0, dt] at the zeros of the velocity a s^2 + b s + c inside it (the
    reversals of the cubic Hermite dx: hysteresis and friction laws have a kink in dv
    there, which costs RK4 its order if stepped over). bnd[0..nseg] = the segment ends;
    returns nseg (1-3). Most intervals have no reversal: decided without a sqrt."""
    bnd[0] = 0.0
    v1 = (a * dt + b) * dt + c
    if c * v1 > 0.0 or (c == 0.0 and v1 == 0.0):
        # no sign change: two zeros inside only if the vertex lies inside with the
        # opposite sign
        if a == 0.0:
            bnd[1] = dt
            return 1
        sv = -0.5 * b / a
        if not (0.0 < sv < dt) or ((a * sv + b) * sv + c) * (c if c != 0.0 else v1) > 0.0:
            bnd[1] = dt
            return 1
    r1 = -1.0
    r2 = -1.0
    if a != 0.0:
        disc = b * b - 4.0 * a * c
        if disc > 0.0:
            q = -0.5 * (b + math.copysign(math.sqrt(disc), b))  # no cancellation
            r1 = q / a
            r2 = c / q if q != 0.0 else -1.0
    elif b != 0.0:
        r1 = -c / b
    if r2 < r1:
        r1, r2 = r2, r1
    n = 0
    if 0.0 < r1 < dt:
        n += 1
        bnd[n] = r1
    if 0.0 < r2 < dt and r2 > r1:
        n += 1
        bnd[n] = r2
    bnd[n + 1] = dt
    return n + 1



@dataclass(frozen=True)
class _Split:
    """The isolator split for the component integrators: the elements with a path kernel
    (``paths``: their generated sum on the full theta / z, None if there are none) and
    the rest (kernels on the rest's own theta columns ``pcols`` and states ``zcols``)."""

    kern: object
    tan: object
    ev: object
    nz: int
    pcols: np.ndarray
    zcols: np.ndarray
    paths: object


_SPLITS: dict = {}


def _split(iso, use_paths) -> _Split:
    from ..effects.composite import Isolator

    # A standard Isolator composes its elements in parallel (each kernel sees only
    # (dx, dv) and its own states: sim.effects.composite), so an element's states can be
    # evaluated apart from the others'. Anything else integrates everything with RK4.
    parts, rest = [], []
    std = type(iso) is Isolator
    for e, ps, zs in zip(iso.elements, iso.param_slices, iso.state_slices, strict=True):
        fn = e.path_kernel() if (use_paths and std) else None
        if fn is None:
            rest.append((e, ps, zs))
        else:
            parts.append((fn, ps.start, ps.stop, zs.start, zs.stop))
    if not parts:
        ev = iso.event_kernel() if iso.has_events else None
        return _Split(iso.kernel(), iso.tangent_kernel(), ev, iso.n_states,
                      np.arange(iso.n_params), np.arange(iso.n_states), None)
    pcols = np.array([i for _, ps, _ in rest for i in range(ps.start, ps.stop)], int)
    zcols = np.array([i for _, _, zs in rest for i in range(zs.start, zs.stop)], int)
    if rest:
        sub = Isolator(*(e for e, _, _ in rest))
        kern, tan, nz = sub.kernel(), sub.tangent_kernel(), sub.n_states
        ev = sub.event_kernel() if sub.has_events else None
    else:
        kern, tan, nz, ev = _zero_kern, _zero_tan, 0, None
    key = tuple(parts)
    if key not in _SPLITS:
        _SPLITS[key] = _generate_paths(parts)
    return _Split(kern, tan, ev, nz, pcols, zcols, _SPLITS[key])


def _generate_paths(parts):
    """Source-generate the sum of the path kernels ``parts`` (fn, p0, p1, z0, z1) on the
    full theta, z, Z (numba cannot loop over a heterogeneous tuple of functions)."""
    refs = {}
    lines = ["from sim.jit import cached_njit", "", "", '@cached_njit(error_model="numpy")',
             "def _paths(theta, px, pdir, pk, z, F, KT, Z, store):"]
    for i, (fn, p0, p1, z0, z1) in enumerate(parts):
        refs[f"_p{i}"] = fn
        lines.append(f"    _p{i}(theta[{p0}:{p1}], px, pdir, pk, z[{z0}:{z1}], F, KT, "
                     f"Z[:, {z0}:{z1}], store)")
    return load_generated("component_paths", "\n".join(lines) + "\n", refs)._paths


@cached_njit(error_model="numpy")
def _zero_kern(theta, dx, dv, z, zdot):
    return 0.0


@cached_njit(error_model="numpy")
def _zero_tan(theta, dx, dv, z):
    return 0.0, 0.0


@cached_njit(error_model="numpy")
def _path_nodes(x, coef, dt):
    """The motion as monotone pieces for path kernels (``sim.effects.base``): nodes at
    the samples and at the velocity reversals of the cubic Hermite interpolant inside
    the intervals (``_segments``: the same points the RK4 core splits at), with the
    sign of dv at the middle of the piece each node starts (0 after the last sample).
    Depends on the motion only: computed once for all parameter sets."""
    N = x.shape[0]
    px = np.empty(3 * N)
    pdir = np.zeros(3 * N)
    pk = np.full(3 * N, -1, dtype=np.int64)
    bnd = np.zeros(4)
    n = 0
    for k in range(N):
        px[n] = x[k]
        pk[n] = k
        if k < N - 1:
            c3 = coef[k, 0]
            c2 = coef[k, 1]
            c1 = coef[k, 2]
            c0 = coef[k, 3]
            nseg = _segments(3.0 * c3, 2.0 * c2, c1, dt, bnd)
            for g in range(nseg):
                if g > 0:
                    n += 1
                    r = bnd[g]
                    px[n] = ((c3 * r + c2) * r + c1) * r + c0
                sm = 0.5 * (bnd[g] + bnd[g + 1])
                vm = (3.0 * c3 * sm + 2.0 * c2) * sm + c1
                pdir[n] = 1.0 if vm > 0.0 else (-1.0 if vm < 0.0 else 0.0)
        n += 1
    return px[:n], pdir[:n], pk[:n]


@cached_njit(error_model="numpy")
def _no_paths(theta, px, pdir, pk, z, F, KT, Z, store):
    return None


