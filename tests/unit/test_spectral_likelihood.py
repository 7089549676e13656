"""SpectralLikelihood: Bendat-Piersol variance, bin independence, model FRFs, -inf rows.

Synthetic records here are built in the frequency domain, independently of the code under
test: a periodic band-limited random force (sim.excitation.random_force) and its exact
steady-state response a = IDFT(H(f) F(f)) with the textbook s.d.o.f. accelerance
H = -w^2 / (k - m w^2 + i w c), plus white sensor noise.
"""

import math

import numpy as np
import pytest

from calib.likelihood.spectral import ResponseChannel, RunData, SpectralLikelihood
from sim.beam.fe import frf as fe_frf
from sim.beam.fe import mdof_structure
from sim.effects import linear_model, paper_model
from sim.excitation import random_force
from sim.rigs import MdofRig, SdofRig
from sim.structure import sdof_structure

M1, KD, C = 1.33, 81e3, 44.6
FS = 256.0


def _acc(f_hz, k=KD, c=C, m=M1):
    w = 2 * np.pi * f_hz
    return -(w**2) / (k - m * w**2 + 1j * w * c)


def _run(seed, level=0.3, duration=16.0, noise=2e-2, label="r"):
    f = random_force(duration, FS, level, band_hz=(0.0, 100.0), rng=seed).f
    F = np.fft.rfft(f)
    fr = np.fft.rfftfreq(f.size, 1 / FS)
    a = np.fft.irfft(_acc(fr) * F, f.size)
    a = a + noise * np.random.default_rng(seed + 1000).standard_normal(f.size)
    return RunData(label, FS, f, {"a1": a}, level_rms_n=level, band_hz=(0.0, 100.0),
                   periodic=True)


def _lik(runs, **kw):
    st = sdof_structure(SdofRig(m1=M1, k_d=1.0))
    return SpectralLikelihood(runs, st, linear_model(), [ResponseChannel("a1")], **kw)


def _z(duration, seeds, **kw):
    z, nd = [], None
    for s in seeds:
        lik = _lik([_run(s, noise=0.05, duration=duration)], **kw)
        z.append(next(iter(lik.residuals(np.array([[KD, C]])).values()))[0])
        nd = lik.spectra[0].n_effective
    return np.concatenate(z), nd


def test_bendat_piersol_variance_matches_scatter_of_h1():
    # standardised residuals z = (H1 - H_true)/s with the estimated Bendat-Piersol s^2
    # (n_d - 1 correction): E|z|^2 = m / (m - 1), m = n_d - 1 complex degrees of freedom
    # of s^2 -- near 1 for many averages, 1.2 for 16-s records of 4-s segments
    for duration, seeds in ((64.0, range(4)), (16.0, range(12))):
        z, nd = _z(duration, seeds)
        assert z.size > 700
        m = nd - 1.0
        m2 = np.mean(np.abs(z) ** 2)
        assert abs(m2 / (m / (m - 1.0)) - 1.0) < 0.08, (duration, m2, nd)
        assert abs(np.mean(z.real**2) / np.mean(z.imag**2) - 1.0) < 0.15


def test_pointwise_terms_are_normalised_densities_of_the_noise_model():
    # Gaussian: mean over bins at the truth = -log(pi s^2) - E|z|^2; Student-t: the
    # density integrates to one over the complex plane (checked by quadrature)
    lik = _lik([_run(3, noise=0.05, duration=64.0)], noise="gaussian")
    ll = lik.log_likelihood_pointwise(np.array([[KD, C]]))[0].reshape(-1, 2).sum(1)
    z = next(iter(lik.residuals(np.array([[KD, C]])).values()))[0]
    ref = -np.log(np.pi * lik.spectra[0].var[0]) - np.abs(z) ** 2
    np.testing.assert_allclose(ll, ref, rtol=1e-10)
    lt = _lik([_run(3, noise=0.05, duration=16.0)])
    m = lt.spectra[0].n_effective - 1
    r = np.linspace(0, 60, 200001)  # |e| / s, density of |e|^2 radial integral
    dens = (1 + r**2 / m) ** (-(m + 1)) / np.pi
    assert abs(np.trapezoid(dens * 2 * np.pi * r, r) - 1.0) < 1e-3
    # and the likelihood uses exactly that kernel
    llt = lt.log_likelihood_pointwise(np.array([[KD, C]]))[0].reshape(-1, 2).sum(1)
    zt = next(iter(lt.residuals(np.array([[KD, C]])).values()))[0]
    v = lt.spectra[0].var[0]
    np.testing.assert_allclose(llt, np.log((1 + np.abs(zt) ** 2 / m) ** (-(m + 1))
                                           / (np.pi * v)), rtol=1e-9)


