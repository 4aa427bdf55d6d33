"""Fitting the attribute pairs to bad-labelled waypoints by EM (PLANIT_MODEL.md, "Manipulation").

As for navigation (:mod:`planit.affordance.em`): from each segment labelled bad,
k waypoints (:func:`segment_poses`); a waypoint of scene E has one
(waypoint, instance) row per instance of E (:func:`training_set`). The E-step
gives each row its responsibility p(z_i | t, E) ∝ p(z_i | E) Ψ_pair(i)(t),
normalised over the scene's instances, in log space; the M-step refits each
pair from the weighted statistics of its rows:

- von Mises: μ = atan2(Σwx), κ by Sra's (2012) first-order form of
  R̄ = |Σwx| / Σw (:func:`planit.affordance.closed_forms.sra_kappa`), capped;
- Gaussian on distance: weighted mean and variance of r (variance floored);
- Beta on h̄ (human pairs): method of moments, the Beta mean m in the
  variance (the note's fix), with a fallback when the moments admit no Beta;
- η: the responsibility shares, then fixed-point steps to the exact maximum
  under per-scene normalised priors (as the navigation code does).

MAP-EM with weak conjugate priors, each worth ``strength`` pseudo-waypoints per
pair (:class:`Prior`): directions spread evenly (shrinks κ), distances with mean
:data:`PRIOR_DISTANCE_M` and SD :data:`PRIOR_DISTANCE_SD_M`, heights of a
Beta(2, 2), a Dirichlet with ``strength / 8`` extra counts on each η. With the
prior the objective is the log posterior; ``strength = 0`` is maximum likelihood.

Beyond the note, switchable and on by default (``EMConfig.volume``): the distance
term as a density of points in space, N(r) / (4π r²) (``densities.log_shell``); a
thin shell around a target otherwise explains waypoints a metre away as well as a
target next to them does (docs/manipulation.md has both measured).

Sra's κ and the moment-matched Beta only approximate the maximum, so each
factor's update (and η's) is taken only if it does not lower the expected
objective (``EMConfig.safeguard``): a generalised EM whose objective never
decreases. Several starts (one from the nearest instance of every waypoint,
the others random); the best final objective wins.

Optional background component (``TrainingSet.log_background``,
:mod:`planit.manipulation.background`, switchable, off by default): a bad waypoint of
scene E is explained either by no pair at all, with a fixed density b_E(t) and a global
share π₀, or by the pairs' mixture,

    p(t | E) = π₀ b_E(t) + (1 - π₀) Σ_i η_pair(i) / Σ_{j∈E} η_pair(j) · Ψ_pair(i)(t).

b_E has no parameters; π₀'s update is its exact maximum, the background's share of the
responsibilities (maximum likelihood: no prior on π₀), floored at
:data:`BACKGROUND_SHARE_FLOOR` from 0 and 1. A waypoint's pair responsibilities then sum to
1 - (the background's); the η fixed point counts each scene's pair mass, not its waypoints.
The cost c(t | E) is the pairs' mixture alone: the background is not a preference.

Optional row weights (``TrainingSet.weight``, :mod:`planit.manipulation.coverage`) scale
each row's responsibility in the M-step's statistics and in η's scene totals (and, with a
background, each waypoint's in π₀'s); the trace and the restarts' comparison stay the
unweighted log posterior (a stopping rule then: weights that differ between a waypoint's
rows make an M-step that climbs no single likelihood; one weight per waypoint,
``training_set(waypoint_weight=)``, makes it an EM step of the weighted likelihood). None
(the default) is the plain fit.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.special import betaln, digamma

from planit.affordance.closed_forms import beta_from_moments, sra_kappa
from planit.affordance.densities import LOG_2PI, FloatArray, log_i0
from planit.manipulation.densities import log_psi, pair_features
from planit.manipulation.model import Instances
from planit.manipulation.params import HUMAN_PAIR, N_PAIRS, IntArray, PairParams, random_params
from planit.manipulation.spec import HeldPath

#: Waypoints taken from each bad segment (PLANIT_MODEL.md: k, default 10).
WAYPOINTS_PER_SEGMENT = 10
#: A pair whose responsibilities sum below this keeps its parameters.
MIN_PAIR_WEIGHT = 1e-8
#: Relative slack when comparing expected objectives (float rounding).
Q_RTOL = 1e-12
#: Mean and SD (m) of the distance prior: within arm's reach of a target.
PRIOR_DISTANCE_M = 0.3
PRIOR_DISTANCE_SD_M = 0.3
#: The reference Beta of the height prior.
PRIOR_BETA = (2.0, 2.0)
#: The background's share π₀ stays this far inside (0, 1), so both logs stay finite.
BACKGROUND_SHARE_FLOOR = 1e-6


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before the objective's gain fell below ``tol``."""


