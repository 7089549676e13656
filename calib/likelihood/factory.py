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
           "rf_selection", "prepared", "likelihood_choice", "BROADBAND", "MOTION"]

#: excitations whose runs are broadband (every bin of the band carries the law)
BROADBAND = ("random", "multisine")
#: the motion quantities that fix a position (restoring force), in order of preference
MOTION = ("acceleration", "velocity", "displacement")

#: every likelihood kind ``calibrate`` accepts
KINDS = ("modal-table", "spectral", "time-domain", "restoring-force")
#: the kinds the discrepancy loop fits candidates with (no time-domain: its noise sds are
#: free parameters and one fit costs a simulation per record)
LOOP_KINDS = ("restoring-force", "spectral", "modal-table")


def _sensor(ds, quantity, at):
    return next((x for x in ds.sensors if x.quantity == quantity and x.at == at), None)


def prepared(dataset):
    """The data set as every likelihood sees it: loaded, and each undeclared sensor noise
    estimated from the data (:func:`sim.measure.data_noise.with_data_noise`: between-period
    for multisine runs, the random-run estimator otherwise; the estimates in
    ``meta["noise"]``). Idempotent; the last few results are cached by identity."""
    from sim.measure.data_noise import NOISE_META_KEY, with_data_noise

    ds = load_dataset(dataset)
    if NOISE_META_KEY in ds.meta or not ds.runs:
        return ds
    hit = _CACHE.get(id(ds))
    if hit is not None and hit[0] is ds:
        return hit[1]
    out = with_data_noise(ds)
    _CACHE[id(ds)] = (ds, out)
    while len(_CACHE) > 4:
        _CACHE.pop(next(iter(_CACHE)))
    return out


_CACHE: dict = {}


def rf_runs(dataset) -> list:
    """The runs the restoring-force likelihood is built on: the random and multisine runs
    (broadband: every bin of the pass band carries the law), or, in a component test without any,
    all its runs -- a machine test is often fixed-sine or swept only, and with the
    displacement measured (not integrated) the equation error of the force holds under
    any excitation. An s.d.o.f. sine run is not used: its displacement is integrated from
    the acceleration over an automatic band (:func:`~sim.measure.restoring_force.
    auto_band`) chosen for broadband motion, which a sine's few bins do not give."""
    ds = load_dataset(dataset)
    rnd = [r for r in ds.runs if r.excitation in BROADBAND]
    return rnd if rnd or ds.rig.kind != "component" else list(ds.runs)


def reconstructable(dataset, m1=None) -> tuple[bool, str]:
    """(True, "") when the isolator force of the data set's runs (:func:`rf_runs`) can be
    reconstructed for the restoring-force likelihood, else (False, why).

    s.d.o.f.: force at m1 and a motion sensor at m1 (acceleration, velocity or
    displacement, :data:`MOTION`), each with a noise r.m.s. -- declared or estimated from
    the data (:func:`prepared`; the likelihood's noise model propagates them) -- and
    ``rig.m1_kg``; component: force at m1 and displacement at m1 (or the imposed one at
    "base") with a noise r.m.s.; m.d.o.f.: never (the beam motion at the isolator is
    interpolated, and boundary effects need the modal view of the spectral likelihood).
    ``m1``: the isolated mass (kg) given for a data set that does not declare it.
    """
    ds = prepared(dataset)
    kind = ds.rig.kind
    if not ds.runs:
        return False, "no runs (table-only data)"
    if not rf_runs(ds):
        return False, ("no random or multisine runs (an s.d.o.f. reconstruction needs "
                       "broadband motion; sine and sweep runs are used by component tests "
                       "only)")
    if kind == "mdof":
        return False, ("m.d.o.f. rig: the beam's boundary and modes are seen by the "
                       "spectral likelihood")
    noise = ds.meta.get("noise", {})
    motion = (MOTION, ("m1",)) if kind == "sdof" else (("displacement",), ("m1", "base"))
    for qs, ats in ((("force",), ("m1",)), motion):
        sen = next((s for s in (_sensor(ds, q, at) for q in qs for at in ats)
                    if s is not None), None)
        if sen is None:
            return False, f"no {' or '.join(qs)} sensor at {' or '.join(ats)}"
        if sen.noise_rms is None:
            why = (noise.get(sen.name) or {}).get("note") or "not declared"
            return False, (f"{sen.quantity} sensor '{sen.name}': no noise_rms declared and "
                           f"none estimated from the data ({why})")
    if kind == "sdof" and ds.rig.m1_kg is None and m1 is None:
        return False, ("rig.m1_kg (the isolated mass) is not declared (give it: m1=... as "
                       "a likelihood option)")
    return True, ""


def default_kind(dataset, m1=None) -> str:
    """The likelihood kind ``isocal calibrate`` and the loop use when none is given.

    * ``"restoring-force"``: s.d.o.f./component data whose runs (:func:`rf_runs`: the
      random ones, or every run of a component test without any) allow the force
      reconstruction (:func:`reconstructable`): an equation error on the isolator force
      sees even (x^2) and hysteretic terms that H1 FRFs barely see (a quadratic stiffness
      enters H1 at O(k2^2)), and integrates state elements along the measured motion;
    * ``"spectral"``: other data with random runs (m.d.o.f.: boundary effects such as
      clamp compliance change the beam modes, not the isolator force);
    * ``"modal-table"``: data with a modal table (``modal.csv``) and neither of the above.

    ``m1``: an isolated mass (kg) given for a data set that does not declare it.
    Anything else (e.g. an s.d.o.f. data set of sine runs only, no table) is a
    :class:`~sim.errors.DatasetFormatError` saying what each likelihood needs.
    """
    ds = prepared(dataset)
    ok, why = reconstructable(ds, m1)
    if ok:
        return "restoring-force"
    if any(r.excitation in BROADBAND for r in ds.runs):
        return "spectral"
    if ds.modal is not None:
        return "modal-table"
    raise DatasetFormatError(
        str(getattr(ds, "path", None) or ds.name), "runs / modal.csv",
        "data one of the loop's likelihoods can use: runs whose isolator force can be "
        f"reconstructed (restoring-force; here: {why}), random or multisine runs "
        "(spectral) or a modal table (modal-table)")


def likelihood_choice(dataset, kind: str | None = None, m1=None) -> dict:
    """Which likelihood the loop uses and why: ``{kind, reason, unavailable: {kind:
    reason}}`` (diagnosis.json ``likelihood_choice``, printed by the CLI).

    ``kind``: the kind asked for (None: :func:`default_kind`). ``unavailable`` lists the
    other loop kinds (:data:`LOOP_KINDS`) this data set cannot feed, each with its reason.
    """
    ds = prepared(dataset)
    ok, why = reconstructable(ds, m1)
    una = {}
    if not ok:
        una["restoring-force"] = why
    if not any(r.excitation in BROADBAND for r in ds.runs):
        una["spectral"] = "no random or multisine runs"
    if ds.modal is None:
        una["modal-table"] = "no modal table (modal.csv)"
    if kind is None:
        kind = default_kind(ds, m1)
        reason = {"restoring-force": "the default where the isolator force can be "
                  "reconstructed: an equation error on the force sees even, friction and "
                  "hysteretic terms",
                  "spectral": "the default for broadband runs whose isolator force "
                  "cannot be reconstructed",
                  "modal-table": "the only likelihood this data set feeds"}[kind]
    else:
        reason = "asked for"
    return {"kind": kind, "reason": reason,
            "unavailable": {k: v for k, v in una.items() if k != kind}}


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

    ds = prepared(dataset)
    ok, why = reconstructable(ds, options.get("m1"))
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
