"""Fitting the planning affordances to bad-labelled waypoints by EM (PLANIT_MODEL.md).

The data are waypoints, each from one room with its activity instances. The
E-step gives every (waypoint, instance) pair its responsibility
p(z_i | t, E) ∝ p(z_i | E) Ψ_type(i)(t), in log space; the M-step refits each
type's factors from the weighted pairs of its instances in closed form:

- von Mises: μ = Σwx/|Σwx|; κ from R̄ = |Σwx|/Σw by Sra's (2012) first-order
  form R̄(2 - R̄²)/(1 - R̄²), capped at ``kappa_max``, optionally refined by
  Newton steps on A(κ) = I₁(κ)/I₀(κ) = R̄ (the exact maximum);
- Beta: method of moments on the weighted mean and variance of d̄, with the
  fallback alpha = β = ``beta_fallback`` when the variance is too large for a Beta;
- Gaussian: weighted mean and variance of r, the variance floored;
- η_a = Σw over type a / number of waypoints (floored at ``eta_floor`` so a
  type absent from the data still has a cost map).

Sra's κ and the moment-matched Beta only approximate the weighted maximum, so a
closed-form update can, rarely, lower the expected log-likelihood Q. With
``safeguard`` on (the default) such an update is not taken: the factor keeps
its previous value, which makes this a generalised EM whose log-likelihood
never decreases. ``FitResult.safeguarded`` counts how often that happened.

Beyond the paper, both switchable and off by default: a uniform background
component per room (``EMConfig.background``) and per-waypoint weights
(``TrainingSet.weight``, e.g. annotator reliabilities) that scale each
waypoint's responsibilities in the M-step and its log-likelihood term.

Pairs that no parameters can explain (an at-a-distance instance whose edge
coordinate is outside [0, 1], where the Beta is 0) are dropped up front, and so
are waypoints left without any pair (``TrainingSet.n_dropped``): their
likelihood would be 0 whatever the parameters.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.special import i0e, i1e

from planit.affordance.densities import FloatArray, log_beta, log_vonmises
from planit.affordance.features import Instances, IntArray, PairFeatures, grid_features
from planit.affordance.model import log_psi
from planit.affordance.params import AT_A_DISTANCE, N_TYPES, AffordanceParams

#: Weights below this (summed over a type) leave that type's parameters as they were.
MIN_TYPE_WEIGHT = 1e-8
#: Relative slack when comparing expected log-likelihoods (float rounding).
Q_RTOL = 1e-12


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before the log-likelihood gain fell below ``tol``."""


@dataclass(frozen=True)
class EMConfig:
    """Settings of :func:`fit`; the defaults are what the service uses."""

    max_iter: int = 200
    #: Stop when the mean log-likelihood per waypoint gains less than this.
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


@dataclass(frozen=True)
class TrainingSet:
    """Labelled waypoints as (waypoint, instance) pairs grouped by waypoint.

    ``pairs`` and ``waypoint`` have length P, with ``waypoint`` non-decreasing
    in 0 … W-1; ``starts`` (W,) is each waypoint's first pair;
    ``type_counts`` (W, 6) counts the instances of each type in the waypoint's
    room (all of them, for the priors, including those whose pair was dropped).
    """

    pairs: PairFeatures
    waypoint: IntArray
    starts: IntArray
    type_counts: FloatArray
    n_dropped: int = 0
    #: log of the room's floor area (W,), for the optional uniform background component.
    log_area: FloatArray | None = None
    #: Weight of each waypoint (W,), e.g. its annotator's reliability; None: all 1.
    weight: FloatArray | None = None

    @property
    def n_waypoints(self) -> int:
        return len(self.starts)

    @property
    def weights(self) -> FloatArray:
        return np.ones(self.n_waypoints) if self.weight is None else self.weight


