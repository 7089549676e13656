"""Never lose work, end to end: ``isocal diagnose`` killed (SIGKILL) right after its
first candidate line and continued with ``--resume`` reuses the stored fits (the killed
candidate's fit is not redone) and makes the same selection, with the same evidence, as
an uninterrupted run; Ctrl-C (SIGINT) prints one line, keeps the partial results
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


def _candidates(doc):
    return [[(c["effect"], c["delta_elpd"], c["error_after"]) for c in r]
            for r in doc["rounds"]]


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
    # deterministic fits (same seed): the same numbers, not merely the same winner (to
    # rounding: summation order may differ between processes, ~1e-13 relative)
    a, b = _candidates(full), _candidates(resumed)
    assert [[c[0] for c in r] for r in a] == [[c[0] for c in r] for r in b]
    assert [x for r in a for c in r for x in c[1:]] == pytest.approx(
        [x for r in b for c in r for x in c[1:]], rel=1e-9)
    assert [it["error"] for it in full["iterations"]] == pytest.approx(
        [it["error"] for it in resumed["iterations"]], rel=1e-9)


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
