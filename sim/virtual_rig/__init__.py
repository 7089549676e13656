"""The virtual test rig: a TOML plan -> a complete isolator-dataset/1 data set + truth.json.

``isocal rig simulate PLAN.toml --out DATASET``; Python: ``simulate_plan(plan, out_dir)``.
The plan format is documented in docs/rig-plan.md (schema: :mod:`sim.virtual_rig.plan`),
the simulation chain in :mod:`sim.virtual_rig.runner`.
"""

from ._chain import ChainPlan, SensorChain
from .plan import (
    EXCITATION_TYPES,
    PLAN_FORMAT,
    ModelOptions,
    Plan,
    RunPlan,
    SimulationOptions,
    load_plan,
)
from .runner import (
    TRUTH_FORMAT,
    build_model,
    linear_modes,
    run_seeds,
    simulate_plan,
    truth_path_for,
)

__all__ = [
    "PLAN_FORMAT",
    "TRUTH_FORMAT",
    "EXCITATION_TYPES",
    "Plan",
    "RunPlan",
    "ModelOptions",
    "SimulationOptions",
    "ChainPlan",
    "SensorChain",
    "load_plan",
    "simulate_plan",
    "build_model",
    "linear_modes",
    "run_seeds",
    "truth_path_for",
]
