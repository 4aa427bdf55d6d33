"""Weak conjugate priors for MAP-EM, with their strength in pseudo-waypoints.

Beyond the paper (PLANIT_MODEL.md, "MAP-EM with weak priors"): a small crowd
gives few bad waypoints per activity type, and maximum likelihood then
returns a κ of hundreds from three aligned points or a Gaussian of 5 cm. Each
factor's prior is its conjugate prior written as ``strength`` imaginary
waypoints per activity type whose features average φ₀
(:mod:`planit.affordance.design`), so that

    log prior(θ_a) = strength · φ₀_a · θ_a,

and the M-step is the paper's closed form on the data's sufficient statistics
plus the pseudo-waypoints'. What the pseudo-waypoints look like:

- **von Mises** (both sides): directions spread evenly (their mean resultant is
  0), which shrinks R̄ = |Σwx| / (Σw + strength) and so κ; μ is untouched.
- **Beta**: the moments and mean logs of a Beta(2, 2) (mean 1/2, variance
  1/20): a gentle hump in the middle of the edge.
- **Corridor term** (when fitted): offsets from the human-target line with
  standard deviation 0.5 m.
- **Gaussian on distance**: mean 0.75 m, standard deviation 0.5 m (personal
  space, Hall's 0.45-1.2 m); a Normal-inverse-gamma prior on (g, sigma²), proper
  from 3 pseudo-waypoints on.
- **η**: a Dirichlet with ``strength / 7`` extra counts per component (the six
  activities and presence; also for the background component when it is fitted).

``strength = 0`` is the paper's maximum-likelihood EM. With thousands of
waypoints per type a strength of 10 moves nothing measurably
(docs/learning.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import digamma

from planit.affordance.densities import FloatArray
from planit.affordance.design import LAT2, LOG_1MD, LOG_D, N_COLUMNS, ONE, U2, U, natural_params
from planit.affordance.params import AT_A_DISTANCE, N_TYPES, AffordanceParams

#: The reference Beta of the edge prior.
PRIOR_BETA = (2.0, 2.0)
#: Mean and standard deviation of the distance prior, metres.
PRIOR_DISTANCE_M = (0.75, 0.5)
#: Standard deviation of the corridor term's prior (the offset from the human-target line).
PRIOR_LATERAL_M = 0.5


@dataclass(frozen=True)
class Prior:
    """Prior strength in pseudo-waypoints per activity type; 0: maximum likelihood."""

    strength: float = 0.0

    @property
    def eta_count(self) -> float:
        """Extra Dirichlet count of each prior η_a (and η₀)."""
        return self.strength / N_TYPES


def pseudo_statistics(prior: Prior) -> FloatArray:
    """The pseudo-waypoints' weighted feature sums, per type (7, 10)."""
    stats = np.zeros((N_TYPES, N_COLUMNS))
    if prior.strength <= 0.0:
        return stats
    a, b = PRIOR_BETA
    mean = a / (a + b)
    variance = a * b / ((a + b) ** 2 * (a + b + 1.0))
    far = AT_A_DISTANCE
    stats[far, LOG_D] = digamma(a) - digamma(a + b)
    stats[far, LOG_1MD] = digamma(b) - digamma(a + b)
    stats[far, U] = mean
    stats[far, U2] = variance + mean**2
    stats[far, LAT2] = PRIOR_LATERAL_M**2
    g0, sd0 = PRIOR_DISTANCE_M
    stats[~far, U] = g0
    stats[~far, U2] = sd0**2 + g0**2
    stats[:, ONE] = 1.0
    return prior.strength * stats


def log_prior(p: AffordanceParams, prior: Prior) -> float:
    """log p(θ) up to a constant: the pseudo-waypoints' log Ψ plus the Dirichlet on η."""
    if prior.strength <= 0.0:
        return 0.0
    on = p.eta > 0  # a component that is off has no parameters and no prior
    value = float((pseudo_statistics(prior)[on] * natural_params(p)[on]).sum())
    value += prior.eta_count * float(np.log(p.eta[on]).sum())
    if p.background:
        value += prior.eta_count * float(np.log(p.eta0[0]))
    return value