class NothingToLearn(ValueError):
    """No bad-labelled waypoint in a scene with any instance."""


@dataclass(frozen=True)
class Prior:
    """Prior strength in pseudo-waypoints per pair; 0: maximum likelihood."""

    strength: float = 0.0

    @property
    def eta_count(self) -> float:
        return self.strength / 8.0


@dataclass(frozen=True)
class EMConfig:
    max_iter: int = 300
    #: Stop when the mean objective per waypoint gains less than this.
    tol: float = 1e-6
    n_restarts: int = 3
    kappa_max: float = 500.0
    #: Smallest Gaussian variance, m²: 2 cm, the size of a fingertip.
    variance_floor: float = 0.02**2
    #: alpha = β when weighted moments admit no Beta (a nearly flat height term).
    beta_fallback: float = 1.0 + 1e-3
    #: Smallest prior of a pair (also that of a pair absent from the data).
    eta_floor: float = 1e-6
    eta_steps: int = 5
    safeguard: bool = True
    nearest_start: bool = True
    prior: Prior = field(default_factory=Prior)
    #: Beyond the note (PairParams.volume, docs/manipulation.md): the distance term as a
    #: density in space. On by default: measured to lift recovery and ranking (the docs).
    volume: bool = True
    #: π₀ at every start when the data has a background (TrainingSet.log_background): half,
    #: knowing nothing of how much of the crowd's bad labelling is noise.
    background_start: float = 0.5


def segment_poses(
    path: HeldPath, start_s: float, end_s: float, k: int = WAYPOINTS_PER_SEGMENT
) -> tuple[FloatArray, FloatArray]:
    """Positions and axes (n, 3) each, n <= k, of the path's waypoints timed in [start_s, end_s);
    when more than ``k`` fall inside, ``k`` evenly spaced ones (first and last included)."""
    positions, axes, times = path.arrays()
    inside = np.flatnonzero((times >= start_s) & (times < end_s))
    if len(inside) > k:
        inside = inside[np.linspace(0, len(inside) - 1, k).round().astype(int)]
    return positions[inside], axes[inside]


@dataclass(frozen=True)
class TrainingSet:
    """Rows are (waypoint, instance) pairs, waypoint by waypoint (each waypoint's rows contiguous).

    ``pair`` (R,) the row's pair index; ``waypoint`` (R,); ``r``, ``hbar`` (R,), ``x`` (R, 2)
    its features; ``starts`` (W,) each waypoint's first row; ``scene`` (W,) each waypoint's
    scene; ``counts`` (S, P) how many instances of each pair every scene has; ``weight`` (R,)
    optional row weights of the M-step (:mod:`planit.manipulation.coverage`), None: all 1;
    ``log_background`` (W,) optional log density of the background component at each
    waypoint (:mod:`planit.manipulation.background`), None: no background.
    """

    pair: IntArray
    waypoint: IntArray
    r: FloatArray
    hbar: FloatArray
    x: FloatArray
    starts: IntArray
    scene: IntArray
    counts: FloatArray
    weight: FloatArray | None = None
    log_background: FloatArray | None = None

    @property
    def n_waypoints(self) -> int:
        return len(self.starts)

    @property
    def present(self) -> np.ndarray:
        """Pairs that occur in some scene of the data, (P,)."""
        return np.asarray(self.counts[np.unique(self.scene)].sum(axis=0) > 0)


