"""Component test: the isolator force for an *imposed* relative displacement dx(t).

The non-resonant (component) test of an isolator drives dx directly and measures G; this
is the forward model for it. The input model (both methods):

* dx samples at fs_hz are joined by a C^2 cubic spline (``scipy.interpolate.CubicSpline``,
  not-a-knot ends) and the velocity is its *analytic derivative* dv(t) = d(dx)/dt -- a
  smooth, third-order-accurate velocity for band-limited signals, unlike the piecewise
  constant slope of a linear interpolant;
* or, when ``dv`` is supplied (e.g. a measured velocity), a cubic Hermite interpolant
  through (dx_k, dv_k) -- dx(t) and dv(t) then honour both at every sample.

Stateless isolators: G_k = G(dx_k, dv_k) exactly (no integration). With internal states z
the state equations z' = zdot(dx(t), dv(t), z) are integrated along the interpolant:
compiled, classical RK4 with ``substeps`` steps per sample (stable for h |dz'/dz| < 2.78;
UNSTABLE_STEP above 2.5, checked by finite differences every 16 steps); reference,
``solve_ivp`` (DOP853, rtol 1e-10) per piece of a sample interval between velocity
reversals (the events applied at each piece's start). Event kernels (friction memory)
run after every step. Compiled: a sample interval containing a velocity reversal (a zero
of the interpolant's quadratic dv, found in closed form) is split there, the substeps
shared in proportion to the pieces (at least one each), and the event kernel also runs at
the reversal with the new direction -- hysteresis and friction laws have a kink in |dv|
there, which RK4 stepped over only to O(h^2). Measured 2026-12-13 (band-limited random
dx, 16-200 Hz at 512 Hz): Bouc-Wen max |G error| / max |G| vs the reference 5.6e-5 at 4
substeps (2.8e-4 without the split); Berg friction self-convergence 2.5e-6 at 4 substeps
(1.6e-3 without). The batch core does not store the states, and the force at a sample
shares its kernel call with the next interval's first RK4 stage.
Closed-form elements (compiled, ``path_kernels=True``, the default): an element of a
standard Isolator with a *path kernel* (``sim.effects.base``; Berg friction) is evaluated
by it along the monotone pieces of the same interpolant, split at the same reversal
points (``_path_nodes``, once per motion), and only the other elements' states are
integrated by RK4; the kernels' forces and static tangents are added before the status
checks. Elements of an Isolator act in parallel (each kernel sees (dx, dv) and its own
states only), which is what makes the split exact; any other composition integrates
everything. Measured 2026-12-13 (32-s 512-Hz run, one pinned core): Berg force 0.155 ms
per set vs 33.7 ms by RK4; agreement with the reference 3.4e-7 of max |F_f| (rtol 1e-10;
5e-10 at rtol 1e-13), RK4 converging to it at 4th order.
MULTIVALUED (static tangent dG/d(dx) < 0 at dv = 0, or |dx| > max_abs_dx) and DIVERGED
(non-finite force or state) stop the record as in :func:`sim.integrate.simulate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from ..errors import ParameterError
from ..jit import cached_closure, cached_njit
from ._component_paths import _no_paths, _path_nodes, _segments, _Split, _split
from .api import _force, _isolator, _positive, _thetas, _vector
from .status import STATUS_MESSAGES, Status

__all__ = ["ComponentSimulation", "simulate_component", "component_force_batch"]

_OK, _DIV, _MV, _UNST = (int(s) for s in (Status.OK, Status.DIVERGED, Status.MULTIVALUED,
                                          Status.UNSTABLE_STEP))
_RK4_LIMIT = 2.5
_CHECK_EVERY = 16
_CORES: dict = {}
_BATCHES: dict = {}


@dataclass(frozen=True)
class ComponentSimulation:
    """Isolator force under an imposed motion (N samples, n_z states; SI).

    Attributes:
        t: (N,) s; dx: (N,) m (the input); dv: (N,) m/s (spline derivative or input);
        G: (N,) force (N); z: (N, n_z) states; status, message, n_valid, steps, method:
        as :class:`sim.integrate.Simulation`.
    """

    t: np.ndarray
    dx: np.ndarray
    dv: np.ndarray
    G: np.ndarray
    z: np.ndarray
    status: int
    message: str
    n_valid: int
    steps: int
    method: str

    @property
    def ok(self) -> bool:
        return self.status == Status.OK


def _stepping(iso, substeps, z0, max_abs_dx):
    """Checked (substeps, n_states, z0, |dx| bound) shared by the single and batched
    component simulations."""
    m = 4 if substeps is None else substeps
    if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
        raise ParameterError("substeps", "an integer >= 1 (steps per sample)", substeps)
    nz = iso.n_states
    z0 = iso.initial_state() if z0 is None else _vector("z0", z0, nz, "state units")
    z0 = np.ascontiguousarray(np.asarray(z0, float).reshape(nz))
    mdx = math.inf if max_abs_dx is None else _positive("max_abs_dx", max_abs_dx, "m",
                                                        allow_inf=True)
    return m, nz, z0, mdx


def simulate_component(isolator, theta, dx, fs_hz, *, dv=None, substeps=None,
                       method="compiled", z0=None, max_abs_dx=None,
                       rtol=1e-10, path_kernels=True) -> ComponentSimulation:
    """Force of ``isolator`` for the imposed relative displacement ``dx`` (component test).

    Args:
        isolator: ``sim.effects`` Element or Isolator.
        theta: (n_params,) parameters in ``isolator.param_names`` order (SI).
        dx: (N,) imposed relative displacement (m) at fs_hz.
        fs_hz: sample rate (Hz).
        dv: optional (N,) relative velocity (m/s); default: derivative of the cubic spline
            through dx (module docstring).
        substeps: RK4 steps per sample for the states (compiled; default 4).
        method: "compiled" or "reference".
        z0: (n_states,) initial states (default ``isolator.initial_state()``).
        max_abs_dx: |dx| bound (m) beyond which the record is MULTIVALUED (default none).
        rtol: reference tolerance.
        path_kernels: compiled: elements with a closed-form path kernel (Berg friction)
            are evaluated by it, the others integrated (False: RK4 for all).

    Returns:
        :class:`ComponentSimulation`.
    """
    iso = _isolator(isolator)
    th = _thetas(iso, theta, True)[0]
    x = _force_like("dx", dx)
    fs = _positive("fs_hz", fs_hz, "Hz")
    if method not in ("compiled", "reference"):
        raise ParameterError("method", "'compiled' or 'reference'", method)
    m, nz, z0, mdx = _stepping(iso, substeps, z0, max_abs_dx)
    N = x.size
    t = np.arange(N) / fs
    if dv is None:
        pp = CubicSpline(t, x, bc_type="not-a-knot")
    else:
        v = _force_like("dv", dv)
        if v.size != N:
            raise ParameterError("dv", f"the same length as dx ({N})", v.size)
        pp = CubicHermiteSpline(t, x, v)
    v = pp(t, 1)
    coef = np.ascontiguousarray(pp.c.T)  # (N-1, 4): c3 s^3 + c2 s^2 + c1 s + c0, s = t-t_k
    kern, tan = iso.kernel(), iso.tangent_kernel()
    ev = iso.event_kernel() if getattr(iso, "has_events", False) else None
    G = np.zeros(N)
    Z = np.zeros((N, nz))
    if method == "compiled":
        sp = _split(iso, path_kernels)
        core = _core_for(sp, store=True)
        Fp, KTp = np.zeros(N), np.zeros(N)
        if sp.paths is not None:
            zp = z0.copy()
            sp.paths(th, *_path_nodes(x, coef, 1.0 / fs), zp, Fp, KTp, Z, True)
        Zr = np.zeros((N, max(sp.nz, 1)))
        status, n_valid, steps = core(th[sp.pcols], x, v, coef, 1.0 / fs, int(m),
                                      np.ascontiguousarray(z0[sp.zcols]), mdx, G, Zr,
                                      Fp, KTp)
        Z[:, sp.zcols] = Zr[:, :sp.nz]
        Z[int(n_valid):] = 0.0
    else:
        status, n_valid, steps = _reference(kern, tan, ev, nz, th, x, v, pp, t, z0, mdx,
                                            rtol, G, Z)
    status, n_valid = int(status), int(n_valid)
    xo = x.copy()
    vo = v.copy()
    xo[n_valid:] = 0.0
    vo[n_valid:] = 0.0
    return ComponentSimulation(t=t, dx=xo, dv=vo, G=G, z=Z, status=status,
                               message=STATUS_MESSAGES[status], n_valid=n_valid,
                               steps=int(steps), method=method)


def component_force_batch(isolator, thetas, dx, dv, fs_hz, *, substeps=None, z0=None,
                          max_abs_dx=None, path_kernels=True
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched compiled :func:`simulate_component`: many parameter sets, one motion.

    The same compiled per-set loop (RK4 states along the cubic Hermite interpolant of
    (dx, dv), the MULTIVALUED / DIVERGED / UNSTABLE_STEP checks) run over the rows of
    ``thetas`` in a numba ``prange`` loop, without the per-set Python overhead and without
    storing the states; row j of the result equals ``simulate_component(isolator,
    thetas[j], dx, fs_hz, dv=dv, ...).G`` (zeros from the first invalid sample on).

    Args:
        isolator: ``sim.effects`` Element or Isolator.
        thetas: (n_sets, n_params) parameter sets in ``isolator.param_names`` order (SI).
        dx: (N,) relative displacement (m); dv: (N,) relative velocity (m/s), required
            (e.g. the spectral derivative of a band-limited dx).
        fs_hz: sample rate (Hz); substeps: RK4 steps per sample (default 4);
        z0: (n_states,) initial states (default ``isolator.initial_state()``);
        max_abs_dx: |dx| bound (m) beyond which a set is MULTIVALUED;
        path_kernels: closed-form path kernels where elements have one (module doc).

    Returns:
        (G (n_sets, N) N, status (n_sets,) int ``Status`` codes, n_valid (n_sets,)).
    """
    iso = _isolator(isolator)
    th = _thetas(iso, thetas, False)
    x = _force_like("dx", dx)
    v = _force_like("dv", dv)
    if v.size != x.size:
        raise ParameterError("dv", f"the same length as dx ({x.size})", v.size)
    fs = _positive("fs_hz", fs_hz, "Hz")
    m, nz, z0, mdx = _stepping(iso, substeps, z0, max_abs_dx)
    N = x.size
    t = np.arange(N) / fs
    coef = np.ascontiguousarray(CubicHermiteSpline(t, x, v).c.T)
    sp = _split(iso, path_kernels)
    key = (sp.kern, sp.tan, sp.nz, sp.ev, sp.paths, nz)
    batch = _BATCHES.get(key)
    if batch is None:
        batch = _BATCHES[key] = _make_batch(_core_for(sp, store=False), sp.nz, sp.paths,
                                            nz)
    n_sets = th.shape[0]
    G = np.zeros((n_sets, N))
    status = np.zeros(n_sets, dtype=np.int64)
    n_valid = np.zeros(n_sets, dtype=np.int64)
    px, pdir, pk = _path_nodes(x, coef, 1.0 / fs) if sp.paths is not None else \
        (np.zeros(1), np.zeros(1), np.zeros(1, dtype=np.int64))
    batch(np.ascontiguousarray(th[:, sp.pcols]), th, x, v, coef, 1.0 / fs, int(m),
          np.ascontiguousarray(z0[sp.zcols]), z0, mdx, px, pdir, pk, G, status, n_valid)
    return G, status, n_valid


