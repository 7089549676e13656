"""Posteriors from the bundled Richards & Singh tables (Tables 2-3), compared with the paper.

Part A -- quasi-linear model (§4-6), joint over the three isolators. Data: each isolator's
lowest-level s.d.o.f. f_n (Table 2) and lowest-level m.d.o.f. f1, f2 (Table 3); the lowest
level because the quasi-linear model is level-independent (the level dependence is the
non-linearity, Part B). Free: k_d of each isolator (N/m), ONE clamp rotational stiffness
k_r = k_r0 = k_rL (N m/rad) shared by the three m.d.o.f. tests -- the beam parameter
``studies/paper_reproduction.py`` chose (clamp compliance, §6) -- and a model-error scale
sigma_f_model (Hz). c of each isolator is fixed at the SI value 2 zeta m_d (2 pi f_n) of
Table 2's lowest level (it moves f by < 0.01 Hz); I2 = 0 (peaks 1-2 are symmetric modes);
f3 (depends on the unknown I2) is not used. m.d.o.f. modes from the FE model (4 elements,
``sim.beam.fe``; < 0.01 Hz from the exact roots for peaks 1-2).

Part B -- Eq. 8 + viscous damping (§7) on Table 2 for Isolators 1 and 3, through the
equivalent-linearisation likelihood with the excitation as the paper states it: white force
0-1024 Hz at the tabulated r.m.s. levels. Free: k_d, c, alpha, eps_gamma (gamma derived),
sigma_f_model, sigma_zeta_model (``isocal calibrate sdof-isolator-i --model paper``).
Compared with the paper's alpha' = 2, gamma'_1 = 50 MN/m^2, gamma'_3 = 6.5 MN/m^2, and the
disagreement is explained with numbers: the r.m.s. isolator deflections those levels
produce and the f_n shift gamma' would then cause.

Run: ``python studies/paper_posteriors.py [--out DIR] [--quick]``; writes DIR/A_quasilinear
(posterior.nc), DIR/B_isolator_{1,3} (posterior.nc, summary.json, report.html) and
DIR/paper_posteriors.md; prints the same tables.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from calib.diagnostics import check
from calib.likelihood.base import Likelihood
from calib.models import parse_model_spec
from calib.paper import load_bundled, published_table
from calib.posterior import LogPosterior
from calib.problem import CalibrationProblem, calibrate, parameter_summary
from calib.results import save, to_inference_data
from calib.sampling import find_map, initial_ball, sample
from calib.space import ParameterSpace
from sim.dataset import ModalTable
from sim.effects import Param, Prior
from sim.sdof import damping_coefficient, effective_stiffness

__all__ = ["JointLikelihood", "quasi_linear", "nonlinear", "paper_check", "main"]

ISOLATORS = (1, 2, 3)
PAPER = {1: (2.0, 50e6), 3: (2.0, 6.5e6)}  # alpha', gamma' (N/m^2), §7


def _lowest(ds, modes):
    t = ds.modal
    lv = np.nanmin(t.level_rms_n)
    sel = (t.level_rms_n == lv) & np.isin(t.mode, modes)
    import dataclasses
    return dataclasses.replace(ds, modal=ModalTable(
        level_rms_n=t.level_rms_n[sel], mode=t.mode[sel], frequency_hz=t.frequency_hz[sel],
        damping_ratio=t.damping_ratio[sel]))


class JointLikelihood(Likelihood):
    """Sum of modal-table likelihoods sharing parameters by name.

    Args:
        parts: [(label, ModalTableLikelihood, {part parameter name: joint name})].
    """

    def __init__(self, parts):
        self.parts = parts
        names = []
        for _, lik, m in parts:
            for n in lik.param_names:
                j = m.get(n, n)
                if j not in names:
                    names.append(j)
        self.param_names = tuple(names)
        self._cols = [np.array([names.index(m.get(n, n)) for n in lik.param_names])
                      for _, lik, m in parts]

    def log_likelihood_pointwise(self, theta_full):
        t = self._check_theta(theta_full)
        return np.concatenate([lik.log_likelihood_pointwise(t[:, c])
                               for (_, lik, _), c in zip(self.parts, self._cols, strict=True)],
                              axis=1)

    def predict(self, theta_full, rng=None):
        t = self._check_theta(theta_full)
        rng = None if rng is None else np.random.default_rng(rng)
        out = {}
        for (lab, lik, _), c in zip(self.parts, self._cols, strict=True):
            for k, v in lik.predict(t[:, c], rng).items():
                out[f"{lab}_{k}"] = v
        return out

    def observed(self):
        return {f"{lab}_{k}": v for lab, lik, _ in self.parts for k, v in lik.observed().items()}

    def obs_dims(self):
        return {f"{lab}_{k}": [f"{lab}_{k}_obs"] for lab, lik, _ in self.parts
                for k in lik.observed()}

    def coords(self):
        return {f"{lab}_{k}": v for lab, lik, _ in self.parts for k, v in lik.coords().items()}


def quasi_linear(out: Path, seed=0, max_steps=3000, n_ensembles=4):
    """Part A. Returns {name: summary}, the k_r MAP and the InferenceData."""
    parts, fixed, free = [], {}, []
    kd_prior = Prior("log-uniform", (3e3, 3e5))
    for i in ISOLATORS:
        sd = load_bundled(f"sdof-isolator-{i}")
        t2 = published_table(f"sdof-isolator-{i}", "table2")
        m = sd.rig.m1_kg
        c = float(damping_coefficient(m, t2["f_n_hz"][0], t2["damping_ratio"][0]))
        fixed[f"c_{i}"] = c
        free.append(Param(f"k_d_{i}", "N/m", f"isolator {i} stiffness", 8e4, (0, math.inf),
                          kd_prior))
        base = {"model": {"builtin": "linear"}, "fixed": {"c": c},
                "free": {"k_d": {}}, "likelihood": {"use_damping": False}}
        pb_s = CalibrationProblem(_lowest(sd, [1]), parse_model_spec(base))
        md = {**base, "free": {"k_d": {}, "k_r": {"prior": "log-uniform",
                                                   "args": [1e2, 1e8]}},
              "fixed": {"c": c, "I2": 0.0},
              "likelihood": {"use_damping": False, "modes": [1, 2]}}
        pb_m = CalibrationProblem(_lowest(load_bundled(f"mdof-isolator-{i}"), [1, 2]),
                                  parse_model_spec(md))
        ren = {"k_d": f"k_d_{i}", "c": f"c_{i}"}
        parts += [(f"sdof{i}", pb_s.likelihood, ren), (f"mdof{i}", pb_m.likelihood, ren)]
    free.append(Param("k_r", "N m/rad", "clamp rotational stiffness", 1e4, (0, math.inf),
                      Prior("log-uniform", (1e2, 1e8)), (True, False)))
    free.append(Param("sigma_f_model", "Hz", "model error", 1.0, (0, math.inf),
                      Prior("halfnormal", (1.0,))))
    lik = JointLikelihood(parts)
    space = ParameterSpace(free, fixed=fixed, order=lik.param_names)
    lp = LogPosterior(space, lik)
    root = np.random.SeedSequence(seed)
    r1, r2, r3 = (np.random.default_rng(s) for s in root.spawn(3))
    m = find_map(lp, space, r1, n_starts=6)
    scale = np.maximum(1e-4 * np.abs(m.theta), 1e-3)
    init = np.stack([initial_ball(m.theta, scale, 16, r2, space, lp)
                     for _ in range(n_ensembles)])
    res = sample(lp, space, n_walkers=16, n_ensembles=n_ensembles, max_steps=max_steps,
                 init=init, seed=r3, check_every=200)
    with warnings.catch_warnings(record=True) as wl:
        warnings.simplefilter("always")
        diag = check(res)
    idata = to_inference_data(res, lik, space)
    d = out / "A_quasilinear"
    d.mkdir(parents=True, exist_ok=True)
    save(idata, d / "posterior.nc")
    return parameter_summary(idata), dict(zip(space.names, m.theta, strict=True)), \
        [str(w.message) for w in wl] + list(diag.warnings)


def nonlinear(i: int, out: Path, seed=0, max_steps=6000):
    """Part B for isolator ``i``: the calibrate() result."""
    pb = CalibrationProblem(f"sdof-isolator-{i}", "paper")
    with warnings.catch_warnings(record=True) as wl:
        warnings.simplefilter("always")
        res = calibrate(pb, out / f"B_isolator_{i}", seed=seed, max_steps=max_steps)
    return pb, res, [str(w.message) for w in wl]


def paper_check(i: int) -> dict:
    """The numbers behind the comparison with the paper (isolator i, Table 2 data):
    r.m.s. deflections at the levels under the linear model, the f_n the paper's
    (alpha', gamma') gives by equivalent linearisation, the measured f_n, the gamma
    alpha = 2 would need for the measured top-level shift, and |gamma|_m (single-valued
    Eq. 8 within 5 sigma)."""
    pb = CalibrationProblem(f"sdof-isolator-{i}", "paper")
    ds = pb.dataset
    t = ds.modal
    m = ds.rig.m1_kg
    k0 = float(effective_stiffness(m, t.frequency_hz[0]))
    c0 = float(damping_coefficient(m, t.frequency_hz[0], t.damping_ratio[0]))
    a, g = PAPER[i]
    ref = pb.spec.gamma_ref_m
    lin = pb.predictor
    th = np.array([[k0, c0, a, 0.0]])
    from calib.likelihood.modal_predict import _sdof_variance
    lo, hi = lin.band
    sig = np.array([math.sqrt(_sdof_variance(k0, c0, m, lv**2 / (hi - lo), 2 * math.pi * lo,
                                             2 * math.pi * hi)) for lv in lin.levels])
    th[0, 3] = g * ref ** (a - 1) / k0
    f_paper, _, ok = lin(th)
    coef = 2 ** 1.5 / math.sqrt(math.pi)  # E[x G]/sigma^2 factor at alpha = 2
    f_top = t.frequency_hz[-1]
    k_top = m * (2 * math.pi * f_top) ** 2
    g_need = (k0 - k_top) / (coef * sig[-1])  # first estimate at the linear sigma
    g_m = k0 / (2 * 5 * sig[-1])
    return {"levels_n": lin.levels.tolist(), "sigma_um": (sig * 1e6).tolist(),
            "f_measured_hz": t.frequency_hz.tolist(),
            "f_with_paper_gamma_hz": f_paper[0, :, 0].tolist(), "valid": ok[0].tolist(),
            "gamma_needed_alpha2": g_need, "gamma_m_alpha2": g_m, "k_d0": k0, "c0": c0}


def _fmt(x):
    return f"{x:.4g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/paper_posteriors")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="short chains (smoke run)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    steps = 600 if a.quick else 3000
    lines = ["# Posteriors from the bundled Richards & Singh tables", ""]
    sA, mapA, wA = quasi_linear(out, a.seed, max_steps=steps,
                                n_ensembles=2 if a.quick else 4)
    lines += ["## A. Quasi-linear model: k_d per isolator + one clamp stiffness k_r", "",
              "| parameter | unit | median | 5 % | 95 % | R-hat |", "|---|---|---|---|---|---|"]
    for n, p in sA.items():
        lines.append(f"| {n} | {p['unit']} | {_fmt(p['median'])} | {_fmt(p['q05'])} | "
                     f"{_fmt(p['q95'])} | {p['r_hat']:.3f} |")
    lines += ["", "paper_reproduction.py's least-squares k_r: 1.77e4 N m/rad.", ""]
    lines += [f"- warning: {w}" for w in wA]
    lines += ["", "## B. Eq. 8 (alpha, gamma) from Table 2, equivalent linearisation", ""]
    for i in (1, 3):
        pb, res, w = nonlinear(i, out, a.seed, max_steps=2000 if a.quick else 8000)
        chk = paper_check(i)
        s = res.summary["parameters"]
        ap_, gp = PAPER[i]
        lines += [f"### Isolator {i}", "",
                  "| parameter | unit | median | 5 % | 95 % | paper |", "|---|---|---|---|---|---|"]
        for n, p in s.items():
            paper = {"alpha": _fmt(ap_), "gamma": _fmt(gp)}.get(n, "")
            lines.append(f"| {n} | {p['unit']} | {_fmt(p['median'])} | {_fmt(p['q05'])} | "
                         f"{_fmt(p['q95'])} | {paper} |")
        sig = chk["sigma_um"]
        lines += ["", f"r.m.s. isolator deflection at the tabulated levels (linear model, "
                  f"white 0-1024 Hz): {', '.join(f'{x:.3g}' for x in sig)} um.",
                  f"Measured f_n: {', '.join(f'{x:.1f}' for x in chk['f_measured_hz'])} Hz; "
                  f"with the paper's alpha' = 2, gamma' = {gp:.3g} N/m^2: "
                  f"{', '.join(f'{x:.2f}' for x in chk['f_with_paper_gamma_hz'])} Hz "
                  f"(shift {chk['f_with_paper_gamma_hz'][-1] - chk['f_with_paper_gamma_hz'][0]:.2f}"
                  f" Hz; measured {chk['f_measured_hz'][-1] - chk['f_measured_hz'][0]:.1f} Hz).",
                  f"alpha = 2 would need gamma ~ {chk['gamma_needed_alpha2']:.3g} N/m^2 "
                  f"({chk['gamma_needed_alpha2'] / gp:.0f} x gamma') for the measured "
                  f"top-level shift, above the single-valued limit |gamma|_m = "
                  f"{chk['gamma_m_alpha2']:.3g} N/m^2 (Eq. 8 monotonic within 5 sigma): at "
                  "these micrometre deflections no alpha = 2 model reproduces Table 2. The "
                  "posterior moves to alpha < 2, where |dx|^(alpha-1) is larger at |dx| << 1 "
                  "m (§7's own argument), with a model-error scale sigma_f_model of "
                  f"{s['sigma_f_model']['median']:.2g} Hz (median): Eq. 8 with that alpha fits "
                  "the five levels. k_d is then the zero-amplitude stiffness, above the "
                  f"lowest-level m_d (2 pi f_n)^2 = {chk['k_d0']:.4g} N/m because alpha < 2 "
                  f"softens already at {sig[0]:.2g} um. gamma' (fitted by the paper by time "
                  "simulation of the m.d.o.f. rig at its highest measured force) is not "
                  "consistent with the s.d.o.f. levels under the stated white 0-1024 Hz "
                  "excitation.", ""]
        lines += [f"- warning: {x}" for x in w]
        lines.append("")
        (out / f"B_isolator_{i}" / "paper_check.json").write_text(json.dumps(chk, indent=1))
    text = "\n".join(lines)
    (out / "paper_posteriors.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
