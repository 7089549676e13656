"""TimeDomainLikelihood / RigSimulator: steady state, discretisation order, decimation,
noise model, -inf rows, layout.

The reference steady state of the linear s.d.o.f. rig under a periodic band-limited force
is computed in the frequency domain (a = IDFT(H F), H the textbook accelerance), not by
the code under test.
"""

import numpy as np
import pytest

from calib.likelihood.spectral import ResponseChannel, RunData
from calib.likelihood.timedomain import RigSimulator, TimeDomainLikelihood, _brickwall
from sim.effects import Maxwell, linear_model, paper_model
from sim.excitation import random_force
from sim.rigs import SdofRig
from sim.structure import sdof_structure

M1, KD, C = 1.33, 81e3, 44.6
FS = 256.0
ST = sdof_structure(SdofRig(m1=M1, k_d=1.0))


def _acc(f_hz, k=KD, c=C, m=M1):
    w = 2 * np.pi * f_hz
    return -(w**2) / (k - m * w**2 + 1j * w * c)


def _force(seed, duration=8.0, level=0.3):
    return random_force(duration, FS, level, band_hz=(0.0, 100.0), rng=seed).f


def _exact(f):
    F = np.fft.rfft(f)
    return np.fft.irfft(_acc(np.fft.rfftfreq(f.size, 1 / FS)) * F, f.size)


def _run(f, a, label="r"):
    return RunData(label, FS, f, {"a1": a}, band_hz=(0.0, 100.0), periodic=True)


def test_periodic_preroll_gives_the_exact_steady_state_second_order_in_the_step():
    f = _force(1)
    ref = _exact(f)
    errs = []
    for r in (4, 8, 16):
        sim = RigSimulator(ST, linear_model(), [ResponseChannel("a1")], [_run(f, ref)],
                           oversample=r)
        y, ok = sim.simulate_run(np.array([[KD, C]]), 0)
        assert ok.all()
        errs.append(np.linalg.norm(y[0, 0] - ref) / np.linalg.norm(ref))
    # first-order-hold input: relative error ~ (pi f_n / (r fs))^2 / 3 at the resonance
    # f_n = 39.3 Hz that dominates the response -> ratio 4 per halving of the step
    fn = np.sqrt(KD / M1) / (2 * np.pi)
    for r, e in zip((4, 8, 16), errs, strict=True):
        assert 0.5 < e / ((np.pi * fn / (r * FS)) ** 2 / 3) < 1.5, (r, e)
    assert 3.0 < errs[0] / errs[1] < 5.0 and 3.0 < errs[1] / errs[2] < 5.0
    # the default pre-roll (ln 1e6 / decay rate c / 2 m) settles the record: the first
    # and last seconds are equally accurate
    d = np.abs(y[0, 0] - ref)
    n1 = int(FS)
    assert np.max(d[:n1]) < 3 * np.max(d[-n1:]) + 1e-12