def _core_for(sp: _Split, store: bool):
    key = (sp.kern, sp.tan, sp.nz, sp.ev, sp.paths is not None, store)
    core = _CORES.get(key)
    if core is None:
        core = _CORES[key] = _make_core(sp.kern, sp.tan, sp.nz, sp.ev, store=store,
                                        offsets=sp.paths is not None)
    return core


def _make_batch(core, nz, paths, nz_full):
    nzb = max(nz, 1)
    nzf = max(nz_full, 1)
    has_path = paths is not None
    pf = paths if has_path else _no_paths

    @cached_closure("component_batch", parallel=True, error_model="numpy")
    def batch(th_rest, th_full, x, v, coef, dt, m, z0r, z0f, max_dx, px, pdir, pk, G,
              status, n_valid):
        N = x.shape[0]
        Z = np.zeros((1, nzb))  # unused: the core does not store the states
        for j in prange(th_rest.shape[0]):
            if has_path:
                Fp = np.zeros(N)
                KTp = np.zeros(N)
                pf(th_full[j], px, pdir, pk, z0f.copy(), Fp, KTp, np.zeros((1, nzf)),
                   False)
            else:
                Fp = np.zeros(1)
                KTp = np.zeros(1)
            s, nv, _ = core(th_rest[j], x, v, coef, dt, m, z0r, max_dx, G[j], Z, Fp, KTp)
            status[j] = s
            n_valid[j] = nv
            for k in range(nv, N):
                G[j, k] = 0.0

    return batch


