"""calib.sampling: emcee ensembles with an adaptive length, MAP starts, convergence checks.

:func:`sample` and :class:`SamplingResult` live in ``sampler``; the stages in ``start``
(seeds, streams, MAP, balls), ``evaluate`` (log-posterior batches over the executor),
``convergence`` (tau, burn-in window, stopping rule), ``backend`` (HDF5 checkpoints),
``lockstep`` (the engine) and ``indep`` (the independence-t move).
Import from here (the private names tests reach are re-exported too, as the flat
module did).
"""

from .sampler import _SERIAL_MAP_S as _SERIAL_MAP_S
from .sampler import (
    IndependenceT,
    MapResult,
    SamplingError,
    SamplingResult,
    find_map,
    indep_template,
    initial_ball,
    laplace_t,
    sample,
    t_mixture,
)
from .sampler import _integrated_time as _integrated_time
from .sampler import _seed_root as _seed_root
from .sampler import _streams as _streams

__all__ = ["IndependenceT", "SamplingError", "MapResult", "SamplingResult", "find_map",
           "indep_template", "initial_ball", "laplace_t", "sample", "t_mixture"]
