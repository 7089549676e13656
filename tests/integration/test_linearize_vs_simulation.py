"""Equivalent linearisation against simulated random tests (the acceptance of the issue).

Chain for the "measured" effective modal parameters, as in the paper (§4): Gaussian white
force over 0-1024 Hz at the Table 2 r.m.s. levels, sampled at 2048 Hz for 192 s (the
paper's 24 blocks of 2^14 points; the compiled integrator needs ~30 ms per record),
time simulation of the non-linear rig (sim.integrate.simulate), 8th-order Chebyshev
anti-alias filter and decimation by 8, H1 with 2048-point Hann segments, LSCF/LSFD modal
fit. The H1 + modal-fit scatter of f_n over seeds is ~0.03 Hz at 192 s (~0.06 Hz at
64 s), well inside the 0.1 Hz acceptance.

Eq. 8 (alpha = 2) with gamma chosen from the closed form k_eq = k_d - 2 sqrt(2/pi) gamma
sigma, sigma^2 = G0 / (4 c k_eq) so that the top level shifts f_n by 2.5 Hz: predictions
within 0.1 Hz of the simulated f_n at every level, s.d.o.f. and the 4-DOF reduced
m.d.o.f. model. Breakdown: strong Coulomb friction, where the linearisation misses the
simulated f_n by far more than 0.1 Hz, the simulated dx is strongly non-Gaussian, and the
linearisation's own indicator (residual_ratio, ``reliable()``) flags it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.beam import fe
from sim.effects import (
    BoucWen,
    CoulombFriction,
    linear_model,
    paper_model,
    single_valued_limit,
)
from sim.excitation import random_force
from sim.integrate import simulate
from sim.linearize import LinStatus, equivalent_linearization
from sim.measure import fit_modes, h1, process_paper_chain
from sim.rigs import MdofRig, SdofRig
from sim.structure import sdof_structure

FS = 2048.0
RECORD_S = 192.0
M1, KD, ZETA = 1.3, 81.0e3, 0.068
C = 2 * ZETA * math.sqrt(KD * M1)  # SI, 44.6 N s/m
LEVELS = np.array([12.8, 86.2, 157.7, 293.7, 884.2]) * 1e-3  # Table 2, Isolator 1
F_N0 = math.sqrt(KD / M1) / (2 * math.pi)


def simulated_modes(structure, iso, theta, level, seed, n_modes, quantity, substeps=None):
    """f_n, zeta (Hz, 1) and dx of a simulated random test through the paper's chain."""
    e = random_force(RECORD_S, FS, level, rng=seed)
    rec = "a" if quantity == "accelerance" else "x"
    s = simulate(structure, iso, theta, e.f, FS, record=(rec,), substeps=substeps)
    assert s.ok, s.message
    y = getattr(s, rec)[:, 0]
    sig, fs_dec = process_paper_chain({"f": e.f, "y": y}, FS)
    H = h1(sig["f"], sig["y"], fs_dec, nperseg=2048)
    fit = fit_modes(H.f_hz, H.value, band_hz=(5.0, 95.0), n_modes=n_modes, max_order=12,
                    quantity=quantity, max_damping=0.9)
    assert fit.n_modes == n_modes
    return fit.frequencies_hz, fit.damping_ratios, s.dx


def gamma_for_shift(shift_hz):
    """gamma (N/m^2) giving f_n - shift at the top level, from the closed form."""
    k_eq = M1 * (2 * math.pi * (F_N0 - shift_hz)) ** 2
    sigma = math.sqrt(LEVELS[-1] ** 2 / 1024.0 / (4 * C * k_eq))
    return (KD - k_eq) / (2 * math.sqrt(2 / math.pi) * sigma), sigma


def test_sdof_eq8_effective_frequency_within_0p1_hz_of_simulated_random_test():
    st = sdof_structure(SdofRig(m1=M1, k_d=KD))
    gam, sigma = gamma_for_shift(2.5)
    # the Eq. 8 law stays single-valued beyond 5 sigma at the top level (paper §7)
    assert gam < single_valued_limit(KD, 2.0, 5 * sigma)
    theta = np.array([KD, C, 2.0, gam])
    lin = equivalent_linearization(st, paper_model(), theta, level_rms_n=LEVELS)
    assert np.all(lin.status == LinStatus.OK)
    f_pred = lin.f_n[:, 0]
    assert F_N0 - f_pred[-1] == pytest.approx(2.5, abs=0.3)  # a shift of a few Hz
    f_sim = np.empty(LEVELS.size)
    z_sim = np.empty(LEVELS.size)
    for i, lv in enumerate(LEVELS):
        f, z, _ = simulated_modes(st, paper_model(), theta, lv, seed=11 + i, n_modes=1,
                                  quantity="accelerance")
        f_sim[i], z_sim[i] = f[0], z[0]
    np.testing.assert_allclose(f_pred, f_sim, atol=0.1, rtol=0)
    # zeta: the H1 peak of a softening rig is broadened by its amplitude-dependent
    # stiffness, so the simulated zeta exceeds the prediction (by ~0.004 at the top level)
    np.testing.assert_allclose(lin.zeta[:, 0], z_sim, atol=0.006, rtol=0)
    assert np.all(z_sim[-1] >= lin.zeta[-1, 0])
    # the simulated shift is real: a linear model would miss it by > 2 Hz
    assert F_N0 - f_sim[-1] > 2.0


