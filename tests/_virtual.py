"""Virtual-rig data sets of the hidden-effect plans for tests (one helper, shared).

``studies/plans/hidden_<name>.toml`` with the first run's levels and duration, the seed
and the integration rate replaced, simulated by ``sim.virtual_rig.simulate_plan`` into
``<tmp>/<name>-<seed>``. Import as ``from _virtual import ...`` (pytest puts ``tests/``,
the directory of the root conftest.py, on ``sys.path``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

PLANS = Path(__file__).resolve().parents[1] / "studies" / "plans"

__all__ = ["PLANS", "hidden_plan", "simulate_hidden", "make_dataset", "loop_dataset"]


def hidden_plan(name: str, *, seed: int, levels, duration: float, oversample: int) -> Plan:
    """The plan hidden_<name> with ``seed``, first-run ``levels`` (N r.m.s.) and
    ``duration`` (s), integrated at ``oversample`` x the sample rate."""
    doc = tomllib.loads((PLANS / f"hidden_{name}.toml").read_text())
    doc["seed"] = seed
    doc["runs"][0]["levels"] = list(levels)
    doc["runs"][0]["duration_s"] = duration
    doc.setdefault("simulation", {})["oversample"] = oversample
    return Plan.from_dict(doc)


def simulate_hidden(tmp, name: str, *, seed: int, levels, duration: float,
                    oversample: int):
    """Simulate :func:`hidden_plan` into ``<tmp>/<name>-<seed>``: (dataset, plan, path)."""
    plan = hidden_plan(name, seed=seed, levels=levels, duration=duration,
                       oversample=oversample)
    out = Path(tmp) / f"{name}-{seed}"
    ds, _ = simulate_plan(plan, out)
    return ds, plan, out


def make_dataset(tmp, name="none", *, levels=(0.3, 1.0, 2.0), duration=8.0, seed=3,
                 oversample=8):
    """A short data set for the restoring-force likelihood tests: (dataset, plan).

    A fixed oversample 8 (fast, deterministic): with 4 (the virtual rig's former default)
    the rig's own integration error near resonance at 2 N is visible in the equation
    error, whose noise there is ~80 dB below the force (c biased by ~9 sd on 32-s data).
    """
    ds, plan, _ = simulate_hidden(tmp, name, seed=seed, levels=levels, duration=duration,
                                  oversample=oversample)
    return ds, plan


def loop_dataset(tmp, name, seed, levels=(0.1, 0.6, 2.0), duration=16.0):
    """A data set for the discrepancy-loop tests: (its directory, the true parameters).

    Integration at 16 x the sample rate: the plans' 4 leaves a first-order-hold error that
    the restoring-force likelihood resolves (c biased by ~0.1 %, many sd).
    """
    _, plan, out = simulate_hidden(tmp, name, seed=seed, levels=levels, duration=duration,
                                   oversample=16)
    return out, plan.source["isolator"]["params"]


def random_motion(n, seed, fs=512.0, rms=2e-5):
    """Band-limited (16-200 Hz) random dx (m) at ``fs`` and its spectral velocity (m/s):
    many velocity reversals fall inside sample intervals, as in the restoring-force
    likelihood's data."""
    import numpy as np

    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, 1 / fs)
    X = np.fft.rfft(rng.standard_normal(n))
    X[(f < 16) | (f > 200)] = 0
    dx = np.fft.irfft(X, n)
    dx *= rms / dx.std()
    dv = np.fft.irfft(2j * np.pi * f * np.fft.rfft(dx), n)
    return dx, dv
