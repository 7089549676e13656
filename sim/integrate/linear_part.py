"""The isolator split and the per-set step matrices of the compiled path.

* :func:`split_linear` sorts the isolator's elements: LinearSpring / ViscousDamper give
  k_lin, c_lin; linear elements with memory (``element.linear`` with states and no events:
  Maxwell, Prony series, fractional Kelvin-Voigt) join the exact linear part, their
  matrices probed from their (linear, homogeneous) kernels with unit inputs; every other
  element is the non-linear remainder, compiled as its own sub-isolator on its slice of
  theta and z.
* :func:`discretise_sets` builds the :class:`~sim.integrate.discrete.Discretisation` of
  every set (cached for repeated linear coefficients), turning non-finite coefficients or an
  overflowing exponential into NaN matrices (-> DIVERGED at the first step).
"""

from __future__ import annotations

import contextlib
import dataclasses
import warnings

import numpy as np

from ..effects import Isolator, LinearSpring, ViscousDamper
from ..errors import ParameterError
from ..jit import cached_njit
from .discrete import discretise

__all__ = ["Parts", "split_linear", "linear_parts", "discretise_sets"]


@dataclasses.dataclass(frozen=True)
class Parts:
    """The isolator split for the compiled path (see ``_split_linear``)."""

    k_idx: tuple[int, ...]
    c_idx: tuple[int, ...]
    lin_elems: tuple  # (element, param slice, state slice) of linear elements with states
    lin_state_idx: np.ndarray
    rest_param_idx: np.ndarray
    rest_state_idx: np.ndarray
    kern: object
    tan: object
    events: object
    n_states: int


_PARTS: dict = {}


@cached_njit
def _zero_kernel(theta, dx, dv, z, zdot):
    return 0.0


@cached_njit
def _zero_tangent(theta, dx, dv, z):
    return 0.0, 0.0


def split_linear(iso: Isolator) -> Parts:
    """LinearSpring / ViscousDamper -> k_lin, c_lin; linear elements with states (Maxwell,
    Prony, fractional Kelvin-Voigt: ``element.linear``, no events) -> exact linear part
    (their states join [x, v]); every other element -> the remainder (its own sub-isolator
    on its slice of theta and z)."""
    key = id(iso)
    hit = _PARTS.get(key)
    if hit is not None and hit[0] is iso:
        return hit[1]
    k_idx, c_idx, lin, lin_z, rest, rest_p, rest_z = [], [], [], [], [], [], []
    for e, ps, zs in zip(iso.elements, iso.param_slices, iso.state_slices, strict=True):
        if type(e) is LinearSpring:
            k_idx.append(ps.start)
        elif type(e) is ViscousDamper:
            c_idx.append(ps.start)
        elif e.linear and e.n_states > 0 and not getattr(e, "has_events", False):
            lin.append((e, ps, zs))
            lin_z.extend(range(zs.start, zs.stop))
        else:
            rest.append(e)
            rest_p.extend(range(ps.start, ps.stop))
            rest_z.extend(range(zs.start, zs.stop))
    if rest:
        sub = Isolator(*rest)
        kern, tan = sub.kernel(), sub.tangent_kernel()
        events = sub.event_kernel() if getattr(sub, "has_events", False) else None
    else:
        kern, tan, events = _zero_kernel, _zero_tangent, None
    parts = Parts(tuple(k_idx), tuple(c_idx), tuple(lin), np.array(lin_z, dtype=np.intp),
                   np.array(rest_p, dtype=np.intp), np.array(rest_z, dtype=np.intp), kern,
                   tan, events, len(rest_z))
    _PARTS[key] = (iso, parts)
    return parts


