"""Ψ_a of each activity type, the mixture over a room's instances, and the cost map.

Ψ_a(t) = VM(x_h; μ_h, κ_h) · VM(x_o; μ_o, κ_o) · B(d̄; alpha, β)   (at a distance)
          [· N(y; 0, s2_lat), y the offset from the human-target line, with the corridor term]
Ψ_a(t) = VM(x_h; μ_h, κ_h) · N(r; g, σ²)                     (close proximity)
          [/ r, with ``AffordanceParams.planar``: a density of the point in the plane]
c(t | E) = Σ_i p(z_i | E) Ψ_type(i)(t),  p(z_i | E) = η_type(i) / Σ_j η_type(j).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planit.affordance.densities import (
    LOG_2PI,
    FloatArray,
    log_beta,
    log_gaussian,
    log_i0,
    log_vonmises,
)
from planit.affordance.features import COINCIDENT_M, PLANAR_R_FLOOR_M, Instances, PairFeatures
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
        if p.planar:
            out[near] -= np.log(np.maximum(f.r[near], PLANAR_R_FLOOR_M))
    return out


def log_instance_priors(type_index: NDArray[np.int64], eta: FloatArray) -> FloatArray:
    """log p(z_i | E) of one room's instances, shape (I,)."""
    weights = eta[type_index]
    return np.asarray(np.log(weights) - np.log(weights.sum()), dtype=float)


def _unit_rows(x: FloatArray, y: FloatArray, norm: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(x, y) / norm, and the axis direction (1, 0) where norm is ~0 (features._normalised)."""
    ok = norm > COINCIDENT_M
    safe = np.where(ok, norm, 1.0)
    return np.where(ok, x / safe, 1.0), np.where(ok, y / safe, 0.0)


def point_log_terms(points: FloatArray, instances: Instances, p: AffordanceParams) -> FloatArray:
    """log p(z_i | E) + log Ψ_i(t) of every point with every instance, shape (N, I).

    The same numbers as :func:`log_psi` on :func:`features.grid_features` (a test
    holds them to it), computed one instance at a time on (N,) vectors instead of
    on N x I pair arrays: the cost map's hot path.
    """
    xy = np.asarray(points, dtype=float)[:, :2]
    out = np.empty((len(xy), len(instances)))
    log_prior = log_instance_priors(instances.type_index, p.eta)
    for i, t in enumerate(instances.type_index):
        h, o = instances.human[i], instances.target[i]
        axis = o - h
        d_ho = float(np.hypot(axis[0], axis[1]))
        apart = d_ho > COINCIDENT_M
        facing = float(instances.facing[i])
        ex = axis / d_ho if apart else np.array([np.cos(facing), np.sin(facing)])
        hx, hy = xy[:, 0] - h[0], xy[:, 1] - h[1]
        along = hx * ex[0] + hy * ex[1]
        across = hx * -ex[1] + hy * ex[0]
        r = np.hypot(hx, hy)
        ux, uy = _unit_rows(along, across, np.hypot(along, across))
        k = p.kappa_h[t]
        term = k * (np.cos(p.mu_h[t]) * ux + np.sin(p.mu_h[t]) * uy) - LOG_2PI - log_i0(k)
        if AT_A_DISTANCE[t]:
            ox, oy = xy[:, 0] - o[0], xy[:, 1] - o[1]
            # The target frame's axes are -e_x and -e_y.
            o_along = -(ox * ex[0] + oy * ex[1])
            o_across = -(ox * -ex[1] + oy * ex[0])
            vx, vy = _unit_rows(o_along, o_across, np.hypot(o_along, o_across))
            ko = p.kappa_o[t]
            term = term + (
                ko * (np.cos(p.mu_o[t]) * vx + np.sin(p.mu_o[t]) * vy) - LOG_2PI - log_i0(ko)
            )
            term = term + log_beta(along / (d_ho if apart else 1.0), p.alpha[t], p.beta[t])
            if p.corridor:
                term = term + log_gaussian(across, 0.0, p.s2_lat[t])
        else:
            term = term + log_gaussian(r, p.g[t], p.s2[t])
            if p.planar:
                term = term - np.log(np.maximum(r, PLANAR_R_FLOOR_M))
        out[:, i] = term + log_prior[i]
    return out


#: Most (point, instance) pairs :func:`cost_map` evaluates at once: the log terms are a
#: few (chunk, M) float64 arrays, so a few tens of MB whatever the room and the picture.
COST_MAP_CHUNK_PAIRS = 1 << 20


def cost_map(points: FloatArray, instances: Instances, p: AffordanceParams) -> FloatArray:
    """c(t | E) at ``points`` (N, 2) of a room with ``instances``; shape (N,). 0 without any.

    Computed :data:`COST_MAP_CHUNK_PAIRS` point-instance pairs at a time; each point's
    value is its own, so the result does not depend on the chunking.
    """
    points = np.asarray(points, dtype=float)
    n, m = len(points), len(instances)
    if m == 0:
        return np.zeros(n)
    check_components(instances, p)
    out = np.empty(n)
    step = max(1, COST_MAP_CHUNK_PAIRS // m)
    for start in range(0, n, step):
        terms = point_log_terms(points[start : start + step], instances, p)
        out[start : start + step] = np.exp(terms).sum(axis=1)
    return out


def check_components(instances: Instances, p: AffordanceParams) -> None:
    """Refuse instances of a component the model does not have (ValueError)."""
    if not (p.eta[instances.type_index] > 0).all():
        raise ValueError(
            "the instances include a component the model does not have "
            "(presence instances for a model without presence?)"
        )
