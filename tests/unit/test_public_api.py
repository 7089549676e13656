"""The public API: every name of ``sim.__all__`` and ``calib.__all__`` imports and is the
object its defining module holds; ``import sim, calib`` stays light (lazy, PEP 562);
``__version__`` and ``isocal --version`` report the installed distribution's version."""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

import calib
import sim

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}


def _installed_version() -> str:
    try:
        return metadata.version("isocal")
    except metadata.PackageNotFoundError:
        return "0+unknown"


@pytest.mark.parametrize("pkg", [sim, calib], ids=["sim", "calib"])
def test_every_public_name_imports(pkg):
    assert len(pkg.__all__) == len(set(pkg.__all__))
    ns: dict = {}
    exec(f"from {pkg.__name__} import *", ns)  # the star import users write
    missing = [n for n in pkg.__all__ if n not in ns or ns[n] is None]
    assert not missing, missing
    assert set(pkg.__all__) <= set(dir(pkg))


@pytest.mark.parametrize("pkg", [sim, calib], ids=["sim", "calib"])
def test_lazy_names_are_the_defining_modules_objects(pkg):
    for name, where in pkg._LAZY.items():
        module, attr = (where, name) if isinstance(where, str) else where
        assert getattr(pkg, name) is getattr(importlib.import_module(module), attr), name


def test_names_users_reach_for():
    # the README's Python example and the list: data, rigs, effects, simulate,
    # virtual rig; calibrate, diagnose, model specs, results
    for n in ("read_dataset", "SdofRig", "MdofRig", "linear_model", "paper_model",
              "BergFriction", "Maxwell", "simulate", "simulate_plan"):
        assert n in sim.__all__, n
    for n in ("calibrate", "CalibrationProblem", "diagnose", "ModelSpec", "resolve_model",
              "load_posterior"):
        assert n in calib.__all__, n
    iso = sim.linear_model() + sim.BergFriction()
    assert isinstance(iso, sim.Isolator)
    assert [type(e).__name__ for e in iso.elements] == [
        "LinearSpring", "ViscousDamper", "BergFriction"]


@pytest.mark.parametrize("pkg", ["sim", "calib"])
def test_unknown_names_raise_attribute_error(pkg):
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = importlib.import_module(pkg).no_such_name


def test_import_sim_and_calib_stays_light():
    # numba kernels, emcee and arviz load on first use only
    code = ("import sys, sim, calib; print(' '.join(sorted(m for m in sys.modules if "
            "m.split('.')[0] in ('numba', 'emcee', 'arviz', 'h5py', 'scipy') or "
            "m.startswith(('sim.effects', 'sim.integrate', 'sim.virtual_rig', "
            "'calib.problem', 'calib.sampling', 'calib.discrepancy')))))")
    out = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True,
                         text=True, check=True, cwd=ROOT)
    assert out.stdout.split() == []


def test_version_is_the_distributions():
    assert sim.__version__ == calib.__version__ == _installed_version()


def test_version_falls_back_when_not_installed(monkeypatch):
    def missing(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "version", missing)
    assert sim._version() == "0+unknown"


def test_isocal_version_prints_the_version():
    cmds = [[sys.executable, "-m", "calib", "--version"]]
    if shutil.which("isocal"):
        cmds.append(["isocal", "--version"])
    for cmd in cmds:
        out = subprocess.run(cmd, env=ENV, capture_output=True, text=True, cwd=ROOT)
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip() == f"isocal {_installed_version()}"


def test_license_file():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License")
    assert "Copyright (c) 2026 the isocal developers" in text
