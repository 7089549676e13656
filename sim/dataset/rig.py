"""Build the rig dataclass of :mod:`sim.rigs` from a data set: ``rig_from_dataset``.

Mapping from dataset.toml (SI) to the flat parameter names of ``sim.rigs``:

=================  ==========================================================  =======
parameter          dataset.toml                                                 kind
=================  ==========================================================  =======
m1 (kg)            [rig] m1_kg                                                 both
k_d (N/m)          [rig.isolator] stiffness_n_per_m (isocal extension key)      both
L, width,          [rig.beam] length_m, width_m, thickness_m,                   mdof
thickness, E, rho  youngs_modulus_pa, density_kg_m3
boundary           [rig.beam] boundary                                         mdof
a (m)              [rig.isolator] location_m                                   mdof
m2 (kg), a2 (m)    [rig.m2] mass_kg, location_m (no [rig.m2]: m2 = 0, a2 = a)   mdof
I2 (kg m^2)        [rig.m2] rotary_inertia_kg_m2, else the cylinder             mdof
                   radius_m/height_m (sim.rigs.cylinder_rotary_inertia)
=================  ==========================================================  =======

``c``, ``eta``, ``zeta_beam`` and the support springs keep the rig defaults unless given
as overrides. Overrides (``rig_from_dataset(ds, k_d=81e3)``, the CLI's ``--set k_d=81000``)
take precedence over the file and may be arrays (a batch, see sim.rigs).
"""

from __future__ import annotations

from ..errors import ParameterError
from ..rigs import MdofRig, SdofRig
from .schema import Dataset

__all__ = ["rig_from_dataset"]

_WHERE = {
    "m1": "[rig] m1_kg",
    "k_d": "[rig.isolator] stiffness_n_per_m",
    "I2": "[rig.m2] rotary_inertia_kg_m2 (or radius_m and height_m of a cylinder)",
}


def rig_from_dataset(ds: Dataset, **overrides) -> SdofRig | MdofRig:
    """The :class:`SdofRig` (kind "sdof") or :class:`MdofRig` (kind "mdof") of ``ds``.

    Args:
        ds: a data set (:func:`sim.dataset.read_dataset`).
        **overrides: flat parameter values (SI) replacing or completing the file's, e.g.
            ``k_d=81e3`` (N/m), ``m1=1.3`` (kg), ``c=7.1`` (N s/m).

    Raises:
        ParameterError: kind "component" (no rig model: the isolator is tested alone), an
            unknown override name, or a parameter the rig needs that neither the file nor
            the overrides give (the message says how to give it).
    """
    r = ds.rig
    if r.kind == "component":
        raise ParameterError("rig.kind", 'kind "sdof" or "mdof": a component test has no rig '
                             "model (it measures the isolator alone)", r.kind)
    cls = SdofRig if r.kind == "sdof" else MdofRig
    p: dict = {"m1": r.m1_kg, "k_d": r.isolator.stiffness_n_per_m}
    if cls is MdofRig:
        b = r.beam
        p.update(L=b.length_m, width=b.width_m, thickness=b.thickness_m,
                 E=b.youngs_modulus_pa, rho=b.density_kg_m3, boundary=b.boundary,
                 a=r.isolator.location_m)
        if r.m2 is None:
            p.update(m2=0.0, I2=0.0, a2=r.isolator.location_m)
        else:
            p.update(m2=r.m2.mass_kg, I2=r.m2.rotary_inertia, a2=r.m2.location_m)
    allowed = set(cls.parameter_names()) | ({"boundary"} if cls is MdofRig else set())
    for k in overrides:
        if k not in allowed:
            raise ParameterError(k, f"a parameter of the {r.kind} rig: "
                                 + ", ".join(sorted(allowed)))
    p.update(overrides)
    for k, v in p.items():
        if v is None:
            raise ParameterError(k, f"a value for {k}; the data set does not give it: "
                                 f"pass --set {k}=... (or {k}=... to rig_from_dataset) or "
                                 f"add {_WHERE.get(k, k)} to dataset.toml")
    return cls(**p)