def test_mdof_4dof_eq8_both_isolator_modes_within_0p1_hz():
    rig = MdofRig(L=0.670, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=M1,
                  m2=6.7, I2=0.03, k_d=KD, zeta_beam=0.02)
    st = fe.mdof_structure(rig, 4, reduction="rotations")  # the paper's N_T = 4 model
    levels = np.array([13.4, 161.1, 800.0]) * 1e-3  # Table 3 range, N r.m.s.
    gam = 6.1e8
    theta = np.array([KD, C, 2.0, gam])
    lin = equivalent_linearization(st, paper_model(), theta, level_rms_n=levels)
    assert np.all(lin.status == LinStatus.OK)
    assert gam < single_valued_limit(KD, 2.0, 6 * lin.sigma_dx[-1])
    f0 = fe.natural_frequencies(st, KD, 2)
    assert f0[1] - lin.f_n[-1, 1] > 1.0  # mode 2 (m1 against the beam) shifts most
    for i, lv in enumerate(levels):
        f, _, _ = simulated_modes(st, paper_model(), theta, lv, seed=31 + i, n_modes=2,
                                  quantity="compliance")
        np.testing.assert_allclose(lin.f_n[i, :2], f, atol=0.1, rtol=0)


def test_strong_friction_breaks_the_gaussian_linearisation_and_is_flagged():
    """Limit 2 of sim.linearize: dry friction comparable to the elastic force."""
    st = sdof_structure(SdofRig(m1=M1, k_d=KD))
    c = 2 * 0.02 * math.sqrt(KD * M1)
    iso = linear_model() + CoulombFriction(v_eps=1e-5)
    level = LEVELS[-1]
    weak, strong = np.array([KD, c, 0.05]), np.array([KD, c, 0.2])
    lin = equivalent_linearization(st, iso, np.stack([weak, strong]), level_rms_n=level)
    assert np.all(lin.converged)
    # friction is pure damping for the linearisation: f_n unchanged
    np.testing.assert_allclose(lin.f_n[:, 0], F_N0, rtol=1e-3)
    f_w, _, dx_w = simulated_modes(st, iso, weak, level, seed=5, n_modes=1,
                                   quantity="accelerance", substeps=8)
    f_s, _, dx_s = simulated_modes(st, iso, strong, level, seed=5, n_modes=1,
                                   quantity="accelerance", substeps=8)
    assert abs(f_w[0] - lin.f_n[0, 0]) < 0.1  # weak friction: still valid
    assert abs(f_s[0] - lin.f_n[1, 0]) > 0.4  # strong friction: misses by >> 0.1 Hz

    def kurtosis(x):
        x = x - x.mean()
        return np.mean(x**4) / np.mean(x**2) ** 2

    assert kurtosis(dx_s) > 4.0  # far from the Gaussian 3
    assert kurtosis(dx_s) > kurtosis(dx_w)
    assert lin.reliable()[0] and not lin.reliable()[1]


def test_bouc_wen_hysteresis_wen_linearisation_within_0p1_hz():
    """Wen's method for a moderately hysteretic isolator: half of k_d hysteretic
    (k_bw = 40 kN/m saturating at F_y = k_bw / (beta + gamma_bw) = 2.7 N)."""
    st = sdof_structure(SdofRig(m1=M1, k_d=KD))
    iso = linear_model() + BoucWen()
    c = 2 * 0.05 * math.sqrt(KD * M1)
    theta = np.array([41.0e3, c, 40.0e3, 1.0e4, 0.5e4, 1.0])
    levels = LEVELS[[0, 4]]
    lin = equivalent_linearization(st, iso, theta, level_rms_n=levels)
    assert np.all(lin.status == LinStatus.OK)
    assert lin.f_n[0, 0] - lin.f_n[1, 0] > 0.2  # hysteresis softens at the top level
    for i, lv in enumerate(levels):
        f, _, dx = simulated_modes(st, iso, theta, lv, seed=41 + i, n_modes=1,
                                   quantity="accelerance", substeps=4)
        assert abs(f[0] - lin.f_n[i, 0]) < 0.1
        assert np.std(dx) == pytest.approx(lin.sigma_dx[i], rel=0.05)