def linear_parts(iso, parts: Parts, T):
    """Per set: k_lin, c_lin (N/m, N s/m) and the linear-state matrices (g_z, A_x, A_v,
    A_z) of the linear elements with states, probed from their (linear) kernels."""
    n_sets = T.shape[0]
    kl = np.zeros(n_sets)
    cl = np.zeros(n_sets)
    for i in parts.k_idx:
        kl += T[:, i]
    for i in parts.c_idx:
        cl += T[:, i]
    nzl = parts.lin_state_idx.size
    if nzl == 0:
        return np.ascontiguousarray(kl), np.ascontiguousarray(cl), None
    gz = np.zeros((n_sets, nzl))
    Ax = np.zeros((n_sets, nzl))
    Av = np.zeros((n_sets, nzl))
    Az = np.zeros((n_sets, nzl, nzl))
    with np.errstate(all="ignore"):
        for b in range(n_sets):
            o = 0
            for e, ps, _zs in parts.lin_elems:
                th = np.ascontiguousarray(T[b, ps])
                k = e.kernel()
                ne = e.n_states
                z = np.zeros(ne)
                zd = np.zeros(ne)
                sl = slice(o, o + ne)
                kl[b] += k(th, 1.0, 0.0, z, zd)
                Ax[b, sl] = zd
                cl[b] += k(th, 0.0, 1.0, z, zd)
                Av[b, sl] = zd
                for j in range(ne):
                    z[:] = 0.0
                    z[j] = 1.0
                    gz[b, o + j] = k(th, 0.0, 0.0, z, zd)
                    Az[b, sl, o + j] = zd
                o += ne
    return np.ascontiguousarray(kl), np.ascontiguousarray(cl), (gz, Ax, Av, Az)


def _blas_single_thread():
    """Context limiting BLAS to one thread: the step matrices are tiny (2n + 6 square) and
    a multi-threaded OpenBLAS spends ~10x longer synchronising than computing them.
    Uses threadpoolctl when installed (optional), else does nothing."""
    global _TPC
    if _TPC is None:
        try:
            from threadpoolctl import ThreadpoolController

            _TPC = ThreadpoolController()
        except ImportError:  # pragma: no cover - optional
            _TPC = False
    if _TPC is False:
        return contextlib.nullcontext()
    return _TPC.limit(limits=1, user_api="blas")


_TPC = None


def discretise_sets(M, C, K, avec, drive, kl, cl, lin, h, B, order=3, force_degree=3):
    with _blas_single_thread():
        return _discretise_sets_inner(M, C, K, avec, drive, kl, cl, lin, h, B, order,
                                      force_degree)


def _discretise_sets_inner(M, C, K, avec, drive, kl, cl, lin, h, B, order=3,
                           force_degree=3):
    n_sets = kl.shape[0]
    cache = {}
    out = []
    for b in range(n_sets):
        lb = None if lin is None else tuple(v[b] for v in lin)
        key = None
        if B in ((), (1,)):
            key = (float(kl[b]), float(cl[b])) if lb is None else \
                (float(kl[b]), float(cl[b])) + tuple(v.tobytes() for v in lb)
        d = cache.get(key) if key is not None else None
        if d is None:
            d = _discretise_safe(M[b], C[b], K[b], avec, drive, kl[b], cl[b], h, lb, order,
                                 force_degree)
            if key is not None:
                cache[key] = d
        out.append(d)
    names = ("Phi", "g_f0", "g_f1", "g_rn", "g_rc", "g_rp", "g_rn1", "g_rc1", "g_f2", "g_f3",
             "g_f4", "g_f5", "g4_rn", "g4_rc", "g4_rp", "g4_rpp", "Ds", "gs", "b_f", "b_r")
    return [np.ascontiguousarray(np.stack([getattr(d, nm) for d in out])) for nm in names]


def _discretise_safe(M, C, K, avec, drive, kl, cl, h, lin=None, order=3, force_degree=3):
    """discretise(), or NaN matrices (-> DIVERGED at the first step, no exception, no
    warning) for non-finite isolator coefficients or an overflowing exponential."""
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ParameterError("structure.M", "a symmetric positive definite mass matrix "
                             "(every DOF needs mass or rotary inertia)") from None
    fin = np.isfinite(kl) and np.isfinite(cl) and (
        lin is None or all(np.all(np.isfinite(v)) for v in lin))
    if fin:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                d = discretise(M, C, K, avec, drive, kl, cl, h, lin, order, force_degree)
                if np.all(np.isfinite(d.Phi)):
                    return d
            except (ValueError, np.linalg.LinAlgError, OverflowError):
                pass
    if lin is not None:
        lin = tuple(np.zeros_like(v) for v in lin)
    d = discretise(M, C, K, avec, drive, 0.0, 0.0, h, lin, order, force_degree)
    return dataclasses.replace(d, Phi=np.full_like(d.Phi, np.nan))
