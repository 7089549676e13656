"""The likelihood interface of the inference engine.

A physics likelihood (modal table, spectral FRF, time domain) is one subclass of
:class:`Likelihood`. It sees *full* parameter sets in its own ``param_names`` order
(``ParameterSpace.full_theta`` builds them) and returns per-observation log-likelihoods,
the quantities LOO / WAIC need and the sampler stores as blobs.

Observation layout: the likelihood has observables ``obs_names`` (e.g. ``"H11"``,
``"f_n"``); observable ``name`` contributes ``prod(obs_shapes()[name])`` pointwise terms,
and the ``n_obs`` columns of :meth:`Likelihood.log_likelihood_pointwise` are the
concatenation of the C-order-raveled blocks in ``obs_names`` order.
"""

from __future__ import annotations

import abc
import math

import numpy as np

from sim.errors import ParameterError

__all__ = ["Likelihood", "GaussianLinearLikelihood"]

_LOG_2PI = math.log(2.0 * math.pi)


class Likelihood(abc.ABC):
    """Abstract likelihood: subclasses set ``param_names`` and implement the hooks.

    Attributes:
        param_names: the parameters the model needs, in the column order of
            ``theta_full`` (the ``order`` of the ``ParameterSpace``).
    """

    param_names: tuple[str, ...] = ()

    @abc.abstractmethod
    def log_likelihood_pointwise(self, theta_full: np.ndarray) -> np.ndarray:
        """Per-observation log-likelihoods.

        Args:
            theta_full: (n_sets, n_params) parameter sets, columns ``param_names``, SI.

        Returns:
            (n_sets, n_obs) float array. A row is all ``-inf`` for an invalid or unstable
            parameter set; never NaN (the posterior counts and neutralises NaN anyway).
        """

    @abc.abstractmethod
    def predict(self, theta_full: np.ndarray, rng=None) -> dict[str, np.ndarray]:
        """Predictions of every observable, ``{name: (n_sets, *obs_shape)}``.

        ``rng=None`` gives the noise-free model output; with a ``Generator`` (or seed) a
        replicated data set drawn from the sampling distribution (posterior predictive).
        """

    @abc.abstractmethod
    def observed(self) -> dict[str, np.ndarray]:
        """The measured observables ``{name: array}`` (SI units)."""

    def constant_data(self) -> dict[str, np.ndarray]:
        """Known inputs (excitation, frequencies, design matrix) ``{name: array}``."""
        return {}

    def constant_dims(self) -> dict[str, list[str]]:
        """Dim names of ``constant_data`` arrays (default: arviz's ``<name>_dim_<i>``)."""
        return {}

    def coords(self) -> dict[str, np.ndarray]:
        """Coordinate values of the observation dims (e.g. ``{"freq": f_Hz}``)."""
        return {}

    def obs_dims(self) -> dict[str, list[str]]:
        """Dim names of each observable; default ``<name>_dim_<i>``."""
        return {n: [f"{n}_dim_{i}" for i in range(len(s))] for n, s in self.obs_shapes().items()}

    def obs_shapes(self) -> dict[str, tuple[int, ...]]:
        """Shape of each observable's block of pointwise terms (default: observed shape)."""
        return {n: np.shape(v) for n, v in self.observed().items()}

    @property
    def obs_names(self) -> tuple[str, ...]:
        """Names of the observables, in block order."""
        return tuple(self.obs_shapes())

    @property
    def n_obs(self) -> int:
        """Total number of pointwise log-likelihood terms."""
        return int(sum(math.prod(s) for s in self.obs_shapes().values()))

    def split_pointwise(self, ll: np.ndarray) -> dict[str, np.ndarray]:
        """Split (..., n_obs) pointwise terms into ``{name: (..., *obs_shape)}`` blocks."""
        ll = np.asarray(ll)
        out, i = {}, 0
        for n, s in self.obs_shapes().items():
            k = math.prod(s)
            out[n] = ll[..., i:i + k].reshape(ll.shape[:-1] + tuple(s))
            i += k
        return out

    def prepare_at(self, theta_full: np.ndarray) -> dict | None:
        """Hook that :func:`calib.problem.calibrate` calls at the MAP (a (P,) row) before
        sampling: a likelihood whose numerics were set up at reference parameters checks
        them there (the time-domain integration rate). Returns a report or None; the
        default does nothing."""
        return None

    def log_likelihood(self, theta_full: np.ndarray) -> np.ndarray:
        """Total log-likelihood, (n_sets, n_params) -> (n_sets,)."""
        return np.sum(self.log_likelihood_pointwise(theta_full), axis=-1)

    def _check_theta(self, theta_full) -> np.ndarray:
        t = np.asarray(theta_full, dtype=float)
        if t.ndim != 2 or t.shape[1] != len(self.param_names):
            raise ParameterError("theta_full", f"shape (n_sets, {len(self.param_names)}) "
                                 f"with columns {self.param_names}", f"shape {t.shape}")
        return t


