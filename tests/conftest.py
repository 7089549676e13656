"""Test-suite configuration.

The suite runs on small machines (CI: 2 cores). Multi-threaded BLAS makes the many small
linear-algebra calls of the tests 10-20x slower there, so BLAS is limited to one thread
before numpy is first imported. Plots use the non-interactive Agg backend.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MPLBACKEND", "Agg")