def training_set(
    rooms: Sequence[tuple[FloatArray, Instances]],
    *,
    areas: Sequence[float] | None = None,
    weights: Sequence[FloatArray] | None = None,
) -> TrainingSet:
    """Pairs of every labelled waypoint (N_r, 2) with every instance of its room.

    ``areas`` (m², one per room) enable the background component; ``weights``
    (one array (N_r,) per room) weight each waypoint in the fit.
    """
    features: list[PairFeatures] = []
    waypoint: list[IntArray] = []
    counts: list[FloatArray] = []
    log_area: list[FloatArray] = []
    weight: list[FloatArray] = []
    offset = 0
    for r, (points, instances) in enumerate(rooms):
        n, m = len(points), len(instances)
        if n == 0:
            continue
        log_area.append(np.full(n, np.log(areas[r]) if areas is not None else 0.0))
        weight.append(np.asarray(weights[r], dtype=float) if weights is not None else np.ones(n))
        if m == 0:
            offset += n
            counts.append(np.zeros((n, N_TYPES)))
            continue
        features.append(grid_features(np.asarray(points, dtype=float), instances))
        waypoint.append(offset + np.repeat(np.arange(n, dtype=np.int64), m))
        per_room = np.bincount(instances.type_index, minlength=N_TYPES).astype(float)
        counts.append(np.tile(per_room, (n, 1)))
        offset += n
    if not features:
        raise ValueError("no labelled waypoint lies in a room with an activity")
    pairs = _concat(features)
    wp = np.concatenate(waypoint)
    explainable = ~AT_A_DISTANCE[pairs.type_index] | ((pairs.dbar > 0.0) & (pairs.dbar < 1.0))
    pairs, wp = pairs.take(explainable), wp[explainable]
    kept, wp = np.unique(wp, return_inverse=True)
    return TrainingSet(
        pairs=pairs,
        waypoint=wp.astype(np.int64),
        starts=np.flatnonzero(np.r_[True, wp[1:] != wp[:-1]]).astype(np.int64),
        type_counts=np.concatenate(counts)[kept],
        n_dropped=offset - len(kept),
        log_area=np.concatenate(log_area)[kept] if areas is not None else None,
        weight=np.concatenate(weight)[kept] if weights is not None else None,
    )


def _concat(parts: Sequence[PairFeatures]) -> PairFeatures:
    return PairFeatures(
        np.concatenate([p.type_index for p in parts]),
        np.concatenate([p.xh for p in parts]),
        np.concatenate([p.xo for p in parts]),
        np.concatenate([p.dbar for p in parts]),
        np.concatenate([p.r for p in parts]),
    )


# ---- E-step -------------------------------------------------------------------


def _group_logsumexp(a: FloatArray, data: TrainingSet) -> FloatArray:
    """log Σ exp(a) over each waypoint's pairs, shape (W,)."""
    peak = np.maximum.reduceat(a, data.starts)
    safe = np.where(np.isfinite(peak), peak, 0.0)
    total = np.add.reduceat(np.exp(a - safe[data.waypoint]), data.starts)
    with np.errstate(divide="ignore"):
        return np.asarray(safe + np.log(total), dtype=float)


def _log_norms(data: TrainingSet, eta: FloatArray, eta0: float) -> FloatArray:
    """log of each waypoint's room's prior normaliser Σ_j η_type(j) (+ η0), shape (W,)."""
    return np.asarray(np.log(data.type_counts @ eta + eta0), dtype=float)


def _log_priors(data: TrainingSet, eta: FloatArray, eta0: float = 0.0) -> FloatArray:
    """log p(z_i | E) of every pair, shape (P,)."""
    norm = _log_norms(data, eta, eta0)
    return np.asarray(np.log(eta)[data.pairs.type_index] - norm[data.waypoint], dtype=float)


def _log_background(data: TrainingSet, eta: FloatArray, eta0: float) -> FloatArray:
    """log of the background's prior times its density 1/area, per waypoint (W,)."""
    if data.log_area is None:
        raise ValueError("the background component needs each room's area (training_set(areas=))")
    return np.asarray(np.log(eta0) - _log_norms(data, eta, eta0) - data.log_area, dtype=float)


def e_step(data: TrainingSet, p: AffordanceParams) -> tuple[FloatArray, float]:
    """Responsibilities of every pair (P,) and the (weighted) log-likelihood Σ_w log c(t_w | E).

    With a background component, a waypoint's pairs' responsibilities sum to
    less than 1; the rest is the background's.
    """
    eta0 = float(p.eta0[0])
    joint = _log_priors(data, p.eta, eta0) + log_psi(data.pairs, p)
    log_c = _group_logsumexp(joint, data)
    if eta0 > 0:
        log_c = np.logaddexp(log_c, _log_background(data, p.eta, eta0))
    resp = np.exp(joint - log_c[data.waypoint])
    return resp, float((data.weights * log_c).sum())


