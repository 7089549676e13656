"""Recovery of known isolator parameters with the spectral (H1) likelihood.

Ground truth: data sets written by the virtual rig (``sim.virtual_rig.simulate_plan``)
at the five r.m.s. levels of Table 2, 16-s random records at 256 Hz (force white to
100 Hz), accelerometer noise 2 mm/s^2. The virtual rig integrates at 32 x 256 Hz so that
its data equal the continuous model to ~1e-5 (its default oversample 4 leaves a 0.5 %
first-order-hold error at 50-100 Hz, which the linear spectral model -- exact in
continuous time -- detects at these SNRs).

Acceptance (per free parameter): the central 90 % interval contains the truth and the
median lies within 2 posterior sd of it. s.d.o.f. linear: a real emcee run (2 ensembles);
m.d.o.f. linear: the Laplace approximation at the MAP.
Eq. 8: posterior by the Laplace approximation at the MAP in (k_d, c, alpha, log gamma)
(the (alpha, gamma) ridge gamma sigma^(alpha - 1) = const is straight in log gamma).
"""

import numpy as np
import pytest

from calib.laplace import laplace as calib_laplace
from calib.likelihood.spectral import SpectralLikelihood
from calib.posterior import LogPosterior
from calib.sampling import sample
from calib.space import ParameterSpace
from sim.effects import Prior, linear_model, paper_model
from sim.virtual_rig import simulate_plan

LEVELS = [0.0128, 0.0862, 0.1577, 0.2937, 0.8842]
LIN = {"k_d": 81e3, "c": 44.6}
EQ8 = {"k_d": 81e3, "c": 44.6, "alpha": 2.0, "gamma": 1.2e8}  # ~3 % f_n shift at the top
BEAM = {"length_m": 0.67, "width_m": 0.1, "thickness_m": 0.00956,
        "youngs_modulus_pa": 70e9, "density_kg_m3": 2700.0, "boundary": "clamped-clamped"}
ZETA_BEAM = 0.02


def plan(kind, params, *, duration=16.0, oversample=32, noise=2e-3, seed=1):
    """A virtual-rig plan: ``kind`` "sdof" or "mdof" (paper beam, m2 = 6.7 kg at L/2)."""
    effects = ["linear_spring", "viscous_damper"] + (["power_law_stiffness"]
                                                     if "alpha" in params else [])
    sensors = [{"name": "f1", "quantity": "force", "at": "m1", "noise_rms": 0.0},
               {"name": "a1", "quantity": "acceleration", "at": "m1", "noise_rms": noise}]
    p = {"format": "isocal-rig-plan/1", "name": f"recovery-{kind}", "seed": seed,
         "rig": {"kind": kind, "m1_kg": 1.33},
         "isolator": {"effects": effects, "params": dict(params)},
         "sensors": sensors,
         "runs": [{"type": "random", "levels": LEVELS, "duration_s": duration,
                   "sample_rate_hz": 256.0, "band_hz": [0.0, 100.0]}],
         "simulation": {"oversample": oversample}}
    if kind == "mdof":
        p["rig"].update({"beam": BEAM, "m2": {"mass_kg": 6.7, "location_m": 0.335},
                         "isolator": {"location_m": 0.335}})
        p["model"] = {"n_elements": 4, "reduction": "rotations", "zeta_beam": ZETA_BEAM}
        sensors.append({"name": "a2", "quantity": "acceleration", "at": "beam",
                        "location_m": 0.335, "noise_rms": noise})
    return p


def make_dataset(tmp_path_factory, name, p):
    out = tmp_path_factory.mktemp("vr") / name
    ds, truth = simulate_plan(p, out)
    return ds


# --- posterior checks --------------------------------------------------------------------

def check_recovery(draws, truth, names):
    """90 % interval contains the truth and |median - truth| < 2 sd, per parameter."""
    for j, n in enumerate(names):
        x = draws[:, j]
        lo, med, hi = np.quantile(x, [0.05, 0.5, 0.95])
        sd = np.std(x)
        assert lo <= truth[j] <= hi, (n, lo, truth[j], hi)
        assert abs(med - truth[j]) < 2 * sd, (n, med, truth[j], sd)


def laplace(f, x0, scale):
    """MAP and Laplace covariance -H^-1 (``calib.laplace.laplace``: batched central
    differences, FD steps refined to 0.2 posterior sd)."""
    r = calib_laplace(f, x0, scale)
    assert r.converged, "MAP is not a local maximum"
    return r.x, r.cov


def laplace_draws(x, cov, n=20000, seed=0):
    return np.random.default_rng(seed).multivariate_normal(x, cov, size=n)


