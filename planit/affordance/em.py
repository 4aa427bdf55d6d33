"""Fitting the planning affordances to bad-labelled waypoints by EM (PLANIT_MODEL.md).

The data are waypoints, each from one room with its activity instances
(:class:`~planit.affordance.training.TrainingSet`). The E-step gives every
(waypoint, instance) pair its responsibility p(z_i | t, E) ∝ p(z_i | E) Ψ_type(i)(t),
in log space; the M-step refits each type's factors in closed form from the
weighted sufficient statistics of its instances' pairs:

- von Mises: μ = Σwx/|Σwx|; κ from R̄ = |Σwx|/Σw by Sra's (2012) first-order
  form R̄(2 - R̄²)/(1 - R̄²), capped at ``kappa_max``, optionally refined by
  Newton steps on A(κ) = I₁(κ)/I₀(κ) = R̄ (the exact maximum);
- Beta: method of moments on the weighted mean and variance of d̄, with the
  fallback alpha = β = ``beta_fallback`` when the variance is too large for a Beta;
- Gaussian: weighted mean and variance of r, the variance floored;
- η_a = Σw over type a / number of waypoints (floored at ``eta_floor`` so a
  type absent from the data still has a cost map), then fixed-point steps to
  the exact maximum under per-room normalised priors (``EMConfig.eta_steps``).

Speed: log Ψ is linear in fixed pair features (:mod:`planit.affordance.design`),
so an E-step is one product of the (P, 9) design matrix with the (9, 6)
natural parameters and a log-sum-exp over reshaped blocks of waypoints, and
an M-step's statistics are one (6, P) by (P, 9) product. No feature, sine or
Bessel function is evaluated per pair inside the loop.

Sra's κ and the moment-matched Beta only approximate the weighted maximum, so a
closed-form update can, rarely, lower the expected log-likelihood Q. With
``safeguard`` on (the default) such an update is not taken: the factor keeps
its previous value, which makes this a generalised EM whose objective never
decreases. ``FitResult.safeguarded`` counts how often that happened.

Beyond the paper, each switchable:

- MAP-EM (``EMConfig.prior``, :mod:`planit.affordance.priors`): weak conjugate
  priors worth ``strength`` pseudo-waypoints per type, added to the
  statistics; the objective (and the trace) is then the log posterior.
  ``strength = 0`` (the default here) is the paper's maximum likelihood.
- A uniform background component per room (``EMConfig.background``).
- Close-proximity terms as planar densities (``EMConfig.planar_distance``):
  Ψ = VM(x_h) N(r; g, σ²) / r, the density of a point whose direction and
  distance from the person follow the two factors. The paper's Ψ integrates
  over the plane to about g, so the likelihood rewards a close-proximity
  component for moving g outwards to cover the room; with the Jacobian its
  mass is at most 1, like the background's (docs/learning.md). The M-step
  is unchanged: 1/r does not depend on the parameters.
- Per-waypoint weights (``TrainingSet.weight``, e.g. annotator reliabilities)
  that scale each waypoint's responsibilities and its log-likelihood term.

Waypoints that no parameters can explain (every pair an at-a-distance instance
whose edge coordinate is outside [0, 1], where the Beta is 0) are dropped when
the training set is built (``TrainingSet.n_dropped``).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.special import xlogy

from planit.affordance.closed_forms import (
    beta_from_moments,
    beta_objective,
    fit_beta_moments,
    fit_gaussian,
    fit_vonmises,
    gaussian_from_sums,
    gaussian_objective,
    newton_kappa,
    sra_kappa,
    vonmises_from_sums,
    vonmises_objective,
    weighted_moments,
)
from planit.affordance.densities import FloatArray
from planit.affordance.design import LAT2, ONE, U2, XH, XO, U, natural_params
from planit.affordance.params import AT_A_DISTANCE, N_TYPES, PRESENCE, AffordanceParams
from planit.affordance.priors import Prior, log_prior, pseudo_statistics
from planit.affordance.starts import (
    normalised_priors,
    random_params,
    with_corridor,
    with_planar,
    with_presence,
)
from planit.affordance.training import NothingToLearn, TrainingSet, assemble, training_set

__all__ = [
    "ConvergenceWarning",
    "EMConfig",
    "FitResult",
    "NothingToLearn",
    "TrainingSet",
    "assemble",
    "e_step",
    "fit",
    "fit_beta_moments",
    "fit_gaussian",
    "fit_vonmises",
    "log_posterior",
    "m_step",
    "newton_kappa",
    "random_params",
    "sra_kappa",
    "sufficient_statistics",
    "training_set",
    "update_priors",
    "weighted_moments",
]

#: Weights below this (summed over a type) leave that type's parameters as they were.
MIN_TYPE_WEIGHT = 1e-8
#: Relative slack when comparing expected log-likelihoods (float rounding).
Q_RTOL = 1e-12


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before the objective's gain fell below ``tol``."""


