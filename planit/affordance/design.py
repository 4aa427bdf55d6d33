"""log Ψ as a linear function of fixed pair features: the design matrix of EM.

Every factor of Ψ is an exponential family, so for a pair of type a

    log Ψ_a(t) = φ(t) · θ_a,

with φ the pair's sufficient features, which never change during a fit, and
θ_a the type's natural parameters, which change every iteration. EM then
needs no transcendental function per pair: the E-step is one matrix product
``Φ @ Θᵀ`` and the M-step's weighted sufficient statistics are another
``Rᵀ @ Φ`` (R the responsibilities spread into one column per type).

Columns of φ (:data:`COLUMNS`); the two types share the 7th and 8th:

===========  ====================  ==========================
column       at a distance         close proximity
===========  ====================  ==========================
xh0, xh1     x_h                   x_h
xo0, xo1     x_o                   0
log_d        log d̄                 log r (floored)
log_1md      log(1 - d̄)            0
u            d̄                     r
u2           d̄²                    r²
lat2         y² (y off the line)   0
one          1                     1
===========  ====================  ==========================

The matching natural parameters: κ cos μ and κ sin μ for each von Mises;
alpha - 1 and β - 1 for the Beta (u and u² get 0: they feed only the moment
updates); g/sigma² and -1/(2sigma²) for the Gaussian, and -1 on log r when the
close-proximity term is a planar density (``AffordanceParams.planar``: the
Jacobian 1/r, a fixed offset that no M-step update depends on; 0 otherwise);
-1/(2 s2_lat) for the optional corridor term (0 when it is off); and the log normaliser in the
``one`` column, where the E-step also adds log η_a.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import betaln

from planit.affordance.densities import LOG_2PI, FloatArray, log_i0
from planit.affordance.features import PLANAR_R_FLOOR_M, PairFeatures
from planit.affordance.params import AT_A_DISTANCE, N_TYPES, AffordanceParams

COLUMNS = ("xh0", "xh1", "xo0", "xo1", "log_d", "log_1md", "u", "u2", "lat2", "one")
N_COLUMNS = len(COLUMNS)
XH, XO, LOG_D, LOG_1MD, U, U2, LAT2, ONE = slice(0, 2), slice(2, 4), 4, 5, 6, 7, 8, 9


def design_matrix(f: PairFeatures) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Features φ of every pair (P, 10), and which pairs any parameters can explain (P,).

    An at-a-distance pair whose d̄ lies outside (0, 1) has Ψ = 0 whatever the
    parameters (the Beta's support); its row is zero and it is marked invalid.
    """
    far = AT_A_DISTANCE[f.type_index]
    valid = ~far | ((f.dbar > 0.0) & (f.dbar < 1.0))
    d = np.where(far & valid, f.dbar, 0.5)
    phi = np.zeros((len(f), N_COLUMNS))
    phi[:, XH] = f.xh
    phi[:, XO] = np.where(far[:, None], f.xo, 0.0)
    phi[:, LOG_D] = np.where(far, np.log(d), np.log(np.maximum(f.r, PLANAR_R_FLOOR_M)))
    phi[:, LOG_1MD] = np.where(far, np.log1p(-d), 0.0)
    u = np.where(far, d, f.r)
    phi[:, U] = u
    phi[:, U2] = u * u
    phi[:, LAT2] = np.where(far, f.lateral**2, 0.0)
    phi[:, ONE] = 1.0
    phi[~valid] = 0.0
    return phi, valid


def natural_params(p: AffordanceParams) -> FloatArray:
    """θ of every type (7, 10): ``log Ψ_a = φ · θ_a`` (without the prior η)."""
    theta = np.zeros((N_TYPES, N_COLUMNS))
    theta[:, 0] = p.kappa_h * np.cos(p.mu_h)
    theta[:, 1] = p.kappa_h * np.sin(p.mu_h)
    log_norm = -LOG_2PI - log_i0(p.kappa_h)
    far = AT_A_DISTANCE
    theta[far, 2] = p.kappa_o[far] * np.cos(p.mu_o[far])
    theta[far, 3] = p.kappa_o[far] * np.sin(p.mu_o[far])
    theta[far, LOG_D] = p.alpha[far] - 1.0
    theta[far, LOG_1MD] = p.beta[far] - 1.0
    log_norm[far] += -LOG_2PI - log_i0(p.kappa_o[far]) - betaln(p.alpha[far], p.beta[far])
    if p.corridor:
        theta[far, LAT2] = -0.5 / p.s2_lat[far]
        log_norm[far] += -0.5 * (LOG_2PI + np.log(p.s2_lat[far]))
    near = ~far
    theta[near, U] = p.g[near] / p.s2[near]
    theta[near, U2] = -0.5 / p.s2[near]
    theta[near, LOG_D] = -1.0 if p.planar else 0.0
    log_norm[near] += -0.5 * (LOG_2PI + np.log(p.s2[near]) + p.g[near] ** 2 / p.s2[near])
    theta[:, ONE] = log_norm
    return theta
