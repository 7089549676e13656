"""A user's own stateless element from a Python callable with declared parameters.

    def cubic_softening(dx, dv, k3):          # G(dx, dv, *theta), numpy-broadcasting
        return -k3 * dx**3
    e = CustomElement(cubic_softening, params=[("k3", "N/m^3", 1e9)])
    iso = paper_model() + e

The numpy face calls ``force(dx, dv, *theta_columns)``. The compiled face njit-compiles
the callable when numba can (plain arithmetic and ``math``/``numpy`` scalar functions);
otherwise it falls back to a numba object-mode call of the Python function (correct but
~100x slower per call) and warns with :class:`CompiledFallbackWarning` naming the reason.
Without an explicit ``tangent`` callable, both faces use central finite differences with
steps h_x = 1e-7 max(|dx|, 1e-6 m) and h_v = 1e-7 max(|dv|, 1e-4 m/s).
"""

from __future__ import annotations

import math
import warnings

import numba
import numpy as np

from ..errors import ParameterError
from ..jit import load_generated
from .base import Element, Param, Prior

__all__ = ["CustomElement", "CompiledFallbackWarning"]


class CompiledFallbackWarning(UserWarning):
    """A custom element's callable could not be compiled by numba (object-mode fallback)."""


def _as_param(p) -> Param:
    if isinstance(p, Param):
        return p
    if isinstance(p, str):
        p = (p, "", 0.0)
    try:
        name, unit, default, *rest = p
    except (TypeError, ValueError):
        raise ParameterError("params", "Param objects, names, or (name, unit, default"
                             "[, (lo, hi)]) tuples", p) from None
    bounds = tuple(float(b) for b in rest[0]) if rest else (-math.inf, math.inf)
    if all(math.isfinite(b) for b in bounds):
        prior = Prior("uniform", bounds)
    else:
        prior = Prior("normal", (float(default), abs(float(default)) or 1.0))
    return Param(str(name), str(unit), "user-defined parameter", float(default), bounds,
                 prior)