# ---- M-step pieces: each a pure function of weighted samples ----------------------


def sra_kappa(r_bar: float, kappa_max: float) -> float:
    """Sra's (2012) first-order κ for a mean resultant length ``r_bar`` in [0, 1]."""
    if r_bar >= 1.0 - 1e-12:
        return kappa_max
    return float(min(r_bar * (2.0 - r_bar**2) / (1.0 - r_bar**2), kappa_max))


def _bessel_ratio(kappa: float) -> float:
    """A(κ) = I₁(κ)/I₀(κ)."""
    return float(i1e(kappa) / i0e(kappa))


def newton_kappa(kappa: float, r_bar: float, steps: int, kappa_max: float) -> float:
    """Refine κ towards the root of A(κ) = R̄ (the exact weighted maximum) by Newton steps."""
    for _ in range(steps):
        a = _bessel_ratio(kappa)
        slope = 1.0 - a * a - a / kappa
        if slope <= 0.0:
            break
        kappa = min(max(kappa - (a - r_bar) / slope, 1e-8), kappa_max)
    return kappa


def fit_vonmises(
    x: FloatArray, w: FloatArray, *, kappa_max: float = 500.0, newton_steps: int = 0
) -> tuple[float, float]:
    """Weighted von Mises fit of unit vectors ``x`` (n, 2) with weights ``w`` (n,): (μ, κ)."""
    s = (w[:, None] * x).sum(axis=0)
    length = float(np.hypot(s[0], s[1]))
    r_bar = min(length / float(w.sum()), 1.0)
    kappa = sra_kappa(r_bar, kappa_max)
    if newton_steps and r_bar < 1.0 - 1e-12:
        kappa = newton_kappa(kappa, r_bar, newton_steps, kappa_max)
    return float(math.atan2(s[1], s[0])), kappa


def weighted_moments(v: FloatArray, w: FloatArray) -> tuple[float, float]:
    """Weighted mean and (population) variance of ``v``."""
    total = float(w.sum())
    mean = float((w * v).sum() / total)
    return mean, float((w * (v - mean) ** 2).sum() / total)


def fit_beta_moments(d: FloatArray, w: FloatArray, *, fallback: float) -> tuple[float, float]:
    """Weighted method-of-moments Beta fit of ``d`` in (0, 1): (alpha, beta), or the fallback."""
    m, v = weighted_moments(d, w)
    if not (0.0 < m < 1.0) or v <= 0.0 or v >= m * (1.0 - m):
        return fallback, fallback
    common = m * (1.0 - m) / v - 1.0
    return m * common, (1.0 - m) * common


def fit_gaussian(r: FloatArray, w: FloatArray, *, variance_floor: float) -> tuple[float, float]:
    """Weighted Gaussian fit: mean and variance (floored)."""
    g, s2 = weighted_moments(r, w)
    return g, max(s2, variance_floor)


# ---- M-step ---------------------------------------------------------------------


def _better(new: float, old: float) -> bool:
    return new >= old - Q_RTOL * max(1.0, abs(old))


def _eta_q(
    data: TrainingSet, resp: FloatArray, background: FloatArray, eta: FloatArray, eta0: float
) -> float:
    """The priors' part of Q: pairs' (weighted) responsibilities, and the background's."""
    q = float((resp * _log_priors(data, eta, eta0)).sum())
    if eta0 > 0:
        q += float((background * _log_background(data, eta, eta0)).sum())
    return q


