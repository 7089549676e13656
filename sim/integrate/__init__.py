"""Time integration of the rigs (Eq. 7) with any composition of isolator effects.

``simulate`` / ``simulate_batch`` (rig + isolator, force input) and ``simulate_component``
(imposed relative displacement); a fast compiled path (numba, exact exponential
integration of the linear part) and a scipy reference. See :mod:`sim.integrate.api`.
"""

from .api import DEFAULT_MAX_ABS_X, Simulation, SimulationBatch, simulate, simulate_batch
from .component import ComponentSimulation, simulate_component
from .status import STATUS_MESSAGES, Status, status_name

__all__ = [
    "simulate",
    "simulate_batch",
    "simulate_component",
    "ComponentSimulation",
    "Simulation",
    "SimulationBatch",
    "Status",
    "STATUS_MESSAGES",
    "status_name",
    "DEFAULT_MAX_ABS_X",
]
