"""The linear structure an isolator is mounted in, as matrices (the linear part of Eq. 7).

``LinearStructure`` is the narrow context shared by the FE model (which builds it), the
time integrators and the equivalent linearisation (which use it): mass, damping and
stiffness matrices of the rig *without the isolator*, plus the two degrees of freedom the
isolator connects. All isolator forces -- the linear k_d and c included -- come from the
isolator's composition of effects, acting on the relative motion

    dx = x[i] - x[j]        (x[j] = 0 when j is None: the isolator sits on rigid ground)

with force +G on DOF i and -G on DOF j, so that for the s.d.o.f. rig
m1 x1'' + G(dx, dv, z) = f1 (paper §4).

Matrices may carry a leading batch shape B: M, C, K of shape B + (n, n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError
from .rigs import SdofRig

__all__ = ["LinearStructure", "sdof_structure"]


@dataclass(frozen=True)
class LinearStructure:
    """Mass M (kg), damping C (N s/m) and stiffness K (N/m) of a rig without its isolator.

    Attributes:
        M, C, K: arrays of shape B + (n, n), symmetric.
        dofs: names of the n degrees of freedom, e.g. ("m1", "w1", "w2", ...).
        isolator: (i, j) -- the isolator's DOFs; j is None for rigid ground.
        drive: index of the DOF the excitation force f1 acts on (m1).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    dofs: tuple[str, ...]
    isolator: tuple[int, int | None]
    drive: int = 0

    def __post_init__(self):
        n = len(self.dofs)
        for name in ("M", "C", "K"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape[-2:] != (n, n):
                raise ParameterError(name, f"an array of shape B + ({n}, {n})", a.shape)
            if not np.all(np.isfinite(a)):
                raise ParameterError(name, "finite entries")
            object.__setattr__(self, name, a)
        i, j = self.isolator
        if not (0 <= i < n) or (j is not None and not (0 <= j < n)) or i == j:
            raise ParameterError("isolator", f"two distinct DOF indices in [0, {n})",
                                 self.isolator)
        if not 0 <= self.drive < n:
            raise ParameterError("drive", f"a DOF index in [0, {n})", self.drive)

    @property
    def n_dof(self) -> int:
        return len(self.dofs)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return np.broadcast_shapes(self.M.shape[:-2], self.C.shape[:-2], self.K.shape[:-2])

    def isolator_vector(self) -> np.ndarray:
        """The vector a with dx = a . x, shape (n,) (the a_j direction of Eq. 7)."""
        a = np.zeros(self.n_dof)
        i, j = self.isolator
        a[i] = 1.0
        if j is not None:
            a[j] = -1.0
        return a


def sdof_structure(rig: SdofRig) -> LinearStructure:
    """m1 over rigid ground: M = [[m1]], C = K = [[0]]; the isolator is all there is."""
    m1 = np.asarray(rig.m1, dtype=float)
    M = m1[..., None, None] * np.ones((1, 1))
    Z = np.zeros_like(M)
    return LinearStructure(M=M, C=Z, K=Z, dofs=("m1",), isolator=(0, None), drive=0)