class CustomElement(Element):
    """Stateless element G = force(dx, dv, *theta) from a user callable (module docstring).

    Args:
        force: callable ``force(dx, dv, p1, p2, ...) -> G`` (N), numpy-broadcasting.
        params: declared parameters, in the callable's order: ``Param`` objects, names
            (unit "", default 0, unbounded) or ``(name, unit, default[, (lo, hi)])``. The
            default prior is uniform on finite bounds, else normal(default, |default|).
        tangent: optional callable ``tangent(dx, dv, *theta) -> (dG/ddx, dG/ddv)``.
        name: element name (used in state/parameter listings).
        dissipative: declare whether it dissipates energy (documentation and tests).
        equation: a text of the law, for listings.
    """

    def __init__(self, force, params, *, tangent=None, name: str = "custom",
                 dissipative: bool = False, equation: str = "user-defined G(dx, dv)"):
        if not callable(force):
            raise ParameterError("force", "a callable force(dx, dv, *theta)", force)
        if tangent is not None and not callable(tangent):
            raise ParameterError("tangent", "a callable tangent(dx, dv, *theta) or None")
        self._force = force
        self._tangent = tangent
        self.params = tuple(_as_param(p) for p in params)
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ParameterError("params", "distinct parameter names", names)
        self.name = str(name)
        self.dissipative = bool(dissipative)
        self.equation = equation
        self._compiled = None
        self.compiled_mode = None  # "nopython" or "object" once compiled

    def __getstate__(self):  # compiled kernels are rebuilt lazily after unpickling
        state = dict(self.__dict__)
        state["_compiled"] = None
        state["compiled_mode"] = None
        return state

    def __repr__(self) -> str:
        return f"CustomElement({getattr(self._force, '__name__', 'force')}, name={self.name!r})"

    def force(self, theta, dx, dv, z=None):
        cols = self._cols(theta)
        dx = np.asarray(dx, float)
        dv = np.asarray(dv, float)
        g = np.asarray(self._force(dx, dv, *cols), dtype=float)
        return g + 0.0 * dx + 0.0 * dv + sum((0.0 * c for c in cols), 0.0)

    def tangent(self, theta, dx, dv, z=None):
        cols = self._cols(theta)
        dx = np.asarray(dx, float)
        dv = np.asarray(dv, float)
        if self._tangent is not None:
            kx, kv = self._tangent(dx, dv, *cols)
        else:
            hx = 1e-7 * np.maximum(np.abs(dx), 1e-6)
            hv = 1e-7 * np.maximum(np.abs(dv), 1e-4)
            f = self._force
            kx = (f(dx + hx, dv, *cols) - f(dx - hx, dv, *cols)) / (2 * hx)
            kv = (f(dx, dv + hv, *cols) - f(dx, dv - hv, *cols)) / (2 * hv)
        shape = np.broadcast_shapes(np.shape(kx), np.shape(kv), dx.shape, dv.shape,
                                    *(c.shape for c in cols))
        return (np.broadcast_to(np.asarray(kx, float), shape).copy(),
                np.broadcast_to(np.asarray(kv, float), shape).copy())

    # compiled face -------------------------------------------------------------------
    def kernel(self):
        return self._build()[0]

    def tangent_kernel(self):
        return self._build()[1]

    def _build(self):
        if self._compiled is None:
            try:
                self._compiled = self._build_nopython()
                self.compiled_mode = "nopython"
            except Exception as exc:  # numba raises many error types when it cannot type
                reason = str(exc).strip().splitlines()[0] if str(exc).strip() else repr(exc)
                warnings.warn(
                    f"custom element '{self.name}': numba could not compile "
                    f"{getattr(self._force, '__name__', 'force')} ({type(exc).__name__}: "
                    f"{reason[:200]}); the compiled kernel calls the Python function in "
                    f"object mode (correct but slow). Write it with plain arithmetic and "
                    f"math/numpy scalar functions to get a fast kernel.",
                    CompiledFallbackWarning, stacklevel=3)
                self._compiled = self._build_object()
                self.compiled_mode = "object"
        return self._compiled

    def _args(self) -> str:
        return ", ".join(f"theta[{i}]" for i in range(self.n_params))

    def _build_nopython(self):
        ns = {"_uf": numba.njit(error_model="numpy")(self._force), "_abs": abs, "_max": max}
        a = self._args()
        sep = ", " if a else ""
        src = [f"def _k(theta, dx, dv, z, zdot):\n    return _uf(dx, dv{sep}{a})\n"]
        if self._tangent is not None:
            ns["_ut"] = numba.njit(error_model="numpy")(self._tangent)
            src.append(f"def _t(theta, dx, dv, z):\n    a, b = _ut(dx, dv{sep}{a})\n"
                       f"    return float(a), float(b)\n")
        else:
            src.append(
                "def _t(theta, dx, dv, z):\n"
                "    hx = 1e-7 * _max(_abs(dx), 1e-6)\n"
                "    hv = 1e-7 * _max(_abs(dv), 1e-4)\n"
                f"    kx = (_uf(dx + hx, dv{sep}{a}) - _uf(dx - hx, dv{sep}{a})) / (2 * hx)\n"
                f"    kv = (_uf(dx, dv + hv{sep}{a}) - _uf(dx, dv - hv{sep}{a})) / (2 * hv)\n"
                "    return kx, kv\n")
        deco = '@cached_njit(error_model="numpy")\n'
        mod = load_generated("custom", "from sim.jit import cached_njit\n\n\n"
                             + "\n\n".join(deco + x for x in src), ns)
        k, t = mod._k, mod._t
        th = np.ascontiguousarray(self.default_theta())
        z = np.zeros(0)
        k(th, 1e-4, 1e-2, z, z)  # trigger compilation now: failures surface here
        t(th, 1e-4, 1e-2, z)
        return k, t

    def _build_object(self):
        elem = self

        def _py_force(theta, dx, dv):
            return float(elem.force(theta, dx, dv))

        def _py_tangent(theta, dx, dv):
            kx, kv = elem.tangent(theta, dx, dv)
            return float(kx), float(kv)

        @numba.njit
        def k(theta, dx, dv, z, zdot):
            with numba.objmode(g="float64"):
                g = _py_force(theta, dx, dv)
            return g

        @numba.njit
        def t(theta, dx, dv, z):
            with numba.objmode(a="float64", b="float64"):
                a, b = _py_tangent(theta, dx, dv)
            return a, b

        return k, t
