"""Checkpoint / resume: an interrupted run resumed from its HDF5 file equals the
uninterrupted run element for element and has exactly the target length."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from calib.likelihood import GaussianLinearLikelihood
from calib.posterior import LogPosterior
from calib.sampling import sample
from calib.space import ParameterSpace
from sim.effects.base import Prior
from sim.errors import DatasetFormatError, ParameterError

SIG = 0.3


def _problem():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1.0, 12)
    X = np.c_[np.ones_like(t), t]
    y = X @ np.array([1.0, 2.0]) + SIG * rng.standard_normal(t.size)
    sp = ParameterSpace([("b0", Prior("normal", (0.0, 10.0))),
                         ("b1", Prior("normal", (0.0, 10.0)))])
    return sp, X, y


class Crash(Exception):
    pass


class CrashingLikelihood(GaussianLinearLikelihood):
    """Raises after ``limit`` calls: a run killed in the middle of a step."""

    def __init__(self, *a, limit=10**9, **k):
        super().__init__(*a, **k)
        self.limit, self.calls = limit, 0

    def log_likelihood_pointwise(self, theta_full):
        self.calls += 1
        if self.calls > self.limit:
            raise Crash
        return super().log_likelihood_pointwise(theta_full)


KW = dict(n_walkers=8, n_ensembles=2, seed=123, check_every=25, init="prior")


def test_fixed_length_run_resumes_bit_for_bit(tmp_path):
    sp, X, y = _problem()
    ref = sample(LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG)), n_steps=80, **KW)
    path = tmp_path / "run.h5"
    # killed mid-way: 2 half-steps per step, one call for all ensembles in lock-step ->
    # inside the second 25-step block
    crashing = CrashingLikelihood(X, y, SIG, limit=2 * 25 + 17)
    with pytest.raises(Crash):
        sample(LogPosterior(sp, crashing), n_steps=80, backend_path=path, **KW)
    # a new object resumes (seed may be omitted: it is stored in the file)
    lp = LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG))
    kw = {**KW, "seed": None}
    res = sample(lp, n_steps=80, backend_path=path, **kw)
    assert res.n_steps == 80
    a, b = ref.get_chain(discard=0), res.get_chain(discard=0)
    assert a.shape == b.shape == (2, 80, 8, 2)
    assert np.array_equal(a, b)
    assert np.array_equal(ref.get_log_prob(discard=0), res.get_log_prob(discard=0))
    assert np.array_equal(ref.get_loglik(discard=0), res.get_loglik(discard=0))
    assert np.array_equal(ref.acceptance_fraction, res.acceptance_fraction)


def test_adaptive_run_resumes_to_the_same_stopping_point(tmp_path):
    sp, X, y = _problem()
    kw = dict(KW, min_tau_multiple=8, burn_tau=2, tau_rtol=0.3, rhat_max=1.05, max_steps=600)
    ref = sample(LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG)), **kw)
    assert ref.converged and ref.n_steps < 600
    path = tmp_path / "adaptive.h5"
    stop_after = 2 * (ref.n_steps - 25) + 3  # crash in the last block
    with pytest.raises(Crash):
        sample(LogPosterior(sp, CrashingLikelihood(X, y, SIG, limit=stop_after)),
               backend_path=path, **kw)
    res = sample(LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG)), backend_path=path,
                 **kw)
    assert res.converged and res.n_steps == ref.n_steps and res.burn == ref.burn
    assert np.array_equal(res.get_chain(discard=0), ref.get_chain(discard=0))
    assert res.tau_history == ref.tau_history
    # calling again on the finished file does not add steps
    again = sample(LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG)), backend_path=path,
                   **kw)
    assert again.n_steps == ref.n_steps


@pytest.mark.slow
def test_killed_process_resumes_in_a_new_process(tmp_path):
    """A run killed hard (os._exit, no cleanup) in a child process, resumed here."""
    sp, X, y = _problem()
    path = tmp_path / "killed.h5"
    child = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        import numpy as np
        import test_resume as T
        from calib.likelihood import GaussianLinearLikelihood
        from calib.posterior import LogPosterior
        from calib.sampling import sample

        class Killed(GaussianLinearLikelihood):
            calls = 0
            def log_likelihood_pointwise(self, theta_full):
                Killed.calls += 1
                if Killed.calls > 130:
                    os._exit(3)
                return super().log_likelihood_pointwise(theta_full)

        sp, X, y = T._problem()
        sample(LogPosterior(sp, Killed(X, y, T.SIG)), n_steps=80,
               backend_path={str(path)!r}, **T.KW)
    """)
    proc = subprocess.run([sys.executable, "-c", child], capture_output=True, timeout=120,
                          cwd=os.getcwd())
    assert proc.returncode == 3, proc.stderr.decode()[-2000:]
    import h5py
    with h5py.File(path, "r") as f:
        done = [int(f[f"ensemble_{e}"].attrs["iteration"]) for e in range(2)]
    assert 0 < min(done) < 80
    res = sample(LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG)), n_steps=80,
                 backend_path=path, **KW)
    ref = sample(LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG)), n_steps=80, **KW)
    assert np.array_equal(res.get_chain(discard=0), ref.get_chain(discard=0))


