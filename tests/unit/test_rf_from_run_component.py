"""Restoring force of component tests read from data sets (restoring_force_from_run).

Signs (sim.measure.rf_dataset): dx = x_m1 - x_base (a side without a
displacement sensor is blocked), G = -f for a force cell at "m1", +f at "base" (the cell
reads the force the isolator passes to its side, +x). Checked against the isolator force
law evaluated here along the measured motion, with the true parameters of the plan.
"""

from __future__ import annotations

import tomllib
import types
from pathlib import Path

import numpy as np
import pytest

from sim.dataset import Dataset, Rig, Run, Sensor, read_dataset, write_dataset
from sim.errors import DatasetFormatError, ParameterError
from sim.integrate import simulate_component
from sim.measure.restoring_force import (
    band_apply,
    band_window,
    component_signals,
    restoring_force_from_run,
)
from sim.measure.rf_dataset import component_edge_s, lowest_drive_hz, sensor_noise
from sim.virtual_rig import simulate_plan
from sim.virtual_rig.plan import Plan

PLANS = Path(__file__).resolve().parents[2] / "studies" / "plans"


@pytest.fixture(scope="module")
def component(tmp_path_factory):
    """studies/plans/component-isolator-1.toml, plus a noiseless base velocity sensor so
    the law can be evaluated along the exact velocity."""
    doc = tomllib.loads((PLANS / "component-isolator-1.toml").read_text())
    doc["sensors"].append({"name": "v_base", "quantity": "velocity", "at": "base",
                           "noise_rms": 0.0})
    plan = Plan.from_dict(doc)
    ds, _ = simulate_plan(plan, tmp_path_factory.mktemp("comp") / "ds")
    return ds, plan


def _law(plan, dx, dv, fs):
    """The plan's isolator force G(dx, dv, z) along the given motion (N)."""
    out = simulate_component(plan.isolator, plan.theta, dx, fs, dv=dv)
    assert out.ok
    return np.asarray(out.G)


def test_virtual_component_data_reconstruct_the_isolator_force(component):
    ds, plan = component
    # Eq. 8 + damping + Maxwell are odd in (dx, dv): the virtual rig's base = dx,
    # cell = G(dx) reads back exactly as dx' = -dx, G' = G(dx') (module docstring)
    for run in ds.runs:
        fs = run.sample_rate_hz
        # the 2-s sine records are 20 whole periods: short edges suffice
        # (the record itself, not its motion estimate: the exact read-back)
        r = restoring_force_from_run(ds, run, edge_s=0.5 if run.excitation == "sine" else None,
                                     denoise_displacement=False)
        assert r.kind == "component" and r.meta["sensors"]["dx"] == {"m1": None,
                                                                     "base": "x_base"}
        dx = -run.plus_x("x_base")  # the m1 side is blocked: dx = 0 - x_base
        dv = -run.plus_x("v_base")
        m = r.valid
        assert np.allclose(r.dx, band_apply(dx, fs, r.band_hz), rtol=0, atol=1e-12)
        G = band_apply(_law(plan, dx, dv, fs), fs, r.band_hz)
        res = (r.G - G)[m]
        rms = np.sqrt(np.mean(G[m] ** 2))
        # what is left is the sensor noise: the cell's 1 mN and the law's response to the
        # 0.1 um displacement noise (tangent stiffness <= ~2e5 N/m -> <= 0.02 N)
        assert np.sqrt(np.mean(res**2)) < 0.003 * rms + 0.03, run.file
        assert np.corrcoef(r.G[m], G[m])[0, 1] > 0.9999
        # tension follows extension: positive secant stiffness, near k_d at small levels
        k_sec = np.sum(r.G[m] * r.dx[m]) / np.sum(r.dx[m] ** 2)
        assert k_sec > 0.5 * plan.params["k_d"]


