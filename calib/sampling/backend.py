"""HDF5 checkpoint / resume of :func:`calib.sampling.sample` (private): the run's
configuration, evaluation counts and tau history stored as JSON attributes of the
emcee ``HDFBackend`` file (the chains are emcee's groups ``ensemble_<e>``), and the
compatibility check when a run is resumed."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np

from sim.errors import DatasetFormatError, ParameterError

from ..posterior import EvalCounts

__all__: list[str] = []

_CONFIG_ATTR = "isocal_config"
_COUNTS_ATTR = "isocal_counts"
_HISTORY_ATTR = "isocal_tau_history"



def _read_attrs(path, *keys):
    if not os.path.exists(path):
        return [None] * len(keys)
    with h5py.File(path, "r") as f:
        vals = [f.attrs.get(k) for k in keys]
    return [json.loads(v) if v is not None else None for v in vals]


def _write_attrs(path, **values):
    with h5py.File(path, "a") as f:
        for k, v in values.items():
            f.attrs[k] = json.dumps(v)


def _open_checkpoint(path: str, cfg: dict, seed, root: np.random.SeedSequence):
    """Resume state of the run stored in ``path``, or record a new run there.

    Args:
        path: the HDF5 checkpoint file (need not exist).
        cfg: the settings a resume must match (JSON-able).
        seed: the user's seed (None accepts the stored one).
        root: the SeedSequence adapted from ``seed``.

    Returns:
        (root, counts, history): the stored run's SeedSequence, evaluation counts and
        [(iteration, tau_max)] checks; for a new file ``root``, zero counts and [].

    Raises:
        DatasetFormatError: a stored setting differs from ``cfg``.
        ParameterError: ``seed`` is not the stored run's seed.
    """
    counts0 = EvalCounts()
    history: list = []
    old, cnt, hist = _read_attrs(path, _CONFIG_ATTR, _COUNTS_ATTR, _HISTORY_ATTR)
    if old is not None:
        for k, v in cfg.items():
            if old.get(k) != v:
                raise DatasetFormatError(path, f"{_CONFIG_ATTR}.{k}",
                                         f"{v!r} to resume this run", old.get(k))
        if seed is not None and int(old["seed_entropy"]) != int(root.entropy):
            raise ParameterError("seed", f"the seed of the run stored in {path} "
                                 f"(entropy {old['seed_entropy']}) or None")
        root = np.random.SeedSequence(int(old["seed_entropy"]))
        counts0 = EvalCounts(**cnt) if cnt else EvalCounts()
        history = [(int(h[0]), float(h[1])) for h in hist or []]
    else:
        _write_attrs(path, **{_CONFIG_ATTR: {**cfg, "seed_entropy": str(root.entropy)}})
    return root, counts0, history