def training_set(
    instances: Sequence[Instances],
    positions: FloatArray,
    axes: FloatArray,
    scene: Sequence[int] | IntArray,
    log_background: FloatArray | None = None,
    waypoint_weight: FloatArray | None = None,
) -> TrainingSet:
    """The rows of waypoints at ``positions`` with ``axes`` (W, 3), of scenes ``scene`` (W,)
    (indices into ``instances``, one per scene), with the background's log density at each
    waypoint ``log_background`` (W,) and a weight per waypoint ``waypoint_weight`` (W,, every
    row of the waypoint gets it) if given. Waypoints of scenes without instances
    are dropped; :class:`NothingToLearn` if none is left."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    scene = np.asarray(scene, dtype=np.int64)
    counts = np.zeros((len(instances), N_PAIRS))
    for s, inst in enumerate(instances):
        np.add.at(counts[s], inst.pair, 1.0)
    keys = ("pair", "r", "hbar", "x", "n", "scene", "background", "weight")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    per_waypoint = {"background": log_background, "weight": waypoint_weight}
    for name, values in per_waypoint.items():
        if values is not None:
            values = np.asarray(values, dtype=float).reshape(-1)
            if values.shape != scene.shape:
                raise ValueError(f"{name}: shape {values.shape}, expected {scene.shape}")
            per_waypoint[name] = values
    for s in np.unique(scene):
        inst = instances[int(s)]
        here = np.flatnonzero(scene == s)
        if len(inst) == 0 or len(here) == 0:
            continue
        r, hbar, x = pair_features(positions[here], axes[here], inst.position, inst.height)
        parts["pair"].append(np.broadcast_to(inst.pair, r.shape).ravel())
        parts["r"].append(r.ravel())
        parts["hbar"].append(hbar.ravel())
        parts["x"].append(x.reshape(-1, 2))
        parts["n"].append(np.full(len(here), len(inst)))
        parts["scene"].append(np.full(len(here), s))
        for name, values in per_waypoint.items():
            if values is not None:
                parts[name].append(values[here])
    if not parts["n"]:
        raise NothingToLearn("no bad-labelled waypoint in a scene with any instance")
    n_rows = np.concatenate(parts["n"]).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(n_rows)[:-1]]).astype(np.int64)
    weight = None if waypoint_weight is None else np.repeat(np.concatenate(parts["weight"]), n_rows)
    return TrainingSet(
        pair=np.concatenate(parts["pair"]).astype(np.int64),
        waypoint=np.repeat(np.arange(len(n_rows)), n_rows),
        r=np.concatenate(parts["r"]),
        hbar=np.concatenate(parts["hbar"]),
        x=np.concatenate(parts["x"]),
        starts=starts,
        scene=np.concatenate(parts["scene"]).astype(np.int64),
        counts=counts,
        weight=weight,
        log_background=None if log_background is None else np.concatenate(parts["background"]),
    )


# ---- E-step -------------------------------------------------------------------------


def _log_norms(data: TrainingSet, eta: FloatArray) -> FloatArray:
    """log Σ_{j ∈ E} η_pair(j) of each scene, (S,); -inf for a scene without instances."""
    with np.errstate(divide="ignore"):
        return np.asarray(np.log(data.counts @ eta), dtype=float)


def e_step(data: TrainingSet, p: PairParams, background: float = 0.0) -> tuple[FloatArray, float]:
    """Responsibilities of every row (R,) and the log-likelihood Σ_w log p(t_w | E_w).

    With the background's share ``background`` = π₀ > 0 (the data must then have
    ``log_background``) p is the module docstring's mixture and a waypoint's rows sum to
    1 - its background responsibility (:func:`background_responsibility`); with 0, p is
    c(t | E)."""
    joint = np.log(p.eta[data.pair]) + log_psi(data.r, data.hbar, data.x, data.pair, p)
    if background <= 0.0:
        peak = np.maximum.reduceat(joint, data.starts)
        resp = np.exp(joint - peak[data.waypoint])
        total = np.add.reduceat(resp, data.starts)
        resp /= total[data.waypoint]
        log_c = peak + np.log(total) - _log_norms(data, p.eta)[data.scene]
        return resp, float(log_c.sum())
    if data.log_background is None:
        raise ValueError("a background share needs the data's log_background")
    # log of (1 - π₀) p(z_i | E) Ψ_i(t) per row and of π₀ b_E(t) per waypoint.
    joint += math.log1p(-background) - _log_norms(data, p.eta)[data.scene][data.waypoint]
    own = math.log(background) + data.log_background
    peak = np.maximum(np.maximum.reduceat(joint, data.starts), own)
    resp = np.exp(joint - peak[data.waypoint])
    total = np.add.reduceat(resp, data.starts) + np.exp(own - peak)
    resp /= total[data.waypoint]
    return resp, float((peak + np.log(total)).sum())


def background_responsibility(data: TrainingSet, resp: FloatArray) -> FloatArray:
    """Each waypoint's background responsibility (W,): 1 - the sum of its rows' ``resp``."""
    return np.asarray(np.clip(1.0 - np.add.reduceat(resp, data.starts), 0.0, 1.0), dtype=float)


def update_background(data: TrainingSet, resp: FloatArray) -> float:
    """π₀ maximising Σ_w v_w [b_w log π₀ + (1 - b_w) log(1 - π₀)], b the background
    responsibilities, v the waypoints' weights (with row weights, each waypoint's first row's:
    a background needs weights common to a waypoint's rows, as ``training_set``'s
    ``waypoint_weight`` gives; else 1): their weighted mean, kept
    :data:`BACKGROUND_SHARE_FLOOR` inside (0, 1)."""
    rho = background_responsibility(data, resp)
    v = None if data.weight is None else data.weight[data.starts]
    share = float(np.average(rho, weights=v))
    return min(max(share, BACKGROUND_SHARE_FLOOR), 1.0 - BACKGROUND_SHARE_FLOOR)


# ---- the statistics, the prior and each factor's objective ------------------------

#: Columns of the statistics: Σw, Σw x (2), Σw r, Σw r², Σw h̄, Σw h̄², Σw log h̄, Σw log(1-h̄).
ONE, X0, X1, R1, R2, H1, H2, LOGH, LOG1H = range(9)
N_STATS = 9


def statistics(data: TrainingSet, resp: FloatArray) -> FloatArray:
    """Σ over each pair's rows of responsibility (times the row's weight, if any) times
    features, (P, 9)."""
    if data.weight is not None:
        resp = resp * data.weight
    columns = (
        np.ones_like(data.r),
        data.x[:, 0],
        data.x[:, 1],
        data.r,
        data.r**2,
        data.hbar,
        data.hbar**2,
        np.log(data.hbar),
        np.log1p(-data.hbar),
    )
    return np.stack(
        [np.bincount(data.pair, weights=resp * c, minlength=N_PAIRS) for c in columns], axis=1
    )


def pseudo_statistics(prior: Prior) -> FloatArray:
    """The prior's pseudo-waypoints' statistics, (P, 9) (the module docstring)."""
    stats = np.zeros((N_PAIRS, N_STATS))
    if prior.strength <= 0.0:
        return stats
    a, b = PRIOR_BETA
    mean = a / (a + b)
    variance = a * b / ((a + b) ** 2 * (a + b + 1.0))
    stats[:, ONE] = 1.0
    stats[:, R1] = PRIOR_DISTANCE_M
    stats[:, R2] = PRIOR_DISTANCE_SD_M**2 + PRIOR_DISTANCE_M**2
    stats[HUMAN_PAIR, H1] = mean
    stats[HUMAN_PAIR, H2] = variance + mean**2
    stats[HUMAN_PAIR, LOGH] = digamma(a) - digamma(a + b)
    stats[HUMAN_PAIR, LOG1H] = digamma(b) - digamma(a + b)
    return prior.strength * stats


def vonmises_q(s: FloatArray, mu: float, kappa: float) -> float:
    """Σ w log VM(x; μ, κ) from a statistics row (9,)."""
    return float(
        kappa * (math.cos(mu) * s[X0] + math.sin(mu) * s[X1]) - s[ONE] * (LOG_2PI + log_i0(kappa))
    )


def gaussian_q(s: FloatArray, g: float, s2: float) -> float:
    """Σ w log N(r; g, s2) from a statistics row."""
    squares = s[R2] - 2.0 * g * s[R1] + s[ONE] * g * g
    return float(-0.5 * (s[ONE] * (LOG_2PI + math.log(s2)) + squares / s2))


def beta_q(s: FloatArray, alpha: float, beta: float) -> float:
    """Σ w log B(h̄; alpha, β) from a statistics row."""
    return float((alpha - 1.0) * s[LOGH] + (beta - 1.0) * s[LOG1H] - s[ONE] * betaln(alpha, beta))


def pair_q(s: FloatArray, p: PairParams, a: int) -> float:
    q = vonmises_q(s, p.mu[a], p.kappa[a]) + gaussian_q(s, p.g[a], p.s2[a])
    return q + (beta_q(s, p.alpha[a], p.beta[a]) if HUMAN_PAIR[a] else 0.0)


def log_prior(data: TrainingSet, p: PairParams, prior: Prior) -> float:
    """log p(θ) up to a constant: the pseudo-waypoints' log Ψ plus the Dirichlet on the
    η of the pairs in the data."""
    if prior.strength <= 0.0:
        return 0.0
    pseudo = pseudo_statistics(prior)
    value = sum(pair_q(pseudo[a], p, a) for a in range(N_PAIRS))
    return value + prior.eta_count * float(np.log(p.eta[data.present]).sum())


def log_posterior(data: TrainingSet, p: PairParams, prior: Prior, background: float = 0.0) -> float:
    """The objective EM climbs: the log-likelihood (with the background's share
    ``background``) plus log p(θ)."""
    return e_step(data, p, background)[1] + log_prior(data, p, prior)


# ---- M-step -------------------------------------------------------------------------


def _better(new: float, old: float) -> bool:
    return new >= old - Q_RTOL * max(1.0, abs(old))


def _eta_q(
    data: TrainingSet, counts: FloatArray, scene_weight: FloatArray, eta: FloatArray
) -> float:
    """η's part of the objective: Σ_a C_a log η_a - Σ_E ω_E log Σ_{j∈E} η_pair(j)."""
    used = counts > 0
    return float(counts[used] @ np.log(eta[used])) - float(
        scene_weight[scene_weight > 0] @ _log_norms(data, eta)[scene_weight > 0]
    )


