"""``isocal calibrate`` under faults, as a user's process meets them (subprocesses):
SIGKILL mid-sampling then ``--resume`` gives the uninterrupted run's chain bit for bit;
SIGINT ends with one line, exit 130, the checkpoint kept; a write failure (file-size
limit) exits 1 naming the OS error and leaves the previous complete set untouched; a
second writer on one ``--out`` is refused; a symlink in ``--out`` is never written
through; a re-run killed at points of its run leaves the old or the new set; the lean
default file works with ``az.loo`` as is."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
import warnings

import emcee
import h5py
import numpy as np
import pytest

from calib.diagnostics import import_arviz
from calib.outputs import OutputSet, verify_set
from calib.results import ALL_OBS, load

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ENV = {**os.environ, "PYTHONPATH": ROOT}
STEPS = 800
ARGS = ["sdof-isolator-2", "--model", "linear", "--seed", "5", "--walkers", "10",
        "--ensembles", "2", "--steps", str(STEPS), "--quiet"]


def _cmd(out, *extra):
    return [sys.executable, "-m", "calib", "calibrate", *ARGS, "--out", str(out), *extra]


def _run(out, *extra, limit_bytes=None):
    pre = None
    if limit_bytes is not None:
        def pre():
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return subprocess.run(_cmd(out, *extra), env=ENV, capture_output=True, text=True,
                          preexec_fn=pre, timeout=600)


def _iterations(path):
    return [emcee.backends.HDFBackend(str(path), name=f"ensemble_{e}",
                                      read_only=True).iteration for e in range(2)]


def _stored(path) -> int:
    """Steps stored in the checkpoint of a running process (0 while unreadable); read
    without HDF5 file locking so as never to block the writer."""
    try:
        with h5py.File(path, "r", locking=False) as f:
            return int(min(f[f"ensemble_{e}"].attrs["iteration"] for e in range(2)))
    except Exception:  # noqa: BLE001 - absent or being written: not yet
        return 0


def _start_and_stop(out, sig):
    """Start a run, wait until its checkpoint holds a first block, send ``sig``."""
    p = subprocess.Popen(_cmd(out), env=ENV, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    ck = out / "chain.h5"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 300 and p.poll() is None:
        if _stored(ck) >= 200:  # two 100-step blocks stored
            break
        time.sleep(0.05)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    return p.returncode, err


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run, into an --out whose summary.json is a planted symlink."""
    base = tmp_path_factory.mktemp("ref")
    outside = base / "outside.json"
    outside.write_text("precious")
    out = base / "out"
    out.mkdir()
    (out / "summary.json").symlink_to(outside)
    r = _run(out, "--keep-all")
    assert r.returncode == 0, r.stderr
    return out, outside


def test_symlink_in_out_is_replaced_not_written_through(reference):
    out, outside = reference
    assert outside.read_text() == "precious"
    assert not (out / "summary.json").is_symlink()
    man = verify_set(out, ["posterior.nc", "summary.json", "report.html"])
    assert man["seed"] == 5 and "--seed 5" in man["command"]


