"""``isocal modes``: JSON against the direct model calls, --set physics, error exits."""

import json
import math

import numpy as np
import pytest

from calib.cli import main
from calib.paper import bundled_dataset, load_bundled
from sim.beam.continuous import mode_shapes, natural_frequencies
from sim.dataset import rig_from_dataset


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_sdof_json_equals_direct_model(capsys):
    out = _json(capsys, ["modes", str(bundled_dataset("sdof-isolator-2")), "--json"])
    assert set(out) == {"frequencies_hz", "model", "parameters"}
    rig = rig_from_dataset(load_bundled("sdof-isolator-2"))
    f = math.sqrt(rig.k_d / rig.m1) / (2 * math.pi)
    assert out["frequencies_hz"] == pytest.approx([f], rel=1e-14)
    assert out["parameters"]["k_d"] == rig.k_d and out["parameters"]["m1"] == rig.m1
    assert out["frequencies_hz"][0] == pytest.approx(53.2, abs=1e-3)  # Table 2, lowest level


def test_set_k_d_scales_the_sdof_frequency_as_sqrt_k(capsys):
    base = _json(capsys, ["modes", "sdof-isolator-1", "--json"])
    k0 = base["parameters"]["k_d"]
    for factor in (0.25, 2.0, 9.0):
        out = _json(capsys, ["modes", "sdof-isolator-1", "--json",
                             "--set", f"k_d={k0 * factor!r}"])
        assert out["parameters"]["k_d"] == pytest.approx(k0 * factor, rel=1e-15)
        ratio = out["frequencies_hz"][0] / base["frequencies_hz"][0]
        assert ratio == pytest.approx(math.sqrt(factor), rel=1e-12)
    # m1 the other way: f ~ 1 / sqrt(m1)
    out = _json(capsys, ["modes", "sdof-isolator-1", "--json", "--set", "m1=5.32"])
    assert out["frequencies_hz"][0] / base["frequencies_hz"][0] == pytest.approx(
        math.sqrt(1.33 / 5.32), rel=1e-12)


def test_mdof_json_equals_continuous_model(capsys):
    argv = ["modes", "mdof-isolator-1", "--json", "--n-modes", "3", "--set", "I2=0",
            "--set", "k_r0=2e4", "--set", "k_rL=2e4"]
    out = _json(capsys, argv)
    rig = rig_from_dataset(load_bundled("mdof-isolator-1"), I2=0.0, k_r0=2e4, k_rL=2e4)
    np.testing.assert_allclose(out["frequencies_hz"], natural_frequencies(rig, 3), rtol=1e-12)
    assert out["parameters"]["k_t0"] == "inf" and out["parameters"]["k_r0"] == 2e4
    assert out["parameters"]["m2"] == 6.7
    # compliant clamps lower the first peak below the rigid-clamp value
    rigid = _json(capsys, ["modes", "mdof-isolator-1", "--json", "--set", "I2=0"])
    assert out["frequencies_hz"][0] < rigid["frequencies_hz"][0]


def test_mdof_text_shows_shapes_at_isolator_and_sensors(capsys):
    assert main(["modes", "mdof-isolator-3", "--set", "I2=0", "--n-modes", "2"]) == 0
    text = capsys.readouterr().out
    assert "isolator (y = a)" in text and "sensor a2" in text
    rig = rig_from_dataset(load_bundled("mdof-isolator-3"), I2=0.0)
    ms = mode_shapes(rig, 2, y=[rig.a])
    # mode 1: m1 in phase with the beam centre; mode 2: out of phase (§5)
    assert ms.m1[0] * ms.beam[0, 0] > 0 and ms.m1[1] * ms.beam[1, 0] < 0
    rows = [ln.split() for ln in text.splitlines() if ln.strip()[:1].isdigit()]
    assert [float(r[1]) for r in rows] == pytest.approx(list(ms.frequencies_hz), abs=5e-4)
    assert [float(r[3]) for r in rows] == pytest.approx(list(ms.beam[:, 0]), abs=5e-5)


def test_unknown_parameter_exits_1_listing_valid_names(capsys):
    assert main(["modes", "sdof-isolator-1", "--set", "stiffness=1e5"]) == 1
    err = capsys.readouterr().err
    assert "stiffness" in err
    for name in ("m1", "k_d", "c", "eta"):
        assert name in err
    assert main(["modes", "mdof-isolator-1", "--set", "k_r=1e4"]) == 1
    err = capsys.readouterr().err
    assert "k_r0" in err and "k_rL" in err and "thickness" in err


@pytest.mark.parametrize("item, fragment", [
    ("k_d", "NAME=VALUE"), ("=3", "NAME=VALUE"), ("k_d=", "NAME=VALUE"),
    ("k_d=stiff", "a number"),
])
def test_malformed_set_is_a_clear_error(capsys, item, fragment):
    assert main(["modes", "sdof-isolator-1", "--set", item]) == 1
    assert fragment in capsys.readouterr().err


def test_missing_i2_is_reported_with_the_fix(capsys):
    assert main(["modes", "mdof-isolator-2"]) == 1
    err = capsys.readouterr().err
    assert "I2" in err and "--set I2=" in err
