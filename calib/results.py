"""Sampling results as arviz ``InferenceData`` and netCDF files.

Layout of the InferenceData (arviz 0.2x schema):

* ``posterior``: one variable per free parameter (``space.names``, attrs ``units``), dims
  ``(chain, draw)``. **chain = ensemble x walker**: chain index ``e * n_walkers + w``
  with non-index coords ``ensemble(chain)`` and ``walker(chain)``, so trace/rank plots
  show every walker. Walkers are *not* independent chains (arviz #2156): do not read
  ``az.rhat(idata)`` / ``az.ess(idata)`` as convergence evidence; use
  :func:`calib.diagnostics.check` (R-hat across ensembles) or
  :func:`ensemble_rhat` below on the file.
* ``sample_stats``: ``lp`` (log posterior), ``accepted`` (int8: the walker moved at that
  step), attrs ``acceptance_fraction`` (per chain), ``tau``, ``burn``, ``thin``.
* ``log_likelihood``: ``all_obs`` (:data:`ALL_OBS`), the pointwise log-likelihood of
  every observable concatenated along ``all_obs_id`` (labels ``name:coordinate``), so
  ``az.loo(idata)`` and ``az.compare`` work as is; float32 and, when the file would
  exceed its budget (20 MB), a regular subset of the draws (``draw`` coordinate = the
  posterior draws used). ``keep_all``: float64, all draws, and the per-observable
  variables with the likelihood's named observation dims beside it.
* ``posterior_predictive``: replicated data of every observable (noise included) for a
  thinned subset of draws (``draw`` coordinate = the posterior draws used); float32
  unless ``keep_all``.
* ``observed_data`` and ``constant_data`` from the likelihood.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import xarray as xr

from sim.errors import DatasetFormatError

from .diagnostics import import_arviz, rhat_ensembles
from .likelihood.base import Likelihood
from .space import ParameterSpace

__all__ = ["to_inference_data", "save", "load", "ensemble_rhat", "ALL_OBS"]

#: the combined pointwise log-likelihood variable (every observable, concatenated)
ALL_OBS = "all_obs"
ALL_OBS_DIM = "all_obs_id"


def to_inference_data(result, likelihood: Likelihood, space: ParameterSpace, *,
                      thin: int | None = None, max_predictive: int = 400, seed=0,
                      keep_all: bool = False, max_bytes: float = 20e6):
    """Convert a :class:`calib.sampling.SamplingResult` to ``arviz.InferenceData``.

    Args:
        result: the sampling result (kept chain = after ``result.burn``).
        likelihood: the likelihood sampled (observed/constant data, predictions).
        space: the parameter space sampled (names, units, fixed values).
        thin: keep every ``thin``-th step; default ``max(1, floor(min tau / 2))``.
        max_predictive: upper bound on posterior-predictive replicates (chains x draws).
        seed: seed of the predictive noise draws.
        keep_all: float64 everywhere, every kept draw in ``log_likelihood`` and the
            per-observable pointwise variables beside the combined one (then pass
            ``var_name=ALL_OBS`` to ``az.loo``); default lean: the file within
            ``max_bytes`` (float32 log-likelihood and replicates, their draws thinned).
        max_bytes: size budget of the lean file (bytes; default 20 MB).

    Returns:
        ``arviz.InferenceData`` with the groups described in the module docstring.
    """
    az = import_arviz()
    if thin is None:
        tmin = float(np.nanmin(result.tau)) if np.any(np.isfinite(result.tau)) else 2.0
        thin = max(1, int(tmin // 2))
    thin = int(thin)
    chain = result.get_chain(thin=thin)  # (E, D, W, P)
    E, D, W, P = chain.shape
    if D == 0:
        raise ValueError(f"no draws kept: n_steps={result.n_steps}, burn={result.burn}, "
                         f"thin={thin}")
    pc = chain.transpose(0, 2, 1, 3).reshape(E * W, D, P)
    ch = np.arange(E * W)
    base = {"chain": ch, "draw": np.arange(D),
            "ensemble": ("chain", ch // W), "walker": ("chain", ch % W)}
    idx = result.burn + thin - 1 + thin * np.arange(D)  # emcee's get_chain(discard, thin)
    attrs = {"inference_library": "emcee", "isocal_chain_layout":
             "chain = ensemble * n_walkers + walker; walkers are not independent chains",
             "n_ensembles": E, "n_walkers": W, "burn": int(result.burn), "thin": thin,
             "n_steps": int(result.n_steps), "converged": int(bool(result.converged)),
             "seed_entropy": str(result.seed_entropy), "space": space.to_json()}

    post = xr.Dataset({n: (("chain", "draw"), pc[..., j], {"units": u})
                       for j, (n, u) in enumerate(zip(space.names, space.units,
                                                      strict=True))},
                      coords=base, attrs=attrs)

    full = result.get_chain(discard=0)
    prev = np.where(idx >= 1, idx - 1, 0)
    moved = np.any(full[:, idx] != full[:, prev], axis=-1) | (idx == 0)[None, :, None]
    lp = result.get_log_prob(thin=thin).transpose(0, 2, 1).reshape(E * W, D)
    acc = result.acceptance_fraction.reshape(E * W)
    stats = xr.Dataset({"lp": (("chain", "draw"), lp),
                        "accepted": (("chain", "draw"),
                                     moved.transpose(0, 2, 1).reshape(E * W, D)
                                     .astype(np.int8))},
                       coords=base, attrs={"acceptance_fraction": acc,
                                           "tau": np.asarray(result.tau, float).ravel(),
                                           "burn": int(result.burn), "thin": thin,
                                           "n_evals": int(result.counts.n_evals),
                                           "n_nan": int(result.counts.n_nan)})

    lcoords = {k: np.asarray(v) for k, v in likelihood.coords().items()}
    odims = likelihood.obs_dims()
    ll = result.get_loglik(thin=thin)
    flat = pc.reshape(E * W * D, P)
    if ll is None:
        ll = np.asarray(likelihood.log_likelihood_pointwise(
            space.full_theta(flat)[:, _perm(space, likelihood)]))
        ll = ll.reshape(E * W, D, -1)
    else:
        ll = ll.transpose(0, 2, 1, 3).reshape(E * W, D, -1)
    blocks = likelihood.split_pointwise(ll)
    dims_used = _used(lcoords, odims)
    budget = float(max_bytes)
    if keep_all:
        ll_sel = np.arange(D)
    else:  # lean: float32, draws thinned to ~60 % of the budget (PSIS-LOO needs hundreds)
        n_ll = E * W * D * ll.shape[-1] * 4
        ll_sel = np.arange(0, D, max(1, math.ceil(n_ll / (0.6 * budget))))
    ll_coords = {**base, "draw": ll_sel}
    comb = ll[:, ll_sel].astype(np.float64 if keep_all else np.float32)
    lvars = {ALL_OBS: (("chain", "draw", ALL_OBS_DIM), comb)}
    if keep_all:
        lvars.update({n: (("chain", "draw", *odims[n]), v) for n, v in blocks.items()})
    loglik = xr.Dataset(lvars, coords={**ll_coords, ALL_OBS_DIM: _labels(blocks, odims,
                                                                          lcoords),
                                       **(dims_used if keep_all else {})},
                        attrs={"observables": list(blocks), "draws_thinned_by":
                               int(ll_sel[1] - ll_sel[0]) if ll_sel.size > 1 else 1})

    n_pp = sum(int(np.prod(np.shape(v)[2:])) for v in blocks.values())
    if not keep_all:  # the replicates: at most ~25 % of the budget
        max_predictive = min(int(max_predictive),
                             max(20, int(0.25 * budget / (4 * max(1, n_pp)))))
    stride = max(1, math.ceil(E * W * D / max(1, int(max_predictive))))
    dsel = np.arange(0, D, stride)
    sub = pc[:, dsel].reshape(-1, P)
    pred = likelihood.predict(space.full_theta(sub)[:, _perm(space, likelihood)],
                              rng=np.random.default_rng(seed))
    pp_coords = {**base, "draw": dsel}
    ptype = np.float64 if keep_all else np.float32
    pp = xr.Dataset({n: (("chain", "draw", *odims[n]),
                         np.asarray(v).reshape(E * W, dsel.size, *np.shape(v)[1:])
                         .astype(ptype))
                     for n, v in pred.items()},
                    coords={**pp_coords, **dims_used})

    obs = likelihood.observed()
    observed = xr.Dataset({n: (tuple(odims[n]), np.asarray(v)) for n, v in obs.items()},
                          coords=_used(lcoords, odims))
    cdims = likelihood.constant_dims()
    cdata = {}
    for n, v in likelihood.constant_data().items():
        v = np.asarray(v)
        cdata[n] = (tuple(cdims.get(n, [f"{n}_dim_{i}" for i in range(v.ndim)])), v)
    const = xr.Dataset(cdata, coords=_used(lcoords, cdims))
    return az.InferenceData(posterior=post, sample_stats=stats, log_likelihood=loglik,
                            posterior_predictive=pp, observed_data=observed,
                            constant_data=const)


def _labels(blocks, odims, lcoords) -> np.ndarray:
    """``name:coordinate`` of every pointwise term of the combined variable, in the
    order of :meth:`Likelihood.split_pointwise` (flat index where a block has no 1-D
    coordinate)."""
    out = []
    for n, v in blocks.items():
        shape = np.shape(v)[2:]
        d = odims[n]
        if len(shape) == 1 and d and d[0] in lcoords and len(lcoords[d[0]]) == shape[0]:
            c = lcoords[d[0]]
            out += [f"{n}:{x:g}" if isinstance(x, (float, np.floating)) else f"{n}:{x}"
                    for x in c]
        else:
            out += [f"{n}:{i}" for i in range(int(np.prod(shape)))]
    return np.array(out)


def _perm(space, likelihood):
    return np.array([space.order.index(n) for n in likelihood.param_names], dtype=int)


def _used(coords, dims):
    names = {d for ds in dims.values() for d in ds}
    return {k: v for k, v in coords.items() if k in names}


def save(idata, path: str | os.PathLike) -> str:
    """Write ``idata`` to a netCDF-4 file (h5netcdf engine); returns the path. The room
    for it is checked first (:func:`calib.outputs.ensure_room`: a failed HDF5 write
    would crash the process)."""
    from .outputs import ensure_room
    ensure_room(path, sum(idata[g].nbytes for g in idata.groups()))
    return idata.to_netcdf(os.fspath(path), engine="h5netcdf")


def load(path: str | os.PathLike, *, verify: bool | None = None):
    """Read an InferenceData written by :func:`save` (all groups loaded into memory).

    Args:
        path: the netCDF file.
        verify: check the output set the file belongs to (:func:`calib.outputs.
            verify_set`: the folder's manifest lists the file with its size and sha256);
            None (default): when the folder has a manifest (``isocal calibrate``'s
            sets do), False: never, True: always (no manifest is an error).

    Raises:
        DatasetFormatError: missing file, no ``posterior`` group, a set whose manifest
            does not match (a changed file, a mix of two runs, an incomplete set).
    """
    from .outputs import MANIFEST, verify_set
    az = import_arviz()
    path = os.fspath(path)
    if not os.path.exists(path):
        raise DatasetFormatError(path, None, "an existing netCDF file written by "
                                 "calib.results.save")
    folder = os.path.dirname(os.path.abspath(path))
    if verify or (verify is None and (os.path.lexists(os.path.join(folder, MANIFEST))
                                      or os.path.isdir(os.path.join(folder,
                                                                    ".isocal-commit")))):
        verify_set(folder, [os.path.basename(path)])
    idata = az.from_netcdf(path, engine="h5netcdf")
    if "posterior" not in idata.groups():
        raise DatasetFormatError(path, "posterior", "a posterior group", idata.groups())
    for g in idata.groups():
        idata[g].load()
    return idata


def ensemble_rhat(idata) -> dict[str, float]:
    """R-hat across ensembles from an InferenceData of :func:`to_inference_data`
    (uses the ``ensemble``/``walker`` chain coords); ``{name: rhat}``."""
    post = idata.posterior
    E, W = int(post.attrs["n_ensembles"]), int(post.attrs["n_walkers"])
    names = json.loads(post.attrs["space"])["free"]
    out = {}
    for item in names:
        x = np.asarray(post[item["name"]].values)  # (E*W, D)
        chain = x.reshape(E, W, -1).transpose(0, 2, 1)[..., None]
        out[item["name"]] = float(rhat_ensembles(chain)[0])
    return out
