"""Never lose work, end to end: ``isocal diagnose`` killed (SIGKILL) right after its
first candidate line and continued with ``--resume`` reuses the stored fits (the killed
candidate's fit is not redone) and makes the same selection and ranking, with the same
evidence, as an uninterrupted run; Ctrl-C (SIGINT) prints one line, keeps the partial results
(``"complete": false``) and exits with 130.

A small data set (3 levels x 8 s, cubic damping hidden) and a cheap configuration (two
candidates, no screen, no SINDy, one worker) keep each run to a minute or so.
"""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from _virtual import loop_dataset

from calib.cli import main

ROOT = Path(__file__).resolve().parents[2]
OPTS = ["--candidates", "cubic_damping", "maxwell", "--max-iterations", "2", "--k-se", "2",
        "--no-screen", "--no-sindy", "--workers", "1", "--seed", "0"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out, _ = loop_dataset(tmp_path_factory.mktemp("resume"), "cubic_damping", 11,
                          duration=8.0)
    return out


def _start(ds, out, *extra):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "calib", "diagnose", str(ds), "--out",
                             str(out), *OPTS, *extra], stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)


def _until(proc, pred, sig):
    """Read stderr until a line satisfies ``pred``, send ``sig``; returns the lines."""
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if pred(line):
            proc.send_signal(sig)
            break
    rest = proc.communicate(timeout=120)[1]
    return lines + rest.splitlines(keepends=True)


def test_killed_mid_round_resumes_to_the_same_selection(data, tmp_path, capsys):
    out = tmp_path / "killed"
    p = _start(data, out)
    lines = _until(p, lambda s: " 1/2 " in s and "round1" in s, signal.SIGKILL)
    assert p.returncode == -signal.SIGKILL
    killed_on = next(s for s in lines if " 1/2 " in s).split()[2]
    partial = json.loads((out / "diagnosis.json").read_text())
    assert partial["complete"] is False
    assert [c["effect"] for c in partial["rounds"][0]] == [killed_on]

    p = _start(data, out, "--resume")
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert "baseline: reused from the checkpoint" in err
    assert "round1: 1 of 2 fits reused" in err
    assert f"round1 1/1 {killed_on}" not in err  # the stored fit was not redone
    resumed = json.loads((out / "diagnosis.json").read_text())
    assert resumed["complete"] is True

    ref = tmp_path / "ref"  # uninterrupted, same options
    assert main(["diagnose", str(data), "--out", str(ref), *OPTS, "--quiet"]) == 0
    capsys.readouterr()
    full = json.loads((ref / "diagnosis.json").read_text())
    assert full["selected"] == resumed["selected"]
    assert full["selected"][:1] == ["cubic_damping"]  # the hidden effect, found
    # the same ranking in every round; round 1 (its fits reused or fitted from the same
    # stored baseline) with the same numbers to rounding. Later rounds start from the
    # adopted candidate's fit, which two processes reproduce only to ~1e-13 (summation
    # order); a new element's optimiser path can amplify that, so their evidence is
    # compared within half its se (seen: round-2 maxwell 9.81 vs 9.46 once, equal once)
    a, b = full["rounds"], resumed["rounds"]
    assert [[c["effect"] for c in r] for r in a] == [[c["effect"] for c in r] for r in b]
    assert [[c["significant"] for c in r] for r in a] == \
        [[c["significant"] for c in r] for r in b]
    assert [x for c in a[0] for x in (c["delta_elpd"], c["error_after"])] == pytest.approx(
        [x for c in b[0] for x in (c["delta_elpd"], c["error_after"])], rel=1e-9)
    for ra, rb in zip(a[1:], b[1:], strict=True):
        for ca, cb in zip(ra, rb, strict=True):
            assert abs(ca["delta_elpd"] - cb["delta_elpd"]) <= 0.5 * cb["delta_elpd_se"]
    assert full["iterations"][0]["error"] == pytest.approx(
        resumed["iterations"][0]["error"], rel=1e-9)

def test_sigint_keeps_the_partial_results_and_exits_130(data, tmp_path):
    out = tmp_path / "int"
    p = _start(data, out)
    lines = _until(p, lambda s: s.startswith("baseline linear: error"), signal.SIGINT)
    assert p.returncode == 130
    tail = [s for s in lines if s.strip()]
    assert "Traceback" not in "".join(lines)
    assert tail[-1].startswith("isocal diagnose: interrupted; partial results kept")
    assert "--resume" in tail[-1]
    doc = json.loads((out / "diagnosis.json").read_text())
    assert doc["complete"] is False and doc["iterations"][0]["model"] == "linear"
    assert (out / "diagnose-state" / "baseline.pkl").is_file()
