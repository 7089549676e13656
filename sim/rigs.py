"""The two test rigs of Richards & Singh as small frozen dataclasses.

* :class:`SdofRig` -- m1 on the isolator over a rigid base (paper §4, Fig. 2(c, d)).
* :class:`MdofRig` -- m1 hung from a flexible beam through the isolator, with a rigid mass
  m2 (and its rotary inertia I2) fixed to the beam (paper §2, §5, Fig. 1; Eq. 1-2, 5-6).

Every numeric field may be a float or an ndarray: arrays broadcast against each other and
form a *batch* of parameter sets (all walkers of an ensemble at once). Fields are validated
in ``__post_init__``; :meth:`replace` changes parameters by their flat names, which are the
names the CLI (``--set k_d=81000``) and the calibration layer use.

Flat parameter names and SI units (``PARAMETER_UNITS``):

=========  ==========  ==================================================================
name       unit        meaning
=========  ==========  ==================================================================
k_d        N/m         effective (linear) dynamic stiffness of the isolator
eta        1           isolator loss factor: complex stiffness k_d (1 + i eta)
c          N s/m       isolator viscous damping: complex stiffness k_d + i omega c
m1         kg          isolated mass
m2         kg          rigid mass fixed to the beam (mdof)
I2         kg m^2      rotary inertia of m2 about the beam's neutral axis (mdof)
a          m           isolator location along the beam (mdof)
a2         m           location of m2 along the beam (mdof)
L          m           beam length
width      m           beam width
thickness  m           beam thickness
E          Pa          beam Young's modulus
rho        kg/m^3      beam density
zeta_beam  1           modal damping ratio of the bare beam (proportional damping)
k_t0       N/m         translational support spring at y = 0 (inf: rigid)
k_r0       N m/rad     rotational support spring at y = 0 (inf: rigid)
k_tL       N/m         translational support spring at y = L
k_rL       N m/rad     rotational support spring at y = L
=========  ==========  ==================================================================
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ._validate import as_param
from .errors import ParameterError

__all__ = [
    "PARAMETER_UNITS",
    "BOUNDARY_SUPPORTS",
    "SdofRig",
    "MdofRig",
    "cylinder_rotary_inertia",
]

PARAMETER_UNITS: dict[str, str] = {
    "k_d": "N/m",
    "eta": "1",
    "c": "N s/m",
    "m1": "kg",
    "m2": "kg",
    "I2": "kg m^2",
    "a": "m",
    "a2": "m",
    "L": "m",
    "width": "m",
    "thickness": "m",
    "E": "Pa",
    "rho": "kg/m^3",
    "zeta_beam": "1",
    "k_t0": "N/m",
    "k_r0": "N m/rad",
    "k_tL": "N/m",
    "k_rL": "N m/rad",
}

INF = math.inf

#: (k_t, k_r) of each ideal end condition; springs given explicitly override these.
BOUNDARY_SUPPORTS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "clamped-clamped": ((INF, INF), (INF, INF)),
    "pinned-pinned": ((INF, 0.0), (INF, 0.0)),
    "clamped-free": ((INF, INF), (0.0, 0.0)),
    "clamped-pinned": ((INF, INF), (INF, 0.0)),
    "free-free": ((0.0, 0.0), (0.0, 0.0)),
}


def cylinder_rotary_inertia(mass_kg: float, radius_m: float, height_m: float) -> float:
    """Rotary inertia I2 (kg m^2) of a solid cylinder standing on the beam (paper §6).

    I2 = m2 (3 r^2 + h^2)/12 + m2 (h/2)^2 = m2 (3 r^2 + 4 h^2)/12: about the axis through
    its base, which sits on the beam's neutral axis.
    """
    m = as_param("m2", mass_kg, unit="kg")
    r = as_param("radius_m", radius_m, unit="m")
    h = as_param("height_m", height_m, unit="m")
    return m * (3.0 * r**2 + 4.0 * h**2) / 12.0


class _Rig:
    """Shared behaviour: replace by flat name, batch shape, parameter listing."""

    def replace(self, **params):
        """Return a copy with parameters changed by their flat names (see module doc)."""
        names = self.parameter_names()
        for k in params:
            if k not in names:
                raise ParameterError(k, "one of " + ", ".join(names))
        return dataclasses.replace(self, **params)

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls) if f.name in PARAMETER_UNITS)

    def parameters(self) -> dict[str, float | np.ndarray]:
        """The flat parameters of this rig, ``{name: value}`` (SI units)."""
        return {n: getattr(self, n) for n in self.parameter_names()}

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return np.broadcast_shapes(*(np.shape(v) for v in self.parameters().values()))


@dataclass(frozen=True)
class SdofRig(_Rig):
    """m1 (kg) on an isolator of stiffness k_d (N/m) and damping c (N s/m) over a rigid base.

    ``eta`` (loss factor) adds hysteretic damping: the isolator's complex stiffness is
    k_d (1 + i eta) + i omega c.
    """

    m1: float | np.ndarray
    k_d: float | np.ndarray
    c: float | np.ndarray = 0.0
    eta: float | np.ndarray = 0.0

    def __post_init__(self):
        object.__setattr__(self, "m1", as_param("m1", self.m1, unit="kg"))
        object.__setattr__(self, "k_d", as_param("k_d", self.k_d, unit="N/m"))
        object.__setattr__(self, "c", as_param("c", self.c, unit="N s/m", allow_zero=True))
        object.__setattr__(self, "eta", as_param("eta", self.eta, allow_zero=True))


@dataclass(frozen=True)
class MdofRig(_Rig):
    """The m.d.o.f. rig of Fig. 1(b): beam + m2 (+I2) + isolator at y = a + m1.

    The beam's ends are set by ``boundary`` (one of ``BOUNDARY_SUPPORTS``); the support
    springs ``k_t0, k_r0, k_tL, k_rL`` default to the ideal values of that boundary
    (``inf`` rigid, ``0`` free) and may be set finite to model clamp compliance (§6).
    """

    L: float | np.ndarray
    width: float | np.ndarray
    thickness: float | np.ndarray
    E: float | np.ndarray
    rho: float | np.ndarray
    m1: float | np.ndarray
    k_d: float | np.ndarray
    m2: float | np.ndarray = 0.0
    I2: float | np.ndarray = 0.0
    a: float | np.ndarray | None = None
    a2: float | np.ndarray | None = None
    c: float | np.ndarray = 0.0
    eta: float | np.ndarray = 0.0
    zeta_beam: float | np.ndarray = 0.0
    boundary: str = "clamped-clamped"
    k_t0: float | np.ndarray | None = None
    k_r0: float | np.ndarray | None = None
    k_tL: float | np.ndarray | None = None
    k_rL: float | np.ndarray | None = None
    meta: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        s = object.__setattr__
        if self.boundary not in BOUNDARY_SUPPORTS:
            raise ParameterError("boundary", "one of " + ", ".join(BOUNDARY_SUPPORTS),
                                 self.boundary)
        for n, u in (("L", "m"), ("width", "m"), ("thickness", "m"), ("E", "Pa"),
                     ("rho", "kg/m^3"), ("m1", "kg"), ("k_d", "N/m")):
            s(self, n, as_param(n, getattr(self, n), unit=u))
        for n, u in (("m2", "kg"), ("I2", "kg m^2"), ("c", "N s/m"), ("eta", "1"),
                     ("zeta_beam", "1")):
            s(self, n, as_param(n, getattr(self, n), unit=u, allow_zero=True))
        (kt0, kr0), (ktL, krL) = BOUNDARY_SUPPORTS[self.boundary]
        for n, default, u in (("k_t0", kt0, "N/m"), ("k_r0", kr0, "N m/rad"),
                              ("k_tL", ktL, "N/m"), ("k_rL", krL, "N m/rad")):
            v = default if getattr(self, n) is None else getattr(self, n)
            s(self, n, as_param(n, v, unit=u, allow_zero=True, allow_inf=True))
        L = self.L
        for n in ("a", "a2"):
            v = getattr(self, n)
            v = np.multiply(L, 0.5) if v is None else v
            v = as_param(n, v, unit="m", allow_zero=True)
            if np.any(np.asarray(v) > np.asarray(L)):
                raise ParameterError(n, f"a location on the beam, 0 <= {n} <= L = {L} m", v)
            s(self, n, v if np.ndim(v) else float(v))

    # Derived beam properties (per unit length) ------------------------------------
    @property
    def EI(self):
        """Bending stiffness E * width * thickness^3 / 12 (N m^2)."""
        return self.E * self.width * self.thickness**3 / 12.0

    @property
    def rhoA(self):
        """Mass per unit length rho * width * thickness (kg/m)."""
        return self.rho * self.width * self.thickness

    @property
    def beam_mass(self):
        """Mass of the bare beam (kg)."""
        return self.rhoA * self.L
