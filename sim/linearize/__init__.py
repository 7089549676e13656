"""Statistical (Gaussian) equivalent linearisation of an isolator under random force.

The paper's random tests (Richards & Singh §4-5: white force over 0-1024 Hz at given r.m.s.
levels, Tables 2-3) measure *effective* natural frequencies and damping ratios that drop
with level because the isolator softens (Eq. 8). This module predicts them without time
simulation, in microseconds per parameter set and level.

Method (Caughey 1963; Atalik & Utku 1976; Roberts & Spanos, "Random Vibration and
Statistical Linearization", 1990, ch. 5). The isolator force G(dx, dv) is replaced by
k_eq dx + c_eq dv minimising E[(G - k_eq dx - c_eq dv)^2] for a zero-mean stationary
Gaussian response. Then dx and dv are independent and

    k_eq = E[dx G] / sigma_dx^2,   c_eq = E[dv G] / sigma_dv^2       (Stein's lemma:
    = E[dG/d dx], E[dG/d dv] for differentiable G).

For Eq. 8, G = k_d dx - gamma dx |dx|^(alpha-1) (+ c dv), this is
k_eq = k_d - gamma 2^((alpha+1)/2) Gamma(alpha/2 + 1) / sqrt(pi) sigma_dx^(alpha-1)
(alpha = 2: k_d - 2 sqrt(2/pi) gamma sigma; alpha = 3: k_d - 3 gamma sigma^2). The
variances follow from the linearised rig, sigma^2 = int_band G0 |H(f)|^2 df with the flat
one-sided force PSD G0 = level_rms^2 / (f_hi - f_lo), and the two are solved
self-consistently by fixed-point iteration. Element by element:

* LinearSpring, ViscousDamper: exact (k_d, c).
* Stateless non-linear elements (PowerLawStiffness, PolynomialStiffness, non-linear
  damping, CoulombFriction, CustomElement): expectations by a split Gauss-Hermite rule
  over their numpy ``force`` (:mod:`sim.linearize.quadrature`), exact for piecewise
  polynomial laws with a kink at 0 (so |dx|^alpha and friction F sign(dv) are fine).
* Linear elements with internal states (Maxwell, PronySeries, FractionalKelvinVoigt in
  its Prony realisation -- the model the integrator solves): their state equations join
  the rig's state-space model, so k*(w) enters the FRF exactly
  (:mod:`sim.linearize.spectral`). ``k_eq``/``c_eq`` report the memoryless part only;
  ``k_static`` adds their static stiffness.
* BoucWen: Wen's statistical linearisation (Y.-K. Wen, "Equivalent linearization for
  hysteretic systems under random excitation", J. Appl. Mech. 47, 1980, 150-154): the
  state equation becomes q' = C_e dv + K_e q with C_e = E[d q'/d dv], K_e = E[d q'/d q]
  over the jointly Gaussian (dv, q) (closed form for n = 1, a conditional-expectation
  quadrature for any n >= 1, :func:`sim.linearize.quadrature.wen_coefficients`), iterated
  with sigma_q and E[dv q] from the state-space model. The element then acts as the
  complex stiffness k_bw C_e i w / (i w - K_e): it is not part of ``k_eq``/``c_eq``;
  the result carries (``bw_k``, ``bw_c_e``, ``bw_k_e``) and
  ``EquivalentLinear.hysteretic_stiffness(f_hz)`` evaluates it.
* Other non-linear elements with internal states (BergFriction): not supported, a
  ParameterError says so (use the time simulation, :func:`sim.integrate.simulate`).
  :func:`supports` / :func:`unsupported_reason` answer this for an element, element class
  or isolator (:mod:`sim.linearize.support`, the same classification the solver uses).

Variances are computed in closed form from the eigen-decomposition of the state matrix
(partial fractions of |H|^2 integrated over the band): no frequency grid, exact for any
band and damping up to rounding (the only assumption is distinct eigenvalues). In the
iteration only the isolator's (k, c) change, a rank-one update of the state matrix, so
m.d.o.f. poles are updated by a secular equation instead of a new eigen-decomposition.

Cost (benchmarks/bench_linearize.py, per parameter set and level, 5 levels): ~15 us
(numpy) or ~3 us (``engine="compiled"``, numba, s.d.o.f. with a stateless isolator) for
the s.d.o.f. rig, ~90 us for the paper's 4-DOF reduced m.d.o.f. model -- 10^3 to 10^4
times less than simulating the paper's 192 s random test and fitting its H1.

Limits of validity (read before trusting a prediction):

1. *Gaussianity.* The method is exact for linear systems and asymptotically exact for
   weak non-linearity. A softening law (Eq. 8 with gamma > 0) makes the true response
   heavier-tailed than Gaussian and a hardening one lighter; the predicted r.m.s. and
   f_n are then biased at second order in the non-linearity. ``residual_ratio``
   (r.m.s. linearisation residual / r.m.s. equivalent force under the Gaussian measure)
   is a cheap indicator: at the Table 2 levels with a 2.5 Hz Eq. 8 shift (residual_ratio
   <= 0.06) the predicted f_n agree with simulated H1 + modal-fit values within 0.1 Hz
   (tests/integration/test_linearize_vs_simulation.py). Damping is predicted less well:
   the H1 peak of a softening rig is broadened by its amplitude-dependent stiffness,
   so the simulated test's zeta exceeds the predicted one (7.6 % vs 7.3 % at the top
   level there) -- part of the Delta zeta of Table 2 may be this, not non-linear damping.
2. *Friction and hysteresis.* Dry friction with a friction force comparable to the
   isolator's elastic force r.m.s. makes the response strongly non-Gaussian (stick-slip:
   kurtosis of dx well above 3). Statistical linearisation turns friction into pure
   damping (c_eq = F_c sqrt(2/pi) / sigma_dv, no stiffness change), while the best
   linear approximation a random test measures (H1 + modal fit) also shifts in
   frequency: for F_c = 0.2 N on the Table 2 rig (zeta 2 %, 884 mN r.m.s.) the simulated
   test's f_n is ~0.8 Hz below the predicted one (residual_ratio 0.37, kurtosis of dx
   ~4.4; tests/integration/test_linearize_vs_simulation.py). Use
   ``EquivalentLinear.reliable()`` (residual_ratio < 0.1) to screen such sets; note that
   residual_ratio measures the memoryless elements only. Hysteresis by Wen's method is
   good for moderate hysteresis (Bouc-Wen with half of the stiffness hysteretic and a
   0.25 Hz shift: f_n within 0.1 Hz and sigma_dx within 5 % of the simulation) and
   degrades as the loops saturate (a 1.6 Hz shift is predicted 0.35 Hz too small).
   Berg friction is not handled.
3. *Multi-valued laws.* Eq. 8 with gamma > 0 is single-valued only for
   |dx| < x* (``sim.effects.multivalued_displacement``); a Gaussian response always has
   tails beyond x*. Sets whose tangent stiffness vanishes within ``multivalued_sigmas``
   (default 5) standard deviations are flagged MULTIVALUED (a simulation of them would
   likely fail, paper §7 |gamma|_m).
4. *Zero mean.* The response is assumed zero-mean: laws with an even part (e.g. the
   k2 dx^2 term of a PolynomialStiffness) produce a mean force that would shift the
   operating point; it is ignored (it enters only ``residual_ratio``).
5. *Self-consistency* can fail for strong softening (the fixed-point map stops being a
   contraction when the non-linear share of k_eq exceeds ~2/3): the set gets status
   NOT_CONVERGED or NON_PHYSICAL (k_eq <= 0), never an exception.
"""

from .core import equivalent_linearization
from .quadrature import gaussian_moments, split_gauss_hermite
from .result import LIN_STATUS_MESSAGES, EquivalentLinear, LinStatus
from .spectral import band_variance
from .support import supports, unsupported_reason

__all__ = [
    "equivalent_linearization",
    "EquivalentLinear",
    "LinStatus",
    "LIN_STATUS_MESSAGES",
    "split_gauss_hermite",
    "gaussian_moments",
    "band_variance",
    "supports",
    "unsupported_reason",
]