def test_bin_stride_makes_residuals_uncorrelated():
    # Hann: H1 errors of adjacent bins correlate by |2/3|^2 = 0.44; two bins apart 1/36
    z1 = []
    for s in range(8):
        run = _run(s, noise=0.05)
        z1.append(next(iter(_lik([run], bin_stride=1).residuals(
            np.array([[KD, C]])).values()))[0])
    z = np.concatenate([np.stack([a[:-2], a[1:-1], a[2:]]) for a in z1], axis=1)
    rho1 = abs(np.mean(z[0] * np.conj(z[1]))) / np.mean(np.abs(z[0]) ** 2)
    rho2 = abs(np.mean(z[0] * np.conj(z[2]))) / np.mean(np.abs(z[0]) ** 2)
    assert 0.3 < rho1 < 0.6  # 4/9 for locally white spectra
    assert rho2 < 0.1       # 1/36


def test_linear_model_frf_equals_textbook_sdof_and_fe_frf():
    run = _run(0)
    lik = _lik([run])
    H, ok = lik.predict_frf(np.array([[KD, C], [70e3, 30.0]]))
    f = lik.spectra[0].f_hz
    h = next(iter(H.values()))
    assert ok.all()
    np.testing.assert_allclose(h[0], _acc(f), rtol=1e-10)
    np.testing.assert_allclose(h[1], _acc(f, 70e3, 30.0), rtol=1e-10)
    # m.d.o.f.: m1 and the beam point under the isolator against the FE direct solution
    rig = MdofRig(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=M1, k_d=1.0,
                  m2=6.7, a=0.335, a2=0.335, zeta_beam=0.02)
    st = mdof_structure(rig, 4, reduction="rotations")
    chans = [ResponseChannel("a1"), ResponseChannel("a2", dof=None, location_m=0.335)]
    run2 = RunData("m", FS, run.force, {"a1": run.responses["a1"], "a2": run.responses["a1"]})
    lm = SpectralLikelihood([run2], st, linear_model(), chans)
    H, ok = lm.predict_frf(np.array([[KD, C]]))
    f = lm.spectra[0].f_hz
    ref = fe_frf(st, KD, C, f, ["m1", st.dofs[st.isolator[1]]], quantity="accelerance")
    np.testing.assert_allclose(H["H_a1_m"][0], ref[0], rtol=1e-8)
    np.testing.assert_allclose(H["H_a2_m"][0], ref[1], rtol=1e-8)


def test_linearised_frf_uses_eq8_gaussian_stiffness_at_the_run_level():
    # Eq. 8 with alpha = 2: k_eq = k_d - 2 sqrt(2/pi) gamma sigma_x (Gaussian
    # linearisation); the model FRF at the run's level is the linear one with k_eq
    from sim.linearize import equivalent_linearization
    run = _run(1, level=0.8842)
    st = sdof_structure(SdofRig(m1=M1, k_d=1.0))
    lik = SpectralLikelihood([run], st, paper_model(), [ResponseChannel("a1")],
                             frf_method="linearized")
    th = np.array([KD, C, 2.0, 1.2e8])
    H, ok = lik.predict_frf(th[None])
    e = equivalent_linearization(st, paper_model(), th, level_rms_n=0.8842,
                                 band_hz=(0.0, 100.0))
    k_eq = KD - 2 * math.sqrt(2 / math.pi) * 1.2e8 * float(e.sigma_dx)
    assert ok.all()
    assert 0.02 < 1 - k_eq / KD < 0.1  # a softening of a few per cent at the top level
    np.testing.assert_allclose(next(iter(H.values()))[0], _acc(lik.spectra[0].f_hz, k_eq),
                               rtol=1e-6)


