"""Starting parameters for EM, and switching a start's optional components on or off."""

from __future__ import annotations

import numpy as np

from planit.affordance.params import AT_A_DISTANCE, N_TYPES, PRESENCE, AffordanceParams

#: The corridor term's variance at a start, m².
CORRIDOR_START_M2 = 0.5**2


def random_params(rng: np.random.Generator) -> AffordanceParams:
    """A random start: directions uniform, concentrations and shapes moderate."""
    nan = np.full(N_TYPES, np.nan)
    far = AT_A_DISTANCE
    return AffordanceParams(
        mu_h=rng.uniform(-np.pi, np.pi, N_TYPES),
        kappa_h=rng.uniform(0.5, 4.0, N_TYPES),
        mu_o=np.where(far, rng.uniform(-np.pi, np.pi, N_TYPES), nan),
        kappa_o=np.where(far, rng.uniform(0.5, 4.0, N_TYPES), nan),
        alpha=np.where(far, rng.uniform(1.0, 3.0, N_TYPES), nan),
        beta=np.where(far, rng.uniform(1.0, 3.0, N_TYPES), nan),
        g=np.where(far, nan, rng.uniform(0.3, 1.0, N_TYPES)),
        s2=np.where(far, nan, rng.uniform(0.1, 0.4, N_TYPES) ** 2),
        eta=np.full(N_TYPES, 1.0 / N_TYPES),
    )


def normalised_priors(start: AffordanceParams) -> AffordanceParams:
    """``start`` with η and η₀ scaled to sum to 1 (switching presence on adds to η)."""
    scale = float(start.eta.sum() + start.eta0[0])
    return start.replace(eta=start.eta / scale, eta0=start.eta0 / scale)


def with_corridor(start: AffordanceParams, on: bool) -> AffordanceParams:
    """``start`` with the corridor term switched to ``on``."""
    if start.corridor == on:
        return start
    s2_lat = np.full(N_TYPES, np.nan)
    if on:
        s2_lat[AT_A_DISTANCE] = CORRIDOR_START_M2
    return start.replace(s2_lat=s2_lat)


def with_planar(start: AffordanceParams, on: bool) -> AffordanceParams:
    """``start`` with its close-proximity terms read as planar densities (the 1/r) or not."""
    if start.planar == on:
        return start
    return start.replace(distance_jacobian=np.array([float(on)]))


def with_presence(start: AffordanceParams, on: bool, rng: np.random.Generator) -> AffordanceParams:
    """``start`` with the presence component switched to ``on`` (random values when it had none)."""
    if start.presence == on:
        return start
    eta = start.eta.copy()
    if not on:
        eta[PRESENCE] = 0.0
        return start.replace(eta=eta)
    fresh = random_params(rng)
    arrays = {k: getattr(start, k).copy() for k in ("mu_h", "kappa_h", "g", "s2")}
    for k, v in arrays.items():
        v[PRESENCE] = getattr(fresh, k)[PRESENCE]
    eta[PRESENCE] = eta.sum() / N_TYPES
    return start.replace(eta=eta, **arrays)
