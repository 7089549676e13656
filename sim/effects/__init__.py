"""The physical-effects library: restoring-force elements and their composition.

See ``sim.effects.base`` for the interface (numpy and numba faces, kernel signatures) and
``sim.effects.composite`` for ``Isolator`` (``a + b``). ``EFFECTS`` lists every named
effect; ``paper_model()`` is the Eq. 8 model of Richards & Singh.

Families (one module each): ``linear`` (LinearSpring k_d, ViscousDamper c; §4),
``stiffness`` (Eq. 8 PowerLawStiffness with |gamma|_m, Eq. 3 PolynomialStiffness),
``damping`` (quadratic, cubic, power-law), ``friction`` (smoothed Coulomb, Berg 1998),
``hysteresis`` (Bouc-Wen), ``viscoelastic`` (Maxwell, Prony series, fractional
Kelvin-Voigt), ``custom`` (a user's callable), ``rig_effects`` (ClampCompliance).
"""

from .base import (
    THETA_CONSTRAINT,
    THETA_NONFINITE,
    THETA_OK,
    THETA_OUT_OF_BOUNDS,
    THETA_STATUS_NAMES,
    Effect,
    Element,
    Param,
    Prior,
    RigEffect,
    no_events,
)
from .composite import Isolator
from .custom import CompiledFallbackWarning, CustomElement
from .damping import CubicDamping, PowerDamping, QuadraticDamping, equivalent_viscous
from .friction import BergFriction, CoulombFriction, berg_branch
from .hysteresis import BoucWen
from .linear import LinearSpring, ViscousDamper
from .registry import EFFECTS, get_effect, linear_model, paper_model
from .rig_effects import ClampCompliance
from .stiffness import (
    PolynomialStiffness,
    PowerLawStiffness,
    equivalent_stiffness,
    multivalued_displacement,
    single_valued_limit,
)
from .viscoelastic import FractionalKelvinVoigt, Maxwell, PronySeries

__all__ = [
    "Prior",
    "Param",
    "Effect",
    "Element",
    "RigEffect",
    "THETA_OK",
    "THETA_NONFINITE",
    "THETA_OUT_OF_BOUNDS",
    "THETA_CONSTRAINT",
    "THETA_STATUS_NAMES",
    "no_events",
    "Isolator",
    "CustomElement",
    "CompiledFallbackWarning",
    "QuadraticDamping",
    "CubicDamping",
    "PowerDamping",
    "equivalent_viscous",
    "CoulombFriction",
    "BergFriction",
    "berg_branch",
    "BoucWen",
    "Maxwell",
    "PronySeries",
    "FractionalKelvinVoigt",
    "ClampCompliance",
    "LinearSpring",
    "ViscousDamper",
    "PowerLawStiffness",
    "PolynomialStiffness",
    "single_valued_limit",
    "multivalued_displacement",
    "equivalent_stiffness",
    "EFFECTS",
    "get_effect",
    "paper_model",
    "linear_model",
]
