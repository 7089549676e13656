"""simulate_batch: equal to a loop of single calls (bit for bit), per-set statuses,
reproducibility, progress, batched structures; input validation naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from sim.effects import linear_model, paper_model
from sim.errors import ParameterError
from sim.integrate import Status, simulate, simulate_batch
from sim.rigs import SdofRig
from sim.structure import LinearStructure, sdof_structure

FS = 2048.0
M1, KD, C = 1.3, 81.0e3, 7.0 * 2.0 * np.pi


def _sdof(m1=M1):
    return sdof_structure(SdofRig(m1=m1, k_d=KD))


def _thetas():
    rng = np.random.default_rng(11)
    T = np.column_stack([rng.uniform(6e4, 1e5, 6), rng.uniform(20, 60, 6),
                         rng.uniform(1.9, 2.1, 6), rng.uniform(1e7, 4e7, 6)])
    T[2, 3] = 2e9  # far beyond |gamma|_m: this set must fail alone
    return T


def test_batch_equals_loop_of_singles_bitwise_with_statuses():
    f = np.random.default_rng(12).normal(0.0, 8.0, 1024)
    T = _thetas()
    b = simulate_batch(_sdof(), paper_model(), T, f, FS, threads=2)
    assert len(b) == 6
    assert b.status[2] == Status.MULTIVALUED
    assert np.all(b.status[[0, 1, 3, 4, 5]] == Status.OK)
    for i in range(6):
        s = simulate(_sdof(), paper_model(), T[i], f, FS)
        for name in ("x", "v", "a", "dx", "G", "z"):
            np.testing.assert_array_equal(getattr(b[i], name), getattr(s, name))
        assert (b[i].status, b[i].n_valid, b[i].steps) == (s.status, s.n_valid, s.steps)
    # results do not depend on the number of threads
    b1 = simulate_batch(_sdof(), paper_model(), T, f, FS, threads=1)
    np.testing.assert_array_equal(b1.x, b.x)


def test_reproducible_identical_arrays():
    f = np.random.default_rng(13).normal(0.0, 5.0, 512)
    th = paper_model().default_theta()
    s1 = simulate(_sdof(), paper_model(), th, f, FS)
    s2 = simulate(_sdof(), paper_model(), th.copy(), f.copy(), FS)
    for name in ("t", "x", "v", "a", "dx", "G"):
        np.testing.assert_array_equal(getattr(s1, name), getattr(s2, name))


def test_batched_structure_one_per_set():
    m1 = np.array([1.0, 1.3, 2.0])
    st = sdof_structure(SdofRig(m1=m1, k_d=KD))
    T = np.tile([KD, C], (3, 1))
    f = np.random.default_rng(14).normal(0.0, 1.0, 256)
    b = simulate_batch(st, linear_model(), T, f, FS)
    for i in range(3):
        s = simulate(_sdof(m1[i]), linear_model(), T[i], f, FS)
        np.testing.assert_array_equal(b.x[i], s.x)
    # heavier mass, lower natural frequency: smaller acceleration r.m.s. under white force
    assert np.std(b.a[0]) > np.std(b.a[1]) > np.std(b.a[2])


def test_progress_callback_reports_completion():
    calls = []
    T = np.tile([KD, C], (5, 1))
    simulate_batch(_sdof(), linear_model(), T, np.zeros(64), FS,
                   progress=lambda done, total: calls.append((done, total)), threads=1)
    assert calls and calls[-1] == (5, 5)
    assert all(a <= b for (a, _), (b, _) in zip(calls, calls[1:], strict=False))


def test_non_finite_parameters_are_a_status_not_an_exception():
    T = np.array([[KD, C], [np.nan, C], [KD, np.inf], [1e300, C]])
    b = simulate_batch(_sdof(), linear_model(), T, np.ones(64), FS)
    assert b.status[0] == Status.OK
    assert np.all(b.status[1:] == Status.DIVERGED)
    assert np.all(np.isfinite(b.x)) and not np.any(b.x[1:])


def test_record_subset_returns_none_for_unrecorded():
    s = simulate(_sdof(), linear_model(), [KD, C], np.ones(32), FS, record=("x",))
    assert s.v is None and s.a is None and s.x.shape == (32, 1)


@pytest.mark.parametrize("kwargs, field", [
    ({"fs_hz": 0.0}, "fs_hz"),
    ({"fs_hz": -2048.0}, "fs_hz"),
    ({"force": np.array([0.0, np.nan, 1.0])}, "force"),
    ({"force": np.ones((4, 2))}, "force"),
    ({"theta": [KD]}, "theta"),
    ({"method": "rk4"}, "method"),
    ({"substeps": 0}, "substeps"),
    ({"record": ("x", "jerk")}, "record"),
    ({"x0": [1.0, 2.0]}, "x0"),
    ({"order": 5}, "order"),
    ({"max_abs_dx": -1.0}, "max_abs_dx"),
    ({"structure": "sdof"}, "structure"),
    ({"isolator": object()}, "isolator"),
])
def test_invalid_inputs_name_the_field(kwargs, field):
    args = {"structure": _sdof(), "isolator": linear_model(), "theta": [KD, C],
            "force": np.ones(16), "fs_hz": FS}
    args.update(kwargs)
    pos = [args.pop(k) for k in ("structure", "isolator", "theta", "force", "fs_hz")]
    with pytest.raises(ParameterError) as exc:
        simulate(*pos, **args)
    assert exc.value.name == field


def test_batch_validation_names_thetas_and_structure_batch():
    with pytest.raises(ParameterError) as exc:
        simulate_batch(_sdof(), linear_model(), np.ones((3, 3)), np.ones(8), FS)
    assert exc.value.name == "thetas"
    st = sdof_structure(SdofRig(m1=np.array([1.0, 2.0]), k_d=KD))
    with pytest.raises(ParameterError) as exc:
        simulate_batch(st, linear_model(), np.ones((3, 2)), np.ones(8), FS)
    assert exc.value.name == "structure"
    bad = LinearStructure(M=np.eye(2), C=np.zeros((2, 2)), K=np.zeros((2, 2)),
                          dofs=("a", "b"), isolator=(0, 1))
    with pytest.raises(ParameterError) as exc:
        simulate(bad, linear_model(), [KD, C], np.ones(8), FS, x0=[0.0])
    assert exc.value.name == "x0"
