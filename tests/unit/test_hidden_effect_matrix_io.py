"""studies/hidden_effect_matrix.py bookkeeping: each finished cell is in the --json file
at once (a killed run keeps it), --resume runs only the missing cells and refuses a file
made with other options. The loop itself is replaced by a cheap stand-in job."""

import importlib.util
import json
from pathlib import Path

import pytest

STUDY = Path(__file__).resolve().parents[2] / "studies" / "hidden_effect_matrix.py"


@pytest.fixture()
def study(monkeypatch):
    spec = importlib.util.spec_from_file_location("hidden_effect_matrix_under_test", STUDY)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    calls = []

    class FakeJob:
        """A cell whose true effect ranks first unless the seed is 3 (and seed 4 fails);
        ``stop_after``: raise KeyboardInterrupt instead of running the n-th call."""

        stop_after = None

        def __init__(self, *args, **kwargs):
            pass

        def __call__(self, item):
            slug, seed = item
            calls.append(item)
            if FakeJob.stop_after is not None and len(calls) > FakeJob.stop_after:
                raise KeyboardInterrupt
            true = mod.CASES[slug][0]
            if seed == 4:
                return {"effect": slug, "seed": seed, "likelihood": "restoring-force",
                        "failed": "RuntimeError: stand-in"}
            hit = seed != 3
            return {"effect": slug, "seed": seed, "true": true,
                    "likelihood": "restoring-force", "ranked_first": hit,
                    "rank": 1 if hit else 2, "selected": [true] if hit and true else [],
                    "selected_first": hit if true else None,
                    "only_true": hit if true else None, "error_before": 3.0,
                    "error_after": 1.0 if hit else 2.0,
                    "null_ok": True if true is None else None, "evaluable": True,
                    "not_evaluable_reason": "", "rounds": [], "seconds": 0.0}

    monkeypatch.setattr(mod, "Job", FakeJob)
    return mod, FakeJob, calls


ARGS = ["--effects", "maxwell", "none", "--seeds", "4"]


def test_killed_run_keeps_its_cells_and_resume_runs_only_the_rest(study, tmp_path, capsys):
    mod, job, calls = study
    out = tmp_path / "rows.json"
    job.stop_after = 3
    with pytest.raises(KeyboardInterrupt):
        mod.main(ARGS + ["--json", str(out)])
    first = json.loads(out.read_text())
    # cells run seed-major (every effect's seed 1 first); the file is sorted by effect
    assert [(r["effect"], r["seed"]) for r in first] == [("maxwell", 1), ("maxwell", 2),
                                                         ("none", 1)]
    printed = capsys.readouterr().out
    assert "[1/8" in printed and "[3/8" in printed and "ETA" in printed
    calls.clear()
    job.stop_after = None
    rows = mod.main(ARGS + ["--json", str(out), "--resume"])
    assert calls == [("none", 2), ("maxwell", 3), ("none", 3), ("maxwell", 4), ("none", 4)]
    assert len(rows) == 8 and len(json.loads(out.read_text())) == 8
    printed = capsys.readouterr().out
    assert "3 of 8 cells already" in printed and "[8/8" in printed
    table = printed.split("\n")
    maxwell = next(line for line in table if line.startswith("maxwell "))
    # seeds 1, 2 rank first, 3 does not, 4 failed: 2 of 4
    assert "2/4" in maxwell and "failed" in maxwell
    # a second resume has nothing left to run; --retry-failed re-runs the failed cells
    calls.clear()
    mod.main(ARGS + ["--json", str(out), "--resume"])
    assert calls == []
    mod.main(ARGS + ["--json", str(out), "--resume", "--retry-failed"])
    assert calls == [("maxwell", 4), ("none", 4)]


def test_resume_refuses_rows_made_with_other_options(study, tmp_path):
    mod, _, _ = study
    out = tmp_path / "rows.json"
    mod.main(["--effects", "none", "--seeds", "1", "--json", str(out)])
    with pytest.raises(SystemExit, match=r"rows.json cell none seed 1 .*fast=False"):
        mod.main(["--effects", "none", "--seeds", "2", "--json", str(out), "--resume",
                  "--fast"])
    out.write_text('{"not": "rows"}')
    with pytest.raises(SystemExit, match="list of rows"):
        mod.main(["--effects", "none", "--json", str(out), "--resume"])