def test_invalid_sets_give_minus_inf_rows_never_nan():
    run = _run(2, level=0.8842)
    st = sdof_structure(SdofRig(m1=M1, k_d=1.0))
    lik = SpectralLikelihood([run], st, paper_model(), [ResponseChannel("a1")],
                             frf_method="linearized")
    th = np.array([[KD, C, 2.0, 1.2e8],       # fine
                   [-KD, C, 2.0, 1.2e8],      # negative stiffness: out of bounds
                   [KD, C, 2.0, 2e9],         # multi-valued Eq. 8 at this level
                   [KD, C, 0.5, 1.2e8]])      # alpha out of bounds
    ll = lik.log_likelihood_pointwise(th)
    assert not np.any(np.isnan(ll))
    assert np.all(np.isfinite(ll[0]))
    assert np.all(ll[1:] == -np.inf)
    pred = lik.predict(th)
    v = next(iter(pred.values()))
    assert np.all(np.isfinite(v[0])) and np.all(np.isnan(v[1:]))


def test_layout_names_and_posterior_predictive_noise():
    runs = [_run(4, level=0.1, label="low"), _run(5, level=0.8, label="high")]
    lik = _lik(runs)
    assert lik.obs_names == ("H_a1_low", "H_a1_high")
    nb = lik.spectra[0].f_hz.size
    assert lik.n_obs == 2 * nb * 2
    f = lik.coords()["freq_low"]
    assert f[0] >= 5.0 and f[-1] <= 100.0
    np.testing.assert_allclose(np.diff(f), 2 * FS / 1024)  # 0.25 Hz bins, stride 2
    # replicated H1 scatter around the model with the Bendat-Piersol sd
    th = np.tile([KD, C], (400, 1))
    rep = lik.predict(th, rng=7)["H_a1_high"]
    mean = lik.predict(th[:1])["H_a1_high"][0]
    z = (rep - mean) / np.sqrt(lik.spectra[1].var[0] / 2)[:, None]
    m = lik.spectra[1].n_effective - 1  # Student-t replicates: E z^2 = m / (m - 1)
    assert abs(np.mean(z**2) / (m / (m - 1)) - 1.0) < 0.05


def test_free_rig_parameter_builds_the_structure_per_set():
    # a free beam modulus E: each set gets its own FE model; at E = 70 GPa the FRFs equal
    # those of the fixed structure, and the beam point's FRF moves with E
    from calib.likelihood.spectral import RigStructure
    rig = MdofRig(L=0.67, width=0.1, thickness=0.00956, E=70e9, rho=2700.0, m1=M1, k_d=1.0,
                  m2=6.7, a=0.335, a2=0.335, zeta_beam=0.02)
    b = RigStructure(rig, ("E",))
    run = _run(8)
    run = RunData("r", FS, run.force, {"a1": run.responses["a1"], "a2": run.responses["a1"]})
    ch = [ResponseChannel("a1"), ResponseChannel("a2", dof=None, location_m=0.2)]
    free = SpectralLikelihood([run], b, linear_model(), ch, rig_params=("E",))
    fixed = SpectralLikelihood([run], b.fixed(), linear_model(), ch)
    assert free.param_names == ("k_d", "c", "E")
    H, ok = free.predict_frf(np.array([[KD, C, 70e9], [KD, C, 60e9], [KD, C, -1.0]]))
    H0, _ = fixed.predict_frf(np.array([[KD, C]]))
    assert ok.tolist() == [True, True, False]
    np.testing.assert_allclose(H["H_a2_r"][0], H0["H_a2_r"][0], rtol=1e-10)
    assert np.max(np.abs(H["H_a2_r"][1] / H0["H_a2_r"][0] - 1)) > 0.05


def test_validation_names_the_field():
    run = _run(6)
    with pytest.raises(Exception, match="band_hz"):
        _lik([run], band_hz=(150.0, 200.0))
    with pytest.raises(Exception, match="a2"):
        SpectralLikelihood([run], sdof_structure(SdofRig(m1=M1, k_d=1.0)), linear_model(),
                           [ResponseChannel("a2")])
