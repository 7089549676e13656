"""Rig effects: physics that changes the structure instead of adding an isolator force.

:class:`ClampCompliance` -- the m.d.o.f. beam of Fig. 1(b) is clamped to massive supports,
but §6 finds the measured natural frequencies lower than the clamped-clamped model
predicts, "possibly due to compliance in the physical boundary conditions (4a-d)". This
effect replaces the two ideal clamps' rotational restraint by rotational springs
k_r0 = k_rL = k_r (N m/rad), keeping the translational restraint rigid. k_r -> inf
recovers the clamped-clamped beam, k_r -> 0 the pinned-pinned beam.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..rigs import MdofRig
from .base import Param, Prior, RigEffect

__all__ = ["ClampCompliance"]


class ClampCompliance(RigEffect):
    """Rotational clamp springs of the m.d.o.f. rig: k_r0 = k_rL = k_r (§6, Eq. 4a-d).

    Parameter ``k_r`` (N m/rad), bounds [0, inf] (inf: ideal clamp), default 5e4
    N m/rad (~65 EI/L for the paper's aluminium beam, EI ~ 510 N m^2, L = 0.67 m: a
    few-percent drop of the first beam frequency), prior log-uniform(1e2, 1e7).
    """

    name = "clamp_compliance"
    equation = ("k_r0 = k_rL = k_r: rotational springs at the beam clamps "
                "(Richards & Singh §6, compliance of boundary conditions 4a-d)")
    params = (Param("k_r", "N m/rad", "rotational stiffness of each beam clamp", 5.0e4,
                    (0.0, math.inf), Prior("log-uniform", (1.0e2, 1.0e7)), allow_inf=True),)

    def apply(self, rig, theta=None):
        """Return ``rig`` with k_r0 = k_rL = k_r; theta (..., 1) (None: default).

        A batch of theta gives a batched rig (k_r0, k_rL arrays of shape B).
        """
        if not isinstance(rig, MdofRig):
            raise ParameterError("rig", "an MdofRig (clamp compliance acts on the beam "
                                 "supports of the m.d.o.f. rig)", type(rig).__name__)
        theta = self.default_theta() if theta is None else theta
        self.check_theta(theta)
        k_r = self._cols(theta)[0]
        k_r = float(k_r) if np.ndim(k_r) == 0 else k_r
        return rig.replace(k_r0=k_r, k_rL=k_r)