def m_step(
    data: TrainingSet, resp: FloatArray, old: AffordanceParams, config: EMConfig
) -> tuple[AffordanceParams, int]:
    """New parameters from responsibilities ``resp`` (P,), and how many updates were refused."""
    new = old.copy()
    refused = 0
    f = data.pairs
    weights = data.weights
    # Weighted responsibilities: a waypoint of weight 2 counts as two.
    resp = resp * weights[data.waypoint]
    background = weights - np.add.reduceat(resp, data.starts) if old.background else None

    def accept(q_new: float, q_old: float) -> bool:
        nonlocal refused
        if not config.safeguard or _better(q_new, q_old):
            return True
        refused += 1
        return False

    def vm_update(x: FloatArray, w: FloatArray, mu: float, kappa: float) -> tuple[float, float]:
        fitted = fit_vonmises(x, w, kappa_max=config.kappa_max, newton_steps=config.newton_steps)
        q_new = float((w * log_vonmises(x, *fitted)).sum())
        q_old = float((w * log_vonmises(x, mu, kappa)).sum())
        return fitted if accept(q_new, q_old) else (mu, kappa)

    for a in range(N_TYPES):
        mask = f.type_index == a
        w = resp[mask]
        if w.sum() < MIN_TYPE_WEIGHT:
            continue
        new.mu_h[a], new.kappa_h[a] = vm_update(f.xh[mask], w, old.mu_h[a], old.kappa_h[a])
        if AT_A_DISTANCE[a]:
            new.mu_o[a], new.kappa_o[a] = vm_update(f.xo[mask], w, old.mu_o[a], old.kappa_o[a])
            d = f.dbar[mask]
            alpha, beta = fit_beta_moments(d, w, fallback=config.beta_fallback)
            if accept(
                float((w * log_beta(d, alpha, beta)).sum()),
                float((w * log_beta(d, old.alpha[a], old.beta[a])).sum()),
            ):
                new.alpha[a], new.beta[a] = alpha, beta
        else:
            r = f.r[mask]
            new.g[a], new.s2[a] = fit_gaussian(r, w, variance_floor=config.variance_floor)
    total = float(weights.sum())
    share = np.bincount(f.type_index, weights=resp, minlength=N_TYPES) / total
    eta = np.maximum(share, config.eta_floor)
    eta0 = 0.0
    if background is not None:
        eta0 = max(float(np.clip(background, 0.0, None).sum()) / total, config.eta_floor)
    scale = eta.sum() + eta0
    eta, eta0 = eta / scale, eta0 / scale
    bg = background if background is not None else np.zeros(0)
    old_eta0 = float(old.eta0[0])
    if accept(_eta_q(data, resp, bg, eta, eta0), _eta_q(data, resp, bg, old.eta, old_eta0)):
        new.eta[:] = eta
        new.eta0[:] = eta0
    return new, refused


# ---- the loop ---------------------------------------------------------------------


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


@dataclass(frozen=True)
class FitResult:
    """The best of the restarts, with its bookkeeping."""

    params: AffordanceParams
    #: Mean log-likelihood per waypoint after each iteration (the first: at the start).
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
        """Mean log-likelihood per waypoint at the end."""
        return self.trace[-1]


def _run(data: TrainingSet, start: AffordanceParams, config: EMConfig) -> FitResult:
    began = time.perf_counter()
    params = start.copy()
    resp, ll = e_step(data, params)
    trace = [ll / data.n_waypoints]
    refused = 0
    converged = False
    n_iter = 0
    for n_iter in range(1, config.max_iter + 1):  # noqa: B007 - n_iter is reported
        params, refused_now = m_step(data, resp, params, config)
        refused += refused_now
        resp, ll = e_step(data, params)
        trace.append(ll / data.n_waypoints)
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
    """EM from ``config.n_restarts`` starts (the first is ``init`` when given); the best wins."""
    config = config or EMConfig()
    starts = [init.copy()] if init is not None else []
    while len(starts) < max(config.n_restarts, 1):
        starts.append(random_params(rng))
    if config.background:
        share = config.background_start
        starts = [
            s if s.background else s.replace(eta=s.eta * (1 - share), eta0=np.array([share]))
            for s in starts
        ]
    else:
        starts = [s.replace(eta=s.eta / s.eta.sum(), eta0=np.zeros(1)) for s in starts]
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


def responsibilities_by_type(data: TrainingSet, resp: FloatArray) -> NDArray[np.float64]:
    """Total responsibility of each type, shape (6,)."""
    return np.bincount(data.pairs.type_index, weights=resp, minlength=N_TYPES).astype(float)
