"""Never lose work, part 1: names and options refused before any fit (with the valid list
and the closest name), the progress line's elapsed time and ETA, and the checkpoint's
store / resume rules (settings must match; a kill leaves whole files)."""

import json
import time

import pytest

from calib._names import close_match, unknown_name
from calib.cli import main
from calib.discrepancy.checkpoint import Checkpoint, Progress, Runner, format_seconds
from calib.discrepancy.loop import diagnose
from sim.errors import ParameterError


def test_unknown_name_suggests_the_closest():
    e = unknown_name("candidate", "maxwel", ["maxwell", "bouc_wen", "coulomb_friction"])
    assert "did you mean 'maxwell'?" in str(e)
    assert "bouc_wen" in str(e) and e.got == "maxwel"
    # nothing close: the list only, no guess
    assert "did you mean" not in str(unknown_name("candidate", "zzz", ["maxwell"]))
    assert close_match("coulomb_frictoin", ["coulomb_friction", "berg_friction"]) == \
        "coulomb_friction"


def test_diagnose_refuses_a_mistyped_candidate_before_any_fit(monkeypatch):
    # any fit would fail the test: the name must be refused first
    import calib.discrepancy.loop as loop

    def no_fit(*a, **k):
        raise AssertionError("a fit started before the names were checked")

    monkeypatch.setattr(loop, "fit_model", no_fit)
    t = time.perf_counter()
    with pytest.raises(ParameterError, match="did you mean 'maxwell'"):
        diagnose("hidden-maxwell", "linear", candidates=["maxwel"])
    with pytest.raises(ParameterError, match="did you mean 'linear'"):
        diagnose("hidden-maxwell", "lineer")
    with pytest.raises(ParameterError, match="max_iterations"):
        diagnose("hidden-maxwell", "linear", max_iterations=-1)
    with pytest.raises(ParameterError, match="screen_duration_s"):
        diagnose("hidden-maxwell", "linear", screen_duration_s=0.0)
    assert time.perf_counter() - t < 30.0  # reading the data set only (no fit)


@pytest.mark.parametrize("argv, msg", [
    (["--candidates", "maxwel"], "did you mean 'maxwell'"),
    (["--set", "kd=81e3"], "did you mean 'k_d'"),
    (["--workers", "0"], "--workers"),
])
def test_cli_refuses_bad_names_with_exit_1(tmp_path, capsys, argv, msg):
    rc = main(["diagnose", "hidden-maxwell", "--out", str(tmp_path / "o"), "--no-sindy",
               *argv])
    assert rc == 1
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err
    assert not (tmp_path / "o" / "diagnosis.json").exists()


def test_format_seconds():
    assert format_seconds(42.4) == "42 s"
    assert format_seconds(185) == "3 min 05 s"
    assert format_seconds(3720) == "1 h 02 min"


def test_progress_eta_is_the_mean_time_per_item_times_the_items_left():
    now = [100.0]
    p = Progress("round1", 4, clock=lambda: now[0])
    now[0] = 130.0  # first item after 30 s: 3 left -> 90 s
    line = p.line("maxwell", "dELPD 3.0")
    assert "1/4" in line and "maxwell" in line and "30 s elapsed" in line
    assert "ETA 1 min 30 s" in line
    now[0] = 190.0  # 3 done in 90 s: 1 left -> 30 s
    p.line("a")
    assert "ETA 30 s" in p.line("b")
    now[0] = 200.0
    last = p.line("c")
    assert "4/4" in last and "done" in last and "1 min 40 s elapsed" in last


class _Square:
    def __init__(self):
        self.calls = []

    def __call__(self, x):
        self.calls.append(x)
        return x * x


def test_runner_stores_each_result_and_resume_reuses_it(tmp_path):
    settings = {"seed": 0, "model": "linear"}
    ck = Checkpoint(tmp_path, report=False)
    ck.start(settings)
    lines = []
    fn = _Square()
    r = Runner(None, ck, lines.append)
    assert r.map("round1", fn, [2, 3], ["a", "b"], describe=str) == [4, 9]
    assert r.once("base", lambda: 7) == 7
    assert len([s for s in lines if "/2" in s]) == 2  # one line per item
    # resumed: nothing recomputed; "b" missing (killed before it was stored) is refitted
    (ck.state / "round1__b.pkl").unlink()
    ck2 = Checkpoint(tmp_path, resume=True, report=False)
    ck2.start(settings)
    fn2 = _Square()
    r2 = Runner(None, ck2, None)
    assert r2.map("round1", fn2, [2, 3], ["a", "b"]) == [4, 9]
    assert fn2.calls == [3]
    assert r2.once("base", lambda: 1 / 0) == 7
    # other settings: refused, naming what differs
    ck3 = Checkpoint(tmp_path, resume=True)
    with pytest.raises(ParameterError, match="seed was 0"):
        ck3.start({"seed": 1, "model": "linear"})
    with pytest.raises(ParameterError, match="interrupted diagnosis"):
        Checkpoint(tmp_path / "none", resume=True).start(settings)


def test_partial_report_is_marked_incomplete(tmp_path):
    doc = {"baseline": "linear", "candidates": [], "selected": [], "rounds": [],
           "iterations": [{"model": "linear", "error": 2.0, "elpd": -10.0,
                           "heldout_error": None}], "settings": {}, "notes": [],
           "complete": False, "progress": {"stage": "round1", "done": 0}}
    ck = Checkpoint(tmp_path)
    js, page = ck.write(doc)
    assert json.loads(js.read_text())["complete"] is False
    assert "Incomplete" in page.read_text()
    assert not list(tmp_path.glob("*.tmp"))


def test_lazy_pool_starts_no_process_until_two_items_run_in_parallel():
    from calib.executors import LazyPoolExecutor, worker_count

    with LazyPoolExecutor(2) as ex:
        assert ex.map(abs, [-3]) == [3]  # one item: in this process
        assert list(ex.imap_unordered(abs, [-2])) == [(0, 2)]
        assert ex.pool is None
    with LazyPoolExecutor(1) as ex:
        assert ex.map(abs, [-1, -2]) == [1, 2] and ex.pool is None
    assert worker_count(None) >= 1
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ParameterError, match="workers"):
            worker_count(bad, "--workers")


def test_set_m1_reaches_the_restoring_force_likelihood(monkeypatch):
    import calib.discrepancy.loop as loop

    seen = {}

    class Stop(Exception):
        pass

    def builder(ds, likelihood, **options):
        seen.update(options, kind=likelihood)
        raise Stop

    monkeypatch.setattr(loop, "LikelihoodBuilder", builder)
    with pytest.raises(Stop):
        diagnose("hidden-maxwell", "linear", likelihood="restoring-force",
                 rig_overrides={"m1": 1.4})
    assert seen["m1"] == 1.4
    # the reconstructed force G = f1 - m1 a1 depends on no other rig parameter
    with pytest.raises(ParameterError, match="m1 only"):
        diagnose("hidden-maxwell", "linear", likelihood="restoring-force",
                 rig_overrides={"k_d": 8e4})
