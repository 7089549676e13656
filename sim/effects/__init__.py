"""The physical-effects library: restoring-force elements and their composition.

See ``sim.effects.base`` for the interface (numpy and numba faces, kernel signatures) and
``sim.effects.composite`` for ``Isolator`` (``a + b``). ``EFFECTS`` lists every named
effect; ``paper_model()`` is the Eq. 8 model of Richards & Singh.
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
)
from .composite import Isolator
from .linear import LinearSpring, ViscousDamper
from .registry import EFFECTS, get_effect, linear_model, paper_model
from .stiffness import (
    PolynomialStiffness,
    PowerLawStiffness,
    multivalued_displacement,
    single_valued_limit,
)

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
    "Isolator",
    "LinearSpring",
    "ViscousDamper",
    "PowerLawStiffness",
    "PolynomialStiffness",
    "single_valued_limit",
    "multivalued_displacement",
    "EFFECTS",
    "get_effect",
    "paper_model",
    "linear_model",
]
