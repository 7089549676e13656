"""Virtual m.d.o.f. rig (paper §5, §7: N_be = 4, rotations reduced) against its FE model.

The data, read back from disk, must reproduce the FE model's accelerances (direct solution
``sim.beam.fe.frf``) at m1, at beam nodes and between nodes (Hermite interpolation), and a
modal fit of the beam sensor must find the model's first two modes.
"""

import numpy as np
import pytest

from sim.beam.fe import deflection, frf, natural_frequencies
from sim.measure import fit_modes, frf_estimate
from sim.virtual_rig import Plan, build_model, simulate_plan

FS = 2048.0
K, C = 81.0e3, 44.6
PLAN = {
    "name": "linear-mdof", "seed": 5,
    "rig": {"kind": "mdof", "m1_kg": 1.33,
            "beam": {"length_m": 0.67, "width_m": 0.1, "thickness_m": 0.00956,
                     "youngs_modulus_pa": 70e9, "density_kg_m3": 2700.0,
                     "boundary": "clamped-clamped"},
            "m2": {"mass_kg": 6.7, "location_m": 0.335},
            "isolator": {"location_m": 0.335}},
    "model": {"n_elements": 4, "reduction": "rotations", "zeta_beam": 0.02},
    "isolator": {"effects": ["linear_spring", "viscous_damper"],
                 "params": {"k_d": K, "c": C}},
    "sensors": [
        {"name": "f1", "quantity": "force", "at": "m1", "noise_rms": 1e-3},
        {"name": "a1", "quantity": "acceleration", "at": "m1", "noise_rms": 2e-4},
        {"name": "a2", "quantity": "acceleration", "at": "beam", "location_m": 0.335,
         "noise_rms": 2e-4},
        {"name": "a3", "quantity": "acceleration", "at": "beam", "location_m": 0.2,
         "noise_rms": 2e-4},
        {"name": "a4", "quantity": "acceleration", "at": "beam", "location_m": 0.1675,
         "noise_rms": 2e-4},
    ],
    "runs": [{"type": "random", "level": 1.0, "duration_s": 64.0, "sample_rate_hz": FS,
              "band_hz": [0.0, 200.0], "periods": 32, "amplitudes": "flat",
              "file": "pseudo.npz"}],
}


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    ds, truth = simulate_plan(PLAN, tmp_path_factory.mktemp("vr") / "mdof")
    _, st = build_model(Plan.from_dict(PLAN))
    run = ds.runs[0]
    names = ("a1", "a2", "a3", "a4")
    e = frf_estimate(run.data["f1"], np.stack([run.data[n] for n in names]), FS,
                     nperseg=4096, window="boxcar", overlap=0.0)
    return ds, truth, st, e


def test_truth_frequencies_are_the_fe_models(made):
    _, truth, st, _ = made
    assert st.dofs == ("m1", "w1", "w2", "w3")  # N_T = (N_be - 1) + 1
    np.testing.assert_allclose(truth["linear"]["undamped_frequencies_hz"],
                               natural_frequencies(st, K), rtol=1e-10)
    f = truth["linear"]["natural_frequencies_hz"]
    assert 20.0 < f[0] < f[1] < 60.0 < 200.0 < f[2]  # two modes in the band of Fig. 8


def test_h1_at_m1_and_beam_nodes_is_the_fe_accelerance(made):
    _, _, st, e = made
    sel = (e.f_hz >= 5.0) & (e.f_hz <= 100.0)
    for row, dof in ((0, "m1"), (1, "w2"), (3, "w1")):
        Hm = frf(st, K, C, e.f_hz[sel], dof, quantity="accelerance")
        rel = np.abs(e.h1[row, sel] - Hm) / np.max(np.abs(Hm))
        assert np.max(rel) < 0.01, dof
        # away from anti-resonances also line by line
        ok = np.abs(Hm) > 0.1 * np.max(np.abs(Hm))
        assert np.max(np.abs(e.h1[row, sel][ok] / Hm[ok] - 1)) < 0.01, dof


def test_h1_between_nodes_follows_the_hermite_field(made):
    _, _, st, e = made
    sel = (e.f_hz >= 5.0) & (e.f_hz <= 100.0)
    w = deflection(st, np.eye(st.n_dof), np.array([0.2]))[:, 0]
    assert w[0] == 0.0 and np.all(w[1:3] != 0)  # between nodes w1 and w2 (+ rotations)
    Hd = np.stack([frf(st, K, C, e.f_hz[sel], d, quantity="accelerance") for d in st.dofs])
    Hm = w @ Hd
    rel = np.abs(e.h1[2, sel] - Hm) / np.max(np.abs(Hm))
    assert np.max(rel) < 0.01


def test_beam_sensor_shows_the_first_two_modes(made):
    _, truth, _, e = made
    fit = fit_modes(e.f_hz, e.h1[2], band_hz=(5.0, 100.0), n_modes=2)
    f = truth["linear"]["natural_frequencies_hz"][:2]
    z = truth["linear"]["damping_ratios"][:2]
    np.testing.assert_allclose(np.sort(fit.frequencies_hz), f, atol=0.1)
    order = np.argsort(fit.frequencies_hz)
    np.testing.assert_allclose(fit.damping_ratios[order], z, atol=0.002)
    # the two-output fit (m1 and beam centre, the paper's H11 and H21) agrees too
    fit2 = fit_modes(e.f_hz, e.h1[:2], band_hz=(5.0, 100.0), n_modes=2, drive_index=0)
    np.testing.assert_allclose(np.sort(fit2.frequencies_hz), f, atol=0.1)


def test_relative_displacement_truth_matches_the_sensors(made):
    ds, truth, _, e = made
    run = ds.runs[0]
    # dx = x1 - w(a): its spectrum is (H_a1 - H_a2) / (-w^2) times the force; check r.m.s.
    # through Parseval on the pseudo-random lines (periodic: exact up to noise)
    f1 = run.data["f1"]
    d = run.data["a1"] - run.data["a2"]
    D, F = np.fft.rfft(d), np.fft.rfft(f1)
    fk = np.fft.rfftfreq(d.size, 1 / FS)
    lines = np.abs(F) > 0.5 * np.max(np.abs(F))  # the excited lines
    X = D[lines] / (-(2 * np.pi * fk[lines]) ** 2)
    rms = np.sqrt(2 * np.sum(np.abs(X) ** 2)) / d.size
    assert truth["runs"][0]["dx_rms_m"] == pytest.approx(rms, rel=0.01)
