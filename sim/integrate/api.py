"""Public API: time simulation of a rig (Eq. 7) with any composition of isolator effects.

Model (Richards & Singh Eq. 7, §4, §7):

    M x'' + C x' + K x + a G(dx, dv, z; theta) = e_drive f1(t),   dx = a . x, dv = a . v,
    z' = zdot(dx, dv, z; theta)

with M, C, K, a and the drive DOF from a :class:`sim.structure.LinearStructure` (the rig
*without* the isolator) and G the isolator's total force (``sim.effects.Isolator``).

Input model (both integrators). The force f1 is given at the samples t_k = k / fs_hz and
is *piecewise linear* between them (first-order hold; compiled ``order=4``: the cubic
through the 4 samples around each interval, see :mod:`sim.integrate.compiled`). Outputs
are at the same samples; x(0) = x0, v(0) = v0 (default rest), z(0) = z0 (default
``isolator.initial_state()``).

Methods. ``"compiled"`` (default): exact exponential integration of the linear part --
the structure plus the isolator's linear elements: LinearSpring k_d, ViscousDamper c and
linear elements with memory (Maxwell, Prony series, fractional Kelvin-Voigt, whose states
join [x, v]; their matrices are probed from their kernels) -- with the non-linear remainder
(PowerLawStiffness, friction, Bouc-Wen ...) as a quadratically interpolated input (order 3)
and its states by AB3/AM3 PECE, numba; see :mod:`sim.integrate.compiled`. The linear
part has no step-size limit (beam rotations, stiff k_d, fast relaxation rates), unlike
the explicit RKF45 of the paper (§7). ``"reference"``: scipy ``solve_ivp`` (DOP853,
rtol 1e-10) on the total force, see :mod:`sim.integrate.reference`.

Accuracy (tests/integration/test_integrator_accuracy.py): Eq. 8 at 10 N r.m.s. white
force (0-1024 Hz, fs = 2048 Hz, substeps = 1): relative r.m.s. difference to the reference
~3e-5 (s.d.o.f.), ~1e-5 (FE N_be = 4); measured order 3. Hysteretic / friction elements
(non-smooth in dv) converge at lower order: use substeps >= 4 for them.

Statuses (:class:`sim.integrate.status.Status`): no exception and no NaN for any parameter
value -- a failing set stops at the failing sample, the rest of its outputs are zero, and
``status`` / ``n_valid`` say what happened.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from ..effects import Element, Isolator
from ..errors import ParameterError
from ..structure import LinearStructure
from .compiled import get_core
from .linear_part import discretise_sets, linear_parts, split_linear
from .reference import integrate_reference
from .status import STATUS_MESSAGES, Status

__all__ = ["Simulation", "SimulationBatch", "simulate", "simulate_batch",
           "DEFAULT_MAX_ABS_X"]

#: default divergence bound on every DOF displacement (m): a rig moving 1 m has diverged.
DEFAULT_MAX_ABS_X = 1.0
_RECORDABLE = ("x", "v", "a")


@dataclass(frozen=True)
class Simulation:
    """One simulated record (SI units; N samples, n DOFs, n_z states).

    Attributes:
        t: (N,) sample times (s).
        x, v, a: (N, n) displacement (m), velocity (m/s), acceleration (m/s^2) of every
            DOF, or ``None`` when not in ``record``.
        dx: (N,) relative displacement across the isolator (m), a . x.
        G: (N,) total isolator force (N).
        z: (N, n_z) internal states of the isolator.
        status: integer :class:`Status` code; message: its text.
        steps: integration steps taken; n_valid: number of valid samples (N when OK).
        method: "compiled" or "reference".
    """

    t: np.ndarray
    x: np.ndarray | None
    v: np.ndarray | None
    a: np.ndarray | None
    dx: np.ndarray
    G: np.ndarray
    z: np.ndarray
    status: int
    message: str
    steps: int
    n_valid: int
    method: str

    @property
    def ok(self) -> bool:
        return self.status == Status.OK

    @property
    def status_name(self) -> str:
        return Status(self.status).name


@dataclass(frozen=True)
class SimulationBatch:
    """Records of n_sets parameter sets: every array of :class:`Simulation` with a leading
    n_sets axis; ``status``, ``steps``, ``n_valid`` are (n_sets,) int arrays and
    ``messages`` a tuple. ``batch[i]`` is the :class:`Simulation` of set i."""

    t: np.ndarray
    x: np.ndarray | None
    v: np.ndarray | None
    a: np.ndarray | None
    dx: np.ndarray
    G: np.ndarray
    z: np.ndarray
    status: np.ndarray
    messages: tuple[str, ...]
    steps: np.ndarray
    n_valid: np.ndarray
    method: str

    def __len__(self) -> int:
        return int(self.status.shape[0])

    @property
    def ok(self) -> np.ndarray:
        return self.status == Status.OK

    def __getitem__(self, i: int) -> Simulation:
        def g(arr):
            return None if arr is None else arr[i]

        return Simulation(t=self.t, x=g(self.x), v=g(self.v), a=g(self.a), dx=self.dx[i],
                          G=self.G[i], z=self.z[i], status=int(self.status[i]),
                          message=self.messages[i], steps=int(self.steps[i]),
                          n_valid=int(self.n_valid[i]), method=self.method)


# ---------------------------------------------------------------------------------------
# validation

def _isolator(isolator) -> Isolator:
    if isinstance(isolator, Isolator):
        return isolator
    if isinstance(isolator, Element):
        return Isolator(isolator)
    raise ParameterError("isolator", "an sim.effects Element or Isolator (e.g. "
                         "paper_model())", type(isolator).__name__)


def _structure(structure, n_sets: int | None) -> LinearStructure:
    if not isinstance(structure, LinearStructure):
        raise ParameterError("structure", "a sim.structure.LinearStructure (e.g. "
                             "sdof_structure(rig) or sim.beam.fe.mdof_structure(...))",
                             type(structure).__name__)
    B = structure.batch_shape
    allowed = [(), (1,)] if n_sets is None else [(), (1,), (n_sets,)]
    if B not in allowed:
        want = "an unbatched structure" if n_sets is None else \
            f"an unbatched structure or batch shape ({n_sets},) matching thetas"
        raise ParameterError("structure", want, f"batch shape {B}")
    return structure


def _force(force) -> np.ndarray:
    try:
        f = np.asarray(force, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("force", "a 1-D array of forces in N", type(force)) from None
    if f.ndim != 1 or f.size < 2:
        raise ParameterError("force", "a 1-D array of >= 2 samples (N)", f.shape)
    if not np.all(np.isfinite(f)):
        raise ParameterError("force", "finite samples (N); found NaN/inf at index "
                             f"{int(np.argmin(np.isfinite(f)))}")
    # a writable C array always: a read-only force (np.load mmap, broadcast view) would
    # otherwise be a second numba specialisation of the kernel (same code, compiled again)
    return np.array(f, dtype=float, order="C", copy=not (f.flags.c_contiguous
                                                         and f.flags.writeable))


def _positive(name, value, unit, *, allow_inf=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f"a positive number in {unit}", value) from None
    if not (v > 0) or (math.isinf(v) and not allow_inf) or math.isnan(v):
        raise ParameterError(name, f"a positive {'' if allow_inf else 'finite '}"
                             f"number in {unit}", value)
    return v


def _thetas(iso: Isolator, thetas, single: bool) -> np.ndarray:
    name = "theta" if single else "thetas"
    try:
        t = np.asarray(thetas, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, "real numbers", type(thetas)) from None
    p = iso.n_params
    want = (p,) if single else (None, p)
    ok = t.shape == (p,) if single else (t.ndim == 2 and t.shape[1] == p and t.shape[0] > 0)
    if not ok:
        raise ParameterError(name, f"shape {want} for parameters {iso.param_names}",
                             t.shape)
    # non-finite *values* are an answer (status DIVERGED), not an exception: a sampler
    # may propose them through a transform
    return np.ascontiguousarray(t.reshape(-1, p))


def _vector(name, value, size, unit) -> np.ndarray:
    if value is None:
        return np.zeros(size)
    v = np.asarray(value, dtype=float)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ParameterError(name, f"a finite vector of shape ({size},) in {unit}", v.shape)
    return v


def _record(record) -> tuple[bool, bool, bool]:
    rec = tuple(record)
    bad = [r for r in rec if r not in _RECORDABLE]
    if bad:
        raise ParameterError("record", f"a subset of {_RECORDABLE}", bad)
    return tuple(r in rec for r in _RECORDABLE)


# ---------------------------------------------------------------------------------------
# public functions

def simulate(structure, isolator, theta, force, fs_hz, *, substeps=None, method="compiled",
             x0=None, v0=None, z0=None, record=("x", "v", "a"), max_abs_dx=None,
             max_abs_x=DEFAULT_MAX_ABS_X, order=3, rtol=1e-10,
             force_degree=None) -> Simulation:
    """Simulate one parameter set of an isolator in a rig (Eq. 7).

    Args:
        structure: :class:`sim.structure.LinearStructure`, unbatched, n DOFs.
        isolator: ``sim.effects`` Element or Isolator (e.g. ``paper_model()``).
        theta: (n_params,) in the order of ``isolator.param_names`` (SI).
        force: (N,) f1 (N) on the drive DOF at the samples, piecewise linear between them
            (cubic for ``order=4``).
        fs_hz: sample rate (Hz) of force and outputs.
        substeps: integration steps per sample (compiled; default 1: the step is 1/fs_hz).
        method: "compiled" (numba, fast) or "reference" (scipy solve_ivp).
        x0, v0: (n,) initial displacement (m) and velocity (m/s); default 0.
        z0: (n_states,) initial states; default ``isolator.initial_state()``.
        record: which of "x", "v", "a" to return (dx, G, z are always returned).
        max_abs_dx: |dx| (m) beyond which the record is MULTIVALUED (default: no bound;
            e.g. ``sim.effects.multivalued_displacement`` or a measured range).
        max_abs_x: |x_i| (m) beyond which the record is DIVERGED (default 1 m).
        order: compiled scheme for the non-linear remainder and the states. 3 (default):
            quadratic interpolation (exponential Adams-Moulton 3, AB3/AM3 for z), error
            O(h^3); slightly dissipative for softening and slightly *anti*-dissipative
            for hardening remainders (amplitude growth ~0.013 (w_r h)^4 per step, w_r^2 =
            dG_r/d(dx) a.M^-1.a; harmless with physical damping). 2: linear
            interpolation (exponential trapezoid), O(h^2), A-stable and energy-neutral --
            for long, lightly damped records with strongly hardening isolators. 4: the
            force held as the cubic through the 4 samples around each interval (instead
            of piecewise linear) and the remainder by exponential Adams-Moulton 4 (states
            z still AB3/AM3), O(h^4) for smooth remainders (Eq. 8 with alpha = 2: an
            extra small O(h^3) term from the kink at dx = 0); see
            :mod:`sim.integrate.compiled`.
        rtol: relative tolerance of the reference method.
        force_degree: ``order=4`` only: the force polynomial between samples, 3 (default:
            the cubic through 4 samples) or 5 (the quintic through the 6 samples
            u_{i-2} .. u_{i+3} around each interval, one-sided at the ends: its
            interpolation error is O(h^6), so the AM4 remainder alone sets the order).

    Returns:
        :class:`Simulation`.

    Raises:
        ParameterError: invalid inputs (named); never for parameter *values* that make
            the dynamics fail -- those give a status.
    """
    batch = simulate_batch(structure, isolator, theta, force, fs_hz, substeps=substeps,
                           method=method, x0=x0, v0=v0, z0=z0, record=record,
                           max_abs_dx=max_abs_dx, max_abs_x=max_abs_x, order=order,
                           rtol=rtol, force_degree=force_degree, _single=True)
    return batch[0]


def simulate_batch(structure, isolator, thetas, force, fs_hz, *, substeps=None,
                   method="compiled", x0=None, v0=None, z0=None, record=("x", "v", "a"),
                   max_abs_dx=None, max_abs_x=DEFAULT_MAX_ABS_X, order=3, rtol=1e-10,
                   progress: bool | Callable[[int, int], None] = False,
                   threads: int | None = None, force_degree=None,
                   _single=False) -> SimulationBatch:
    """Simulate many parameter sets (e.g. all walkers of an ensemble) at once.

    Args:
        thetas: (n_sets, n_params) parameter sets (rows in ``isolator.param_names`` order).
        structure: unbatched (shared by every set) or batch shape (n_sets,) (one structure
            per set, e.g. beam parameters sampled too).
        progress: False (default), True (a progress line on stderr) or a callable
            ``progress(done, total)`` called as sets finish (compiled: per chunk of sets).
        threads: threads for the compiled path (default: ``os.cpu_count()``, at most
            n_sets); results do not depend on it.
        Other arguments: as :func:`simulate` (shared by every set).

    Returns:
        :class:`SimulationBatch` with per-set statuses. The compiled path loops over sets
        in numba (chunks of sets on threads, GIL released; deterministic -- each set is
        computed exactly as a single call would).
    """
    iso = _isolator(isolator)
    T = _thetas(iso, thetas, _single)
    n_sets = T.shape[0]
    st = _structure(structure, None if _single else n_sets)
    f = _force(force)
    fs = _positive("fs_hz", fs_hz, "Hz")
    if method not in ("compiled", "reference"):
        raise ParameterError("method", "'compiled' or 'reference'", method)
    if order not in (2, 3, 4) or isinstance(order, bool):
        raise ParameterError("order", "2 (exponential trapezoid), 3 (exponential "
                             "Adams-Moulton 3) or 4 (cubic force input, exponential "
                             "Adams-Moulton 4)", order)
    order = int(order)
    if force_degree is None:
        fdeg = 3
    elif order == 4 and not isinstance(force_degree, bool) and force_degree in (3, 5):
        fdeg = int(force_degree)
    else:
        raise ParameterError("force_degree", "None, or 3 or 5 with order=4 (degree of the "
                             "force polynomial between samples)", force_degree)
    m = 1 if substeps is None else substeps
    if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
        raise ParameterError("substeps", "an integer >= 1 (steps per sample)", substeps)
    m = int(m)
    n = st.n_dof
    nz = iso.n_states
    x0 = _vector("x0", x0, n, "m")
    v0 = _vector("v0", v0, n, "m/s")
    z0 = iso.initial_state() if z0 is None else _vector("z0", z0, nz, "state units")
    z0 = np.asarray(z0, float).reshape(nz)
    rec = _record(record)
    mdx = math.inf if max_abs_dx is None else _positive("max_abs_dx", max_abs_dx, "m",
                                                        allow_inf=True)
    mx = _positive("max_abs_x", max_abs_x, "m", allow_inf=True)
    N = f.size
    t = np.arange(N) / fs
    avec = st.isolator_vector()
    M = np.broadcast_to(st.M, (n_sets, n, n))
    C = np.broadcast_to(st.C, (n_sets, n, n))
    K = np.broadcast_to(st.K, (n_sets, n, n))
    s0 = np.concatenate([x0, v0])
    cb = _progress_callback(progress, n_sets)
    if method == "reference":
        return _run_reference(iso, T, M, C, K, avec, st.drive, f, fs, s0, z0, mx, mdx, rtol,
                              rec, t, cb)
    parts = split_linear(iso)
    kl, cl, lin = linear_parts(iso, parts, T)
    nzl = parts.lin_state_idx.size
    h = 1.0 / (fs * m)
    mats = discretise_sets(M, C, K, avec, st.drive, kl, cl, lin, h, st.batch_shape, order,
                           fdeg)
    core = get_core(parts.kern, parts.tan, parts.n_states, n, parts.events, nzl)
    Tr = np.ascontiguousarray(T[:, parts.rest_param_idx])
    nr = N
    X = np.zeros((n_sets, nr if rec[0] else 0, n))
    V = np.zeros((n_sets, nr if rec[1] else 0, n))
    A = np.zeros((n_sets, nr if rec[2] else 0, n))
    DX = np.zeros((n_sets, N))
    GG = np.zeros((n_sets, N))
    Zr = np.zeros((n_sets, N, parts.n_states))
    ZL = np.zeros((n_sets, N, nzl))
    status = np.zeros(n_sets, np.int64)
    n_valid = np.zeros(n_sets, np.int64)
    steps = np.zeros(n_sets, np.int64)
    s0 = np.concatenate([s0, z0[parts.lin_state_idx]])
    # np.array copies: writable C arrays for every n_sets. (ascontiguousarray of a
    # broadcast view returns the *read-only* view itself when n_sets == 1 -- a size-1 axis
    # counts as contiguous -- and a writable copy otherwise: numba types read-only arrays
    # differently, so the kernel was compiled a second time when n_sets went 1 -> 8.)
    S0 = np.array(np.broadcast_to(s0, (n_sets, s0.size)), dtype=float, order="C")
    Z0 = np.array(np.broadcast_to(z0[parts.rest_state_idx], (n_sets, parts.n_states)),
                  dtype=float, order="C")
    n_thr = _n_threads(threads, n_sets)
    size = -(-n_sets // n_thr)
    if cb is not None:
        size = max(1, min(size, 64))
    chunks = [slice(lo, min(n_sets, lo + size)) for lo in range(0, n_sets, size)]

    def run(sl):
        core(Tr[sl], *(mm[sl] for mm in mats), avec, kl[sl], f, m, h, S0[sl], Z0[sl], mx,
             mdx, order, fdeg, rec[0], rec[1], rec[2], X[sl], V[sl], A[sl], DX[sl], GG[sl],
             Zr[sl], ZL[sl], status[sl], n_valid[sl], steps[sl])
        return sl.stop - sl.start

    if n_thr == 1:
        done = 0
        for sl in chunks:
            done += run(sl)
            if cb is not None:
                cb(done, n_sets)
    else:
        with ThreadPoolExecutor(max_workers=n_thr) as pool:
            done = 0
            for fut in as_completed([pool.submit(run, sl) for sl in chunks]):
                done += fut.result()
                if cb is not None:
                    cb(done, n_sets)
    Z = np.zeros((n_sets, N, nz))
    Z[..., parts.rest_state_idx] = Zr
    Z[..., parts.lin_state_idx] = ZL
    return SimulationBatch(
        t=t, x=X if rec[0] else None, v=V if rec[1] else None, a=A if rec[2] else None,
        dx=DX, G=GG, z=Z, status=status,
        messages=tuple(STATUS_MESSAGES[int(s)] for s in status), steps=steps,
        n_valid=n_valid, method="compiled")


def _n_threads(threads, n_sets):
    if threads is None:
        threads = os.cpu_count() or 1
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
        raise ParameterError("threads", "None or an integer >= 1", threads)
    return int(min(threads, n_sets))


def _progress_callback(progress, total):
    if progress is False or progress is None:
        return None
    if callable(progress):
        return progress
    t0 = time.perf_counter()

    def line(done, tot):
        el = time.perf_counter() - t0
        eta = el / done * (tot - done) if done else math.nan
        end = "\n" if done >= tot else ""
        print(f"\rsimulate_batch: {done}/{tot} sets, {el:.1f} s elapsed, "
              f"~{eta:.1f} s left", end=end, file=sys.stderr, flush=True)

    return line


def _run_reference(iso, T, M, C, K, avec, drive, f, fs, s0, z0, mx, mdx, rtol, rec, t, cb):
    kern, tan = iso.kernel(), iso.tangent_kernel()
    ev = iso.event_kernel() if getattr(iso, "has_events", False) else None
    res = []
    for b in range(T.shape[0]):
        res.append(integrate_reference(M[b], C[b], K[b], avec, drive, kern, tan,
                                       iso.n_states, T[b], f, fs, s0, z0, max_abs_x=mx,
                                       max_abs_dx=mdx, rtol=rtol, events=ev))
        if cb is not None:
            cb(b + 1, T.shape[0])

    def stack(key):
        return np.stack([r[key] for r in res])

    status = np.array([r["status"] for r in res], np.int64)
    return SimulationBatch(
        t=t, x=stack("x") if rec[0] else None, v=stack("v") if rec[1] else None,
        a=stack("a") if rec[2] else None, dx=stack("dx"), G=stack("G"), z=stack("z"),
        status=status, messages=tuple(STATUS_MESSAGES[int(s)] for s in status),
        steps=np.array([r["steps"] for r in res], np.int64),
        n_valid=np.array([r["n_valid"] for r in res], np.int64), method="reference")
