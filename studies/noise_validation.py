"""Validation of sim.measure.noise_estimate against the virtual rig's true sensor noise.

For each plan, seed and noise scale: simulate the plan's first random run at a few levels
(short records), drop every declared ``noise_rms`` and estimate it from the data; print
estimate / truth, the method, the band and the dof per sensor (docs/noise-estimation.md
quotes the table). Usage: ``python studies/noise_validation.py [OUT_DIR]``.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import tomllib
from pathlib import Path

from sim.dataset.schema import Dataset
from sim.measure.noise_estimate import estimate_noise
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

PLANS = Path(__file__).resolve().parent / "plans"

CASES = [  # plan, levels (N r.m.s. or m r.m.s.), duration s, noise scale
    ("hidden_none", (0.1, 0.6, 2.0), 8.0, 1.0),
    ("hidden_none", (0.1, 0.6, 2.0), 8.0, 0.1),
    ("hidden_cubic_damping", (0.1, 0.6, 2.0), 8.0, 1.0),
    ("hidden_bouc_wen", (0.1, 0.6, 2.0), 8.0, 1.0),
    ("hidden_coulomb_friction", (0.1, 0.6, 2.0), 8.0, 1.0),
    ("component-isolator-1", (1e-5, 3e-5, 1e-4), 4.0, 1.0),
    ("sdof-isolator-1-eq8", (0.0128, 0.2937, 0.8842), 4.0, 1.0),
]
SEEDS = (11, 12, 13)


def _strip(ds):
    sens = tuple(dataclasses.replace(s, noise_rms=None) for s in ds.sensors)
    runs = tuple(dataclasses.replace(r, sensors=()) for r in ds.runs)
    return Dataset(name=ds.name, rig=ds.rig, sensors=sens, runs=runs)


def one(out, plan, levels, duration, scale, seed):
    doc = tomllib.loads((PLANS / f"{plan}.toml").read_text())
    doc["seed"] = seed
    doc["runs"] = [r for r in doc["runs"] if r["type"] == "random"][:1]
    r = doc["runs"][0]
    r.pop("level", None)
    r["levels"], r["duration_s"] = list(levels), duration
    for s in doc["sensors"]:
        s["noise_rms"] *= scale
    doc.setdefault("simulation", {})["oversample"] = 4
    ds, _ = simulate_plan(Plan.from_dict(doc), Path(out) / f"{plan}-{seed}-{scale}")
    return ds, estimate_noise(_strip(ds))


def main(out):
    print("| plan | noise x | seed | sensor | estimate / truth | method | band (Hz) | dof |")
    print("|---|---|---|---|---|---|---|---|")
    for plan, levels, duration, scale in CASES:
        for seed in SEEDS:
            ds, est = one(out, plan, levels, duration, scale, seed)
            for s in ds.sensors:
                e = est[s.name]
                ratio = "None (upper bound %.3g x)" % (e.upper_rms / s.noise_rms) \
                    if e.rms is None and e.upper_rms else \
                    ("None" if e.rms is None else f"{e.rms / s.noise_rms:.3f}")
                band = "" if e.band_hz is None else f"{e.band_hz[0]:.0f}-{e.band_hz[1]:.0f}"
                print(f"| {plan} | {scale:g} | {seed} | {s.name} | {ratio} | {e.method} | "
                      f"{band} | {e.dof:.0f} |", flush=True)


if __name__ == "__main__":
    if len(sys.argv) > 1:
        main(sys.argv[1])
    else:
        with tempfile.TemporaryDirectory() as d:
            main(d)
