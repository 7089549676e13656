"""Commands accept bundled data-set names as well as paths (calib.paper.resolve_dataset)."""

from pathlib import Path

import numpy as np
import pytest

from calib.cli import main
from calib.paper import PAPER_DATASETS, bundled_dataset, resolve_dataset
from sim.dataset import read_dataset


@pytest.mark.parametrize("name", PAPER_DATASETS)
def test_paper_names_resolve_to_their_directories(name):
    assert resolve_dataset(name) == bundled_dataset(name)


def test_existing_path_wins_and_unknown_name_is_left_for_the_reader(tmp_path):
    assert resolve_dataset(tmp_path) == tmp_path
    missing = "no-such-data-set"
    assert resolve_dataset(missing) == Path(missing)
    assert main(["data", "check", missing]) == 1


def test_data_check_of_a_bundled_name_prints_the_computed_rms(capsys):
    data_root = Path(bundled_dataset(PAPER_DATASETS[0])).parents[1]
    shipped = sorted(p.parent for p in data_root.glob("*/*/dataset.toml")
                     if p.parent.parent.name != "paper")
    if not shipped:
        pytest.skip("no bundled time-series data set")
    path = shipped[0]
    assert resolve_dataset(path.name) == path
    assert main(["data", "check", path.name]) == 0
    out = capsys.readouterr().out
    ds = read_dataset(path)
    run = ds.runs[0]
    name = ds.force_sensor.name
    rms = float(np.sqrt(np.mean(run.data[name] ** 2)))
    assert f"rms {name} = {rms:.9g}" in out or f"{rms:.6g}" in out