def test_sigkill_then_resume_equals_the_uninterrupted_chain(reference, tmp_path):
    ref, _ = reference
    rc, _ = _start_and_stop(tmp_path, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    assert not (tmp_path / "summary.json").exists()  # killed before any set was committed
    done = _iterations(tmp_path / "chain.h5")
    assert 0 < min(done) and max(done) < STEPS  # killed mid-sampling
    r = _run(tmp_path, "--resume", "--keep-all")
    assert r.returncode == 0, r.stderr
    a, b = load(ref / "posterior.nc"), load(tmp_path / "posterior.nc")
    for n in a.posterior.data_vars:
        assert np.array_equal(a.posterior[n].values, b.posterior[n].values), n
    assert np.array_equal(a.sample_stats["lp"].values, b.sample_stats["lp"].values)
    assert _iterations(tmp_path / "chain.h5") == [STEPS, STEPS]


def test_sigint_one_line_exit_130_checkpoint_kept(tmp_path):
    rc, err = _start_and_stop(tmp_path, signal.SIGINT)
    assert rc == 130, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 2 and "Traceback" not in err, err  # the run's header + one line
    assert lines[1].startswith("isocal calibrate: interrupted; checkpoint kept in ")
    assert lines[1].endswith("continue with --resume")
    assert 0 < min(_iterations(tmp_path / "chain.h5"))
    assert not (tmp_path / "posterior.nc").exists()


def test_write_failure_exits_1_and_keeps_the_previous_set(reference, tmp_path):
    ref, _ = reference
    out = tmp_path / "out"
    out.mkdir()
    for n in ("posterior.nc", "summary.json", "report.html", "manifest.json"):
        (out / n).write_bytes((ref / n).read_bytes())
    before = {n: (out / n).read_bytes() for n in os.listdir(out)}
    r = _run(out, limit_bytes=150_000)  # the chain file outgrows it
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "File too large" in r.stderr, r.stderr
    assert {n: (out / n).read_bytes() for n in before} == before
    verify_set(out, ["posterior.nc"])
    assert not (out / ".isocal-staging").exists()


def test_second_writer_is_refused(tmp_path):
    with OutputSet(tmp_path):
        r = _run(tmp_path)
    assert r.returncode == 1
    assert "locked by process" in r.stderr and "--out" in r.stderr
    assert "Traceback" not in r.stderr


def test_lean_default_file_loo_as_is_and_equal_to_keep_all(reference, tmp_path):
    """Same seed and settings: the lean file's combined float32 log-likelihood is the
    keep-all file's per-observable terms, concatenated and rounded; az.loo(idata) works
    without var_name and its elpd is the sum of the per-observable elpds."""
    ref, _ = reference
    r = _run(tmp_path)
    assert r.returncode == 0, r.stderr
    az = import_arviz()
    lean, full = load(tmp_path / "posterior.nc"), load(ref / "posterior.nc")
    assert list(lean.log_likelihood.data_vars) == [ALL_OBS]
    cat = np.concatenate([full.log_likelihood[n].values for n in ("f", "zeta")], axis=-1)
    assert np.array_equal(lean.log_likelihood[ALL_OBS].values, cat.astype(np.float32))
    with warnings.catch_warnings():  # a Pareto-k warning on 10 points is a finding here
        warnings.simplefilter("ignore", UserWarning)
        e_all = az.loo(full, var_name=ALL_OBS).elpd_loo
        e_sum = sum(az.loo(full, var_name=n).elpd_loo for n in ("f", "zeta"))
        e_lean = az.loo(lean).elpd_loo
    assert e_all == pytest.approx(e_sum, rel=1e-9)
    assert e_lean == pytest.approx(e_all, abs=1e-3)
    assert (tmp_path / "posterior.nc").stat().st_size <= 20e6
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["files"]["manifest"] == "manifest.json"


@pytest.mark.parametrize("frac", [pytest.param(0.35, marks=pytest.mark.slow), 0.8,
                                  pytest.param(0.97, marks=pytest.mark.slow)])
def test_sigkill_at_points_of_a_rerun_leaves_the_old_or_the_new_set(reference, tmp_path,
                                                                     frac):
    """A complete set (seed 5), then a run with seed 6 killed at a fraction of its
    duration (measured on the first re-run): afterwards the folder verifies and every
    file belongs to one run (the summary's seed is the manifest's)."""
    ref, _ = reference
    for n in ("posterior.nc", "summary.json", "report.html", "manifest.json"):
        (tmp_path / n).write_bytes((ref / n).read_bytes())
    cmd = _cmd(tmp_path)
    cmd[cmd.index("--seed") + 1] = "6"
    duration = _rerun_seconds()
    p = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + frac * duration
    while time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.02)
    p.kill()
    p.wait()
    man = verify_set(tmp_path, ["posterior.nc", "summary.json"])
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["seed"] == man["seed"] in (5, 6)
    idata = load(tmp_path / "posterior.nc")
    assert idata.posterior.attrs["n_steps"] == STEPS


_RERUN: list[float] = []


def _rerun_seconds() -> float:
    """Wall time of one complete run on this machine now (measured once)."""
    if not _RERUN:
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            t0 = time.monotonic()
            assert _run(d).returncode == 0
            _RERUN.append(time.monotonic() - t0)
    return _RERUN[0]
