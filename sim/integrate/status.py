"""Integer status codes of a time integration (a sampler reads these, never exceptions).

==============  ====  =========================================================================
name            code  meaning
==============  ====  =========================================================================
OK              0     the whole record was integrated
DIVERGED        1     a DOF displacement left ``|x| <= max_abs_x`` or a value became non-finite
MULTIVALUED     2     Eq. 8 regime of Richards & Singh §7: the isolator's static tangent
                      stiffness dG/d(dx) at dv = 0 became negative (the restoring force is no
                      longer single-valued in dx; past |gamma|_m), or |dx| > ``max_abs_dx``
UNSTABLE_STEP   3     the step violates a stability limit of an explicitly treated part:
                      internal states h |dz'/dz| > 1.5 (PECE limits 1.73 AB3/AM3, 2.0
                      AB2/AM2); isolator remainder: the implicit step equation lost its
                      unique solution, or (order 3) h^2 |dG_r/d(dx)| a.M^-1.a > 1
==============  ====  =========================================================================

On any status other than OK the integration stops at the failing sample; every output from
that sample on is zero (never NaN) and ``n_valid`` tells how many samples are valid.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Status", "STATUS_MESSAGES", "status_name"]


class Status(IntEnum):
    """Outcome of a simulation (integer codes, stable across versions)."""

    OK = 0
    DIVERGED = 1
    MULTIVALUED = 2
    UNSTABLE_STEP = 3


STATUS_MESSAGES: dict[int, str] = {
    Status.OK: "ok",
    Status.DIVERGED: "diverged: |x| beyond max_abs_x or a non-finite value",
    Status.MULTIVALUED: "multivalued restoring force: static tangent dG/d(dx) < 0 at dv = 0 "
    "(Eq. 8 beyond |gamma|_m) or |dx| > max_abs_dx",
    Status.UNSTABLE_STEP: "step too long for an explicitly integrated part "
    "(stiff internal state or remainder); increase substeps",
}


def status_name(code: int) -> str:
    """The name (``"OK"``, ``"DIVERGED"`` ...) of an integer status code."""
    return Status(int(code)).name
