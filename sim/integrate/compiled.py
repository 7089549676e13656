"""Compiled (numba) integrator of Eq. 7 with any composition of isolator effects.

Scheme (per step h = 1 / (fs_hz * substeps)):

* the linear structure plus the isolator's linear elements are advanced *exactly* by the
  discrete state-space matrices of :mod:`sim.integrate.discrete` (matrix exponential; the
  piecewise-linear force is exact) -- no stability limit from stiff k_d or from the beam's
  high (rotational) modes, unlike the explicit RKF45 of the paper (§7);
* the isolator's non-linear remainder r = G - k_lin dx - c_lin dv (the composite's
  ``remainder_kernel``: every element but LinearSpring / ViscousDamper) is an input to that
  exact map, interpolated over the step by the quadratic through r_{k-1}, r_k, r_{k+1}
  (``order=3``, exponential Adams-Moulton 3, global error O(h^3)) or the line through
  r_k, r_{k+1} (``order=2``, exponential trapezoid: A-stable, no energy drift, O(h^2)).
  The implicit equation for r_{k+1} (a scalar, since the isolator acts along one vector)
  is solved by one Newton step from a quadratic extrapolation, with the tangent kernel.
  For ``order=3`` the step is UNSTABLE_STEP when h^2 |dG_r/d(dx)| a.M^-1.a > 1 (the
  AM3 rule's growth for stiff hardening remainders, ~0.013 (w_r h)^4 per step, is no
  longer negligible there);
* ``order=4``: the force is the cubic through the four samples u_{i-1} .. u_{i+2} around
  each sample interval [t_i, t_{i+1}] (one-sided at the ends: u_0 .. u_3 on the first
  interval, u_{N-4} .. u_{N-1} on the last; interpolation error O(h^4) on every interval,
  the one-sided ones only with a larger constant, so the global order stays 4; records of
  N < 4 samples fall back to the first-order hold), integrated exactly through the
  4-block exponential of :mod:`sim.integrate.discrete` (with substeps the same cubic is
  re-expanded on every substep). ``force_degree=5``: the quintic through the 6 samples
  u_{i-2} .. u_{i+3} instead (one-sided at the ends; N < 6 -> first-order hold), input
  error O(h^6) -- the cubic's error constant (its step integral is off by
  11/720 h^5 u'''') is ~20x that of the Richardson-extrapolated first-order hold, so with
  the cubic the input, not the remainder, can dominate. The remainder is interpolated by
  the cubic through r_{k-2}, r_{k-1}, r_k, r_{k+1} (exponential Adams-Moulton 4, O(h^4));
  r_{k+1} by one Newton step from the cubic extrapolation 4 r_k - 6 r_{k-1} + 4 r_{k-2}
  - r_{k-3} (quadratic while only 3 values exist). Start-up (and after an event): trapezoid on
  the 1st step, AM3 on the 2nd, AM4 from the 3rd (their local errors are a one-off
  O(h^3) term, negligible from rest, where r and its first derivatives vanish). States
  z stay at AB3/AM3 PECE (order 3; the target of order 4 is stateless Eq. 8). Measured:
  linear s.d.o.f. under a sum of sines, error / 14-16 per step halving (order 3: / 4,
  its first-order-hold input). A remainder that is only C^1 in time -- Eq. 8's
  -gamma dx |dx| (alpha = 2) has a jump of d^2 r/dt^2 at every zero crossing of dx --
  adds an O(h^3) term per crossing (the interpolant straddles the kink) with a small
  constant: measured ratios 12-13 at coarse steps falling towards 8 at fine ones
  (alpha = 3: 14-16). UNSTABLE_STEP when h^2 dG_r/d(dx) a.M^-1.a > 0.5 for hardening
  (``AM4_STEP_LIMIT``) or < -1 for softening remainders (as AM3). Derivation (as for AM3): linear
  test problem, one DOF, the linear part k_lin = m w0^2 exact and the remainder a
  hardening spring m w_r^2 through the rule; the spectral radius rho of the step's
  companion matrix gives the spurious growth rho - 1 per step. Pure remainder (w0 = 0):
  AM3 ~0.020 (w_r h)^4, AM4 ~0.011 (w_r h)^6 -- AM4 grows less than AM3 for every
  w_r h <= 1 while w0 h <= 1. For w0 h in (1, 20] (a stiff linear part near the step's
  Nyquist rate) AM4 grows more: the worst growth over w0 h at the AM3 limit w_r h = 1 is
  0.111 per step for AM3 but 0.169 for AM4 (undamped; 0.050 / 0.108 at 2 % damping), and
  at (w_r h)^2 = 0.5 it is 0.088 (0.027) -- below AM3's budget, hence 0.5 (w_r h <= 0.71).
  Softening remainders (w_r^2 < 0, w_r < w0: else MULTIVALUED) damp instead: the worst
  growth over w0 h in (0, 20], |w_r h| <= 1 is 0.019 per step for AM4, 0.036 for AM3,
  so AM4 keeps AM3's limit 1 there (Eq. 8 with gamma > 0 at fs = 256 Hz reaches 0.55);
* internal states z (hysteresis, relaxation) are integrated alongside by the AB3/AM3
  predictor-corrector in PECE mode (order 3; stable for h |dz'/dz| < 1.73);
* elements with discrete events (``event_kernel``) update z after every step; when one
  fires, the remainder is re-evaluated and the multistep history restarts.

Each step costs one force-kernel and one tangent-kernel call for stateless isolators (two
force-kernel calls with states). The static tangent from the same call gives the
MULTIVALUED check (dG/d(dx) at dv = 0, Richards & Singh §7, Eq. 8).

Batches loop over parameter sets in compiled code (``nogil``: the API runs chunks of sets on
threads); every set writes only its own slice and the arithmetic is the same as a single
call, so results are deterministic and identical to a loop of single calls. (A serial
driver on Python threads compiles ~3x faster than a ``parallel=True`` prange driver.)
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from .._jit import cached_njit, load_generated
from .status import Status

__all__ = ["get_core", "Z_STIFFNESS_LIMIT", "Z_CHECK_EVERY", "NEWTON_MIN_DENOMINATOR",
           "AM3_STEP_LIMIT", "AM4_STEP_LIMIT"]

#: h |dz'/dz| above this flags UNSTABLE_STEP (PECE AB3/AM3 real stability limit is 1.728).
Z_STIFFNESS_LIMIT = 1.5
#: the state stiffness is estimated by finite differences every this many steps.
Z_CHECK_EVERY = 16
#: the implicit remainder equation 1 - dR/dr must stay above this (else UNSTABLE_STEP).
NEWTON_MIN_DENOMINATOR = 0.5

_OK = int(Status.OK)
_DIV = int(Status.DIVERGED)
_MV = int(Status.MULTIVALUED)
_UNST = int(Status.UNSTABLE_STEP)

#: step test of the remainder's interpolation rule: UNSTABLE_STEP when
#: h^2 |dG_r/d(dx)| a.M^-1.a exceeds this (AM3, order 3, and AM4 for softening remainders;
#: AM4, order 4, for hardening ones, dG_r/d(dx) > 0: module doc).
AM3_STEP_LIMIT = 1.0
AM4_STEP_LIMIT = 0.5

#: (3, 4, 4) monomial coefficients (rows 1, sigma, sigma^2, sigma^3) of the cubic through
#: 4 force samples (columns) at sigma = -c, 1 - c, 2 - c, 3 - c for c = 0, 1, 2 (c: the
#: interval's position in its stencil; 1 = centred, 0 = first interval, 2 = last one)
_FCUB = np.ascontiguousarray(np.stack([
    np.linalg.inv(np.vander(np.arange(4.0) - c, 4, increasing=True)) for c in range(3)]))
#: (5, 6, 6) the same for the quintic through 6 samples (``force_degree=5``; c = 2 centred)
_FQUI = np.ascontiguousarray(np.stack([
    np.linalg.inv(np.vander(np.arange(6.0) - c, 6, increasing=True)) for c in range(5)]))
#: binomial coefficients C(q, p) (re-expanding the force polynomial on a substep)
_BINOM = np.array([[math.comb(q, p) for p in range(6)] for q in range(6)], dtype=float)

_CORES: dict = {}


@cached_njit
def _no_event(theta, dx, dv, z):
    return False


def get_core(kern, tan, n_states: int, n_dof: int, events=None, n_lin_states: int = 0):
    """The compiled batch driver for one isolator composition and DOF count (cached).

    Args:
        kern, tan: the isolator's remainder force and tangent kernels (full theta, z).
        n_states, n_dof: compile-time constants of the driver (fixed-length loops that
            LLVM unrolls and vectorises).
        events: the event kernel ``ev(theta, dx, dv, z) -> bool`` or None (no events).
        n_lin_states: linear internal states carried in the exact part (s = [x, v, z_lin]);
            only whether it is > 0 is a compile-time constant (one core serves every count).
    """
    key = (kern, tan, int(n_states), int(n_dof), events, int(n_lin_states) > 0)
    core = _CORES.get(key)
    if core is None:
        core = _make_core(kern, tan, int(n_states), int(n_dof), events, int(n_lin_states))
        _CORES[key] = core
    return core


#: fast-math flags that keep IEEE NaN/inf semantics (the status checks rely on them):
#: fused multiply-add and reassociation (vectorised dot products). Deterministic for a
#: given build; batch and single calls run the same machine code.
_FASTMATH = {"contract", "reassoc", "nsz", "arcp"}


def _make_core(kern, tan, n_states, n_dof, events, n_lin):
    """Generate the driver module for one composition (``_core_template.py`` with its
    compile-time constants) and load it through the on-disk kernel cache."""
    has_ev = events is not None
    consts = {
        "has_ev": has_ev, "nz": n_states, "n": n_dof, "has_lin": n_lin > 0,
        "S_const": 2 * n_dof, "nzb": max(n_states, 1), "has_z": n_states > 0,
        "zlim": Z_STIFFNESS_LIMIT, "zevery": Z_CHECK_EVERY, "dmin": NEWTON_MIN_DENOMINATOR,
        "lim3": AM3_STEP_LIMIT, "lim4": AM4_STEP_LIMIT, "_OK": _OK, "_DIV": _DIV,
        "_MV": _MV, "_UNST": _UNST, "_FASTMATH": set(_FASTMATH)}
    refs = {"kern": kern, "tan": tan, "ev": events if has_ev else _no_event,
            "_FCUB": _FCUB, "_FQUI": _FQUI, "_BINOM": _BINOM}
    head = "".join(f"{k} = {v!r}\n" for k, v in consts.items() if k != "_FASTMATH")
    head += f"_FASTMATH = {{{', '.join(repr(f) for f in sorted(_FASTMATH))}}}\n"
    src = ("import math\n\nimport numpy as np\n\nfrom sim._jit import cached_njit\n\n"
           + head + "\n\n" + _template_body())
    return load_generated("integrator_core", src, refs).run_batch


@functools.cache
def _template_body() -> str:
    text = (Path(__file__).parent / "_core_template.py").read_text(encoding="utf-8")
    return text.split("# --- body ---\n", 1)[1]