def test_brickwall_decimation_keeps_white_noise_white():
    g = np.random.default_rng(0)
    x = g.standard_normal(2**16)
    for q in (2, 4):
        y = _brickwall(x, q, x.size // q)
        assert abs(np.var(y) * q - 1.0) < 0.03
        rho = np.mean(y[1:] * y[:-1]) / np.var(y)
        assert abs(rho) < 0.03


def _lik_with_noise(sigma, seed=3, decimate=1, durations=(8.0,), iso=None, theta=(KD, C)):
    iso = iso or linear_model()
    runs = []
    for i, d in enumerate(durations):
        f = _force(seed + i, duration=d)
        runs.append(_run(f, np.zeros_like(f), label=f"r{i}"))
    clean = TimeDomainLikelihood(runs, ST, iso, [ResponseChannel("a1")], oversample=4)
    g = np.random.default_rng(seed)
    noisy = []
    for r, run in enumerate(runs):
        y, ok = clean.sim.simulate_run(np.array([list(theta) + [1.0]]), r)
        assert ok.all()
        noisy.append(_run(run.force, y[0, 0] + sigma * g.standard_normal(run.n_samples),
                          run.label))
    return TimeDomainLikelihood(noisy, ST, iso, [ResponseChannel("a1")], oversample=4,
                                decimate=decimate)


def test_noise_sd_maximising_the_likelihood_is_the_noise_level():
    # at the true model parameters the Gaussian log-likelihood in sigma peaks at the
    # sample noise sd; after decimation by q at sigma / sqrt(q) (white noise stays white)
    s0 = 0.02
    for q in (1, 2):
        lik = _lik_with_noise(s0, decimate=q)
        sig = np.linspace(0.5, 1.5, 201) * s0 / np.sqrt(q)
        ll = lik.log_likelihood(np.column_stack([np.full(sig.size, KD), np.full(sig.size, C),
                                                 sig]))
        best = sig[np.argmax(ll)]
        assert abs(best / (s0 / np.sqrt(q)) - 1.0) < 0.03
    # and the k_d curvature gives a sd that shrinks with the record as 1/sqrt(T)
    sds = []
    for T in (4.0, 16.0):
        lik = _lik_with_noise(s0, durations=(T,))
        h = 2.0
        ll = lik.log_likelihood(np.array([[KD - h, C, s0], [KD, C, s0], [KD + h, C, s0]]))
        sds.append(h / np.sqrt(-(ll[0] - 2 * ll[1] + ll[2])))
    assert abs(sds[0] / sds[1] - 2.0) < 0.25


def test_invalid_sets_and_failed_simulations_give_minus_inf():
    lik = _lik_with_noise(0.02)
    th = np.array([[KD, C, 0.02],
                   [KD, C, 0.0],      # sigma = 0
                   [KD, C, -0.01],    # sigma < 0
                   [-KD, C, 0.02],    # out of bounds
                   [KD, -C, 0.02]])   # negative damping: out of bounds
    ll = lik.log_likelihood_pointwise(th)
    assert not np.any(np.isnan(ll))
    assert np.all(np.isfinite(ll[0]))
    assert np.all(ll[1:] == -np.inf)
    pred = lik.predict(th)["y_a1_r0"]  # the noise sd does not enter the noise-free mean
    assert np.all(np.isnan(pred[3:])) and np.all(np.isfinite(pred[:3]))
    # a simulation that stops (status DIVERGED: |x| beyond max_abs_x) is -inf, not NaN
    tight = TimeDomainLikelihood(lik.runs, ST, linear_model(), [ResponseChannel("a1")],
                                 oversample=4, max_abs_x=1e-7)
    y, ok = tight.sim.simulate_run(th[:1], 0)
    assert not ok[0] and np.all(y == 0.0)
    assert np.all(tight.log_likelihood_pointwise(th[:1]) == -np.inf)


@pytest.mark.slow
def test_multivalued_eq8_simulation_gives_minus_inf():
    lik = _lik_with_noise(0.02, iso=paper_model(), theta=(KD, C, 2.0, 1e8))
    th = np.array([[KD, C, 2.0, 1e8, 0.02],
                   [KD, C, 2.0, 1e11, 0.02]])   # Eq. 8 multi-valued within the record
    ll = lik.log_likelihood_pointwise(th)
    assert np.all(np.isfinite(ll[0])) and np.all(ll[1] == -np.inf)


def test_block_layout_and_predictive_draws():
    lik = _lik_with_noise(0.02, durations=(8.0, 4.0), decimate=2)
    assert lik.param_names == ("k_d", "c", "sigma_a1")
    assert lik.obs_shapes() == {"y_a1_r0": (8,), "y_a1_r1": (4,)}
    assert lik.n_obs == 12
    np.testing.assert_allclose(lik.coords()["block_r0"], np.arange(8.0))
    obs = lik.observed()
    assert obs["y_a1_r0_series"].shape == (8, 128)
    th = np.tile([KD, C, 0.02 / np.sqrt(2)], (200, 1))
    rep = lik.predict(th, rng=5)["y_a1_r0_series"]
    mean = lik.predict(th[:1])["y_a1_r0_series"][0]
    assert abs(np.std(rep - mean) / (0.02 / np.sqrt(2)) - 1.0) < 0.02
    # the per-block sums are the whole-record Gaussian log density
    ll = lik.log_likelihood_pointwise(th[:1])[0]
    r = np.concatenate([v.ravel() for v in lik.residuals(th[:1]).values()])
    s = 0.02 / np.sqrt(2)
    ref = np.sum(-0.5 * (r / s) ** 2 - np.log(s) - 0.5 * np.log(2 * np.pi))
    assert abs(ll.sum() / ref - 1.0) < 1e-10


def test_free_rig_parameter_simulates_one_structure_per_set():
    # free m1: at the nominal mass the records equal the fixed-structure ones; a heavier
    # m1 changes them; m1 <= 0 is an invalid set
    from calib.likelihood.spectral import RigStructure
    f = _force(2, duration=4.0)
    b = RigStructure(SdofRig(m1=M1, k_d=1.0), ("m1",))
    run = _run(f, _exact(f))
    free = TimeDomainLikelihood([run], b, linear_model(), [ResponseChannel("a1")],
                                rig_params=("m1",))
    fixed = TimeDomainLikelihood([run], b.fixed(), linear_model(), [ResponseChannel("a1")])
    assert free.param_names == ("k_d", "c", "m1", "sigma_a1")
    y, ok = free.sim.simulate_run(np.array([[KD, C, M1, 1.0], [KD, C, 1.5, 1.0],
                                            [KD, C, -1.0, 1.0]]), 0)
    y0, _ = fixed.sim.simulate_run(np.array([[KD, C, 1.0]]), 0)
    assert ok.tolist() == [True, True, False]
    np.testing.assert_allclose(y[0], y0[0], rtol=0, atol=1e-12)
    assert np.max(np.abs(y[1] - y0[0])) > 0.1 * np.max(np.abs(y0))


def test_non_periodic_record_starts_at_rest_and_skips_the_transient():
    # a steady-state record declared non-periodic: the simulation starts from rest, the
    # default skip_s (settling time ln 1e6 / (c / 2 m) at the isolator's default theta)
    # drops the transient, and every remaining block's residual is the sensor noise alone
    f = _force(4, duration=8.0)
    s0 = 0.02
    a = _exact(f) + s0 * np.random.default_rng(1).standard_normal(f.size)
    run = RunData("np", FS, f, {"a1": a}, band_hz=(0.0, 100.0), periodic=False)
    lik = TimeDomainLikelihood([run], ST, linear_model(), [ResponseChannel("a1")],
                               oversample=8)
    t_settle = np.log(1e6) / (C / (2 * M1))
    assert abs(lik.sim.preroll_s / t_settle - 1) < 1e-3  # at the default c = 44.61
    assert lik.coords()["block_np"][0] == pytest.approx(round(t_settle * FS) / FS)
    r = lik.residuals(np.array([[KD, C, s0]]))["y_a1_np"][0]
    np.testing.assert_allclose(r.std(axis=-1) / s0, 1.0, atol=0.2)


@pytest.mark.parametrize("scheme", [{"extrapolate": False, "order": 3},
                                    {"extrapolate": True, "order": 3}, {}],
                         ids=["plain", "richardson", "default-order4"])
def test_auto_oversample_is_within_tol_noise_sd_of_the_exact_steady_state(scheme):
    # "auto" promises a model whose discretisation error over the whole record is about
    # tol = 0.1 noise sd (norm of all samples) at the reference parameters: checked against
    # the frequency-domain steady state, for two noise levels. Plain first-order hold:
    # the step-halving changes fall by 4 per doubling (second order) and 10x less noise
    # needs >= 2x the rate; Richardson: by >= 8 per doubling (the h^2 term is gone); the
    # default for a stateless isolator (one order-4 integration, quintic force input):
    # by >= 12 per doubling.
    extrapolate = scheme.get("extrapolate", False)
    f = _force(5, duration=8.0)
    ref = _exact(f)
    rs = []
    for sd in (1e-2, 1e-3):
        sim = RigSimulator(ST, linear_model(), [ResponseChannel("a1")], [_run(f, ref)],
                           noise_sd=sd, reference_theta=[KD, C], **scheme)
        chk = sim.oversample_check
        assert chk["order"] == scheme.get("order", 4) and sim.extrapolate == extrapolate
        assert chk["converged"] and chk["oversample"] == sim.r and sim.r >= 2
        y, ok = sim.simulate_run(np.array([[KD, C]]), 0)
        assert ok.all()
        assert np.linalg.norm(y[0, 0] - ref) / sd < 0.15, (sd, sim.r)
        ch = np.array([c[1] for c in chk["changes"]])
        ratio = (ch[:-1] / ch[1:])[-2:]  # the last two doublings (asymptotic range)
        if not scheme:
            assert np.all(ratio > 12.0), ratio
        elif extrapolate:
            assert np.all(ratio > 8.0), ratio
        else:
            assert np.all((ratio > 3.0) & (ratio < 5.0)), ratio
        rs.append(sim.r)
    assert rs[1] >= 2 * rs[0] if scheme.get("order") == 3 and not extrapolate \
        else rs[1] >= rs[0]


def test_auto_oversample_noise_estimate_reporting_and_validation():
    # without noise_sd the check uses the r.m.s. residual at the reference parameters:
    # at the true parameters that is the sensor noise
    s0 = 0.02
    f = _force(6, duration=8.0)
    a = _exact(f) + s0 * np.random.default_rng(2).standard_normal(f.size)
    lik = TimeDomainLikelihood([_run(f, a)], ST, linear_model(), [ResponseChannel("a1")],
                               reference_theta=[KD, C])
    chk = lik.sim.oversample_check
    assert chk["noise_sd_source"].startswith("residual")
    assert abs(chk["noise_sd"][0] / s0 - 1.0) < 0.05
    assert lik.constant_data()["oversample"] == lik.sim.r
    # stateless isolator: one order-4 integration, not the Richardson pair
    assert lik.sim.order == 4 and not lik.sim.extrapolate
    assert lik.constant_dims()["oversample"] == []
    # with internal states (integrated at order 3 by either scheme): the Richardson pair
    states = RigSimulator(ST, linear_model() + Maxwell(), [ResponseChannel("a1")],
                          [_run(f, a)], noise_sd=s0)
    assert states.order == 3 and states.extrapolate
    with pytest.raises(Exception, match="extrapolate"):
        RigSimulator(ST, linear_model(), [ResponseChannel("a1")], [_run(f, a)],
                     order=4, extrapolate=True)
    given = RigSimulator(ST, linear_model(), [ResponseChannel("a1")], [_run(f, a)],
                         oversample=8)
    assert given.r == 8 and not given.extrapolate
    # reference parameters that never simulate (|x| beyond max_abs_x at every rate): no
    # check is possible, the former default 4 is used and the report says why
    stuck = RigSimulator(ST, linear_model(), [ResponseChannel("a1")], [_run(f, a)],
                         noise_sd=s0, max_abs_x=1e-9, max_oversample=8)
    assert stuck.r == 4 and not stuck.oversample_check["converged"]
    assert "failed" in stuck.oversample_check["reason"]
    for bad in (0.0, -1.0, [1.0, 2.0], "x"):
        with pytest.raises(Exception, match="noise_sd"):
            RigSimulator(ST, linear_model(), [ResponseChannel("a1")], [_run(f, a)],
                         noise_sd=bad)
    for kw, name in (({"oversample_tol": 0.0}, "oversample_tol"),
                     ({"max_oversample": 100}, "max_oversample"),
                     ({"oversample": "fine"}, "oversample")):
        with pytest.raises(Exception, match=name):
            RigSimulator(ST, linear_model(), [ResponseChannel("a1")], [_run(f, a)], **kw)


def test_validation_names_the_field():
    f = _force(0)
    with pytest.raises(Exception, match="block_s"):
        TimeDomainLikelihood([_run(f, f)], ST, linear_model(), [ResponseChannel("a1")],
                             block_s=100.0)
    with pytest.raises(Exception, match="oversample"):
        TimeDomainLikelihood([_run(f, f)], ST, linear_model(), [ResponseChannel("a1")],
                             oversample=0)


def test_auto_oversample_rechecked_at_the_map_raises_a_rate_that_fails_there():
    # the construction checks the rate at reference parameters; a softer reference
    # (f_n halved: first-order-hold error ~ (pi f_n / (r fs))^2, 4x smaller) passes at a
    # lower rate than the data's own parameters need. calibrate's hook at the MAP
    # (prepare_at) must raise it until the model is within ~tol noise sd of the exact
    # steady state at those parameters.
    sd = 1e-3
    f = _force(5, duration=8.0)
    ref = _exact(f)
    lik = TimeDomainLikelihood([_run(f, ref)], ST, linear_model(), [ResponseChannel("a1")],
                               noise_sd=sd, reference_theta=[KD / 4, C], extrapolate=False,
                               order=3)
    r0 = lik.sim.r
    y0, _ = lik.sim.simulate_run(np.array([[KD, C]]), 0)
    err0 = np.linalg.norm(y0[0, 0] - ref) / sd
    assert err0 > 0.3, (r0, err0)  # the reference's rate is too coarse at [KD, C]
    rep = lik.prepare_at(np.array([KD, C, sd]))
    assert rep["oversample_before"] == r0 and rep["converged"]
    assert lik.sim.r == rep["oversample"] > r0
    assert lik.sim.oversample_check["recheck"] is rep
    assert lik.constant_data()["oversample"] == lik.sim.r
    y1, ok = lik.sim.simulate_run(np.array([[KD, C]]), 0)
    assert ok.all() and np.linalg.norm(y1[0, 0] - ref) / sd < 0.15
    # at parameters where the rate passes, it stays
    again = lik.prepare_at(np.array([KD, C, sd]))
    assert again["oversample"] == again["oversample_before"] == lik.sim.r
    # a given rate is the user's: not re-checked
    given = TimeDomainLikelihood([_run(f, ref)], ST, linear_model(), [ResponseChannel("a1")],
                                 oversample=4)
    assert given.prepare_at(np.array([KD, C, sd])) is None and given.sim.r == 4
