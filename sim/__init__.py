"""isocal.sim: forward physics of rubber-isolator test rigs (Richards & Singh).

Pure functions and small frozen dataclasses; everything vectorised over parameter sets.
``sim`` never imports ``calib``.
"""

from .errors import DatasetFormatError, IntegrationError, IsocalError, ParameterError
from .rigs import PARAMETER_UNITS, MdofRig, SdofRig

__all__ = [
    "IsocalError",
    "DatasetFormatError",
    "ParameterError",
    "IntegrationError",
    "PARAMETER_UNITS",
    "MdofRig",
    "SdofRig",
]