def emcee_draws(lik, priors, x_map, cov, *, n_walkers=16, n_steps=600, burn=200, seed=3):
    """A real emcee run (2 ensembles) started in a Laplace ball around the MAP."""
    space = ParameterSpace([(n, p) for n, p in priors.items()],
                           order=lik.param_names)
    lp = LogPosterior(space, lik)
    g = np.random.default_rng(seed)
    init = g.multivariate_normal(x_map, cov * 0.25, size=(2, n_walkers))
    res = sample(lp, space, n_walkers=n_walkers, n_ensembles=2, n_steps=n_steps,
                 burn=burn, init=init, seed=seed, store_blobs=False)
    return res.flat_samples(), res


def eq8_transformed(lik, extra=()):
    """log-likelihood in (k_d, c, alpha, log gamma, *extra)."""
    def f(z):
        t = np.array(z, float)
        t[:, 3] = np.exp(t[:, 3])
        return lik.log_likelihood(t)
    return f


def eq8_check(lik, truth, extra=(), extra_scale=()):
    t0 = np.array([truth["k_d"], truth["c"], truth["alpha"], np.log(truth["gamma"]), *extra])
    start = t0 * np.r_[1.001, 1.01, 1.01, 1.0, np.ones(len(extra))] + \
        np.r_[0, 0, 0, 0.05, np.zeros(len(extra))]
    x, cov = laplace(eq8_transformed(lik), start,
                     np.r_[t0[0] * 1e-3, t0[1] * 1e-2, 0.02, 0.1, *extra_scale])
    d = laplace_draws(x, cov)
    d[:, 3] = np.exp(d[:, 3])
    check_recovery(d, np.r_[truth["k_d"], truth["c"], truth["alpha"], truth["gamma"],
                            *extra], ["k_d", "c", "alpha", "gamma", *["s"] * len(extra)])
    return x, cov


# --- tests -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sdof_linear(tmp_path_factory):
    return make_dataset(tmp_path_factory, "sdof-lin", plan("sdof", LIN))


@pytest.fixture(scope="module")
def mdof_linear(tmp_path_factory):
    return make_dataset(tmp_path_factory, "mdof-lin", plan("mdof", LIN))


LIN_PRIORS = {"k_d": Prior("uniform", (5e4, 1.2e5)), "c": Prior("uniform", (10.0, 100.0))}


def test_sdof_linear_emcee_recovers_k_d_and_c(sdof_linear):
    lik = SpectralLikelihood.from_dataset(sdof_linear, linear_model())
    truth = np.array([LIN["k_d"], LIN["c"]])
    x, cov = laplace(lik.log_likelihood, truth * [1.002, 1.02], truth * [1e-3, 1e-2])
    draws, res = emcee_draws(lik, LIN_PRIORS, x, cov)
    assert np.all(res.acceptance_fraction > 0.2)
    check_recovery(draws, truth, ["k_d", "c"])
    # emcee and the Laplace approximation agree on the posterior sd (near-Gaussian)
    np.testing.assert_allclose(np.std(draws, axis=0), np.sqrt(np.diag(cov)), rtol=0.2)


def test_mdof_linear_laplace_recovers_k_d_and_c(mdof_linear):
    lik = SpectralLikelihood.from_dataset(mdof_linear, linear_model(),
                                          rig_overrides={"zeta_beam": ZETA_BEAM})
    assert lik.obs_names[:2] == ("H_a1_01_random_12_8mN", "H_a2_01_random_12_8mN")
    truth = np.array([LIN["k_d"], LIN["c"]])
    x, cov = laplace(lik.log_likelihood, truth * [1.002, 1.02], truth * [1e-3, 1e-2])
    check_recovery(laplace_draws(x, cov), truth, ["k_d", "c"])


@pytest.mark.slow
def test_sdof_eq8_recovers_k_d_c_alpha_gamma(tmp_path_factory):
    ds = make_dataset(tmp_path_factory, "sdof-eq8", plan("sdof", EQ8))
    lik = SpectralLikelihood.from_dataset(ds, paper_model(), frf_method="simulated",
                                          simulator_options={"oversample": 32})
    eq8_check(lik, EQ8)


@pytest.mark.slow
def test_mdof_eq8_recovers_k_d_c_alpha_gamma(tmp_path_factory):
    ds = make_dataset(tmp_path_factory, "mdof-eq8", plan("mdof", EQ8))
    lik = SpectralLikelihood.from_dataset(ds, paper_model(), frf_method="simulated",
                                          rig_overrides={"zeta_beam": ZETA_BEAM},
                                          simulator_options={"oversample": 32})
    eq8_check(lik, EQ8)
