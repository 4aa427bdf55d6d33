"""Ψ_a of each activity type, the mixture over a room's instances, and the cost map.

Ψ_a(t) = VM(x_h; μ_h, κ_h) · VM(x_o; μ_o, κ_o) · B(d̄; alpha, β)   (at a distance)
          [· N(y; 0, s2_lat), y the offset from the human-target line, with the corridor term]
Ψ_a(t) = VM(x_h; μ_h, κ_h) · N(r; g, σ²)                     (close proximity)
c(t | E) = Σ_i p(z_i | E) Ψ_type(i)(t),  p(z_i | E) = η_type(i) / Σ_j η_type(j).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planit.affordance.densities import FloatArray, log_beta, log_gaussian, log_vonmises
from planit.affordance.features import Instances, PairFeatures, grid_features
from planit.affordance.params import AT_A_DISTANCE, AffordanceParams


def log_psi(f: PairFeatures, p: AffordanceParams) -> FloatArray:
    """log Ψ_type(pair) for each pair, shape (P,); ``-inf`` off an edge's [0, 1]."""
    t = f.type_index
    out = log_vonmises(f.xh, p.mu_h[t], p.kappa_h[t])
    far = AT_A_DISTANCE[t]
    if far.any():
        tf = t[far]
        out[far] += log_vonmises(f.xo[far], p.mu_o[tf], p.kappa_o[tf]) + log_beta(
            f.dbar[far], p.alpha[tf], p.beta[tf]
        )
        if p.corridor:
            out[far] += log_gaussian(f.lateral[far], 0.0, p.s2_lat[tf])
    near = ~far
    if near.any():
        tn = t[near]
        out[near] += log_gaussian(f.r[near], p.g[tn], p.s2[tn])
    return out


def log_instance_priors(type_index: NDArray[np.int64], eta: FloatArray) -> FloatArray:
    """log p(z_i | E) of one room's instances, shape (I,)."""
    weights = eta[type_index]
    return np.asarray(np.log(weights) - np.log(weights.sum()), dtype=float)


def cost_map(points: FloatArray, instances: Instances, p: AffordanceParams) -> FloatArray:
    """c(t | E) at ``points`` (N, 2) of a room with ``instances``; shape (N,). 0 without any."""
    n, m = len(points), len(instances)
    if m == 0:
        return np.zeros(n)
    if not (p.eta[instances.type_index] > 0).all():
        raise ValueError(
            "the instances include a component the model does not have "
            "(presence instances for a model without presence?)"
        )
    log_terms = log_psi(grid_features(points, instances), p).reshape(n, m)
    log_terms += log_instance_priors(instances.type_index, p.eta)[None, :]
    return np.asarray(np.exp(log_terms).sum(axis=1), dtype=float)
