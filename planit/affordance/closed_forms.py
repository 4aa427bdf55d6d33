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


#: The largest Beta shape the closed form gives (the exposure refits' box,
#: ``LOG_SHAPE_RANGE``, has the same top). Without it a spread of a few ulps (waypoints
#: at one d̄, whose one-pass variance rounds to ±1e-16) gave shapes of 1e15.
BETA_SHAPE_MAX = 200.0
#: A variance at most this share of m(1 - m) is no spread (the moments' rounding, not
#: data): the fallback, whatever sign the rounding gave it.
BETA_NO_SPREAD = 1e-9


def beta_from_moments(m: float, v: float, fallback: float) -> tuple[float, float]:
    """Method-of-moments Beta (alpha, beta) of mean ``m`` and variance ``v``; ``(fallback,
    fallback)`` when they admit none (m outside (0, 1), no spread, v >= m(1 - m)). The
    concentration alpha + beta is capped so that neither shape exceeds
    :data:`BETA_SHAPE_MAX`, keeping the mean."""
    spread = m * (1.0 - m)
    if not (0.0 < m < 1.0) or v <= BETA_NO_SPREAD * spread or v >= spread:
        return fallback, fallback
    common = min(spread / v - 1.0, BETA_SHAPE_MAX / max(m, 1.0 - m))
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
