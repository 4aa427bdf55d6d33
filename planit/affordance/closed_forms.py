"""The M-step's closed forms: pure functions of weighted samples or of their sums.

Each factor's update (PLANIT_MODEL.md, "M-step") from weighted samples, for
tests and notebooks, and from a type's sufficient-statistics row (the
columns of :mod:`planit.affordance.design`), for EM; and each factor's part of
the expected log-likelihood from that row, for the safeguard.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import betaln, i0e, i1e

from planit.affordance.densities import LOG_2PI, FloatArray, log_i0
from planit.affordance.design import LOG_1MD, LOG_D, ONE, U2, U


def sra_kappa(r_bar: float, kappa_max: float) -> float:
    """Sra's (2012) first-order κ for a mean resultant length ``r_bar`` in [0, 1]."""
    if r_bar >= 1.0 - 1e-12:
        return kappa_max
    return float(min(r_bar * (2.0 - r_bar**2) / (1.0 - r_bar**2), kappa_max))


def bessel_ratio(kappa: float) -> float:
    """A(κ) = I₁(κ)/I₀(κ)."""
    return float(i1e(kappa) / i0e(kappa))


def newton_kappa(kappa: float, r_bar: float, steps: int, kappa_max: float) -> float:
    """Refine κ towards the root of A(κ) = R̄ (the exact weighted maximum) by Newton steps."""
    for _ in range(steps):
        a = bessel_ratio(kappa)
        slope = 1.0 - a * a - a / kappa
        if slope <= 0.0:
            break
        kappa = min(max(kappa - (a - r_bar) / slope, 1e-8), kappa_max)
    return kappa


def vonmises_from_sums(
    resultant: FloatArray, total: float, kappa_max: float, newton_steps: int
) -> tuple[float, float]:
    """(μ, κ) from the weighted vector sum Σwx (2,) and the weight Σw."""
    r_bar = min(float(np.hypot(resultant[0], resultant[1])) / total, 1.0)
    kappa = sra_kappa(r_bar, kappa_max)
    if newton_steps and r_bar < 1.0 - 1e-12:
        kappa = newton_kappa(kappa, r_bar, newton_steps, kappa_max)
    return float(math.atan2(resultant[1], resultant[0])), kappa


def fit_vonmises(
    x: FloatArray, w: FloatArray, *, kappa_max: float = 500.0, newton_steps: int = 0
) -> tuple[float, float]:
    """Weighted von Mises fit of unit vectors ``x`` (n, 2) with weights ``w`` (n,): (μ, κ)."""
    s = (w[:, None] * x).sum(axis=0)
    return vonmises_from_sums(s, float(w.sum()), kappa_max, newton_steps)


def weighted_moments(v: FloatArray, w: FloatArray) -> tuple[float, float]:
    """Weighted mean and (population) variance of ``v``."""
    total = float(w.sum())
    mean = float((w * v).sum() / total)
    return mean, float((w * (v - mean) ** 2).sum() / total)


def beta_from_moments(m: float, v: float, fallback: float) -> tuple[float, float]:
    if not (0.0 < m < 1.0) or v <= 0.0 or v >= m * (1.0 - m):
        return fallback, fallback
    common = m * (1.0 - m) / v - 1.0
    return m * common, (1.0 - m) * common


def fit_beta_moments(d: FloatArray, w: FloatArray, *, fallback: float) -> tuple[float, float]:
    """Weighted method-of-moments Beta fit of ``d`` in (0, 1): (alpha, β), or the fallback."""
    return beta_from_moments(*weighted_moments(d, w), fallback)


def fit_gaussian(r: FloatArray, w: FloatArray, *, variance_floor: float) -> tuple[float, float]:
    """Weighted Gaussian fit: mean and variance (floored)."""
    g, s2 = weighted_moments(r, w)
    return g, max(s2, variance_floor)


def vonmises_objective(s: FloatArray, n: float, mu: float, kappa: float) -> float:
    """Σ w log VM(x; μ, κ) from the vector sum ``s`` (2,) and the weight ``n``."""
    return float(
        kappa * (math.cos(mu) * s[0] + math.sin(mu) * s[1]) - n * (LOG_2PI + log_i0(kappa))
    )


def beta_objective(s: FloatArray, alpha: float, beta: float) -> float:
    """Σ w log B(d̄; alpha, β) from a type's statistics row (9,)."""
    return float(
        (alpha - 1.0) * s[LOG_D] + (beta - 1.0) * s[LOG_1MD] - s[ONE] * betaln(alpha, beta)
    )


def gaussian_objective(s: FloatArray, g: float, s2: float) -> float:
    """Σ w log N(r; g, s2) from a type's statistics row."""
    squares = s[U2] - 2.0 * g * s[U] + s[ONE] * g * g
    return float(-0.5 * (s[ONE] * (LOG_2PI + math.log(s2)) + squares / s2))


def gaussian_from_sums(s: FloatArray, floor: float) -> tuple[float, float]:
    g = s[U] / s[ONE]
    return float(g), max(float(s[U2] / s[ONE] - g * g), floor)
