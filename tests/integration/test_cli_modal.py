"""``isocal modal`` on a written data set of a simulated linear 2-DOF (m1 under a beam)."""

import argparse
import json
import re

import numpy as np
import pytest
from scipy import linalg, signal

from calib.cli import modal_cmd
from sim.dataset import Beam, Dataset, Isolator, Mass, Rig, Run, Sensor, write_dataset
from sim.excitation import fixed_sine, random_force, stepped_sine
from sim.measure import add_sensor_noise, mac

# lumped m.d.o.f. rig: m1 on the isolator k_d under the beam's effective mass/stiffness
M = np.diag([1.3, 8.0])
KD, KB = 81.0e3, 1.2e6
K = np.array([[KD, -KD], [-KD, KD + KB]])
C = 2.0 * M + 1.0e-4 * K  # Rayleigh: modes stay real, zeta_r = (2/w_r + 1e-4 w_r) / 2


def modes():
    w2, phi = linalg.eigh(K, M)  # mass-normalised
    w = np.sqrt(w2)
    return w / (2 * np.pi), 0.5 * (2.0 / w + 1.0e-4 * w), phi


def accelerance(f):
    w = 2 * np.pi * np.asarray(f)[:, None, None]
    e = np.broadcast_to(np.array([[1.0], [0.0]]), (w.shape[0], 2, 1))
    return (-(w[..., 0] ** 2) * np.linalg.solve(K - w**2 * M + 1j * w * C, e)[..., 0]).T


def _time_response(force, fs):
    """Exact (FOH) response of the 2-DOF to the sampled force: accelerations (2, n)."""
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    B = np.vstack([np.zeros((2, 1)), Mi[:, :1]])
    Cm = np.hstack([-Mi @ K, -Mi @ C])
    D = Mi[:, :1]
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, Cm, D), 1 / fs, method="foh")
    num, den = signal.ss2tf(Ad, Bd, Cd, Dd)
    return np.stack([signal.lfilter(b, den, force) for b in num])


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("mdof2")
    fs = 2048.0
    e = random_force(96.0, fs, 0.3, rng=1)
    X = np.fft.rfft(e.f)
    H = accelerance(np.fft.rfftfreq(e.f.size, 1 / fs))
    acc = np.fft.irfft(H * X, e.f.size)
    acc = add_sensor_noise(acc, 0.05 * np.std(acc, axis=1), rng=2)
    runs = [Run("random_300mN.npz", "random", fs,
                {"f1": add_sensor_noise(e.f, 1e-3, rng=3), "a1": acc[0],
                 "a2": -acc[1]})]  # a2 mounted upside down: direction "-x"
    fs_s = 1024.0
    # dwell 2 s: the second half is steady to ~2 % of the step transient of mode 1
    st = stepped_sine(5.0, 105.0, 1.0, 2.0, fs_s, 0.4, direction="up")
    a_s = _time_response(st.f, fs_s)
    runs.append(Run("sweep_up.npz", "sweep-up", fs_s, {"f1": st.f, "a1": a_s[0],
                                                       "a2": -a_s[1]},
                    start_hz=5.0, stop_hz=105.0, step_hz=1.0, dwell_s=2.0))
    sd = stepped_sine(105.0, 5.0, 1.0, 2.0, fs_s, 0.4, direction="down")
    a_d = _time_response(sd.f, fs_s)
    runs.append(Run("sweep_down.npz", "sweep-down", fs_s, {"f1": sd.f, "a1": a_d[0],
                                                           "a2": -a_d[1]},
                    start_hz=105.0, stop_hz=5.0, step_hz=1.0, dwell_s=2.0))
    sn = fixed_sine(30.0, 4.0, fs_s, 0.4)
    a_n = _time_response(sn.f, fs_s)
    runs.append(Run("sine_30Hz.csv", "sine", fs_s, {"f1": sn.f, "a1": a_n[0], "a2": -a_n[1]},
                    frequency_hz=30.0))
    rig = Rig(kind="mdof", m1_kg=1.3,
              beam=Beam(0.670, 0.100, 0.00956, 70e9, 2700.0, "clamped-clamped"),
              m2=Mass(6.7, 0.335), isolator=Isolator(name="linear", location_m=0.335))
    sensors = (Sensor("f1", "force", "m1"), Sensor("a1", "acceleration", "m1"),
               Sensor("a2", "acceleration", "beam", direction="-x", location_m=0.335))
    write_dataset(Dataset("lin-2dof", rig, sensors, tuple(runs)), root)
    return root


def _cli(argv, capsys):
    parser = argparse.ArgumentParser(prog="isocal")
    modal_cmd.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    assert args.func(args) == 0
    return capsys.readouterr().out


