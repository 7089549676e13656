"""What the loop reports besides the ranking: coverage notes and SINDy probabilities.

Split from :mod:`calib.discrepancy.loop` (re-exported there): :func:`coverage_notes`,
what the data cannot tell apart from what they cover, and
:func:`sindy_probabilities`, the term search's inclusion probability per effect.
"""

from __future__ import annotations

import numpy as np

from .builder import rf_runs
from .fitting import ModelFit

__all__ = ["coverage_notes", "sindy_probabilities"]


def coverage_notes(spec, span, candidates) -> list:
    """What the data cannot tell apart, from what they cover: ``span`` (lowest, highest)
    declared drive frequency (Hz) of the runs used, or None.

    At one drive frequency a linear element beyond the spring and dashpot (Maxwell,
    Prony series, fractional Kelvin-Voigt: complex stiffness K(w)) acts as the stiffness
    Re K(w) and the damping Im K(w) / w only, which a free k_d and c absorb exactly; such
    data can neither show nor rule out a frequency dependence, and the loop's finding
    "nothing significant" is then no evidence against one."""
    from sim.effects.linear import LinearSpring, ViscousDamper

    if span is None or span[0] != span[1]:
        return []
    iso = spec.isolator
    ks, cs = iso.linear_indices()
    names, free = iso.param_names, set(spec.free_names)
    if not (any(names[i] in free for i in ks) and any(names[i] in free for i in cs)):
        return []
    rate = [c.name for c in candidates if getattr(c.effect, "linear", False)
            and type(c.effect) not in (LinearSpring, ViscousDamper)]
    if not rate:
        return []
    return [f"every run drives at {span[0]:g} Hz: there a linear rate-dependent element "
            f"({', '.join(rate)}) is a stiffness and a damping only, which k_d and c "
            "absorb, so these data can neither show nor rule out a frequency dependence "
            "of the isolator (test at several frequencies)"]


def sindy_probabilities(builder, fit: ModelFit) -> dict:
    """Inclusion probability per registry effect from the SINDy term search
    (:func:`calib.discrepancy.term_search.term_search`) on the restoring forces of the
    random runs (or of every run when there are none: :func:`.builder.rf_runs`), with the
    calibrated model ``fit`` as baseline: ``{effect: P}``.
    Requires run data and a model without free rig parameters. The term search is the
    default stability selection (docs/term-search.md); it refuses fixed-sine records."""
    from sim.measure.restoring_force import restoring_force_from_run

    from .term_search import term_search

    ds = builder.dataset
    rf = [restoring_force_from_run(ds, r, m1=builder.options.get("m1")) for r in rf_runs(ds)]
    spec = fit.spec
    vals = {**dict(spec.fixed_isolator), **fit.theta_map}
    theta = np.array([vals[n] for n in spec.isolator.param_names])
    ts = term_search(rf, isolator=spec.isolator, theta=theta)
    out: dict = {}
    for t in ts.ranked:
        for e in t.effects:
            out[e] = max(out.get(e, 0.0), float(t.inclusion_probability))
    return out