def _scene_weight(data: TrainingSet, resp: FloatArray) -> FloatArray:
    """ω_E, (S,): each scene's pair mass, Σ of its rows' responsibilities (times the rows'
    weights, if any); its number of waypoints without weights and background."""
    if data.weight is None and data.log_background is None:
        return np.bincount(data.scene, minlength=len(data.counts)).astype(float)
    per_waypoint = np.add.reduceat(resp if data.weight is None else resp * data.weight, data.starts)
    return np.bincount(data.scene, weights=per_waypoint, minlength=len(data.counts)).astype(float)


def update_eta(
    data: TrainingSet, stats: FloatArray, old: FloatArray, config: EMConfig, resp: FloatArray
) -> FloatArray:
    """η maximising its part of Q on the simplex (PLANIT_MODEL.md's share, then fixed-point
    steps: C_a / η_a = Σ_E ω_E c_Ea / N_E(η) + λ, λ = Σ C - Σ ω)."""
    present = data.present
    counts = np.where(present, stats[:, ONE] + config.prior.eta_count, 0.0)
    scene_weight = _scene_weight(data, resp)
    lam = max(float(counts.sum() - scene_weight.sum()), 0.0)
    # A pair in no scene of the data has no say in the likelihood: it keeps the floor, so
    # it still has a cost in other scenes and takes no share from the pairs that are here.
    eta = np.maximum(counts / counts.sum(), config.eta_floor)
    eta = eta / eta.sum()
    for _ in range(config.eta_steps):
        denominator = (scene_weight / (data.counts @ eta + 1e-300)) @ data.counts + lam
        fixed = counts / np.maximum(denominator, 1e-300)
        eta = np.maximum(np.where(present, fixed, 0.0), config.eta_floor)
        eta = eta / eta.sum()
    if config.safeguard and not _better(
        _eta_q(data, counts, scene_weight, eta), _eta_q(data, counts, scene_weight, old)
    ):
        return old
    return np.asarray(eta, dtype=float)


