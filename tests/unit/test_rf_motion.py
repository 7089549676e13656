"""Component tests: the displacement's motion estimate (sim.measure.motion) and the
errors-in-variables bias it removes from the restoring-force likelihood.

Statistics checked against independent Monte Carlo and against a virtual-rig data set
(exponential integrator of the rig, white sensor noise of declared r.m.s.)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal.windows import tukey

from calib.likelihood.restoring_force import RestoringForceLikelihood
from sim.effects import LinearSpring, Maxwell, PowerLawStiffness, ViscousDamper
from sim.errors import ParameterError
from sim.measure.motion import denoise, motion_gain, passed_noise_fraction
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

FS, N, SIGMA = 2048.0, 8192, 1e-7


def test_noise_only_record_has_no_motion_but_its_mean():
    rng = np.random.default_rng(3)
    for _ in range(5):
        beta = motion_gain(2e-3 + SIGMA * rng.standard_normal(N), FS, SIGMA)
        assert beta[0] == 1.0 and np.all(beta[1:] == 0.0)


def test_sine_of_whole_periods_is_recovered_far_below_the_sensor_noise():
    rng = np.random.default_rng(4)
    t = np.arange(N) / FS
    x0 = 3e-4 * np.sin(2 * np.pi * 10.0 * t) + 2e-5 * np.sin(2 * np.pi * 30.0 * t + 1.0)
    x = x0 + SIGMA * rng.standard_normal(N)
    beta = motion_gain(x, FS, SIGMA)
    f = np.fft.rfftfreq(N, 1.0 / FS)
    # both lines are kept whole; the error is the noise of the kept bins only
    for f0 in (10.0, 30.0):
        assert beta[np.argmin(np.abs(f - f0))] > 0.999
    kept = np.sum(beta)
    err = np.std(denoise(x, beta) - x0)
    assert kept < 0.05 * beta.size
    assert err < 2.0 * SIGMA * np.sqrt(kept / beta.size) and err < 0.2 * SIGMA


def test_random_motion_in_a_band_is_kept_and_the_noise_above_it_removed():
    rng = np.random.default_rng(5)
    f = np.fft.rfftfreq(N, 1.0 / FS)
    spec = (f > 1.0) & (f < 100.0)
    X = spec * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    x0 = np.fft.irfft(X, N)
    x0 *= 1e-4 / np.std(x0)
    beta = motion_gain(x0 + SIGMA * rng.standard_normal(N), FS, SIGMA)
    inside = (f > 5.0) & (f < 95.0)
    assert np.mean(beta[inside]) > 0.99
    assert np.max(beta[f > 200.0]) == 0.0


def test_passed_noise_fraction_equals_monte_carlo():
    """E|DFT_w(e)_k|^2 for an error of spectrum beta N: Monte Carlo filters white noise
    with sqrt(beta) (power gain beta), tapers the span and averages."""
    rng = np.random.default_rng(6)
    f = np.fft.rfftfreq(N, 1.0 / FS)
    beta = np.clip(1.0 - np.abs(f - 40.0) / 30.0, 0.0, 1.0)  # a soft line
    beta[(f > 300) & (f < 400)] = 1.0  # and a band
    i0, i1 = 400, N - 420
    w = tukey(i1 - i0, 0.1)
    bins = np.arange(1, 2900)
    g = passed_noise_fraction(beta, N, i0, i1, w, bins)
    R = 300
    acc = np.zeros(bins.size)
    for _ in range(R):
        e = np.fft.irfft(np.sqrt(beta) * np.fft.rfft(rng.standard_normal(N)), N)
        acc += np.abs(np.fft.rfft(e[i0:i1] * w)[bins]) ** 2
    mc = acc / R / np.sum(w**2)
    # block sums of 20 bins: sd of the Monte Carlo mean ~ 1 / sqrt(20 R) of the mean
    gb = np.add.reduceat(g, np.arange(0, bins.size, 20))
    mb = np.add.reduceat(mc, np.arange(0, bins.size, 20))
    sel = gb > 1.0
    assert np.all(np.abs(mb[sel] / gb[sel] - 1.0) < 5.0 / np.sqrt(20 * R))
    assert np.all(g[(bins * FS / (i1 - i0) > 120) & (bins * FS / (i1 - i0) < 250)] < 1e-3)
    assert np.all(g >= -1e-9) and np.all(g <= 1.0 + 1e-9)


@pytest.fixture(scope="module")
def null_sine(tmp_path_factory):
    """A 10-Hz sine component test of the Eq. 8 isolator (no Maxwell branch), the
    displacement sensor's noise times |K| ten times the force cell's."""
    plan = Plan.from_dict({
        "format": "isocal-rig-plan/1", "name": "null-sine", "seed": 11,
        "rig": {"kind": "component", "isolator": {"name": "Isolator 1 (virtual)"}},
        "isolator": {"effects": ["linear_spring", "viscous_damper", "power_law_stiffness"],
                     "params": {"k_d": 81.0e3, "c": 44.6, "alpha": 2.0, "gamma": 50.0e6}},
        "sensors": [{"name": "x_base", "quantity": "displacement", "at": "base",
                     "noise_rms": SIGMA},
                    {"name": "f_cell", "quantity": "force", "at": "m1", "noise_rms": 1e-3}],
        "runs": [{"type": "sine", "levels": [3e-4], "frequency_hz": 10.0,
                  "duration_s": 4.0, "sample_rate_hz": FS}],
    })
    ds, _ = simulate_plan(plan, tmp_path_factory.mktemp("nullsine") / "d")
    return ds, plan


def _branch_absorbing_10hz(theta, tau=3.5e-3, dc=20.0):
    """Eq. 8 + a Maxwell branch whose 10-Hz complex stiffness is taken out of k_d and c:
    the same law at 10 Hz, a smaller |K| above it."""
    w = 2 * np.pi * 10.0
    km = dc * (1 + (w * tau) ** 2) / tau
    re = km * (w * tau) ** 2 / (1 + (w * tau) ** 2)
    k, c, a, g = theta
    return np.array([k - re, c - dc, a, g, km, km * tau])


@pytest.mark.parametrize("denoised", [True, False])
def test_null_sine_truth_beats_a_branch_that_only_shrinks_K_off_the_drive(null_sine,
                                                                         denoised):
    ds, plan = null_sine
    base = LinearSpring() + ViscousDamper() + PowerLawStiffness()
    lik0 = RestoringForceLikelihood.from_dataset(ds, base, denoise_displacement=denoised)
    lik1 = RestoringForceLikelihood.from_dataset(ds, base + Maxwell(),
                                                 denoise_displacement=denoised)
    th0 = plan.theta
    l0 = lik0.log_likelihood_pointwise(th0[None]).sum()
    l1 = lik1.log_likelihood_pointwise(_branch_absorbing_10hz(th0)[None]).sum()
    (z,) = lik0.residuals(th0[None]).values()
    a = np.abs(z[0]) ** 2
    if denoised:
        # at the truth the residuals are at the noise level, and the truth wins
        assert abs(a.mean() - 1.0) < 4.0 / np.sqrt(a.size)
        assert l0 > l1
    else:
        # the measured displacement's noise fed to the law: the log-determinant of
        # sigma_F^2 + sigma_X^2 |K|^2 rewards the branch's smaller |K| off the drive
        assert l1 > l0 + 100.0


@pytest.mark.parametrize("denoised", [True, False])
def test_sindy_at_the_truth_sees_no_rate_dependence_in_the_motion_estimate(null_sine,
                                                                           denoised):
    """The term search's residual force at the true parameters: along the motion estimate
    it is the force cell's noise; along the record the displacement noise through K looks
    like a rate-dependent force (errors in variables) to the time-domain bootstrap search.
    The stability search (the default) refuses these fixed-sine records: their evidence
    sits in the drive's few lines, too few blocks to halve."""
    from calib.discrepancy.term_search import term_search
    from sim.measure.restoring_force import restoring_force_from_run

    ds, plan = null_sine
    rf = [restoring_force_from_run(ds, r, denoise_displacement=denoised) for r in ds.runs]
    rate = {"maxwell", "prony_series", "fractional_kelvin_voigt"}
    ts = term_search(rf, isolator=plan.isolator, theta=plan.theta, method="bootstrap")
    p = max([t.inclusion_probability for t in ts.ranked if rate & set(t.effects)],
            default=0.0)
    assert (p < 0.5) if denoised else (p > 0.5)
    # fixed-sine records: too few blocks of DFT lines for the stability search
    with pytest.raises(ParameterError, match="method='bootstrap'"):
        term_search(rf, isolator=plan.isolator, theta=plan.theta)