@dataclass(frozen=True)
class EMConfig:
    """Settings of :func:`fit`."""

    max_iter: int = 200
    #: Stop when the mean objective per waypoint gains less than this.
    tol: float = 1e-6
    n_restarts: int = 3
    kappa_max: float = 500.0
    #: Newton steps on A(κ) = R̄ after Sra's approximation (0: the paper's form only).
    newton_steps: int = 0
    #: Smallest Gaussian variance, m²: 5 cm, far below a person's size.
    variance_floor: float = 0.05**2
    #: alpha = β used when weighted moments admit no Beta (a nearly flat edge term).
    beta_fallback: float = 1.0 + 1e-3
    #: Smallest prior of a type.
    eta_floor: float = 1e-6
    safeguard: bool = True
    #: Beyond the paper (PLANIT_MODEL.md "Deviation"): a uniform component over each room
    #: that absorbs bad labels no activity explains. Needs ``training_set(areas=)``.
    background: bool = False
    #: The background's share of the priors at a start.
    background_start: float = 0.1
    #: Beyond the paper: MAP-EM with weak conjugate priors (strength 0: maximum likelihood).
    prior: Prior = field(default_factory=Prior)
    #: Beyond the paper: a corridor term for the at-a-distance types, a Gaussian on the
    #: offset from the human-target line (docs/learning.md).
    corridor: bool = False
    #: Beyond the paper: the close-proximity terms as planar densities, VM · N(r) / r
    #: (``AffordanceParams.planar``; docs/learning.md).
    planar_distance: bool = False
    #: Fixed-point steps of the η update towards its exact maximum (0: the paper's share).
    eta_steps: int = 3
    #: One start from the data, each waypoint given to its nearest instance (the paper
    #: leaves starts open); the others random.
    nearest_start: bool = True


# ---- E-step -------------------------------------------------------------------


def has_presence(data: TrainingSet) -> bool:
    """Whether the training set's rooms carry presence instances (the component is on)."""
    return bool(data.count_rows[:, PRESENCE].any())


def _log_norms(data: TrainingSet, eta: FloatArray, eta0: float) -> FloatArray:
    """log Σ_j η_type(j) (+ η0) of each distinct room row, shape (R,) (``data.count_rows``)."""
    return np.asarray(np.log(data.count_rows @ eta + eta0), dtype=float)


def _joint(data: TrainingSet, p: AffordanceParams) -> FloatArray:
    """log η_type + log Ψ_type of every pair (P,), before the room's normaliser; -inf if invalid."""
    theta = natural_params(p)
    with np.errstate(divide="ignore"):  # η = 0 for a component that is off (no pairs)
        theta[:, ONE] += np.log(p.eta)
    by_type = np.empty(data.design.shape[1])
    for a, rows in enumerate(data.type_rows):
        # One matrix-vector product per type on contiguous rows of the transposed design:
        # a (P, 9) @ (9, 6) product instead measured 10x slower with other work on the cores.
        by_type[rows] = theta[a] @ data.design[:, rows]
    joint = by_type[data.row_of_pair]
    joint[data.invalid] = -np.inf
    return joint


