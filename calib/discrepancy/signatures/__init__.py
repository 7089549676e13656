"""Signatures of missing physics: what the data (and a calibrated model's misfit) point to.

Each function returns a small frozen dataclass with the numbers, a *significance* (a
z-score: an estimate over its standard error, |z| > ``z_crit`` = 3 by default means
significant), a ``family`` (a key of :data:`calib.discrepancy.term_search.FAMILY_EFFECTS`,
``"boundary"`` for a rig effect, or None) and a one-line physical ``reading``.

Standard errors of per-run quantities come from a *bootstrap over blocks*: each run is cut
into ``n_blocks`` contiguous blocks, the quantity is computed per block and its standard
error is std / sqrt(n_blocks) (blocks much longer than the correlation time are nearly
independent). With a calibrated model (``G_model``: its force along each run's measured
motion, comparable with G -- linear part on dx, dv, non-linear part band-windowed, as
:func:`calib.discrepancy.term_search.model_force` returns it), signatures are of the
*misfit* measured - model; without one, of the data themselves.

Noise-dominated runs. Errors in the reconstructed dx (accelerometer noise integrated
twice) bias the apparent stiffness, more at low levels and near the band edges; the
signatures that regress on dx (amplitude trend, asymmetry, frequency dependence) leave out
runs with ``RestoringForce.noise_ratio`` = sigma_dx / x_rms above ``max_noise_ratio``
(default 5 %, as the term search) -- reconstruct with ``band_hz="auto"`` to keep more.

Signatures and their physics:

* :func:`amplitude_trend` -- k_eq, c_eq (per-run least squares of G on dx, dv) against the
  r.m.s. amplitude (§4, Table 2: f_n falls with level). Equivalent (statistical)
  linearisation: cubic damping c3 v^3 -> c_eq = c + 3 c3 sigma_v^2 (rises); Coulomb
  friction F_c sign(v) -> c_eq = c + sqrt(2/pi) F_c / sigma_v (falls, stiffness unchanged);
  softening Eq. 8 -> k_eq falls, c_eq flat; rate-independent hysteresis (Bouc-Wen, Berg)
  -> k_eq falls (the hysteretic spring saturates) while the added damping falls too.
* :func:`loop_energy` -- energy dissipated per cycle E = closed integral of G dx of sine
  runs, fitted as E ~ X^p f^q: viscous p = 2, q = 1; Coulomb friction p = 1, q = 0;
  structural/hysteretic q = 0; cubic damping p = 4, q = 3.
* :func:`harmonic_content` -- harmonics 2..n of the (residual) force of sine runs: odd
  orders from symmetric non-linearities, even orders only from asymmetric ones.
* :func:`sweep_jump` -- up/down stepped-sine FRFs (§4-5): a peak displaced between the
  sweep directions (jump) means softening (down peak lower) or hardening.
* :func:`asymmetry` -- tension/compression asymmetry: the even part of G(dx), as the
  coefficient of dx^2 in the misfit.
* :func:`frequency_dependence` -- the complex stiffness misfit dk*(f) = H1(dx -> r) from
  random runs: k' rising with frequency is the Maxwell (viscoelastic) signature; k''
  falling relative to the model's c w is rate-independent damping.
* :func:`mode_selective_misfit` -- m.d.o.f.: per-mode frequency misfits; an isolator error
  shifts every mode in proportion to the isolator's share of its modal strain energy
  (2 df_r / f_r = e_r dk/k), so a misfit that this one-parameter law cannot explain -- one
  mode off while the others fit, independent of level -- is a boundary (rig) effect such as
  clamp compliance (§6), not the isolator.
"""


from __future__ import annotations

from ._common import Z_CRIT
from .amplitude import AmplitudeTrend, LoopEnergy, amplitude_trend, loop_energy
from .asymmetry import Asymmetry, asymmetry
from .frequency import FrequencyDependence, frequency_dependence
from .harmonics import HarmonicContent, SweepJump, harmonic_content, sweep_jump
from .modal import ModeSelectiveMisfit, isolator_energy_fractions, mode_selective_misfit

__all__ = [
    "Z_CRIT",
    "AmplitudeTrend",
    "LoopEnergy",
    "HarmonicContent",
    "SweepJump",
    "Asymmetry",
    "FrequencyDependence",
    "ModeSelectiveMisfit",
    "amplitude_trend",
    "loop_energy",
    "harmonic_content",
    "sweep_jump",
    "asymmetry",
    "frequency_dependence",
    "mode_selective_misfit",
    "isolator_energy_fractions",
    "summarize",
]


# ---------------------------------------------------------------------------------------
def summarize(signatures) -> list[str]:
    """Readings of the significant signatures, most significant first (one line each)."""
    sig = [s for s in signatures if s.significant]
    sig.sort(key=lambda s: -s.significance)
    return [f"[{type(s).__name__}, z = {s.significance:.1f}] {s.reading}" for s in sig]
