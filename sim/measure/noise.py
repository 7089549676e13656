"""Sensor noise: what a piezoelectric accelerometer / force cell adds to a signal."""

from __future__ import annotations

import numpy as np

from .._validate import as_param

__all__ = ["add_sensor_noise"]


def add_sensor_noise(x, noise_rms, rng: np.random.Generator | int | None = None) -> np.ndarray:
    """Return x plus zero-mean white Gaussian noise of r.m.s. ``noise_rms``.

    Args:
        x: signal(s), shape (..., n), in the sensor's unit (N, m/s^2, ...); time last.
        noise_rms: noise r.m.s. in the same unit, >= 0; a scalar or an array that
            broadcasts against x's leading shape (...,), e.g. one value per channel.
        rng: seed or Generator (same seed, same noise).

    Returns:
        A new array of x's shape (x is not modified). White noise sampled at fs has a
        one-sided PSD noise_rms^2 / (fs / 2) over 0-fs/2.
    """
    x = np.asarray(x, dtype=float)
    s = np.asarray(as_param("noise_rms", noise_rms, allow_zero=True), dtype=float)
    g = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    return x + s[..., None] * g.standard_normal(x.shape)
