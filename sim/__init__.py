"""isocal.sim: forward physics of rubber-isolator test rigs (Richards & Singh).

Pure functions and small frozen dataclasses; everything vectorised over parameter sets.
``sim`` never imports ``calib``. The names below are the public API; the heavy ones
(numba kernels behind effects, integration, the virtual rig) load on first use:

>>> from sim import SdofRig, linear_model, BergFriction       # doctest: +SKIP
>>> iso = linear_model() + BergFriction()                       # doctest: +SKIP
"""

from __future__ import annotations

import importlib

from .errors import DatasetFormatError, IntegrationError, IsocalError, ParameterError
from .rigs import PARAMETER_UNITS, MdofRig, SdofRig

#: public name -> module that defines it (imported on first attribute access, PEP 562)
_LAZY: dict[str, str] = {
    # data sets (isolator-dataset/1)
    **dict.fromkeys(("read_dataset", "write_dataset", "rig_from_dataset", "Dataset"),
                    "sim.dataset"),
    # isolator models: the composite, the two built-ins, the effect classes
    **dict.fromkeys((
        "Isolator", "linear_model", "paper_model", "get_effect", "EFFECTS", "Param", "Prior",
        "Element", "CustomElement", "LinearSpring", "ViscousDamper", "PowerLawStiffness",
        "PolynomialStiffness", "QuadraticDamping", "CubicDamping", "PowerDamping",
        "CoulombFriction", "BergFriction", "BoucWen", "Maxwell", "PronySeries",
        "FractionalKelvinVoigt", "ClampCompliance"), "sim.effects"),
    # time integration of a rig or of a component test
    **dict.fromkeys(("simulate", "simulate_batch", "simulate_component", "Simulation"),
                    "sim.integrate"),
    # the virtual rig: a plan TOML -> a complete data set + truth.json
    **dict.fromkeys(("simulate_plan", "load_plan", "Plan"), "sim.virtual_rig"),
}

__all__ = [
    "__version__",
    "IsocalError",
    "DatasetFormatError",
    "ParameterError",
    "IntegrationError",
    "PARAMETER_UNITS",
    "MdofRig",
    "SdofRig",
    *_LAZY,
]


def _version() -> str:
    """The installed distribution's version (``0+unknown`` in an uninstalled tree)."""
    from importlib import metadata

    try:
        return metadata.version("isocal")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def __getattr__(name: str):
    if name == "__version__":  # lazy too: importlib.metadata costs ~0.1 s
        value = globals()["__version__"] = _version()
        return value
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