class GaussianLinearLikelihood(Likelihood):
    """Linear model with Gaussian noise, y = X b + e, e_i ~ N(0, sigma_i^2).

    The analytic test problem of the engine: with a normal prior b ~ N(m0, S0) and known
    sigma the posterior is normal with precision S^-1 = X^T W X + S0^-1 and mean
    S (X^T W y + S0^-1 m0), W = diag(sigma^-2).

    Args:
        X: (n_obs, n_coef) design matrix.
        y: (n_obs,) observations.
        sigma: known noise standard deviation, scalar or (n_obs,), > 0; or the *name* of
            a noise-scale parameter (then the last parameter column, must be > 0).
        coef_names: names of the coefficients (default ``b0, b1, ...``).
        x: optional (n_obs,) coordinate of the observations (e.g. time in s).
    """

    def __init__(self, X, y, sigma=1.0, coef_names=None, x=None):
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float)
        if X.ndim != 2:
            raise ParameterError("X", "a 2-D design matrix (n_obs, n_coef)", f"shape {X.shape}")
        if y.shape != (X.shape[0],):
            raise ParameterError("y", f"shape ({X.shape[0]},) matching X", f"shape {y.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
            raise ParameterError("X, y", "finite values")
        n_coef = X.shape[1]
        coef_names = tuple(coef_names or (f"b{i}" for i in range(n_coef)))
        if len(coef_names) != n_coef:
            raise ParameterError("coef_names", f"{n_coef} names", coef_names)
        self.X, self.y = X, y
        self.sigma_name = sigma if isinstance(sigma, str) else None
        if self.sigma_name is None:
            s = np.broadcast_to(np.asarray(sigma, dtype=float), y.shape).copy()
            if not np.all(np.isfinite(s) & (s > 0)):
                raise ParameterError("sigma", "finite noise standard deviations > 0", sigma)
            self.sigma = s
            self.param_names = coef_names
        else:
            self.sigma = None
            self.param_names = coef_names + (self.sigma_name,)
        self.x = np.arange(y.size, dtype=float) if x is None else np.asarray(x, dtype=float)
        self._n_coef = n_coef

    def _mean_sigma(self, theta_full):
        t = self._check_theta(theta_full)
        mean = t[:, :self._n_coef] @ self.X.T
        sig = self.sigma[None, :] if self.sigma is not None else t[:, -1:]
        return mean, np.broadcast_to(sig, mean.shape)

    def log_likelihood_pointwise(self, theta_full):
        """(n_sets, n_params) -> (n_sets, n_obs) Gaussian log densities; -inf rows for
        sigma <= 0 or non-finite parameters."""
        mean, sig = self._mean_sigma(theta_full)
        ok = np.all(np.isfinite(mean), axis=1) & np.all(np.isfinite(sig) & (sig > 0), axis=1)
        out = np.full(mean.shape, -np.inf)
        r = (self.y[None, :] - mean[ok]) / sig[ok]
        out[ok] = -0.5 * r * r - np.log(sig[ok]) - 0.5 * _LOG_2PI
        return out

    def predict(self, theta_full, rng=None):
        """``{"y": (n_sets, n_obs)}``: X b, plus N(0, sigma^2) noise when ``rng`` is given."""
        mean, sig = self._mean_sigma(theta_full)
        if rng is None:
            return {"y": mean}
        rng = np.random.default_rng(rng)
        return {"y": mean + np.abs(sig) * rng.standard_normal(mean.shape)}

    def observed(self):
        return {"y": self.y}

    def constant_data(self):
        return {"X": self.X}

    def obs_dims(self):
        return {"y": ["obs"]}

    def constant_dims(self):
        return {"X": ["obs", "coef"]}

    def coords(self):
        return {"obs": self.x, "coef": np.array(self.param_names[:self._n_coef])}
