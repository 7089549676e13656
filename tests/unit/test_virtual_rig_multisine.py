"""Virtual-rig multisine runs: written with the multisine fields; the between-period noise
estimate recovers the plan's true sensor noise (truth), the BLA the analytic accelerance,
and a cubic (quadratic) spring puts distortion on the odd (even) detection lines only."""

import numpy as np
import pytest
from scipy import stats

from sim.dataset import read_dataset
from sim.errors import DatasetFormatError
from sim.measure.periodic import analyse_run
from sim.rigs import SdofRig
from sim.sdof import frf
from sim.virtual_rig import load_plan, simulate_plan

M1, K, C, FS = 1.33, 81.0e3, 44.6, 1024.0
NOISE = {"f1": 1e-2, "a1": 5e-3, "x1": 1e-7}
LIN = (["linear_spring", "viscous_damper"], {"k_d": K, "c": C})


def _plan(effects, params, seed=3, level=1.0, periods=6):
    return {
        "name": "ms", "seed": seed, "rig": {"kind": "sdof", "m1_kg": M1},
        "isolator": {"effects": effects, "params": params},
        "sensors": [
            {"name": "f1", "quantity": "force", "at": "m1", "noise_rms": NOISE["f1"]},
            {"name": "a1", "quantity": "acceleration", "at": "m1", "noise_rms": NOISE["a1"]},
            {"name": "x1", "quantity": "displacement", "at": "m1", "noise_rms": NOISE["x1"]},
        ],
        "runs": [{"type": "multisine", "level": level, "periods": periods,
                  "samples_per_period": 1024, "sample_rate_hz": FS, "band_hz": [1.0, 150.0],
                  "lines": "random-odd", "transient_periods": 1, "file": "ms.npz"}],
    }


@pytest.fixture(scope="module")
def linear(tmp_path_factory):
    out = tmp_path_factory.mktemp("ms") / "lin"
    simulate_plan(_plan(*LIN, periods=12), out)
    return read_dataset(out)


def test_multisine_run_is_written_with_its_fields(linear):
    r = linear.runs[0]
    assert r.excitation == "multisine" and r.n_samples == 12 * 1024
    assert (r.periods, r.samples_per_period, r.transient_periods) == (12, 1024, 1)
    k = np.asarray(r.excited_lines)
    assert np.all(k % 2 == 1) and k.min() >= 1 and k.max() <= 150
    X = np.abs(np.fft.rfft(r.data["f1"][1024:2048]))
    off = np.setdiff1d(np.arange(1, 151), k)
    # the recorded force: power on the excited lines, only sensor noise elsewhere
    assert np.mean(X[off] ** 2) < 1e-3 * np.mean(X[k] ** 2)


@pytest.mark.parametrize("seed,level", [(3, 1.0), (4, 0.2)])
def test_noise_rms_recovers_the_true_sensor_noise(tmp_path, linear, seed, level):
    if seed == 3:
        ds = linear
    else:
        simulate_plan(_plan(*LIN, seed=seed, level=level), tmp_path / "d")
        ds = read_dataset(tmp_path / "d")
    r = ds.runs[0]
    for out in ("a1", "x1"):
        a = analyse_run(r, "f1", out)
        assert a.u.noise_rms == pytest.approx(NOISE["f1"], rel=0.10)
        assert a.y.noise_rms == pytest.approx(NOISE[out], rel=0.10)


def test_bla_is_the_analytic_accelerance_within_its_noise(linear):
    b = analyse_run(linear.runs[0], "f1", "a1").bla
    H = frf(SdofRig(m1=M1, k_d=K, c=C), b.frequency_hz, "accelerance")
    z = np.abs(b.G - H) ** 2 / b.variance
    # with the variance estimated from P = 11 periods, z ~ F(2, 2(P - 1)): mean
    # (P - 1)/(P - 2) = 1.11, s.d. of the mean over ~57 lines ~ 0.17; few beyond its 99 %
    dof = 2 * (b.periods - 1)
    assert np.mean(z) == pytest.approx(dof / (dof - 2), abs=0.4)
    assert np.mean(z > stats.f.ppf(0.99, 2, dof)) < 0.05
    assert np.median(z) == pytest.approx(stats.f.median(2, dof), rel=0.4)


@pytest.mark.parametrize("order,coef", [(3, 1e13), (2, 4e7)])
def test_cubic_spring_odd_lines_quadratic_even_lines(tmp_path, order, coef):
    eff = LIN[0] + [{"name": "polynomial_stiffness", "orders": [order]}]
    par = dict(LIN[1], **{f"k{order}": coef})
    simulate_plan(_plan(eff, par), tmp_path / "d")
    r = read_dataset(tmp_path / "d").runs[0]
    det = np.setdiff1d(np.arange(1, 151), r.excited_lines)
    d = analyse_run(r, "f1", "x1", detection_lines=det).distortion
    hit, quiet = (d.odd_ratio, d.even_ratio) if order == 3 else (d.even_ratio, d.odd_ratio)
    assert hit > 30.0
    assert quiet < 3.0


@pytest.mark.parametrize("key,value", [("transient_periods", 5), ("lines", "even"),
                                       ("periods", 1), ("samples_per_period", None)])
def test_plan_errors_name_the_field(key, value):
    bad = _plan(*LIN)
    if value is None:
        del bad["runs"][0][key]
    else:
        bad["runs"][0][key] = value
    with pytest.raises(DatasetFormatError) as e:
        load_plan(bad)
    assert e.value.field == f"runs[1].{key}"
