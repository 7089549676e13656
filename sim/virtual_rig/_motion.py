"""Motion runs (s.d.o.f. / m.d.o.f. rigs) of the virtual rig, at a converged integration rate.

Part of :mod:`sim.virtual_rig.runner` (split for size). :func:`simulate_motion` integrates
Eq. 7 with the run's ideal excitation on the grid r fs (``sim.integrate.simulate``: exact
linear part, the force piecewise linear between fine samples -- a second-order error in
the step, relative FRF error ~ (pi f / (r fs))^2 / 3) and records every motion sensor,
anti-aliased and decimated to fs (:mod:`sim.virtual_rig.acquire`), noise-free.

``[simulation] oversample = "auto"`` (the default): the virtual rig stands for a real one,
whose data come from continuous time, so its discretisation error must be negligible even
for a calibration that uses the whole (long, high-SNR) data set -- which plain step
refinement reaches only at r ~ 256-1024 (0.1 noise sd in the whole-record norm for 5 x 16 s
at 256 Hz, 2 mm/s^2; gigabytes of fine-grid records for 64-s runs at 2 kHz). The error is
second order in the step with a smooth expansion, so the records are Richardson-
extrapolated: E(r) = (4 y_2r - y_r) / 3 (error O(h^3): the non-linear remainder's AM3 rule;
O(h^4) for linear isolators). Starting at r = 4, r is doubled until the change
E(r) - E(2r) passes, for every motion sensor s:

* noisy sensors (``noise_rms`` sigma_s > 0): sqrt(sum_s ||E(r) - E(2r)||^2 / sigma_s^2) over
  the whole record < ``AUTO_TOL`` (0.02 per run: a data set of up to 25 runs stays below
  the time-domain likelihood's own threshold 0.1) in the noise-sd norm that bounds the
  bias of any fitted parameter in posterior sd (``calib.likelihood._td_oversample``).
  Per run, so that a run's data do not change when other runs are added;
* noise-free sensors: ||E(r) - E(2r)|| < ``REL_TOL`` ||E(2r)|| (1e-6; 1e-5 for sine and
  sweep runs, the flatness of the anti-alias FIR pass band, which differs between rates);

and the finer record E(2r) (from 2r and 4r) is kept. At most ``AUTO_MAX`` (256) for the
finest simulation; a run that does not pass there keeps E(AUTO_MAX / 2) and truth.json
says so (``runs[i].oversample_check``). Measured (5 x 16 s, 256 Hz, linear s.d.o.f.):
E(8) is within 0.007 noise-sd norm of the r = 512 record, plain r = 16 within 14.5.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from ..integrate import simulate
from . import acquire
from .waveforms import fine_waveform

__all__ = ["AUTO_START", "AUTO_MAX", "AUTO_TOL", "REL_TOL", "REL_TOL_FIR", "Motion",
           "simulate_motion"]

AUTO_START = 4
AUTO_MAX = 256
AUTO_TOL = 0.02
REL_TOL = 1e-6
REL_TOL_FIR = 1e-5
_LOG = logging.getLogger("sim.virtual_rig")


@dataclass
class Motion:
    """One motion run simulated at r fs: noise-free sensor records at fs, the simulation
    on the fine grid, the fine index ``n_pre`` of the record's first sample, the FIR
    half length ``half`` and the auto check (``None`` for a given oversample)."""

    data: dict
    sim: object
    n_pre: int
    half: int
    r: int
    check: dict | None = field(default=None)


def simulate_motion(plan, run, structure, weights, exc, pre_s: float, fail):
    """The run at the plan's oversample, or at the auto one (module doc).

    ``fail(status_name, t_s, message)`` raises for a failed simulation (runner._fail).
    """
    over = plan.simulation.oversample
    if over != "auto":
        return _at(plan, run, structure, weights, exc, pre_s, int(over), fail)
    noisy = [s for s in plan.sensors if s.quantity != "force" and (s.noise_rms or 0) > 0]
    quiet = [s for s in plan.sensors if s.quantity != "force" and not (s.noise_rms or 0) > 0]
    tol = AUTO_TOL
    rel = REL_TOL if run.excitation in ("random", "multisine") else REL_TOL_FIR
    r = AUTO_START
    a = _at(plan, run, structure, weights, exc, pre_s, r, fail)
    b = _at(plan, run, structure, weights, exc, pre_s, 2 * r, fail)
    prev = _richardson(a, b)
    del a  # the coarsest fine-grid records are not needed any more
    changes = []
    while True:
        c = _at(plan, run, structure, weights, exc, pre_s, 4 * r, fail)
        nxt = _richardson(b, c)
        q = math.sqrt(sum(float(np.sum((prev[s.name] - nxt[s.name]) ** 2))
                          / s.noise_rms ** 2 for s in noisy)) / tol
        for s in quiet:
            y = nxt[s.name]
            d = float(np.linalg.norm(prev[s.name] - y))
            q = max(q, d / (rel * max(float(np.linalg.norm(y)), 1e-300)))
        changes.append([r, q])
        if q < 1.0 or 8 * r > AUTO_MAX:
            break
        b, prev, r = c, nxt, 2 * r
    ok = changes[-1][1] < 1.0
    c.data = nxt
    c.check = {"mode": "auto (Richardson (4 y_2r - y_r) / 3)", "records_from": [2 * r, 4 * r],
               "changes_over_tolerance": changes, "converged": ok, "noise_tol": tol,
               "rel_tol": rel}
    if not ok:
        _LOG.warning("run '%s': oversample %d reached with a step-halving change %.3g x "
                     "the tolerance", run.file, 4 * r, changes[-1][1])
    return c


def _richardson(a: Motion, b: Motion) -> dict:
    """(4 y_2r - y_r) / 3 per sensor: the h^2 term of the step error cancels."""
    return {k: (4.0 * b.data[k] - a.data[k]) / 3.0 for k in a.data}


def _at(plan, run, structure, weights, exc, pre_s, r, fail) -> Motion:
    so = plan.simulation
    fs = run.sample_rate_hz
    half = 0 if run.excitation in ("random", "multisine") else acquire.fir_half_length(r)
    n_pre = int(round(pre_s * r * fs)) + half
    wf = fine_waveform(exc, run, r, n_pre, 2 * half)
    need = {o for _, o in weights.values()}
    record = tuple(k for k, o in (("x", 0), ("v", 1), ("a", 2)) if o in need) or ("x",)
    fs_f = r * fs
    sim = simulate(structure, plan.isolator, plan.theta, wf.u, fs_f, substeps=so.substeps,
                   record=record, max_abs_dx=so.max_abs_dx_m, max_abs_x=so.max_abs_x_m)
    if not sim.ok:
        fail(sim.status_name, (sim.n_valid - n_pre) / fs_f, sim.message)
    arrays = {0: sim.x, 1: sim.v, 2: sim.a}
    data = {}
    n = wf.n
    for s in plan.sensors:
        if s.quantity == "force":
            continue
        w, o = weights[s.name]
        y = arrays[o] @ w
        if wf.periodic:
            data[s.name] = acquire.decimate_periodic(y[n_pre:n_pre + r * n], r, n)
        else:
            data[s.name] = acquire.decimate_fir(y, r, n_pre, n)
    return Motion(data, sim, n_pre, half, r)
