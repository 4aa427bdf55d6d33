"""Log densities of the three affordance factors, vectorised over any array shape.

All in log space: products of small densities underflow, and EM needs logs anyway.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import betaln, i0e

FloatArray = NDArray[np.float64]

LOG_2PI = float(np.log(2.0 * np.pi))


def log_i0(kappa: ArrayLike) -> FloatArray:
    """log I₀(κ), stable for large κ: ``log(i0e(κ)) + κ``."""
    k = np.asarray(kappa, dtype=float)
    return np.asarray(np.log(i0e(k)) + k, dtype=float)


def log_vonmises(cos_sin: FloatArray, mu: ArrayLike, kappa: ArrayLike) -> FloatArray:
    """log VM(x; μ, κ) for unit vectors ``cos_sin`` of shape (..., 2); μ an angle (radians).

    ``mu`` and ``kappa`` broadcast against ``cos_sin[..., 0]``.
    """
    mu = np.asarray(mu, dtype=float)
    k = np.asarray(kappa, dtype=float)
    dot = np.cos(mu) * cos_sin[..., 0] + np.sin(mu) * cos_sin[..., 1]
    return np.asarray(k * dot - LOG_2PI - log_i0(k), dtype=float)


def log_beta(d: ArrayLike, alpha: ArrayLike, beta: ArrayLike) -> FloatArray:
    """log B(d; alpha, β); ``-inf`` outside the open interval (0, 1)."""
    d = np.asarray(d, dtype=float)
    a = np.asarray(alpha, dtype=float)
    b = np.asarray(beta, dtype=float)
    inside = (d > 0.0) & (d < 1.0)
    safe = np.where(inside, d, 0.5)
    value = (a - 1.0) * np.log(safe) + (b - 1.0) * np.log1p(-safe) - betaln(a, b)
    return np.asarray(np.where(inside, value, -np.inf), dtype=float)


def log_gaussian(r: ArrayLike, mean: ArrayLike, variance: ArrayLike) -> FloatArray:
    """log N(r; g, σ²)."""
    r = np.asarray(r, dtype=float)
    g = np.asarray(mean, dtype=float)
    v = np.asarray(variance, dtype=float)
    return np.asarray(-0.5 * (LOG_2PI + np.log(v) + (r - g) ** 2 / v), dtype=float)
