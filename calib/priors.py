"""Prior distributions of calibration parameters, built from ``sim.effects.base.Prior``.

Every effect parameter carries a documented default prior ``Prior(kind, args)``; this
module turns such a value into a distribution object with a vectorised, NaN-free
``logpdf``, a ``cdf``/``ppf`` pair (inverse-CDF draws for initialisation and
simulation-based calibration) and ``sample(n, rng)``.

Kinds and arguments (SI units of the parameter):

==============  =====================  ===========================================
kind            args                   density on the support
==============  =====================  ===========================================
uniform         (lo, hi)               1 / (hi - lo) on [lo, hi]
log-uniform     (lo, hi), 0 < lo       1 / (x ln(hi / lo)) on [lo, hi]
normal          (mu, sd)               N(mu, sd^2) on the real line
truncnormal     (mu, sd, lo, hi)       N(mu, sd^2) renormalised on [lo, hi]
halfnormal      (sd,)                  2 N(0, sd^2) on [0, inf): noise scales
lognormal       (median, gsd)          ln x ~ N(ln median, ln(gsd)^2), gsd > 1 (the
                or (median, gsd,       factor of one sd); the 4-argument form is
                lo, hi)                truncated to [lo, hi], 0 < lo < hi: the
                                       data-scaled defaults (sim.effects.scaling)
==============  =====================  ===========================================

A prior may be *truncated* further to a parameter's physically admissible ``bounds``
(``Param.bounds``): the density is renormalised by the prior mass inside the window, so
``logpdf`` stays a normalised log-density (it matters for evidence / model comparison)
and ``ppf`` maps ``u`` in [0, 1] into the window exactly.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from sim.effects.base import Prior
from sim.errors import ParameterError

__all__ = ["Distribution", "make_prior", "PRIOR_KINDS"]

#: accepted spellings of each kind -> canonical kind
PRIOR_KINDS: dict[str, str] = {
    "uniform": "uniform",
    "log-uniform": "log-uniform",
    "loguniform": "log-uniform",
    "log_uniform": "log-uniform",
    "normal": "normal",
    "gaussian": "normal",
    "truncnormal": "truncnormal",
    "truncated-normal": "truncnormal",
    "truncated_normal": "truncnormal",
    "halfnormal": "halfnormal",
    "half-normal": "halfnormal",
    "half_normal": "halfnormal",
    "lognormal": "lognormal",
    "log-normal": "lognormal",
    "log_normal": "lognormal",
}

_N_ARGS = {"uniform": (2,), "log-uniform": (2,), "normal": (2,), "truncnormal": (4,),
           "halfnormal": (1,), "lognormal": (2, 4)}
_MIN_MASS = 1e-12


class Distribution:
    """A univariate prior of one named parameter, optionally truncated to ``bounds``.

    Args:
        name: the parameter's name (used in every error message).
        kind: canonical kind (see module table).
        args: the kind's arguments, SI units of the parameter.
        bounds: (lo, hi) admissible window intersected with the kind's support
            (``-inf``/``inf`` allowed); ``None`` for no extra truncation.
        strict: (lo excluded, hi excluded) for the ``bounds`` ends (``Param.strict``):
            an excluded end has density -inf and is never drawn.

    Attributes:
        support: (lo, hi), the closed interval where ``logpdf`` is finite.
    """

    def __init__(self, name: str, kind: str, args, bounds=None, strict=(False, False)):
        self.name = name
        self.kind = kind
        self.args = tuple(float(a) for a in args)
        self._dist, nat = _frozen(name, kind, self.args)
        lo, hi = nat
        if bounds is not None:
            blo, bhi = (float(b) for b in bounds)
            if math.isnan(blo) or math.isnan(bhi) or not blo < bhi:
                raise ParameterError(name, "bounds (lo, hi) with lo < hi", bounds)
            lo, hi = max(lo, blo), min(hi, bhi)
            if not lo < hi:
                raise ParameterError(
                    name, f"a prior support {nat} that overlaps the bounds {tuple(bounds)}"
                )
        self.support = (lo, hi)
        s_lo, s_hi = (bool(x) for x in strict) if bounds is not None else (False, False)
        self._open = (s_lo and lo == float(bounds[0]), s_hi and hi == float(bounds[1]))
        self._cdf_lo = float(self._dist.cdf(lo)) if np.isfinite(lo) else 0.0
        self._cdf_hi = float(self._dist.cdf(hi)) if np.isfinite(hi) else 1.0
        mass = self._cdf_hi - self._cdf_lo
        if not mass > _MIN_MASS:
            raise ParameterError(
                name,
                f"a prior with non-negligible mass inside the bounds [{lo}, {hi}]",
                f"{kind}{self.args} with mass {mass:.3g}",
            )
        self._log_mass = math.log(mass)
        # fast log density: the kind's kernel plus a constant calibrated against scipy
        x0 = float(self.ppf(0.5))
        self._const = float(self._dist.logpdf(x0)) - float(_KERNELS[kind](x0, self.args))

    # -- densities ---------------------------------------------------------------------
    def logpdf(self, x) -> np.ndarray:
        """Log prior density (1/unit), same shape as ``x``; ``-inf`` outside the support
        and for NaN inputs, never NaN."""
        x = np.asarray(x, dtype=float)
        out = np.full(x.shape, -np.inf)
        lo, hi = self.support
        inside = ((x > lo) if self._open[0] else (x >= lo)) & (
            (x < hi) if self._open[1] else (x <= hi))  # False for NaN
        if np.any(inside):
            with np.errstate(divide="ignore", invalid="ignore"):
                vals = _KERNELS[self.kind](x[inside], self.args) + (self._const
                                                                   - self._log_mass)
            out[inside] = np.where(np.isnan(vals), -np.inf, vals)
        return out if out.ndim else out[()]

    def cdf(self, x) -> np.ndarray:
        """Cumulative distribution in [0, 1], shape of ``x`` (NaN maps to NaN)."""
        x = np.asarray(x, dtype=float)
        xc = np.clip(x, *self.support)
        c = (self._dist.cdf(xc) - self._cdf_lo) / (self._cdf_hi - self._cdf_lo)
        return np.clip(c, 0.0, 1.0)

    def ppf(self, u) -> np.ndarray:
        """Inverse CDF: ``u`` in [0, 1] (any shape) -> values inside the support."""
        u = np.asarray(u, dtype=float)
        if np.any((u < 0) | (u > 1) | np.isnan(u)):
            raise ParameterError(f"{self.name} (ppf argument u)", "values in [0, 1]")
        p = self._cdf_lo + u * (self._cdf_hi - self._cdf_lo)
        lo, hi = self.support
        lo = np.nextafter(lo, np.inf) if self._open[0] else lo
        hi = np.nextafter(hi, -np.inf) if self._open[1] else hi
        return np.clip(self._dist.ppf(p), lo, hi)

    def sample(self, n: int, rng=None) -> np.ndarray:
        """``n`` independent draws, shape (n,), by inverse CDF of ``rng.random``."""
        rng = np.random.default_rng(rng)
        return self.ppf(rng.random(int(n)))

    @property
    def mean(self) -> float:
        """Mean of the (truncated) prior, numerically from the quantile function."""
        u = (np.arange(2000) + 0.5) / 2000
        return float(np.mean(self.ppf(u)))

    @property
    def std(self) -> float:
        """Standard deviation of the (truncated) prior, from 2000 mid-point quantiles."""
        u = (np.arange(2000) + 0.5) / 2000
        return float(np.std(self.ppf(u)))

    def to_prior(self) -> Prior:
        """The ``Prior(kind, args)`` value this distribution was built from."""
        return Prior(self.kind, self.args)

    def __repr__(self) -> str:
        return f"Distribution({self.name!r}, {self.kind!r}, {self.args}, support={self.support})"


_KERNELS = {  # log density up to a constant, on the support
    "uniform": lambda x, a: np.zeros_like(x),
    "log-uniform": lambda x, a: -np.log(x),
    "normal": lambda x, a: -0.5 * ((x - a[0]) / a[1]) ** 2,
    "truncnormal": lambda x, a: -0.5 * ((x - a[0]) / a[1]) ** 2,
    "halfnormal": lambda x, a: -0.5 * (x / a[0]) ** 2,
    "lognormal": lambda x, a: -np.log(x) - 0.5 * (np.log(x / a[0]) / math.log(a[1])) ** 2,
}


def make_prior(name: str, prior: Prior, bounds=None, strict=(False, False)) -> Distribution:
    """Build the :class:`Distribution` of parameter ``name`` from ``Prior(kind, args)``.

    Args:
        name: the parameter's flat name (``k_d``...), quoted in errors.
        prior: a ``sim.effects.base.Prior``.
        bounds: optional admissible window (lo, hi), e.g. ``Param.bounds``.
        strict: which ends of ``bounds`` are excluded (``Param.strict``).

    Raises:
        ParameterError: unknown kind, wrong number of args, hi <= lo, sd <= 0, lo <= 0 for
            a log-uniform prior, non-finite arguments, or no prior mass inside ``bounds``.
    """
    if not isinstance(prior, Prior):
        raise ParameterError(name, "a sim.effects.base.Prior(kind, args)", prior)
    kind = PRIOR_KINDS.get(str(prior.kind).lower())
    if kind is None:
        raise ParameterError(f"{name} (prior kind)", f"one of {sorted(set(PRIOR_KINDS))}",
                             prior.kind)
    return Distribution(name, kind, prior.args, bounds, strict)


def _frozen(name: str, kind: str, args: tuple[float, ...]):
    """Validate ``args`` of ``kind``; return (frozen scipy distribution, natural support)."""
    ns = _N_ARGS[kind]
    if len(args) not in ns:
        raise ParameterError(f"{name} (prior args)", " or ".join(map(str, ns))
                             + f" arguments for a {kind} prior", args)
    if any(math.isnan(a) for a in args):
        raise ParameterError(f"{name} (prior args)", "numbers, not NaN", args)
    if kind in ("uniform", "log-uniform"):
        lo, hi = args
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            raise ParameterError(f"{name} (prior args)", f"finite (lo, hi) with hi > lo for "
                                 f"a {kind} prior", args)
        if kind == "uniform":
            return stats.uniform(loc=lo, scale=hi - lo), (lo, hi)
        if lo <= 0:
            raise ParameterError(f"{name} (prior args)", "0 < lo < hi for a log-uniform prior",
                                 args)
        return stats.loguniform(lo, hi), (lo, hi)
    if kind == "normal":
        mu, sd = args
        _check_sd(name, mu, sd, args)
        return stats.norm(loc=mu, scale=sd), (-math.inf, math.inf)
    if kind == "truncnormal":
        mu, sd, lo, hi = args
        _check_sd(name, mu, sd, args)
        if not hi > lo:
            raise ParameterError(f"{name} (prior args)", "(mu, sd, lo, hi) with hi > lo", args)
        return stats.truncnorm((lo - mu) / sd, (hi - mu) / sd, loc=mu, scale=sd), (lo, hi)
    if kind == "lognormal":
        med, gsd = args[:2]
        if not (math.isfinite(med) and med > 0 and math.isfinite(gsd) and gsd > 1):
            raise ParameterError(f"{name} (prior args)", "a median > 0 and a geometric sd "
                                 "factor gsd > 1 for a lognormal prior", args)
        d = stats.lognorm(s=math.log(gsd), scale=med)
        if len(args) == 2:
            return d, (0.0, math.inf)
        lo, hi = args[2:]
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ParameterError(f"{name} (prior args)", "(median, gsd, lo, hi) with "
                                 "0 <= lo < hi finite for a truncated lognormal prior", args)
        return d, (lo, hi)
    (sd,) = args
    if not (math.isfinite(sd) and sd > 0):
        raise ParameterError(f"{name} (prior args)", "sd > 0 for a halfnormal prior", args)
    return stats.halfnorm(scale=sd), (0.0, math.inf)


def _check_sd(name, mu, sd, args):
    if not math.isfinite(mu):
        raise ParameterError(f"{name} (prior args)", "a finite mean mu", args)
    if not (math.isfinite(sd) and sd > 0):
        raise ParameterError(f"{name} (prior args)", "a finite standard deviation sd > 0",
                             args)