def e_step(data: TrainingSet, p: AffordanceParams) -> tuple[FloatArray, float]:
    """Responsibilities of every pair (P,) and the (weighted) log-likelihood Σ_w log c(t_w | E).

    With a background component, a waypoint's pairs' responsibilities sum to
    less than 1; the rest is the background's.
    """
    eta0 = float(p.eta0[0])
    if eta0 > 0 and data.log_area is None:
        raise ValueError("the background component needs each room's area (training_set(areas=))")
    resp = _joint(data, p)  # overwritten block by block with the responsibilities
    log_mix = np.empty(data.n_waypoints)  # log of each waypoint's unnormalised mixture
    for b in data.blocks:
        block = resp[b.pairs].reshape(b.n_instances, b.n_waypoints)
        peak = block.max(axis=0)
        if eta0 > 0:
            assert data.log_area is not None
            background = math.log(eta0) - data.log_area[b.waypoints]
            peak = np.maximum(peak, background)
        np.exp(block - peak, out=block)
        total = block.sum(axis=0)
        if eta0 > 0:
            total += np.exp(background - peak)
        block /= total
        log_mix[b.waypoints] = peak + np.log(total)
    log_c = log_mix - _log_norms(data, p.eta, eta0)[data.count_row]
    ll = float(log_c.sum()) if data.weight is None else float(data.weight @ log_c)
    return resp, ll


def log_posterior(data: TrainingSet, p: AffordanceParams, prior: Prior) -> float:
    """The objective EM climbs: the (weighted) log-likelihood plus log p(θ)."""
    return e_step(data, p)[1] + log_prior(p, prior)


# ---- M-step ---------------------------------------------------------------------


def sufficient_statistics(data: TrainingSet, resp: FloatArray) -> FloatArray:
    """Σ over each type's pairs of (weighted) responsibility times features, shape (7, 10).

    Column ``one`` is the type's total responsibility.
    """
    weighted = resp[data.by_type]
    if data.weight is not None:
        weighted *= data.weight[data.waypoint[data.by_type]]
    stats = np.zeros((N_TYPES, data.design.shape[0]))
    for a, rows in enumerate(data.type_rows):
        stats[a] = data.design[:, rows] @ weighted[rows]
    return stats


def _eta_objective(
    data: TrainingSet,
    row_weights: FloatArray,
    stats: FloatArray,
    background: float,
    eta: FloatArray,
    eta0: float,
    prior: Prior,
) -> float:
    """The priors' part of Q (plus their Dirichlet prior): Σ_pairs w log p(z | E) + background's.

    Every waypoint's pair and background responsibilities add up to its weight,
    so the room normalisers enter once per waypoint, weighted: ``row_weights`` (R,)
    sums the waypoints' weights per distinct room row.
    """
    q = float(xlogy(stats[:, ONE], eta).sum()) - float(row_weights @ _log_norms(data, eta, eta0))
    q += prior.eta_count * float(np.log(eta[eta > 0]).sum())
    if eta0 > 0:
        q += (background + prior.eta_count) * math.log(eta0)
    return q


def _better(new: float, old: float) -> bool:
    return new >= old - Q_RTOL * max(1.0, abs(old))