def test_modal_json_recovers_modes_of_every_run(dataset_dir, capsys):
    doc = json.loads(_cli(["modal", str(dataset_dir), "--json", "--n-modes", "2"], capsys))
    fn, zeta, phi = modes()
    assert doc["dataset"] == "lin-2dof"
    by_file = {r["file"]: r for r in doc["runs"]}
    assert set(by_file) == {"random_300mN.npz", "sweep_up.npz", "sweep_down.npz",
                            "sine_30Hz.csv"}
    rnd = by_file["random_300mN.npz"]
    assert rnd["method"] == "H1" and rnd["analysis_rate_hz"] == 256.0  # chain applied
    assert rnd["level_rms_n"] == pytest.approx(0.3, rel=0.01)
    # resolution check: the Hann noise bandwidth is <= 1/6 of the narrowest 2 zeta f_n,
    # so the paper-rule segment (n/24 = 1024 samples, 0.25 Hz) was lengthened
    assert 1.5 * 256.0 / rnd["nperseg"] <= np.min(2 * zeta * fn) / 6
    assert rnd["n_averages"] >= 15
    # standard errors reported, and the frequency errors are within them (4 sigma)
    f_rnd = np.array([m["frequency_hz"] for m in rnd["modes"]])
    f_sd = np.array([m["frequency_sd_hz"] for m in rnd["modes"]])
    assert np.all(f_sd > 0) and np.all(np.abs(f_rnd - fn) < 4 * f_sd)
    for name in ("random_300mN.npz", "sweep_up.npz", "sweep_down.npz"):
        r = by_file[name]
        f = np.array([m["frequency_hz"] for m in r["modes"]])
        z = np.array([m["damping_ratio"] for m in r["modes"]])
        assert np.allclose(f, fn, rtol=2e-3), name
        assert np.allclose(z, zeta, rtol=0.015), name
        shapes = np.array([[complex(*m["shape"][s]) for m in r["modes"]]
                           for s in ("a1", "a2")])
        assert r["shape_normalisation"] == "mass"
        assert np.all(np.diag(mac(shapes, phi)) > 0.99), name
        # mass-normalised, in the +x convention (a2's "-x" mounting undone)
        assert np.allclose(shapes.real * np.sign(shapes.real[0]),
                           phi * np.sign(phi[0]), rtol=0.03, atol=0.01), name
    sine = by_file["sine_30Hz.csv"]
    assert sine["modes"] == []
    assert max(sine["harmonics"]["a1"][1:]) < 1e-3  # linear rig: no super-harmonics
    # linear rig: up and down sweeps agree (paper §4: "no significant differences")
    (cmp,) = doc["sweep_comparisons"]
    assert (cmp["up"], cmp["down"]) == ("sweep_up.npz", "sweep_down.npz")
    for v in cmp["sensors"].values():
        assert v["max_relative_difference"] < 0.05
        assert abs(v["peak_ratio"]) < 0.02 and abs(v["peak_shift_hz"]) < 0.05


def test_modal_text_output_and_automatic_mode_count(dataset_dir, capsys):
    out = _cli(["modal", str(dataset_dir), "--band", "5", "100"], capsys)
    fn, zeta, _ = modes()
    assert "random_300mN.npz" in out and "sweep-up" in out
    found = re.findall(r"mode (\d): f_n = ([\d.]+) Hz, zeta = ([\d.]+) %", out)
    # both runs, both modes, found without --n-modes from the stabilisation diagram
    assert [int(k) for k, _, _ in found] == [1, 2, 1, 2, 1, 2]
    f = np.array([float(v) for _, v, _ in found]).reshape(3, 2)
    z = np.array([float(v) for _, _, v in found]).reshape(3, 2) / 100
    assert np.allclose(f, fn, rtol=2e-3) and np.allclose(z, zeta, rtol=0.03, atol=5e-4)


def test_registered_command_and_error_exit(dataset_dir, tmp_path, monkeypatch, capsys):
    from calib import cli
    from sim.dataset import read_dataset

    monkeypatch.setattr(cli, "_COMMANDS", tuple(dict.fromkeys(cli._COMMANDS + ("modal_cmd",))))
    assert cli.main(["modal", str(dataset_dir), "--n-modes", "1"]) == 0
    assert capsys.readouterr().out.count("mode 2:") == 0
    # a data set without any response sensor: exit 1 and a message naming the field
    ds = read_dataset(dataset_dir)
    only_force = [Run(r.file, r.excitation, r.sample_rate_hz, {"f1": r.data["f1"]},
                      frequency_hz=r.frequency_hz, start_hz=r.start_hz, stop_hz=r.stop_hz,
                      step_hz=r.step_hz, dwell_s=r.dwell_s) for r in ds.runs[:1]]
    write_dataset(Dataset("force-only", ds.rig, ds.sensors[:1], tuple(only_force)),
                  tmp_path / "bad")
    assert cli.main(["modal", str(tmp_path / "bad")]) == 1
    err = capsys.readouterr().err
    assert "sensors" in err and "acceleration" in err
