"""Likelihoods: the abstract base every physics likelihood implements, and an analytic
linear-Gaussian example used to test the inference engine."""

from .base import GaussianLinearLikelihood, Likelihood

__all__ = ["Likelihood", "GaussianLinearLikelihood"]
