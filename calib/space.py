"""The parameter space of a calibration: free parameters with priors, fixed values, order.

One :class:`ParameterSpace` feeds the model (``full_theta`` in the model's parameter
order), the sampler (free-parameter columns, emcee ``parameter_names``) and the results
(arviz ``var_names``, units in attrs). No positional ``p=[...]`` anywhere.

Shapes: ``theta`` of free parameters is ``(..., n_free)`` in the order of ``names``;
``full_theta`` is ``(..., n_order)`` in the order of ``order`` (free and fixed together).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.special import expit, logit

from sim.effects.base import Param, Prior
from sim.errors import ParameterError

from .priors import Distribution, make_prior

__all__ = ["ParameterSpace"]


class ParameterSpace:
    """Free parameters (with priors) plus fixed values, in a model's parameter order.

    Args:
        free: items, each a ``Param`` (its default ``prior`` is used), a ``(Param, Prior)``
            pair (the user's prior replaces the default), or a ``(name, Prior)`` pair for
            analytic models without a ``Param`` (unit ``""``, no bounds).
        fixed: ``{name: value}`` of parameters held constant (SI units).
        order: the model's parameter order for :meth:`full_theta`; every name must be free
            or fixed, and every free/fixed name must appear once. Default: free names then
            fixed names.

    The effective support of a free parameter is its prior's support intersected with
    ``Param.bounds``; the prior is renormalised on it (see :mod:`calib.priors`).
    """

    def __init__(self, free, fixed: Mapping[str, float] | None = None,
                 order: Sequence[str] | None = None):
        if isinstance(free, Param) or (isinstance(free, tuple) and len(free) == 2
                                       and isinstance(free[1], Prior)):
            free = [free]  # a single item
        names, units, priors = [], [], []
        for item in free:
            name, unit, dist = _parse_free(item)
            if name in names:
                raise ParameterError(name, "a name that appears once among the free "
                                     "parameters")
            names.append(name)
            units.append(unit)
            priors.append(dist)
        if not names:
            raise ParameterError("free", "at least one free parameter", list(free))
        fixed = dict(fixed or {})
        for k, v in fixed.items():
            if k in names:
                raise ParameterError(k, "either free or fixed, not both")
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ParameterError(k, "a fixed real value (SI units)", v) from None
            if math.isnan(fv):
                raise ParameterError(k, "a fixed real value (SI units), not NaN", v)
            fixed[k] = fv
        everything = names + list(fixed)
        if order is None:
            order = everything
        order = [str(o) for o in order]
        missing = [o for o in order if o not in everything]
        if missing:
            raise ParameterError(missing[0], f"a free or fixed parameter (model order "
                                 f"{order}); free: {names}, fixed: {sorted(fixed)}")
        unused = [n for n in everything if n not in order]
        if unused or len(set(order)) != len(order):
            raise ParameterError(unused[0] if unused else "order",
                                 f"each free/fixed parameter exactly once in the model "
                                 f"order {order}")
        self.names: tuple[str, ...] = tuple(names)
        self.units: tuple[str, ...] = tuple(units)
        self.priors: tuple[Distribution, ...] = tuple(priors)
        self.fixed: dict[str, float] = fixed
        self.order: tuple[str, ...] = tuple(order)
        self._free_pos = np.array([order.index(n) for n in names], dtype=int)
        self._fixed_pos = np.array([order.index(n) for n in fixed], dtype=int)
        self._fixed_val = np.array(list(fixed.values()), dtype=float)
        self._lp = _vector_prior(self.priors)

    # -- basic properties --------------------------------------------------------------
    @property
    def n_free(self) -> int:
        """Number of free parameters."""
        return len(self.names)

    @property
    def bounds(self) -> np.ndarray:
        """Effective supports, shape (n_free, 2), SI units (``inf`` where unbounded)."""
        return np.array([p.support for p in self.priors], dtype=float)

    def index(self, name: str) -> int:
        """Column of free parameter ``name`` in ``theta``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ParameterError(name, f"one of the free parameters {self.names}") from None

    # -- priors ------------------------------------------------------------------------
    def _check(self, theta, what="theta") -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.ndim == 0 or theta.shape[-1] != self.n_free:
            raise ParameterError(what, f"an array of shape (..., {self.n_free}) with columns "
                                 f"{self.names}", f"shape {theta.shape}")
        return theta

    def log_prior(self, theta) -> np.ndarray:
        """Joint log prior density, theta (..., n_free) -> (...,); -inf outside support."""
        theta = self._check(theta)
        if self._lp is not None:  # all columns at once (a sampler calls this per step)
            lo, hi, olo, ohi, const, qi, mu, sd, li, gi, gmu, gsd = self._lp
            inside = (np.where(olo, theta > lo, theta >= lo)
                      & np.where(ohi, theta < hi, theta <= hi))  # False for NaN
            vals = np.broadcast_to(const, theta.shape).copy()
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                if qi.size:
                    vals[..., qi] += -0.5 * ((theta[..., qi] - mu) / sd) ** 2
                if li.size:
                    vals[..., li] += -np.log(theta[..., li])
                if gi.size:
                    lg = np.log(theta[..., gi])
                    vals[..., gi] += -lg - 0.5 * ((lg - gmu) / gsd) ** 2
            vals = np.where(inside & ~np.isnan(vals), vals, -np.inf)
            return np.sum(vals, axis=-1)
        out = np.zeros(theta.shape[:-1])
        for j, p in enumerate(self.priors):
            out = out + p.logpdf(theta[..., j])
        return out

    def ppf(self, u) -> np.ndarray:
        """Map u in [0, 1]^n_free, shape (..., n_free), to theta by the prior quantiles."""
        u = self._check(u, "u")
        return np.stack([p.ppf(u[..., j]) for j, p in enumerate(self.priors)], axis=-1)

    def sample_prior(self, n: int, rng=None) -> np.ndarray:
        """``n`` independent prior draws, shape (n, n_free)."""
        rng = np.random.default_rng(rng)
        return self.ppf(rng.random((int(n), self.n_free)))

    # -- model view --------------------------------------------------------------------
    def full_theta(self, theta) -> np.ndarray:
        """Free values (..., n_free) -> all values (..., n_order) in ``order``, fixed
        values broadcast to the batch."""
        theta = self._check(theta)
        out = np.empty(theta.shape[:-1] + (len(self.order),))
        out[..., self._free_pos] = theta
        out[..., self._fixed_pos] = self._fixed_val
        return out

    def as_dict(self, theta) -> dict[str, np.ndarray]:
        """Free values (..., n_free) -> ``{name: (...,)}`` for every name in ``order``."""
        full = self.full_theta(theta)
        return {n: full[..., i] for i, n in enumerate(self.order)}

    # -- unconstrained transform (optimiser, initial balls) -----------------------------
    def to_unconstrained(self, theta) -> np.ndarray:
        """theta (..., n_free) -> z in R^n_free: logit on [lo, hi], log(x - lo) or
        log(hi - x) on half-lines, identity on the real line."""
        theta = self._check(theta)
        z = np.empty_like(theta)
        with np.errstate(divide="ignore", invalid="ignore"):
            for j, (lo, hi) in enumerate(self.bounds):
                x = theta[..., j]
                if np.isfinite(lo) and np.isfinite(hi):
                    z[..., j] = logit((x - lo) / (hi - lo))
                elif np.isfinite(lo):
                    z[..., j] = np.log(x - lo)
                elif np.isfinite(hi):
                    z[..., j] = np.log(hi - x)
                else:
                    z[..., j] = x
        return z

    def from_unconstrained(self, z) -> np.ndarray:
        """Inverse of :meth:`to_unconstrained`, z (..., n_free) -> theta inside support."""
        z = self._check(z, "z")
        theta = np.empty_like(z)
        for j, (lo, hi) in enumerate(self.bounds):
            s = z[..., j]
            if np.isfinite(lo) and np.isfinite(hi):
                theta[..., j] = np.clip(lo + (hi - lo) * expit(s), lo, hi)
            elif np.isfinite(lo):
                theta[..., j] = lo + np.exp(s)
            elif np.isfinite(hi):
                theta[..., j] = hi - np.exp(s)
            else:
                theta[..., j] = s
        return theta

    # -- serialisation -----------------------------------------------------------------
    def to_json(self) -> str:
        """A JSON description (names, units, priors, supports, fixed, order) for attrs."""
        return json.dumps({
            "free": [{"name": n, "unit": u, "prior": p.kind, "args": list(p.args),
                      "support": [str(s) for s in p.support]}
                     for n, u, p in zip(self.names, self.units, self.priors, strict=True)],
            "fixed": self.fixed,
            "order": list(self.order),
        })

    def __repr__(self) -> str:
        return f"ParameterSpace(free={self.names}, fixed={self.fixed}, order={self.order})"


def _vector_prior(priors):
    """Column arrays of the priors' log densities (:class:`Distribution` kernels of
    calib.priors: supports, open ends, normalising constants) for a one-pass
    ``log_prior``; None when a prior is not a plain Distribution of a known kind."""
    quad, logk = ("normal", "truncnormal", "halfnormal"), ("log-uniform",)
    need = ("support", "_open", "_const", "_log_mass", "kind", "args")
    if not all(type(p) is Distribution and all(hasattr(p, a) for a in need)
               and p.kind in quad + logk + ("uniform", "lognormal") for p in priors):
        return None
    lo = np.array([p.support[0] for p in priors], float)
    hi = np.array([p.support[1] for p in priors], float)
    olo = np.array([p._open[0] for p in priors], bool)
    ohi = np.array([p._open[1] for p in priors], bool)
    const = np.array([p._const - p._log_mass for p in priors], float)
    qi = np.array([j for j, p in enumerate(priors) if p.kind in quad], np.intp)
    mu = np.array([0.0 if priors[j].kind == "halfnormal" else priors[j].args[0]
                   for j in qi], float)
    sd = np.array([priors[j].args[0] if priors[j].kind == "halfnormal"
                   else priors[j].args[1] for j in qi], float)
    li = np.array([j for j, p in enumerate(priors) if p.kind in logk], np.intp)
    gi = np.array([j for j, p in enumerate(priors) if p.kind == "lognormal"], np.intp)
    gmu = np.array([math.log(priors[j].args[0]) for j in gi], float)
    gsd = np.array([math.log(priors[j].args[1]) for j in gi], float)
    return lo, hi, olo, ohi, const, qi, mu, sd, li, gi, gmu, gsd


def _parse_free(item) -> tuple[str, str, Distribution]:
    if isinstance(item, Param):
        return item.name, item.unit, make_prior(item.name, item.prior, item.bounds,
                                                _strict(item))
    if isinstance(item, tuple) and len(item) == 2 and isinstance(item[1], Prior):
        head, prior = item
        if isinstance(head, Param):
            return head.name, head.unit, make_prior(head.name, prior, head.bounds,
                                                    _strict(head))
        if isinstance(head, str):
            return head, "", make_prior(head, prior)
    raise ParameterError(
        "free", "items Param, (Param, Prior) or (name, Prior)", repr(item)
    )


def _strict(p: Param) -> tuple[bool, bool]:
    return tuple(getattr(p, "strict", (False, False)))