def test_machine_channels_give_a_positive_stiffness(component):
    """As a test machine shows it: base up (+x) compresses the isolator, which pushes the
    blocked cell up (+x): cell force / base displacement is the (positive) stiffness."""
    ds, plan = component
    run = next(r for r in ds.runs if r.excitation == "sine")
    x, f = run.plus_x("x_base"), run.plus_x("f_cell")
    k = np.sum(f * x) / np.sum(x * x)
    assert 0.9 * plan.params["k_d"] < k < 1.5 * plan.params["k_d"]
    cs = component_signals(ds, run)
    assert cs.force_sign == -1.0 and cs.noise_dx == pytest.approx(1e-7)
    assert np.array_equal(cs.G, -f) and np.array_equal(cs.dx, -x)


def _synthetic(tmp, sensors, signals, fs=1024.0, n=8192):
    ds = Dataset(name="comp-hand", rig=Rig(kind="component"), sensors=tuple(sensors),
                 runs=(Run(file="r.npz", excitation="random", sample_rate_hz=fs,
                           data=signals),))
    write_dataset(ds, tmp)
    return read_dataset(tmp)


def _motion(n, fs, rng, scale):
    f = np.fft.rfftfreq(n, 1 / fs)
    X = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * (
        (f > 3) & (f < 80))
    x = np.fft.irfft(X, n)
    v = np.fft.irfft(2j * np.pi * f * X, n)
    s = scale / np.std(x)
    return x * s, v * s


@pytest.mark.parametrize("cell_at", ["m1", "base"])
def test_m1_side_displacement_and_either_force_cell(tmp_path, cell_at):
    """A compliant frame (displacement sensors on both sides) and a cell declared "-x"
    on either side: dx = x_m1 - x_base and G from the transmitted force."""
    fs, n, k, c = 1024.0, 8192, 8.0e4, 30.0
    rng = np.random.default_rng(4)
    xb, vb = _motion(n, fs, rng, 1e-4)
    xm, vm = _motion(n, fs, rng, 2e-5)
    G = k * (xm - xb) + c * (vm - vb)  # tension of the isolator
    f_plus_x = -G if cell_at == "m1" else G  # what the cell passes on, +x
    sensors = [Sensor("xb", "displacement", "base", noise_rms=3e-8),
               Sensor("xm", "displacement", "m1", noise_rms=4e-8),
               Sensor("fc", "force", cell_at, direction="-x", noise_rms=1e-3)]
    ds = _synthetic(tmp_path / cell_at, sensors, {"xb": xb, "xm": xm, "fc": -f_plus_x})
    r = restoring_force_from_run(ds, ds.runs[0])
    m = r.valid
    assert np.std((r.G - band_apply(G, fs, r.band_hz))[m]) < 1e-9 * np.std(G)
    assert np.std((r.G - k * r.dx - c * r.dv)[m]) < 1e-3 * np.std(r.G[m])
    # independent noises of the two displacement sensors add in quadrature
    _, W = band_window(n, fs, r.band_hz)
    gain = np.sqrt((W[0] ** 2 + 2 * np.sum(W[1:-1] ** 2) + W[-1] ** 2) / n)
    assert r.sigma_dx == pytest.approx(5e-8 * gain, rel=1e-9)
    assert r.sigma_G == pytest.approx(1e-3 * gain, rel=1e-9)
    # a caller's noise values override the declared ones, by sensor name
    r2 = restoring_force_from_run(ds, ds.runs[0], noise_rms={"xb": 6e-8, "fc": 0.0})
    assert r2.sigma_dx == pytest.approx(np.hypot(6e-8, 4e-8) * gain, rel=1e-9)
    assert r2.sigma_G == 0.0 and np.array_equal(r2.G, r.G)
    with pytest.raises(ParameterError, match="noise_rms.*fc, xb, xm"):
        restoring_force_from_run(ds, ds.runs[0], noise_rms={"x_base": 1e-8})


