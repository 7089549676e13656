"""Component-test signs end to end: virtual rig -> data set -> restoring-force likelihood.

The README's convention (dx = x_m1 - x_base, the driven base reads -dx with m1 blocked, the
cell at m1 reads -G) is only visible with a law that is *even* in dx: with an odd law a
consistent sign flip of both dx and G reads back the same. An asymmetric (x^2) stiffness
must therefore be preferred with its true sign by a wide margin.
"""

import tomllib
from pathlib import Path

import numpy as np

from calib.likelihood.restoring_force import RestoringForceLikelihood
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

PLAN = Path(__file__).resolve().parents[2] / "studies" / "plans" / "component-isolator-1.toml"


def test_even_stiffness_term_is_read_back_with_its_sign(tmp_path):
    doc = tomllib.loads(PLAN.read_text())
    doc["isolator"] = {"effects": ["linear_spring", "viscous_damper", "polynomial_stiffness"],
                       "params": {"k_d": 81.0e3, "c": 44.6, "k2": -4.0e7, "k3": 0.0}}
    doc["runs"] = [doc["runs"][1]]  # the 8-s random run
    plan = Plan.from_dict(doc)
    ds, _ = simulate_plan(plan, tmp_path / "comp")
    lik = RestoringForceLikelihood.from_dataset(ds, plan.isolator)
    th = np.array([plan.theta, plan.theta])
    j = list(plan.isolator.param_names).index("k2")
    th[1, j] = -th[1, j]
    ll = lik.log_likelihood(th)
    (z,) = lik.residuals(th[:1]).values()
    a = np.abs(z[0]) ** 2
    assert abs(a.mean() - 1.0) < 5.0 / np.sqrt(a.size)  # the true law fits to the noise
    assert ll[0] - ll[1] > 100.0, ll  # the flipped even term misfits