def _force_like(name, value):
    try:
        return _force(value)
    except ParameterError as exc:
        raise ParameterError(name, exc.expected.replace("(N)", "").replace("in N", ""),
                             exc.got) from None


def _make_core(kern, tan, nz, events, store=True, offsets=False):
    """Compiled per-set loop. ``store``: keep the states in Z (the batch does not, so it
    needs no (N, n_z) scratch per set). ``offsets``: add the path kernels' force Fp[k]
    and static tangent KTp[k] before the status checks (otherwise Fp, KTp are unused).
    The 4 RK4 stages are written out (no per-stage branches), and the force at a
    sample is evaluated together with the first RK4 stage of the next interval -- the
    same (dx_k, dv_k, z_k), so one kernel call serves both."""
    nzb = max(nz, 1)
    has_ev = events is not None
    ev = events if has_ev else _no_event

    @cached_closure("component_core", error_model="numpy")
    def run(theta, x, v, coef, dt, m, z0, max_dx, G, Z, Fp, KTp):
        N = x.shape[0]
        z = np.zeros(nzb)
        zt = np.zeros(nzb)
        zd = np.zeros(nzb)
        k1 = np.zeros(nzb)
        k2 = np.zeros(nzb)
        k3 = np.zeros(nzb)
        zscale = np.zeros(nzb)
        for i in range(nz):
            z[i] = z0[i]
            zscale[i] = max(abs(z0[i]), 1e-300)
        steps = 0
        have_k1 = False  # k1 holds zdot(x[k-1], v[k-1], z) from the force evaluation
        bnd = np.zeros(4)
        for k in range(N):
            if k > 0 and nz > 0:
                c3 = coef[k - 1, 0]
                c2 = coef[k - 1, 1]
                c1 = coef[k - 1, 2]
                c0 = coef[k - 1, 3]
                nseg = _segments(3.0 * c3, 2.0 * c2, c1, dt, bnd)
                for g in range(nseg):
                    a0 = bnd[g]
                    L = bnd[g + 1] - a0
                    ms = m if nseg == 1 else max(1, int(math.ceil(m * L / dt - 1e-9)))
                    h = L / ms
                    hh = 0.5 * h
                    h6 = h / 6.0
                    for j in range(ms):
                        s0 = a0 + j * h
                        if not (g == 0 and j == 0 and have_k1 and c0 == x[k - 1]
                                and c1 == v[k - 1]):
                            kern(theta, ((c3 * s0 + c2) * s0 + c1) * s0 + c0,
                                 (3.0 * c3 * s0 + 2.0 * c2) * s0 + c1, z, k1)
                        s = s0 + hh
                        xs = ((c3 * s + c2) * s + c1) * s + c0
                        vs = (3.0 * c3 * s + 2.0 * c2) * s + c1
                        for i in range(nz):
                            zt[i] = z[i] + hh * k1[i]
                        kern(theta, xs, vs, zt, k2)
                        for i in range(nz):
                            zt[i] = z[i] + hh * k2[i]
                        kern(theta, xs, vs, zt, k3)
                        if steps % _CHECK_EVERY == 0:
                            xs0 = ((c3 * s0 + c2) * s0 + c1) * s0 + c0
                            vs0 = (3.0 * c3 * s0 + 2.0 * c2) * s0 + c1
                            for i in range(nz):
                                zscale[i] = max(zscale[i], abs(z[i]))
                            for i in range(nz):
                                for q in range(nz):
                                    zt[q] = z[q]
                                eps = 1.5e-8 * zscale[i]
                                zt[i] = z[i] + eps
                                kern(theta, xs0, vs0, zt, zd)
                                lam = (zd[i] - k1[i]) / eps
                                if not (h * abs(lam) <= _RK4_LIMIT):
                                    return _UNST, k, steps
                        s = s0 + h
                        xs = ((c3 * s + c2) * s + c1) * s + c0
                        vs = (3.0 * c3 * s + 2.0 * c2) * s + c1
                        for i in range(nz):
                            zt[i] = z[i] + h * k3[i]
                        kern(theta, xs, vs, zt, zd)
                        for i in range(nz):
                            z[i] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + zd[i])
                        steps += 1
                        if has_ev:
                            ev(theta, xs, vs, z)
                    if has_ev and g < nseg - 1:
                        # a velocity reversal at bnd[g+1]: the memory (e.g. the reversal
                        # force) is set there, with the direction of the next segment
                        s = bnd[g + 1]
                        sp = s + 0.5 * (bnd[g + 2] - s)
                        ev(theta, ((c3 * s + c2) * s + c1) * s + c0,
                           (3.0 * c3 * sp + 2.0 * c2) * sp + c1, z)
            g = kern(theta, x[k], v[k], z, k1)
            have_k1 = True
            kt, ct = tan(theta, x[k], 0.0, z)
            if offsets:
                g += Fp[k]
                kt += KTp[k]
            bad = not (math.isfinite(g) and math.isfinite(kt))
            for i in range(nz):
                if not math.isfinite(z[i]):
                    bad = True
            if bad:
                return _DIV, k, steps
            if kt < 0.0 or abs(x[k]) > max_dx:
                return _MV, k, steps
            G[k] = g
            if store:
                for i in range(nz):
                    Z[k, i] = z[i]
        return _OK, N, steps

    return run


