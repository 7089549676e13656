"""One place for the likelihood kinds: their names, the default choice, the runs used.

``calibrate`` (:class:`calib.problem.CalibrationProblem`) and the discrepancy loop
(:class:`calib.discrepancy.builder.LikelihoodBuilder`) both take their kind list, their
default (:func:`default_kind`) and the restoring-force likelihood's run selection
(:func:`rf_runs`, :func:`reconstructable`, :func:`rf_selection`) from here.
"""

from __future__ import annotations

from sim.errors import DatasetFormatError, ParameterError

from ..paper import load_dataset

__all__ = ["KINDS", "LOOP_KINDS", "default_kind", "reconstructable", "rf_runs",
           "rf_selection"]

#: every likelihood kind ``calibrate`` accepts
KINDS = ("modal-table", "spectral", "time-domain", "restoring-force")
#: the kinds the discrepancy loop fits candidates with (no time-domain: its noise sds are
#: free parameters and one fit costs a simulation per record)
LOOP_KINDS = ("restoring-force", "spectral", "modal-table")


def _sensor(ds, quantity, at):
    return next((x for x in ds.sensors if x.quantity == quantity and x.at == at), None)


def rf_runs(dataset) -> list:
    """The runs the restoring-force likelihood is built on: the random runs (broadband:
    every bin of the pass band carries the law), or, in a component test without any,
    all its runs -- a machine test is often fixed-sine or swept only, and with the
    displacement measured (not integrated) the equation error of the force holds under
    any excitation. An s.d.o.f. sine run is not used: its displacement is integrated from
    the acceleration over an automatic band (:func:`~sim.measure.restoring_force.
    auto_band`) chosen for broadband motion, which a sine's few bins do not give."""
    ds = load_dataset(dataset)
    rnd = [r for r in ds.runs if r.excitation == "random"]
    return rnd if rnd or ds.rig.kind != "component" else list(ds.runs)


def reconstructable(dataset) -> tuple[bool, str]:
    """(True, "") when the isolator force of the data set's runs (:func:`rf_runs`) can be
    reconstructed for the restoring-force likelihood, else (False, why).

    s.d.o.f.: force and acceleration at m1, both with a declared ``noise_rms`` (the
    likelihood's noise model propagates them; an undeclared one is an error there) and
    ``rig.m1_kg``; component: force at m1 and displacement at m1 (or the imposed one at
    "base") with declared noise; m.d.o.f.: never (the beam motion at the isolator is
    interpolated, and boundary effects need the modal view of the spectral likelihood).
    """
    ds = load_dataset(dataset)
    kind = ds.rig.kind
    if not ds.runs:
        return False, "no runs (table-only data)"
    if not rf_runs(ds):
        return False, ("no random runs (an s.d.o.f. or m.d.o.f. reconstruction needs "
                       "broadband motion; sine and sweep runs are used by component tests "
                       "only)")
    if kind == "mdof":
        return False, ("m.d.o.f. rig: the beam's boundary and modes are seen by the "
                       "spectral likelihood")
    motion = ("acceleration", ("m1",)) if kind == "sdof" else ("displacement", ("m1", "base"))
    for q, ats in (("force", ("m1",)), motion):
        sen = next((s for s in (_sensor(ds, q, at) for at in ats) if s is not None), None)
        if sen is None:
            return False, f"no {q} sensor at {' or '.join(ats)}"
        if sen.noise_rms is None:
            return False, f"{q} sensor '{sen.name}' has no declared noise_rms"
    if kind == "sdof" and ds.rig.m1_kg is None:
        return False, "rig.m1_kg (the isolated mass) is not declared"
    return True, ""


def default_kind(dataset) -> str:
    """The likelihood kind ``isocal calibrate`` and the loop use when none is given.

    * ``"restoring-force"``: s.d.o.f./component data whose runs (:func:`rf_runs`: the
      random ones, or every run of a component test without any) allow the force
      reconstruction (:func:`reconstructable`): an equation error on the isolator force
      sees even (x^2) and hysteretic terms that H1 FRFs barely see (a quadratic stiffness
      enters H1 at O(k2^2)), and integrates state elements along the measured motion;
    * ``"spectral"``: other data with random runs (m.d.o.f.: boundary effects such as
      clamp compliance change the beam modes, not the isolator force);
    * ``"modal-table"``: data with a modal table (``modal.csv``) and neither of the above.

    Anything else (e.g. an s.d.o.f. data set of sine runs only, no table) is a
    :class:`~sim.errors.DatasetFormatError` saying what each likelihood needs.
    """
    ds = load_dataset(dataset)
    ok, why = reconstructable(ds)
    if ok:
        return "restoring-force"
    if any(r.excitation == "random" for r in ds.runs):
        return "spectral"
    if ds.modal is not None:
        return "modal-table"
    raise DatasetFormatError(
        str(getattr(ds, "path", None) or ds.name), "runs / modal.csv",
        "data one of the loop's likelihoods can use: runs whose isolator force can be "
        f"reconstructed (restoring-force; here: {why}), random runs (spectral) or a modal "
        "table (modal-table)")


def rf_selection(dataset, **options) -> tuple[list, dict]:
    """The runs the restoring-force likelihood is built on, and the ones it leaves out.

    Parameters
    ----------
    dataset : sim.dataset.Dataset, path or bundled name
    **options
        restoring-force likelihood options (``band_hz``, ``block_hz``, ..., ``m1``).

    Returns
    -------
    runs : list
        the runs of :func:`rf_runs` with a usable band (probed once with the linear
        model: a noise-dominated run has none).
    skipped : dict
        {run label: reason} of the runs of :func:`rf_runs` left out.

    Raises
    ------
    ParameterError
        the isolator force cannot be reconstructed (:func:`reconstructable`), or no run
        has a usable band.
    """
    from sim.effects import linear_model

    from .restoring_force import RestoringForceLikelihood, run_label

    ds = load_dataset(dataset)
    ok, why = reconstructable(ds)
    if not ok:
        raise ParameterError("likelihood", "a data set whose isolator force can be "
                             f"reconstructed for restoring-force ({why}); use "
                             "spectral", "restoring-force")
    runs = rf_runs(ds)
    probe = RestoringForceLikelihood.from_dataset(ds, linear_model(), runs=None, **options)
    ids = {id(r) for r in runs}
    mine = {run_label(r, i) for i, r in enumerate(ds.runs) if id(r) in ids}
    skipped = {k: v for k, v in probe.skipped.items() if k in mine}
    usable = {rr.rf.name for rr in probe.runs}
    keep = [r for r in runs if r.file in usable]
    if not keep:
        raise ParameterError("likelihood", "runs the restoring-force likelihood "
                             f"can use (skipped: {skipped}); use spectral",
                             "restoring-force")
    return keep, skipped
