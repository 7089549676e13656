"""isocal.calib: simulators as likelihoods, posteriors, diagnostics, reports, CLI.

``calib`` imports ``sim``; ``sim`` never imports ``calib``. The names below are the public
API, loaded on first use (the samplers and likelihoods pull in numba, emcee and arviz):

>>> from calib import CalibrationProblem, calibrate, diagnose     # doctest: +SKIP
>>> result = calibrate(CalibrationProblem("sdof-isolator-1", "paper"), "out")  # doctest: +SKIP
"""

from __future__ import annotations

import importlib

#: public name -> (module, attribute) (imported on first attribute access, PEP 562)
_LAZY: dict[str, tuple[str, str]] = {
    # calibration: a data set + a model spec -> posterior.nc, summary.json, report.html
    **{n: ("calib.problem", n) for n in (
        "calibrate", "CalibrationProblem", "CalibrationResult", "load_dataset")},
    # the discrepancy loop: which effect the data ask for
    **{n: ("calib.discrepancy.loop", n) for n in ("diagnose", "Diagnosis")},
    # model specs (built-in and TOML)
    **{n: ("calib.models", n) for n in (
        "ModelSpec", "FreeParam", "BUILTIN_MODELS", "builtin_spec", "load_model_spec",
        "resolve_model")},
    # likelihood kinds and the default choice of a data set
    "LIKELIHOOD_KINDS": ("calib.likelihood.factory", "KINDS"),
    "default_likelihood": ("calib.likelihood.factory", "default_kind"),
    # results: arviz InferenceData in netCDF
    "load_posterior": ("calib.results", "load"),
    "save_posterior": ("calib.results", "save"),
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name == "__version__":
        from sim import __version__

        value = __version__
    elif name in _LAZY:
        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
    else:
        raise AttributeError(f"module 'calib' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
