"""Run a virtual-rig plan: simulate every run, write the data set and its truth.json.

``simulate_plan(plan, out_dir) -> (Dataset, truth)``.

Per run (sdof / mdof):

1. the ideal excitation f1 at fs from :mod:`sim.excitation` (seeded), interpolated to the
   integration grid r fs (``[simulation] oversample`` r; default "auto": doubled from 4
   until the records are converged against the sensor noise, :mod:`sim.virtual_rig._motion`;
   see :mod:`sim.virtual_rig.waveforms`), with a pre-roll before random and sine records so
   the rig is in steady state when acquisition starts (auto: ln(1e6) / sigma_min, sigma_min
   the slowest decay rate -Re(lambda) of the linear part's modes, between 1 s and 20 s);
2. Eq. 7 integrated by the compiled exponential integrator (``sim.integrate.simulate``) at
   r fs; a status other than OK raises :class:`sim.errors.IntegrationError` naming the run
   and nothing is written;
3. each sensor's signal on the fine grid (m1 DOF; beam points by the FE model's Hermite
   shape functions at ``location_m``, ``sim.beam.fe.deflection``, through the reduction's
   transform), anti-aliased and decimated to fs (:mod:`sim.virtual_rig.acquire`); the force
   sensor records the ideal f1 at the samples;
4. sensor noise (``noise_rms``, white Gaussian, ``sim.measure.add_sensor_noise``) and the
   sign of ``direction`` ("-x" data are stored raw, negated); with a ``[chain]`` table the
   measurement chain's imperfections instead (:mod:`sim.virtual_rig._chain`: gain, coloured
   noise, sign, offset, drift, hum, ADC range and bits), recorded in truth.json.

Component rigs: the imposed relative displacement dx(t) (the base sensor; ``level`` in m)
and the force-cell signal G(dx, dv, z), the isolator's force law sampled at the sample
instants (no anti-alias filter: the instantaneous force law is the quantity under test),
by :func:`sim.integrate.simulate_component` on the grid r fs (r = oversample x substeps;
"auto": 4) with the analytic dx(t), dv(t) of the waveform.

Seeds: run ``file`` with master seed s (the plan's, or the run's own ``seed``) uses
SeedSequence([s, crc32(file), 0]) for its excitation and SeedSequence([s, crc32(file), 1,
crc32(sensor)]) for each sensor's noise, as 64-bit integers recorded in truth.json; a run's
data do not change when other runs are added. Same plan -> byte-identical files.

truth.json is written NEXT TO the data set, ``<out_dir>.truth.json`` (override with
``truth_path``): the data set never needs it and a blind calibration never sees it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import zipfile
import zlib
from pathlib import Path

import numpy as np
import scipy.linalg

from ..beam.fe import deflection, mdof_structure, with_linear_isolator
from ..dataset import Dataset, Run, read_dataset, write_dataset
from ..dataset.rig import rig_from_dataset
from ..dataset.writer import output_target
from ..errors import DatasetFormatError, IntegrationError, ParameterError
from ..integrate import Status, simulate_component
from ..measure.noise import add_sensor_noise
from ..rigs import SdofRig
from ..structure import sdof_structure
from ._chain import apply_sensor_chain
from ._motion import AUTO_START, simulate_motion
from .plan import PLAN_FORMAT, Plan, load_plan
from .waveforms import fine_waveform, run_excitation

__all__ = ["TRUTH_FORMAT", "simulate_plan", "build_model", "linear_modes", "truth_path_for",
           "run_seeds"]

TRUTH_FORMAT = "isocal-rig-truth/1"
_PREROLL_MIN_S, _PREROLL_MAX_S = 1.0, 20.0
_ORDER = {"displacement": 0, "velocity": 1, "acceleration": 2}


def truth_path_for(out_dir) -> Path:
    """Default truth.json location: ``<out_dir>.truth.json`` beside the data-set directory."""
    p = Path(out_dir)
    return p.parent / (p.name + ".truth.json")


def run_seeds(seed: int, file: str, sensors) -> dict:
    """{"excitation": int, "noise": {sensor: int}} for run ``file`` (module doc)."""
    crc = zlib.crc32(file.encode())

    def s64(*key):
        return int(np.random.SeedSequence(list(key)).generate_state(1, np.uint64)[0])

    return {"excitation": s64(seed, crc, 0),
            "noise": {s.name: s64(seed, crc, 1, zlib.crc32(s.name.encode()))
                      for s in sensors}}


# ---------------------------------------------------------------------------------------
# model

def build_model(plan: Plan):
    """(rig, structure) of a plan's sdof/mdof rig with the isolator's linear part.

    ``rig`` is the :class:`sim.rigs.SdofRig` / :class:`sim.rigs.MdofRig` (k_d, c = the
    summed LinearSpring / ViscousDamper of the composition, rig effects applied) and
    ``structure`` the LinearStructure *without* the isolator (sim.structure,
    sim.beam.fe). (None, None) for a component rig.
    """
    kind = plan.rig.kind
    if kind == "component":
        return None, None
    k_lin, c_lin = (float(v) for v in plan.isolator.linear_coefficients(plan.theta))
    # the structure does not use k_d; a rig dataclass needs a positive one
    k_rig = k_lin if k_lin > 0 else 1.0
    if kind == "sdof":
        rig = SdofRig(m1=plan.rig.m1_kg, k_d=k_rig, c=c_lin)
        return rig, sdof_structure(rig)
    m = plan.model
    over = {"k_d": k_rig, "c": c_lin, "zeta_beam": m.zeta_beam}
    if m.reduction == "rotations" and (plan.rig.m2 is None or
                                       plan.rig.m2.rotary_inertia is None):
        over["I2"] = 0.0  # the co-ordinate reduction has no rotations: I2 is not modelled
    try:
        rig = rig_from_dataset(types.SimpleNamespace(rig=plan.rig), **over)
    except ParameterError as e:
        where = "rig.m2.rotary_inertia_kg_m2" if e.name == "I2" else f"rig ({e.name})"
        raise DatasetFormatError(plan.file, where, e.expected if e.name != "I2" else
                                 "I2 for a model with rotations: rotary_inertia_kg_m2, or "
                                 "radius_m and height_m (or model.reduction = "
                                 '"rotations")') from None
    for eff, th in plan.rig_effects:
        rig = eff.apply(rig, th)
    try:
        st = mdof_structure(rig, m.n_elements, mass=m.mass, reduction=m.reduction,
                            damping=m.damping)
    except ParameterError as e:
        raise DatasetFormatError(plan.file, f"model ({e.name})", e.expected, e.got) from None
    return rig, st


def linear_modes(structure, k_lin: float, c_lin: float) -> dict:
    """Modes of the rig with the isolator's linear part (Eq. 7 with a_j y_j = 0).

    Complex eigenvalues lambda of the first-order form (non-proportional damping
    included): natural frequency |lambda| / 2 pi (Hz), damping ratio -Re(lambda)/|lambda|,
    damped frequency Im(lambda) / 2 pi, ascending; plus the undamped frequencies
    sqrt(eig(K, M)) / 2 pi. Over-damped (real) roots are left out.
    """
    M, C, K = with_linear_isolator(structure, k_lin, c_lin)
    n = M.shape[-1]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 1e-9 * np.abs(lam)]
    lam = lam[np.argsort(np.abs(lam))]
    und = scipy.linalg.eigh(K, M, eigvals_only=True)
    return {
        "natural_frequencies_hz": (np.abs(lam) / (2 * np.pi)).tolist(),
        "damping_ratios": (-lam.real / np.abs(lam)).tolist(),
        "damped_frequencies_hz": (lam.imag / (2 * np.pi)).tolist(),
        "decay_rates_per_s": (-lam.real).tolist(),
        "undamped_frequencies_hz": (np.sqrt(np.clip(und, 0, None)) / (2 * np.pi)).tolist(),
    }


def _sensor_weights(plan, structure):
    """Per motion sensor: (weights over DOFs (n,), derivative order)."""
    out = {}
    n = structure.n_dof
    for s in plan.sensors:
        if s.quantity == "force":
            continue
        if s.at == "m1":
            w = np.zeros(n)
            w[0] = 1.0
        else:
            w = deflection(structure, np.eye(n), np.array([s.location_m]))[:, 0]
        out[s.name] = (w, _ORDER[s.quantity])
    return out


# ---------------------------------------------------------------------------------------
# runs

def _preroll(plan, run, modes) -> float:
    if run.preroll_s is not None:
        return run.preroll_s
    if plan.simulation.preroll_s is not None:
        return plan.simulation.preroll_s
    if modes is None or run.excitation not in ("random", "sine", "multisine"):
        return 0.0
    rates = [s for s in modes["decay_rates_per_s"] if s > 0]
    t = math.log(1e6) / min(rates) if rates else _PREROLL_MAX_S
    return min(max(t, _PREROLL_MIN_S), _PREROLL_MAX_S)


def _simulate_run(plan, run, structure, weights, modes):
    so = plan.simulation
    seeds = run_seeds(plan.seed if run.seed is None else run.seed, run.file, plan.sensors)
    exc = run_excitation(run, seeds["excitation"])
    kind = plan.rig.kind
    fs = run.sample_rate_hz
    pre_s = _preroll(plan, run, modes)
    n = exc.f.size
    data, info = {}, {"file": run.file, "excitation": run.excitation, "level": run.level,
                      "level_unit": "m" if kind == "component" else "N",
                      "sample_rate_hz": fs, "n_samples": n, "duration_s": n / fs,
                      "seeds": seeds}

    def fail(status, t, message):
        _fail(run, status, t, message)

    if kind == "component":
        # no rig dynamics: the states are integrated on the grid r * substeps by
        # sim.integrate.simulate_component (RK4 along the cubic Hermite interpolant of
        # the analytic dx, dv; "auto" = the default 4, RK4 converges at fourth order)
        over = AUTO_START if so.oversample == "auto" else int(so.oversample)
        r = over * so.substeps
        n_pre = int(round(pre_s * r * fs))
        wf = fine_waveform(exc, run, r, n_pre, 0)
        comp = simulate_component(plan.isolator, plan.theta, wf.u, r * fs, dv=wf.du,
                                  substeps=1, max_abs_dx=so.max_abs_dx_m)
        if not comp.ok:
            hint = " (raise [simulation] substeps/oversample)" if comp.status in (
                Status.DIVERGED, Status.UNSTABLE_STEP) else ""
            fail(Status(comp.status).name, (comp.n_valid - n_pre) / (r * fs),
                 comp.message + hint)
        dx, dv, G = wf.u, wf.du, comp.G
        kx = plan.isolator.tangent(plan.theta, dx, np.zeros_like(dx),
                                   comp.z if plan.isolator.n_states else None)[0]
        bad = np.flatnonzero(~(kx > 0))
        if bad.size:
            fail("MULTIVALUED", (bad[0] - n_pre) / (r * fs), "static tangent dG/d(dx) <= 0 "
                 f"at dx = {dx[bad[0]]:.6g} m (Eq. 8 beyond |gamma|_m: the force law is "
                 "no longer single-valued)")
        rec = slice(n_pre, n_pre + r * n, r)
        # the README's component convention: dx = x_m1 - x_base with m1 blocked, so the
        # driven base moves by -dx; the cell at m1 reads the force on m1 in +x, -G
        sig = {"force": -G[rec], ("base", 0): -dx[rec], ("base", 1): -dv[rec],
               ("base", 2): -wf.ddu[rec]}
        for s in plan.sensors:
            data[s.name] = sig["force"] if s.quantity == "force" else \
                sig[("base", _ORDER[s.quantity])]
        dx_rec, g_rec = dx[n_pre:n_pre + r * n], G[n_pre:n_pre + r * n]
        info.update(preroll_s=n_pre / (r * fs), integration_rate_hz=r * fs,
                    oversample=over, status="OK")
    else:
        mo = simulate_motion(plan, run, structure, weights, exc, pre_s, fail)
        r, sim = mo.r, mo.sim
        data.update(mo.data)
        for s in plan.sensors:
            if s.quantity == "force":
                data[s.name] = np.array(exc.f, dtype=float)
        info.update(preroll_s=(mo.n_pre - mo.half) / (r * fs),
                    integration_rate_hz=r * fs * so.substeps, oversample=r)
        if mo.check is not None:
            info["oversample_check"] = mo.check
        dx_rec = sim.dx[mo.n_pre:mo.n_pre + r * n]
        g_rec = sim.G[mo.n_pre:mo.n_pre + r * n]
        info.update(status=sim.status_name, steps=int(sim.steps))
        info["ideal_force_rms_n"] = float(np.sqrt(np.mean(exc.f**2)))
    info.update(dx_rms_m=float(np.sqrt(np.mean(dx_rec**2))),
                dx_max_abs_m=float(np.max(np.abs(dx_rec))),
                G_rms_n=float(np.sqrt(np.mean(g_rec**2))))
    cp = plan.chain
    if cp is None:
        for s in plan.sensors:
            x = add_sensor_noise(data[s.name], s.noise_rms, seeds["noise"][s.name])
            data[s.name] = s.sign * x
    else:
        info["chain"] = {}
        for s in plan.sensors:
            data[s.name], info["chain"][s.name] = apply_sensor_chain(
                cp, plan.seed, plan.seed if run.seed is None else run.seed, run.file, s,
                data[s.name], fs, seeds["noise"][s.name])
    return _dataset_run(run, exc, kind, data), info


def _fail(run, status, t, message):
    raise IntegrationError(
        f"run '{run.file}' (runs[{run.source}]): simulation status {status} at t = "
        f"{t:.6g} s of the record: {message}; no data set written")


def _dataset_run(run, exc, kind, data) -> Run:
    kw: dict = {"band_hz": run.band_hz, "frequency_hz": run.frequency_hz,
                "start_hz": None, "stop_hz": None}
    meta: dict = {}
    if run.excitation.startswith("sweep"):
        p = exc.parameters
        kw.update(start_hz=p["start_hz"], stop_hz=p["stop_hz"])
        if run.stepped:
            kw.update(step_hz=run.step_hz, dwell_s=p["dwell_s"])
            meta["settle_s"] = p["settle_s"]
        else:
            kw["rate_hz_per_s"] = run.rate_hz_per_s
            meta["law"] = run.law
    if kind == "component":
        meta["level_rms_m" if run.excitation in ("random", "multisine") else "amplitude_m"] = \
            run.level
    else:
        if run.excitation in ("random", "multisine"):
            kw["level_rms_n_declared"] = run.level
        else:
            kw["level_rms_n_declared"] = run.level / math.sqrt(2.0)
            meta["amplitude_n"] = run.level
    if run.excitation == "random":
        meta["amplitudes"] = run.amplitudes
        meta["periods"] = run.periods
    if run.excitation == "multisine":
        p = exc.parameters
        kw.update(periods=run.periods, samples_per_period=run.samples_per_period,
                  excited_lines=tuple(p["excited_lines"]),
                  transient_periods=run.transient_periods)
        meta["line_set"] = run.lines
    return Run(file=run.file, excitation=run.excitation, sample_rate_hz=run.sample_rate_hz,
               data=data, meta=meta, **kw)


# ---------------------------------------------------------------------------------------
# public

def simulate_plan(plan, out_dir, *, overwrite: bool = False, truth_path=None):
    """Simulate every run of ``plan`` and write the data set and truth.json.

    Args:
        plan: a :class:`Plan`, a plan dict, or the path of a plan TOML file.
        out_dir: data-set directory to write (isolator-dataset/1).
        overwrite: replace an existing data set in ``out_dir``.
        truth_path: where to write the truth (default :func:`truth_path_for`).

    Returns:
        (Dataset as read back by ``read_dataset``, truth dict as written).

    Raises:
        DatasetFormatError: an invalid plan (file = the plan), or ``out_dir`` holds a data
            set and ``overwrite`` is False.
        IntegrationError: a run's simulation failed (status named); nothing is written.
    """
    plan = load_plan(plan)
    out = Path(out_dir)
    if (out / "dataset.toml").exists() and not overwrite:
        raise DatasetFormatError(str(out / "dataset.toml"), None, "no existing data set at "
                                 "the target (pass overwrite=True / --overwrite)",
                                 "dataset.toml exists")
    tp = truth_path_for(out) if truth_path is None else Path(truth_path)
    for f in [r.file for r in plan.runs] + ["dataset.toml"]:  # refuse links before work
        if out.exists():
            output_target(out, f)
    if tp.parent.exists():
        output_target(tp.parent, tp.name)
    rig, structure = build_model(plan)
    k_lin, c_lin = (float(v) for v in plan.isolator.linear_coefficients(plan.theta))
    modes = None if structure is None else linear_modes(structure, k_lin, c_lin)
    weights = {} if structure is None else _sensor_weights(plan, structure)
    runs, infos = [], []
    for run in plan.runs:
        r, info = _simulate_run(plan, run, structure, weights, modes)
        runs.append(r)
        infos.append(info)
    rig_decl, sensors_decl = plan.rig, plan.sensors
    if plan.chain is not None and not plan.chain.declare_m1:
        rig_decl = dataclasses.replace(rig_decl, m1_kg=None)
    if plan.chain is not None and not plan.chain.declare_noise:
        sensors_decl = tuple(dataclasses.replace(s, noise_rms=None) for s in sensors_decl)
    ds = Dataset(name=plan.name, rig=rig_decl, sensors=sensors_decl, runs=tuple(runs),
                 description=plan.description,
                 meta={"generated_by": "isocal rig simulate (sim.virtual_rig)"})
    root = write_dataset(ds, out, overwrite=overwrite)
    for r in runs:
        if r.file.lower().endswith(".npz"):
            _normalise_npz(root / r.file)
    truth = _truth(plan, rig, structure, k_lin, c_lin, modes, infos, out)
    tp = truth_path_for(out) if truth_path is None else Path(truth_path)
    tp.parent.mkdir(parents=True, exist_ok=True)
    output_target(tp.parent, tp.name)
    tp.write_text(json.dumps(truth, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return read_dataset(root), truth


def _normalise_npz(path: Path) -> None:
    """Rewrite an .npz with fixed zip timestamps (numpy stamps the current time)."""
    with zipfile.ZipFile(path) as z:
        items = [(i.filename, z.read(i.filename)) for i in z.infolist()]
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        for name, blob in items:
            zi = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            zi.external_attr = 0o644 << 16
            z.writestr(zi, blob)


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.generic):
        return _jsonable(v.item())
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
    if hasattr(v, "isoformat"):
        return v.isoformat()
    return v


def _truth(plan, rig, structure, k_lin, c_lin, modes, infos, out) -> dict:
    iso = plan.isolator
    effects = []
    for e, ps in zip(iso.elements, iso.param_slices, strict=True):
        flat = iso.params[ps]
        effects.append({"name": e.name, "class": type(e).__name__, "equation": e.equation,
                        "params": {p.name: {"value": float(plan.theta[ps][i]),
                                            "unit": p.unit, "doc": p.doc}
                                   for i, p in enumerate(flat)}})
    for e, th in plan.rig_effects:
        effects.append({"name": e.name, "class": type(e).__name__, "equation": e.equation,
                        "kind": "rig",
                        "params": {p.name: {"value": float(np.asarray(th)[i]),
                                            "unit": p.unit, "doc": p.doc}
                                   for i, p in enumerate(e.params)}})
    t = {
        "format": TRUTH_FORMAT,
        "plan_format": PLAN_FORMAT,
        "dataset": {"name": plan.name, "directory": Path(out).name},
        "seed": plan.seed,
        "isolator": {"param_names": list(iso.param_names), "theta": plan.theta.tolist(),
                     "params": plan.params, "effects": effects,
                     "linear_part": {"k_lin_n_per_m": k_lin, "c_lin_n_s_per_m": c_lin}},
        "runs": infos,
        "simulation": {
            "integrator": "sim.integrate.simulate (compiled exponential integrator)"
            if structure is not None else "component force law "
            "(sim.integrate.simulate_component)",
            "oversample": plan.simulation.oversample,
            "substeps": plan.simulation.substeps,
            "anti_alias": "random: ideal DFT brick wall at fs/2 on the steady-state period;"
            " sine/sweeps: linear-phase Kaiser FIR, flat to 1e-5 below 0.8 fs/2; component:"
            " none (force law sampled)",
        },
        "plan": plan.source,
    }
    if plan.chain is not None:
        t["chain"] = plan.chain.truth(plan)
    if structure is not None:
        params = dict(rig.parameters(), k_d=k_lin, c=c_lin)  # the linear part (rig docs)
        t["rig_model"] = {"class": type(rig).__name__, "parameters": params,
                          "dofs": list(structure.dofs),
                          "isolator_dofs": list(structure.isolator)}
        if plan.model is not None:
            t["rig_model"]["model"] = {"n_elements": plan.model.n_elements,
                                       "reduction": plan.model.reduction,
                                       "mass": getattr(structure, "mass", None),
                                       "damping": plan.model.damping,
                                       "zeta_beam": plan.model.zeta_beam,
                                       "includes_I2": getattr(structure, "includes_I2",
                                                              None)}
        t["linear"] = modes
    pl = [e for e in iso.elements if e.name == "power_law_stiffness"]
    if pl and k_lin > 0:
        from ..effects import multivalued_displacement

        i = iso.param_names.index("alpha")
        t["isolator"]["multivalued_dx_m"] = float(multivalued_displacement(
            k_lin, plan.theta[i], plan.theta[i + 1]))
    return _jsonable(t)