def m_step(
    data: TrainingSet, resp: FloatArray, old: AffordanceParams, config: EMConfig
) -> tuple[AffordanceParams, int]:
    """New parameters from responsibilities ``resp`` (P,), and how many updates were refused."""
    new = old.copy()
    refused = 0

    def accept(q_new: float, q_old: float) -> bool:
        nonlocal refused
        if not config.safeguard or _better(q_new, q_old):
            return True
        refused += 1
        return False

    data_stats = sufficient_statistics(data, resp)
    stats = data_stats + pseudo_statistics(config.prior)
    for a in range(N_TYPES):
        s = stats[a]
        if data_stats[a, ONE] < MIN_TYPE_WEIGHT:
            continue
        sides = [(s[XH], new.mu_h, new.kappa_h)]
        if AT_A_DISTANCE[a]:
            sides.append((s[XO], new.mu_o, new.kappa_o))
        for resultant, mu, kappa in sides:
            fitted = vonmises_from_sums(resultant, s[ONE], config.kappa_max, config.newton_steps)
            if accept(
                vonmises_objective(resultant, s[ONE], *fitted),
                vonmises_objective(resultant, s[ONE], mu[a], kappa[a]),
            ):
                mu[a], kappa[a] = fitted
        if AT_A_DISTANCE[a]:
            m = s[U] / s[ONE]
            alpha, beta = beta_from_moments(m, s[U2] / s[ONE] - m * m, config.beta_fallback)
            if accept(beta_objective(s, alpha, beta), beta_objective(s, old.alpha[a], old.beta[a])):
                new.alpha[a], new.beta[a] = alpha, beta
            if old.corridor:  # the exact maximum: a zero-mean Gaussian's variance
                new.s2_lat[a] = max(float(s[LAT2] / s[ONE]), config.variance_floor)
        else:
            g, s2 = gaussian_from_sums(s, config.variance_floor)
            if accept(gaussian_objective(s, g, s2), gaussian_objective(s, old.g[a], old.s2[a])):
                new.g[a], new.s2[a] = g, s2
    update_priors(data, data_stats, old, new, config, accept)
    return new, refused


def update_priors(
    data: TrainingSet,
    stats: FloatArray,
    old: AffordanceParams,
    new: AffordanceParams,
    config: EMConfig,
    accept: Callable[[float, float], bool],
) -> None:
    """η (and η₀): shares of the responsibility plus the Dirichlet counts, then
    ``config.eta_steps`` fixed-point steps towards the exact maximum; in place in ``new``.

    The share is the paper's update, but with priors normalised per room it is
    exact only when every room holds the same instances. On the simplex the
    maximiser solves C_a / η_a = Σ_rooms ω_r c_ra / N_r(η) + λ (C_a = S_a plus
    the Dirichlet count, c_ra the room's instances of type a, N_r its
    normaliser, ω_r its waypoints' weight, λ = Σ C - Σ ω, 0 without a prior),
    which the steps iterate. Without them a room of one worker and five
    presences would keep its starting η: the share lowers Q there, and the
    safeguard refuses it.
    """
    weights = data.weights
    total = float(weights.sum())
    row_weights = np.bincount(
        data.count_row, weights=weights, minlength=len(data.count_rows)
    ).astype(float)
    extra = config.prior.eta_count
    counts = stats[:, ONE] + extra
    background = max(total - float(stats[:, ONE].sum()), 0.0) if old.background else 0.0
    background_count = background + extra if old.background else 0.0
    present = data.count_rows.any(axis=0)
    used = np.ones(N_TYPES, dtype=bool)
    used[PRESENCE] = has_presence(data)
    lam = max(float(counts[used].sum()) + background_count - total, 0.0)
    eta = np.maximum(counts / total, config.eta_floor)
    eta0 = max(background_count / total, config.eta_floor) if old.background else 0.0
    for step in range(config.eta_steps + 1):
        if step:
            per_room = row_weights / (data.count_rows @ eta + eta0)
            denominator = per_room @ data.count_rows + lam
            eta = np.where(present | (lam > 0), counts / np.maximum(denominator, 1e-300), eta)
            eta = np.maximum(eta, config.eta_floor)
            if old.background:
                eta0 = max(background_count / (float(per_room.sum()) + lam), config.eta_floor)
        eta[~used] = 0.0
        scale = eta.sum() + eta0
        eta, eta0 = eta / scale, eta0 / scale
    prior = config.prior
    old_eta0 = float(old.eta0[0])
    if accept(
        _eta_objective(data, row_weights, stats, background, eta, eta0, prior),
        _eta_objective(data, row_weights, stats, background, old.eta, old_eta0, prior),
    ):
        new.eta[:] = eta
        new.eta0[:] = eta0