def m_step(
    data: TrainingSet, resp: FloatArray, old: PairParams, config: EMConfig
) -> tuple[PairParams, int]:
    """New parameters from responsibilities ``resp`` (R,), and how many updates were refused."""
    new = old.copy()
    refused = 0
    data_stats = statistics(data, resp)
    stats = data_stats + pseudo_statistics(config.prior)
    for a in range(N_PAIRS):
        s = stats[a]
        if data_stats[a, ONE] < MIN_PAIR_WEIGHT:
            continue
        r_bar = min(math.hypot(s[X0], s[X1]) / s[ONE], 1.0)
        mu, kappa = math.atan2(s[X1], s[X0]), sra_kappa(r_bar, config.kappa_max)
        if not config.safeguard or _better(
            vonmises_q(s, mu, kappa), vonmises_q(s, old.mu[a], old.kappa[a])
        ):
            new.mu[a], new.kappa[a] = mu, kappa
        else:
            refused += 1
        g = s[R1] / s[ONE]  # the Gaussian's update is its exact maximum
        new.g[a], new.s2[a] = g, max(s[R2] / s[ONE] - g * g, config.variance_floor)
        if HUMAN_PAIR[a]:
            m = s[H1] / s[ONE]
            alpha, beta = beta_from_moments(m, s[H2] / s[ONE] - m * m, config.beta_fallback)
            if not config.safeguard or _better(
                beta_q(s, alpha, beta), beta_q(s, old.alpha[a], old.beta[a])
            ):
                new.alpha[a], new.beta[a] = alpha, beta
            else:
                refused += 1
    eta = update_eta(data, data_stats, old.eta, config, resp)
    refused += int(eta is old.eta)
    return new.replace(eta=eta.copy()), refused