@cached_njit
def _no_event(theta, dx, dv, z):
    return False


def _reference(kern, tan, ev, nz, theta, x, v, pp, t, z0, max_dx, rtol, G, Z):
    zb = np.zeros(max(nz, 1))
    zd = np.zeros(max(nz, 1))
    dpp = pp.derivative()
    N = x.size

    def rhs(tt, z):
        zb[:nz] = z
        kern(theta, float(pp(tt)), float(dpp(tt)), zb, zd)
        return zd[:nz].copy()

    z = z0.copy()
    steps = 0
    run_max = np.maximum(np.abs(z0), 1e-6 * max(float(np.max(np.abs(x))), 1e-300))
    bnd = np.zeros(4)
    for k in range(N):
        if k > 0 and nz:
            # pieces between the interpolant's velocity reversals (the kink of |dv|), the
            # memory events applied at each piece's start with its direction
            c3, c2, c1, c0 = pp.c[:, k - 1]
            dt = t[k] - t[k - 1]
            nseg = _segments(3.0 * c3, 2.0 * c2, c1, dt, bnd)
            for g in range(nseg):
                a, b = bnd[g], bnd[g + 1]
                if ev is not None:
                    sm = 0.5 * (a + b)
                    zb[:nz] = z
                    if ev(theta, float(((c3 * a + c2) * a + c1) * a + c0),
                          float((3.0 * c3 * sm + 2.0 * c2) * sm + c1), zb):
                        z = zb[:nz].copy()
                sol = solve_ivp(rhs, (t[k - 1] + a, t[k - 1] + b), z, method="DOP853",
                                rtol=rtol, atol=1e-3 * rtol * run_max)
                steps += len(sol.t) - 1
                if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
                    return _DIV, k, steps
                z = sol.y[:, -1].copy()
            if ev is not None:
                zb[:nz] = z
                if ev(theta, float(x[k]), float(v[k]), zb):
                    z = zb[:nz].copy()
            np.maximum(run_max, np.abs(z), out=run_max)
        zb[:nz] = z
        g = kern(theta, float(x[k]), float(v[k]), zb, zd)
        kt = tan(theta, float(x[k]), 0.0, zb)[0]
        if not (math.isfinite(g) and math.isfinite(kt)):
            return _DIV, k, steps
        if kt < 0.0 or abs(x[k]) > max_dx:
            return _MV, k, steps
        G[k] = g
        Z[k] = z
    return _OK, N, steps