def test_incompatible_checkpoint_is_rejected(tmp_path):
    sp, X, y = _problem()
    path = tmp_path / "run.h5"
    lp = LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG))
    sample(lp, n_steps=10, backend_path=path, **KW)
    with pytest.raises(DatasetFormatError, match="n_walkers"):
        sample(lp, n_steps=10, backend_path=path, **{**KW, "n_walkers": 10})
    with pytest.raises(ParameterError, match="seed"):
        sample(lp, n_steps=10, backend_path=path, **{**KW, "seed": 7})


def test_resume_in_sampling_coordinates_equals_the_uninterrupted_run(tmp_path):
    """With a sampling transform (calib.reparam pivots) the HDF5 file stores the sampling
    coordinates: a run stopped at 50 steps and resumed to 100 equals the uninterrupted
    run bit for bit (chain in the model's coordinates and log posterior); a different
    transform is refused."""
    import dataclasses

    from calib.models import builtin_spec
    from calib.paper import load_bundled
    from calib.problem import CalibrationProblem
    from calib.reparam import PowerLawPivots
    from sim.dataset import ModalTable

    ds = load_bundled("sdof-isolator-1")
    t = ModalTable(level_rms_n=[0.05, 0.5, 2.0], mode=[1] * 3, frequency_hz=[39.0] * 3,
                   damping_ratio=[0.068] * 3)
    pb = CalibrationProblem(dataclasses.replace(ds, modal=t),
                            builtin_spec("paper", model_error=False))
    truth = np.array([8.1e4, 44.7, 2.0, 0.037])
    pb = pb.with_observed(pb.simulate(truth, rng=2))
    init = truth * (1 + 1e-3 * np.random.default_rng(0).standard_normal((2, 10, 4)))
    kw = dict(n_walkers=10, n_ensembles=2, seed=5, check_every=25, init=init,
              transform=pb.sampling_transform)
    ref = sample(pb.log_post, n_steps=100, **kw)
    path = str(tmp_path / "chain.h5")
    sample(pb.log_post, n_steps=50, backend_path=path, **kw)
    res = sample(pb.log_post, n_steps=100, backend_path=path, **kw)
    assert np.array_equal(res.get_chain(discard=0), ref.get_chain(discard=0))
    assert np.array_equal(res.get_log_prob(discard=0), ref.get_log_prob(discard=0))
    T = pb.sampling_transform
    other = PowerLawPivots(0, 2, 3, 2 * T.sigma_lo_m, T.sigma_hi_m, T.gamma_ref_m)
    with pytest.raises(DatasetFormatError):
        sample(pb.log_post, n_steps=150, backend_path=path, **{**kw, "transform": other})