# ---- the loop -------------------------------------------------------------------------


def nearest_start(data: TrainingSet, rng: np.random.Generator, config: EMConfig) -> PairParams:
    """Each waypoint given wholly to its nearest instance, then one M-step from a random start."""
    order = np.lexsort((data.r, data.waypoint))  # by waypoint, then by distance
    first = np.searchsorted(data.waypoint[order], np.arange(data.n_waypoints))
    resp = np.zeros(len(data.r))
    resp[order[first]] = 1.0
    params, _ = m_step(
        data,
        resp,
        random_params(rng, volume=config.volume),
        EMConfig(**{**config.__dict__, "safeguard": False}),
    )
    return params


@dataclass(frozen=True)
class FitResult:
    params: PairParams
    #: Mean objective per waypoint after each iteration (the first at the start).
    trace: list[float]
    n_iter: int
    converged: bool
    n_waypoints: int
    n_rows: int
    seconds: float
    refused: int = 0
    restart_objectives: list[float] = field(default_factory=list)
    #: Σ of the final responsibilities per pair, (P,): how much of the data each pair explains.
    pair_weight: FloatArray = field(default_factory=lambda: np.zeros(N_PAIRS))
    #: The background's final share π₀ (0 without a background; pair_weight then sums to
    #: the number of waypoints, with it to about (1 - π₀) times that, unweighted; with
    #: waypoint weights π₀ is the weighted mean of the background's responsibilities).
    background_share: float = 0.0

    @property
    def objective(self) -> float:
        return self.trace[-1]


def _run(
    data: TrainingSet, start: PairParams, config: EMConfig, background: float = 0.0
) -> FitResult:
    """EM from ``start`` (and the background's share ``background``, > 0 only with a
    background in the data; π₀ is then refitted every iteration)."""
    began = time.perf_counter()
    params = start.copy()
    resp, ll = e_step(data, params, background)
    trace = [(ll + log_prior(data, params, config.prior)) / data.n_waypoints]
    refused, converged, n_iter = 0, False, 0
    for n_iter in range(1, config.max_iter + 1):  # noqa: B007 - n_iter is reported
        params, refused_now = m_step(data, resp, params, config)
        if background > 0.0:  # π₀'s part of Q is separate from the pairs': exact, monotone
            background = update_background(data, resp)
        refused += refused_now
        resp, ll = e_step(data, params, background)
        trace.append((ll + log_prior(data, params, config.prior)) / data.n_waypoints)
        if abs(trace[-1] - trace[-2]) < config.tol:
            converged = True
            break
    return FitResult(
        params=params,
        trace=trace,
        n_iter=n_iter,
        converged=converged,
        n_waypoints=data.n_waypoints,
        n_rows=len(data.r),
        seconds=time.perf_counter() - began,
        refused=refused,
        pair_weight=np.bincount(data.pair, weights=resp, minlength=N_PAIRS).astype(float),
        background_share=background,
    )


def _background_start(data: TrainingSet, config: EMConfig) -> float:
    """π₀ at a start: ``config.background_start`` when the data has a background, else 0."""
    return 0.0 if data.log_background is None else config.background_start


def fit_from(data: TrainingSet, start: PairParams, config: EMConfig | None = None) -> FitResult:
    """EM from the one start ``start`` (e.g. the truth, to ask whether EM keeps it)."""
    config = config or EMConfig()
    return _run(data, start, config, _background_start(data, config))


def fit(data: TrainingSet, rng: np.random.Generator, config: EMConfig | None = None) -> FitResult:
    """EM from ``config.n_restarts`` starts (one nearest-instance start when configured); the best
    final objective wins. :class:`ConvergenceWarning` if the best did not converge."""
    config = config or EMConfig()
    starts = [nearest_start(data, rng, config)] if config.nearest_start else []
    while len(starts) < max(config.n_restarts, 1):
        starts.append(random_params(rng, volume=config.volume))
    runs = [_run(data, s, config, _background_start(data, config)) for s in starts]
    best = max(runs, key=lambda r: r.objective)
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
            "restart_objectives": [r.objective for r in runs],
        }
    )
