"""Multisine runs in isolator-dataset/1 (isocal extension): round trip, range form, errors
naming the field, old files (``periods`` on random runs) unchanged; the generator's lines."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from sim.dataset import Dataset, Rig, Run, Sensor, read_dataset, write_dataset
from sim.errors import DatasetFormatError, ParameterError
from sim.excitation import multisine, multisine_lines

FS, N, P = 1024.0, 256, 4


def _ds(fmt="npz", lines=(1, 3, 5, 7, 9), **kw) -> Dataset:
    g = np.random.default_rng(0)
    data = {"f1": g.standard_normal(N * P), "x1": g.standard_normal(N * P)}
    run_kw = dict(periods=P, samples_per_period=N, excited_lines=lines, transient_periods=1)
    run_kw.update(kw)
    run = Run(f"ms.{fmt}", "multisine", FS, data, **run_kw)
    sensors = (Sensor("f1", "force", "m1"), Sensor("x1", "displacement", "m1"))
    return Dataset("ms", Rig("sdof"), sensors, (run,))


@pytest.mark.parametrize("fmt", ["csv", "npz"])
@pytest.mark.parametrize("lines", [(1, 3, 5, 7, 9), (2, 3, 11, 40)])
def test_multisine_round_trip(tmp_path, fmt, lines):
    ds = _ds(fmt, lines)
    back = read_dataset(write_dataset(ds, tmp_path / "d"))
    assert back == ds
    r = back.runs[0]
    assert (r.periods, r.samples_per_period, r.transient_periods) == (P, N, 1)
    assert r.excited_lines == lines
    doc = tomllib.loads((tmp_path / "d" / "dataset.toml").read_text())
    written = doc["runs"][0]["excited_lines"]
    # an arithmetic progression is written in the range form, others as a list
    assert written == ({"first": 1, "last": 9, "step": 2} if lines[0] == 1 else list(lines))


def test_range_form_and_default_transients(tmp_path):
    ds = _ds(lines={"first": 2, "last": 100}, transient_periods=None)
    r = ds.runs[0]
    assert r.excited_lines == tuple(range(2, 101)) and r.transient_periods is None
    assert read_dataset(write_dataset(ds, tmp_path / "d")) == ds


@pytest.mark.parametrize("kw,field", [
    (dict(periods=3), "periods"),                       # 3 x 256 != 1024 samples
    (dict(samples_per_period=100), "samples_per_period"),
    (dict(excited_lines=(1, 128)), "excited_lines"),    # the Nyquist line
    (dict(excited_lines=(0, 3)), "excited_lines"),      # DC
    (dict(excited_lines=(5, 3)), "excited_lines"),      # not increasing
    (dict(excited_lines=(1.0, 3)), "excited_lines"),    # not integers
    (dict(excited_lines={"first": 3}), "excited_lines"),
    (dict(transient_periods=4), "transient_periods"),   # no steady period left
    (dict(periods=None), "periods"),
    (dict(excited_lines=None), "excited_lines"),
    (dict(periods=True), "periods"),
])
def test_bad_multisine_fields_name_the_field(kw, field):
    with pytest.raises(DatasetFormatError) as e:
        _ds(**kw)
    if field == "samples_per_period":
        # 100 is a fine period length; the record (1024) is not 4 x 100: the run file errs
        assert e.value.file == "ms.npz" and "periods x samples_per_period" in e.value.expected
    elif field == "periods" and kw["periods"] == 3:
        assert e.value.file == "ms.npz" and "3 x 256" in e.value.expected
    else:
        assert e.value.field == f'runs["ms.npz"].{field}', e.value


def test_multisine_keys_on_a_random_run_are_kept_as_metadata(tmp_path):
    # files written before the extension: the virtual rig put periods on random runs
    ds = _ds()
    root = write_dataset(ds, tmp_path / "d")
    text = (root / "dataset.toml").read_text().replace('"multisine"', '"random"')
    (root / "dataset.toml").write_text(text)
    r = read_dataset(root).runs[0]
    assert r.excitation == "random" and r.periods is None and r.meta["periods"] == P
    with pytest.raises(DatasetFormatError) as e:  # in memory, a known field is an error
        Run("r.npz", "random", FS, {"f1": np.zeros(8)}, periods=2)
    assert e.value.field == 'runs["r.npz"].periods'


def test_multisine_lines_sets():
    fs, n = 1000.0, 1000  # 1 Hz lines
    full, d = multisine_lines(n, fs, (10.0, 50.0), "full")
    assert full.tolist() == list(range(10, 51)) and d.size == 0
    odd, even = multisine_lines(n, fs, (10.0, 50.0), "odd")
    assert np.all(odd % 2 == 1) and np.all(even % 2 == 0)
    assert sorted(odd.tolist() + even.tolist()) == full.tolist()
    ex, det = multisine_lines(n, fs, (1.0, 400.0), "random-odd", group=4, rng=1)
    all_odd = np.arange(1, 401, 2)
    dropped = np.setdiff1d(all_odd, ex)
    # exactly one odd line omitted per complete block of 4 consecutive odd lines
    blocks = np.searchsorted(all_odd, dropped) // 4
    assert np.array_equal(blocks, np.arange(all_odd.size // 4))
    assert np.array_equal(np.sort(np.concatenate([ex, det])), np.arange(1, 401))
    ex2, _ = multisine_lines(n, fs, (1.0, 400.0), "random-odd", group=4, rng=2)
    assert not np.array_equal(ex, ex2)  # seeded


def test_multisine_signal_exact_rms_lines_only_and_periodic():
    lines = np.array([3, 5, 9, 20])
    e = multisine(64, 128.0, 0.5, lines, periods=3, rng=4)
    assert e.f.size == 192 and e.rms_n == pytest.approx(0.5, rel=1e-12)
    assert np.allclose(e.f[:64], e.f[64:128]) and np.allclose(e.f[:64], e.f[128:])
    X = np.abs(np.fft.rfft(e.f[:64]))
    off = np.setdiff1d(np.arange(33), lines)
    assert X[off].max() < 1e-12 * X[lines].max()
    assert np.ptp(X[lines]) < 1e-9 * X[lines].mean()  # flat amplitude spectrum
    shaped = multisine(64, 128.0, 1.0, lines, rng=4, amplitudes=lambda f: 1.0 / f)
    Xs = np.abs(np.fft.rfft(shaped.f))[lines]
    fk = lines * 2.0
    assert np.allclose(Xs * fk, (Xs * fk)[0])  # amplitude ~ 1/f as asked
    with pytest.raises(ParameterError) as err:
        multisine(64, 128.0, 1.0, [3, 32])
    assert err.value.name == "lines"
