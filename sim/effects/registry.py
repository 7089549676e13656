"""The registry of named effects (``EFFECTS``) and the paper's standard compositions.

Adding an element type: write its class in its family's module and add one line here.
"""

from __future__ import annotations

from ..errors import ParameterError
from .base import Effect
from .composite import Isolator
from .damping import CubicDamping, PowerDamping, QuadraticDamping
from .friction import BergFriction, CoulombFriction
from .hysteresis import BoucWen
from .linear import LinearSpring, ViscousDamper
from .rig_effects import ClampCompliance
from .stiffness import PolynomialStiffness, PowerLawStiffness
from .viscoelastic import FractionalKelvinVoigt, Maxwell, PronySeries

__all__ = ["EFFECTS", "get_effect", "paper_model", "linear_model"]

#: registry key -> effect class (force elements and rig effects), in listing order.
EFFECTS: dict[str, type[Effect]] = {
    cls.name: cls
    for cls in (
        LinearSpring,
        ViscousDamper,
        PowerLawStiffness,
        PolynomialStiffness,
        QuadraticDamping,
        CubicDamping,
        PowerDamping,
        CoulombFriction,
        BergFriction,
        BoucWen,
        Maxwell,
        PronySeries,
        FractionalKelvinVoigt,
        ClampCompliance,
    )
}


def get_effect(name: str, **config) -> Effect:
    """An instance of the effect registered as ``name`` (``config``: constructor options).

    Raises ``ParameterError`` listing the valid names when ``name`` is unknown.
    """
    try:
        cls = EFFECTS[name]
    except (KeyError, TypeError):
        raise ParameterError("effect", "one of " + ", ".join(EFFECTS), name) from None
    return cls(**config)


def paper_model() -> Isolator:
    """Richards & Singh §7: LinearSpring + ViscousDamper + PowerLawStiffness (Eq. 8).

    theta = (k_d N/m, c N s/m, alpha 1, gamma N/m^alpha).
    """
    return LinearSpring() + ViscousDamper() + PowerLawStiffness()


def linear_model() -> Isolator:
    """The quasi-linear model of §4-6: LinearSpring + ViscousDamper, theta = (k_d, c)."""
    return LinearSpring() + ViscousDamper()