def test_no_usable_displacement_or_force_sensor_is_named():
    run = types.SimpleNamespace(file="run7.npz", sample_rate_hz=1024.0, excitation="random",
                                frequency_hz=None, level_rms_n=None)
    ds = types.SimpleNamespace(rig=types.SimpleNamespace(kind="component"), sensors=(
        Sensor("vb", "velocity", "base"), Sensor("fc", "force", "m1")))
    with pytest.raises(DatasetFormatError, match=r"run7\.npz.*displacement sensor at "
                       r"'base'.*or at 'm1'.*'vb' \(velocity at 'base'\)"):
        restoring_force_from_run(ds, run)
    ds.sensors = (Sensor("xb", "displacement", "base"), Sensor("ab", "acceleration", "base"))
    with pytest.raises(DatasetFormatError, match=r"run7\.npz.*force sensor.*'m1' or "
                       r"'base'.*'xb' \(displacement at 'base'\)"):
        component_signals(ds, run)


def test_short_sine_records_keep_all_but_two_drive_periods_at_each_end(component):
    """The displacement of a component test is measured, not integrated: the default band
    removes only the mean, so a 2-s, 10-Hz record (20 periods) is usable; its ends, two
    periods each, hold the start-up of the states integrated from rest."""
    ds, plan = component
    sines = [r for r in ds.runs if r.excitation == "sine"]
    assert sines
    for run in sines:
        fs, f0 = run.sample_rate_hz, run.frequency_hz
        r = restoring_force_from_run(ds, run)
        assert r.band_hz[0] == 0.0 and r.band_hz[1] > 5 * f0  # odd harmonics inside
        k = np.flatnonzero(r.valid)
        assert abs(k[0] / fs - 2.0 / f0) <= 1.0 / fs
        assert abs((r.n - 1 - k[-1]) / fs - 2.0 / f0) <= 1.0 / fs
        dx, dv = -run.plus_x("x_base"), -run.plus_x("v_base")
        m = r.valid
        # mean removal only: dx is the measured motion less its mean, up to the sensor
        # noise above the band (0.1 um r.m.s. white: ~0.05 um of it above 0.8 f_s / 2)
        assert np.max(np.abs(r.dx - (dx - dx.mean()))[m]) < 5e-7
        G = band_apply(_law(plan, dx, dv, fs), fs, r.band_hz)
        rms = np.sqrt(np.mean(G[m] ** 2))
        assert np.sqrt(np.mean((r.G - G)[m] ** 2)) < 0.003 * rms + 0.03, run.file


def test_lowest_drive_frequency_sets_the_component_edges():
    def run(**kw):
        base = dict(frequency_hz=None, start_hz=None, stop_hz=None, band_hz=None,
                    sample_rate_hz=1024.0)
        return types.SimpleNamespace(**{**base, **kw})

    band = (0.0, 0.8 * 512.0)
    assert lowest_drive_hz(run(frequency_hz=25.0)) == 25.0
    assert lowest_drive_hz(run(start_hz=105.0, stop_hz=5.0)) == 5.0
    assert lowest_drive_hz(run(band_hz=(1.0, 100.0))) == 1.0
    # undeclared (or a band from 0 Hz): the s.d.o.f. default f_lo, 2 Hz
    assert lowest_drive_hz(run(band_hz=(0.0, 100.0))) == 2.0 == lowest_drive_hz(run())
    assert component_edge_s(run(frequency_hz=25.0), band) == pytest.approx(2.0 / 25.0)
    # a fast drive: the band window's own upper-ramp transient, 4 / (f_s/2 - f_hi)
    fast = component_edge_s(run(frequency_hz=400.0), band)
    assert fast == pytest.approx(4.0 / (512.0 - 0.8 * 512.0)) and fast > 2.0 / 400.0


def test_sensor_noise_takes_the_override_else_the_declared_rms_and_names_a_bad_sensor(
        component):
    ds, _ = component
    declared = {s.name: s.noise_rms for s in ds.sensors}
    some = next(iter(declared))
    noise = sensor_noise(ds, {some: 7.5e-3})
    for s in ds.sensors:
        assert noise(s) == (7.5e-3 if s.name == some else declared[s.name])
    assert [sensor_noise(ds)(s) for s in ds.sensors] == list(declared.values())
    with pytest.raises(ParameterError, match="noise_rms.*no_such_sensor"):
        sensor_noise(ds, {"no_such_sensor": 1.0})