def nearest_instance_start(
    data: TrainingSet, rng: np.random.Generator, config: EMConfig
) -> AffordanceParams:
    """A start from the data: each waypoint given wholly to its nearest explainable instance
    (the k-means-style start of mixture fitting), then one M-step; a type without any
    waypoint keeps random values."""
    resp = np.zeros(len(data.waypoint))
    distance = np.where(data.valid, data.pairs.r, np.inf)
    for b in data.blocks:
        block = distance[b.pairs].reshape(b.n_instances, b.n_waypoints)
        nearest = block.argmin(axis=0)
        resp[b.first_pair + nearest * b.n_waypoints + np.arange(b.n_waypoints)] = 1.0
    # No background here: fit() gives every start the same background share.
    start = random_params(rng)
    params, _ = m_step(data, resp, start, replace(config, safeguard=False))
    return params


@dataclass(frozen=True)
class FitResult:
    """The best of the restarts, with its bookkeeping."""

    params: AffordanceParams
    #: Mean objective per waypoint after each iteration (the first: at the start): the
    #: log-likelihood, plus log p(θ) under MAP-EM.
    trace: list[float]
    n_iter: int
    converged: bool
    n_waypoints: int
    n_pairs: int
    n_dropped: int
    seconds: float
    safeguarded: int = 0
    restart_log_likelihoods: list[float] = field(default_factory=list)

    @property
    def log_likelihood(self) -> float:
        """Mean objective per waypoint at the end (the log posterior under MAP-EM)."""
        return self.trace[-1]


def _run(data: TrainingSet, start: AffordanceParams, config: EMConfig) -> FitResult:
    began = time.perf_counter()
    params = start.copy()
    resp, ll = e_step(data, params)
    trace = [(ll + log_prior(params, config.prior)) / data.n_waypoints]
    refused = 0
    converged = False
    n_iter = 0
    for n_iter in range(1, config.max_iter + 1):  # noqa: B007 - n_iter is reported
        params, refused_now = m_step(data, resp, params, config)
        refused += refused_now
        resp, ll = e_step(data, params)
        trace.append((ll + log_prior(params, config.prior)) / data.n_waypoints)
        if abs(trace[-1] - trace[-2]) < config.tol:
            converged = True
            break
    return FitResult(
        params=params,
        trace=trace,
        n_iter=n_iter,
        converged=converged,
        n_waypoints=data.n_waypoints,
        n_pairs=len(data.pairs),
        n_dropped=data.n_dropped,
        seconds=time.perf_counter() - began,
        safeguarded=refused,
    )


def fit(
    data: TrainingSet,
    rng: np.random.Generator,
    config: EMConfig | None = None,
    init: AffordanceParams | None = None,
) -> FitResult:
    """EM from ``config.n_restarts`` starts; the best wins.

    The starts: ``init`` when given, then (with ``config.nearest_start``) one
    from :func:`nearest_instance_start`, then random ones.
    """
    config = config or EMConfig()
    starts = [init.copy()] if init is not None else []
    if config.nearest_start and len(starts) < config.n_restarts:
        starts.append(nearest_instance_start(data, rng, config))
    while len(starts) < max(config.n_restarts, 1):
        starts.append(random_params(rng))
    starts = [
        with_planar(
            with_corridor(with_presence(s, has_presence(data), rng), config.corridor),
            config.planar_distance,
        )
        for s in starts
    ]
    if config.background:
        share = config.background_start
        starts = [
            s if s.background else s.replace(eta=s.eta * (1 - share), eta0=np.array([share]))
            for s in starts
        ]
    else:
        starts = [s.replace(eta=s.eta / s.eta.sum(), eta0=np.zeros(1)) for s in starts]
    starts = [normalised_priors(s) for s in starts]
    runs = [_run(data, start, config) for start in starts]
    best = max(runs, key=lambda r: r.log_likelihood)
    if not best.converged:
        warnings.warn(
            f"EM did not converge in {config.max_iter} iterations "
            f"(last gain {best.trace[-1] - best.trace[-2]:.2e} per waypoint, tol {config.tol})",
            ConvergenceWarning,
            stacklevel=2,
        )
    return FitResult(
        **{
            **best.__dict__,
            "seconds": sum(r.seconds for r in runs),
            "restart_log_likelihoods": [r.log_likelihood for r in runs],
        }
    )
