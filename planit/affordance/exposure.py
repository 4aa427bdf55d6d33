"""Beyond the paper: EM that knows where the robot was seen (the exposure-normalised mixture).

The paper's EM fits Ψ to the *density* of bad-labelled waypoints. That
density is where the sampled paths went times how much annotators minded
being there: behind a worker, paths that pass 0.9 m away are labelled bad
because that is where the paths are, and the Gaussian on distance learns
the paths' band (g 0.93 m, sd 0.12 m at paper size, against the truth's
0.6 m, 0.3 m; docs/learning.md). The labels also say where the robot went
*without* being marked, and the paper's model throws that away.

This model keeps it. Bad waypoints are read as a thinning of the labelled
waypoints (every waypoint of every labelled trajectory, once per label,
the *exposure*): a waypoint at t is marked bad at the rate

    λ(t) = η₀ + Σ_i η_type(i) Ψ_type(i)(t),

so, given how many bad waypoints a room has, each is drawn from
ĉ(t) λ(t) / ∫ ĉ λ, with ĉ the room's exposure. ĉ(t) multiplies every
term and drops out; what is left is the paper's mixture with two changes:

- each instance's prior is normalised by its *exposure mass*
  Z_i(θ) = mean of Ψ_i over the room's labelled waypoints, not by 1 (the
  paper's normaliser Σ_j η_type(j) is this one with every Z_i = 1):
  log p(t) = log(η₀ + Σ_i η Ψ_i(t)) - log(η₀ + Σ_i η Z_i);
- the background's density is 1 per unit of exposure, not 1 / area.

The responsibilities are the paper's (∝ η Ψ_i(t), background ∝ η₀). The
M-step is no longer closed form, because Z_i depends on θ: each type's
factors are refitted by L-BFGS-B on its part of the expected log
posterior, the other types and η held fixed, then η by the fixed point of
:func:`planit.affordance.em.update_priors` with the exposure masses in place
of the instance counts. Each step is kept only if it does not lower the
objective (a generalised EM, as the paper's with its safeguard), and the
MAP priors are the same pseudo-waypoints.

The learned parameters are an ordinary :class:`AffordanceParams`, flagged
``exposure_normalised``: the cost map, heatmaps and aggregations read them as
before, the cost is the rate λ up to each room's scale, and the product
aggregation reads η₀ per labelled waypoint. The service and the protocols
refit this way by default (``PLANIT_LEARN_EXPOSURE``, ``Settings.exposure``;
docs/learning.md has the measurements).
"""

from __future__ import annotations

import itertools
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from planit.affordance.closed_forms import BETA_SHAPE_MAX
from planit.affordance.densities import FloatArray
from planit.affordance.design import ONE, design_matrix, natural_params
from planit.affordance.em import (
    MIN_TYPE_WEIGHT,
    ConvergenceWarning,
    EMConfig,
    FitResult,
    e_step,
    sufficient_statistics,
    update_priors,
)
from planit.affordance.features import Instances, grid_features
from planit.affordance.params import AT_A_DISTANCE, N_TYPES, AffordanceParams
from planit.affordance.priors import Prior, log_prior, pseudo_statistics
from planit.affordance.training import NothingToLearn, TrainingSet, training_set

__all__ = [
    "ExposureRoom",
    "ExposureSet",
    "NothingToLearn",
    "exposure_set",
    "fit",
    "log_likelihood",
    "log_posterior",
    "log_sum_by_runs",
    "m_step",
    "rated",
    "room_masses",
    "type_objective",
]

IntArray = NDArray[np.int64]

#: Bounds of the M-step's search (the closed forms' floors and caps, and a room's size).
LOG_KAPPA_MIN = np.log(1e-4)
G_MAX_M = 4.0
S2_MAX_M2 = 4.0
LOG_SHAPE_RANGE = (np.log(0.05), np.log(BETA_SHAPE_MAX))
#: The refit stops when its objective gains less than this per waypoint (EMConfig.tol, at
#: least): at paper size 10⁻⁶ took 4x the iterations of 10⁻⁵ and moved no activity's grid
#: correlation by more than 0.04 (docs/learning.md).
EXPOSURE_TOL = 1e-5
#: Fixed-point steps of the η update (EMConfig.eta_steps, at least).
ETA_STEPS = 50
#: Relative slack when comparing objectives (float rounding of the optimiser).
Q_RTOL = 1e-12
#: BLAS threads during the refit. Its searches are over a handful of numbers per type, and
#: with another busy process on the machine (the web server beside the learn job) threaded
#: BLAS inside L-BFGS-B waits on itself: at paper size with presence, the other core busy,
#: a refit took 9.3-10.1 s with the default threads against 1.6 s with one
#: (docs/learning.md).
REFIT_BLAS_THREADS = 1
#: Every how many labelled waypoints one enters the exposure. Z_i is a mean over them, and
#: waypoints 0.1 s apart lie 3-5 cm apart: every fourth gives the same fits (docs/learning.md)
#: at a quarter of the memory and time.
EXPOSURE_STRIDE = 4


@dataclass(frozen=True)
class ExposureRoom:
    """One room's data: bad waypoints (N, 2), the labelled waypoints (M, 2) with their
    weights (M,) (how many labels saw each, or the sum of their annotators' weights), its
    activity instances, and optionally each bad waypoint's weight (N,) (its annotator's)."""

    bad: FloatArray
    seen: FloatArray
    seen_weight: FloatArray
    instances: Instances
    bad_weight: FloatArray | None = None


@dataclass(frozen=True)
class ExposureSet:
    """The bad waypoints' training set plus every instance's exposure pairs.

    ``data`` is an ordinary :class:`TrainingSet` (areas 1: the background's
    density is per unit of exposure) whose ``count_rows`` are replaced, each
    step, by the rooms' exposure masses per type (``waypoint_room`` (W,)
    gives each waypoint's room). Instances are numbered over all rooms
    (``instance_room`` (I,) gives each one's room). The exposure pairs'
    design is stored transposed by type (``design`` (10, Q), columns
    ``type_cols[a]``), with each column's weight (Q,), and per type the start
    of each instance's run (``runs[a]``, for reductions) and which instance
    it is (``run_instance[a]``).
    """

    data: TrainingSet
    waypoint_room: IntArray
    instance_room: IntArray
    n_rooms: int
    design: FloatArray
    weight: FloatArray
    type_cols: tuple[slice, ...]
    runs: tuple[IntArray, ...]
    run_instance: tuple[IntArray, ...]
    #: log of the total exposure weight of each instance's room (I,).
    log_room_exposure: FloatArray
    #: The bad waypoints' weight in each room (rooms,): W_r.
    room_weight: FloatArray


def exposure_set(rooms: Sequence[ExposureRoom], *, stride: int = EXPOSURE_STRIDE) -> ExposureSet:
    """The training set of ``rooms`` (those with bad waypoints and instances; the others
    say nothing under this model), every ``stride``-th labelled waypoint in the exposure.
    Raises :class:`NothingToLearn` when no bad waypoint can be explained."""
    if stride < 1:
        raise ValueError(f"stride must be at least 1, got {stride}")
    kept = [r for r in rooms if len(r.bad) and len(r.instances)]
    if not kept:
        raise NothingToLearn("no bad waypoint lies in a room with an activity")
    weighted = any(r.bad_weight is not None for r in kept)
    data = training_set(
        [(r.bad, r.instances) for r in kept],
        areas=[1.0] * len(kept),
        weights=[np.ones(len(r.bad)) if r.bad_weight is None else r.bad_weight for r in kept]
        if weighted
        else None,
    )
    inst_offset = np.concatenate([[0], np.cumsum([len(r.instances) for r in kept])])
    pair_room = []
    for k, r in enumerate(kept):
        n, m = len(r.bad), len(r.instances)
        pair_room.append(np.full(n * m, k, dtype=np.int64))
    source = data.pair_source
    room_of_pair = np.concatenate(pair_room)[source]
    waypoint_room = np.zeros(data.n_waypoints, dtype=np.int64)
    waypoint_room[data.waypoint] = room_of_pair
    columns, col_weight, col_instance = [], [], []
    log_room_exposure = np.empty(int(inst_offset[-1]))
    for k, r in enumerate(kept):
        m = len(r.instances)
        seen = np.asarray(r.seen, dtype=float)[::stride, :2]
        seen_weight = np.asarray(r.seen_weight, dtype=float)[::stride]
        phi, valid = design_matrix(grid_features(seen, r.instances))
        w = np.repeat(seen_weight, m)
        inst = inst_offset[k] + np.tile(np.arange(m, dtype=np.int64), len(seen))
        columns.append(phi[valid])
        col_weight.append(w[valid])
        col_instance.append(inst[valid])
        log_room_exposure[inst_offset[k] : inst_offset[k + 1]] = np.log(float(seen_weight.sum()))
    instance_type = np.concatenate([r.instances.type_index for r in kept]).astype(np.int64)
    instance_room = np.concatenate(
        [np.full(len(r.instances), k, dtype=np.int64) for k, r in enumerate(kept)]
    )
    phi_all = np.concatenate(columns)
    w_all = np.concatenate(col_weight)
    inst_all = np.concatenate(col_instance)
    order = np.lexsort((inst_all, instance_type[inst_all]))
    inst_sorted = inst_all[order]
    types_sorted = instance_type[inst_sorted]
    bounds = np.concatenate([[0], np.cumsum(np.bincount(types_sorted, minlength=N_TYPES))])
    type_cols = tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(bounds))
    runs, run_instance = [], []
    for cols in type_cols:
        inst = inst_sorted[cols]
        starts = np.flatnonzero(np.r_[True, inst[1:] != inst[:-1]]) if len(inst) else inst
        runs.append(starts.astype(np.int64))
        run_instance.append(inst[starts].astype(np.int64) if len(inst) else inst)
    return ExposureSet(
        data=data,
        waypoint_room=waypoint_room,
        instance_room=instance_room,
        n_rooms=len(kept),
        design=np.ascontiguousarray(phi_all[order].T),
        weight=w_all[order],
        type_cols=type_cols,
        runs=tuple(runs),
        run_instance=tuple(run_instance),
        log_room_exposure=log_room_exposure,
        room_weight=np.bincount(waypoint_room, weights=data.weights, minlength=len(kept)).astype(
            float
        ),
    )


def log_sum_by_runs(
    log_values: FloatArray, weight: FloatArray, runs: IntArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """log Σ w exp(v) over consecutive runs of ``log_values`` (Q,) starting at ``runs`` (K,),
    weights ``weight`` (Q,), shifted per run so no exp overflows; with each value's shifted
    weighted exp (Q,) and each run's sum of them (K,), for gradients."""
    peak = np.maximum.reduceat(log_values, runs)
    lengths = np.diff(np.r_[runs, len(log_values)])
    scaled = weight * np.exp(log_values - np.repeat(peak, lengths))
    sums = np.add.reduceat(scaled, runs)
    with np.errstate(divide="ignore"):
        return np.asarray(peak + np.log(sums), dtype=float), scaled, sums


def _log_masses_of_type(x: ExposureSet, a: int, theta_a: FloatArray) -> FloatArray:
    """log Z_i of type a's instances, in ``x.run_instance[a]`` order: log of the exposure-weighted
    mean of Ψ_i over the room's labelled waypoints."""
    cols = x.type_cols[a]
    if cols.stop == cols.start:
        return np.zeros(0)
    log_sums, _, _ = log_sum_by_runs(theta_a @ x.design[:, cols], x.weight[cols], x.runs[a])
    return np.asarray(log_sums - x.log_room_exposure[x.run_instance[a]], dtype=float)


def _room_masses_of_type(x: ExposureSet, a: int, theta_a: FloatArray) -> FloatArray:
    """Σ_i Z_i over each room's instances of type a, shape (rooms,)."""
    if not len(x.run_instance[a]):
        return np.zeros(x.n_rooms)
    z = np.exp(_log_masses_of_type(x, a, theta_a))
    rooms = x.instance_room[x.run_instance[a]]
    return np.bincount(rooms, weights=z, minlength=x.n_rooms).astype(float)


def room_masses(x: ExposureSet, p: AffordanceParams) -> FloatArray:
    """Σ_i Z_i(θ) over each room's instances of each type, shape (rooms, 7)."""
    theta = natural_params(p)
    return np.stack([_room_masses_of_type(x, a, theta[a]) for a in range(N_TYPES)], axis=1)


def rated(x: ExposureSet, p: AffordanceParams) -> TrainingSet:
    """``x.data`` with the exposure masses as its room normalisers (for the paper's E-step)."""
    return replace(x.data, count_rows=room_masses(x, p), count_row=x.waypoint_room)


def log_likelihood(x: ExposureSet, p: AffordanceParams) -> float:
    """Σ_w log p(t_w): the bad waypoints' log-likelihood under the exposure-normalised mixture."""
    return e_step(rated(x, p), p)[1]


def log_posterior(x: ExposureSet, p: AffordanceParams, prior: Prior) -> float:
    """The objective the fit climbs: :func:`log_likelihood` plus log p(θ)."""
    return log_likelihood(x, p) + log_prior(p, prior)


# ---- the M-step of one type ---------------------------------------------------------

_CLOSE = ("mu_h", "kappa_h", "g", "s2")
_FAR = ("mu_h", "kappa_h", "mu_o", "kappa_o", "alpha", "beta")
_LOG = frozenset({"kappa_h", "kappa_o", "s2", "alpha", "beta", "s2_lat"})


def _names(a: int, p: AffordanceParams) -> tuple[str, ...]:
    if not AT_A_DISTANCE[a]:
        return _CLOSE
    return (*_FAR, "s2_lat") if p.corridor else _FAR


def _pack(p: AffordanceParams, a: int) -> FloatArray:
    return np.array(
        [np.log(getattr(p, n)[a]) if n in _LOG else getattr(p, n)[a] for n in _names(a, p)]
    )


def _unpack(vector: FloatArray, p: AffordanceParams, a: int) -> AffordanceParams:
    changes = {}
    for n, v in zip(_names(a, p), vector, strict=True):
        arr = getattr(p, n).copy()
        arr[a] = np.exp(v) if n in _LOG else v
        changes[n] = arr
    return replace(p, **changes)


def _bounds(a: int, p: AffordanceParams, config: EMConfig) -> list[tuple[float, float]]:
    log_floor = float(np.log(config.variance_floor))
    box = {
        "mu_h": (-4 * np.pi, 4 * np.pi),
        "mu_o": (-4 * np.pi, 4 * np.pi),
        "kappa_h": (LOG_KAPPA_MIN, float(np.log(config.kappa_max))),
        "kappa_o": (LOG_KAPPA_MIN, float(np.log(config.kappa_max))),
        "g": (0.0, G_MAX_M),
        "s2": (log_floor, float(np.log(S2_MAX_M2))),
        "s2_lat": (log_floor, float(np.log(S2_MAX_M2))),
        "alpha": LOG_SHAPE_RANGE,
        "beta": LOG_SHAPE_RANGE,
    }
    return [box[n] for n in _names(a, p)]


#: Step of the central differences of θ_a(v): only the closed-form map from the packed
#: parameters to the natural ones is differenced, never the data.
JACOBIAN_STEP = 1e-6


def _natural_row(v: FloatArray, base: AffordanceParams, a: int) -> FloatArray:
    return np.asarray(natural_params(_unpack(v, base, a))[a], dtype=float)


def type_objective(
    x: ExposureSet,
    a: int,
    v: FloatArray,
    base: AffordanceParams,
    stats_a: FloatArray,
    rest: FloatArray,
) -> tuple[float, FloatArray]:
    """Type a's part of the expected log posterior at packed parameters ``v``, and its gradient.

    Q_a = (S_a + pseudo_a) · θ_a - Σ_r W_r log(rest_r + η_a Σ_{i∈r} Z_i), with ``stats_a``
    (10,) the responsibilities' statistics plus the prior's pseudo-waypoints, ``rest``
    (rooms,) every other component's part of each room's normaliser, W_r each room's bad
    waypoints' weight. dQ/dθ_a takes one pass over the exposure
    (dZ_i/dθ = mean of Ψ_i φ); dθ_a/dv, a closed form of a few numbers, is differenced.
    """
    theta = _natural_row(v, base, a)
    eta_a = float(base.eta[a])
    cols = x.type_cols[a]
    design = x.design[:, cols]
    runs = x.runs[a]
    instance = x.run_instance[a]
    log_sums, scaled, sums = log_sum_by_runs(theta @ design, x.weight[cols], runs)
    lengths = np.diff(np.r_[runs, design.shape[1]])
    z = np.exp(log_sums - x.log_room_exposure[instance])
    rooms = x.instance_room[instance]
    room_weight = x.room_weight
    normaliser = rest + eta_a * np.bincount(rooms, weights=z, minlength=x.n_rooms)
    with np.errstate(divide="ignore"):
        value = float(stats_a @ theta - room_weight @ np.log(normaliser))
    per_instance = room_weight[rooms] * eta_a / normaliser[rooms] * z / sums
    gradient_theta = stats_a - design @ (scaled * np.repeat(per_instance, lengths))
    jacobian = np.empty((len(theta), len(v)))
    for k in range(len(v)):
        step = np.zeros(len(v))
        step[k] = JACOBIAN_STEP
        jacobian[:, k] = (_natural_row(v + step, base, a) - _natural_row(v - step, base, a)) / (
            2 * JACOBIAN_STEP
        )
    return value, gradient_theta @ jacobian


def _wrap(p: AffordanceParams) -> AffordanceParams:
    """Angles back to (-π, π]."""
    return replace(p, mu_h=np.angle(np.exp(1j * p.mu_h)), mu_o=np.angle(np.exp(1j * p.mu_o)))


def m_step(
    x: ExposureSet, resp: FloatArray, old: AffordanceParams, config: EMConfig
) -> tuple[AffordanceParams, int]:
    """New parameters from the responsibilities ``resp`` (P,), and how many updates were refused."""
    data = x.data
    refused = 0

    def accept(q_new: float, q_old: float) -> bool:
        nonlocal refused
        if q_new >= q_old - Q_RTOL * max(1.0, abs(q_old)):
            return True
        refused += 1
        return False

    data_stats = sufficient_statistics(data, resp)
    stats = data_stats + pseudo_statistics(config.prior)
    new = old.copy()
    masses = room_masses(x, new)
    eta0 = float(new.eta0[0])
    for a in range(N_TYPES):
        if data_stats[a, ONE] < MIN_TYPE_WEIGHT or not len(x.run_instance[a]):
            continue
        rest = masses @ new.eta - new.eta[a] * masses[:, a] + eta0

        def negative(
            v: FloatArray, a: int = a, rest: FloatArray = rest, base: AffordanceParams = new
        ) -> tuple[float, FloatArray]:
            value, gradient = type_objective(x, a, v, base, stats[a], rest)
            return -value, -gradient

        start = _pack(new, a)
        found = minimize(
            negative, start, jac=True, method="L-BFGS-B", bounds=_bounds(a, new, config)
        )
        if accept(-float(found.fun), -negative(start)[0]):
            new = _unpack(np.asarray(found.x), new, a)
            masses[:, a] = _room_masses_of_type(x, a, natural_params(new)[a])
    new = _wrap(new)
    # The paper's share, where the fixed point starts, assumes masses of 1; exposure masses
    # are far from it, so it takes more steps to get past the old η.
    steps = replace(config, eta_steps=max(config.eta_steps, ETA_STEPS))
    update_priors(rated(x, new), data_stats, old, new, steps, accept)
    return new, refused


def fit(x: ExposureSet, init: AffordanceParams, config: EMConfig | None = None) -> FitResult:
    """The exposure-normalised EM from ``init`` (for example the paper's fit of the same
    waypoints); ``config``'s prior, floors and iteration cap apply, and its tolerance or
    :data:`EXPOSURE_TOL`, whichever is larger. Warns (:class:`ConvergenceWarning`) when the
    cap stops it."""
    config = config or EMConfig()
    tol = max(config.tol, EXPOSURE_TOL)
    began = time.perf_counter()
    params = init.copy()
    objective = log_posterior(x, params, config.prior)
    n = x.data.n_waypoints
    trace = [objective / n]
    refused = 0
    converged = False
    n_iter = 0
    with threadpool_limits(REFIT_BLAS_THREADS, user_api="blas"):
        for n_iter in range(1, config.max_iter + 1):  # noqa: B007 - n_iter is reported
            resp, _ = e_step(rated(x, params), params)
            params, refused_now = m_step(x, resp, params, config)
            refused += refused_now
            trace.append(log_posterior(x, params, config.prior) / n)
            if abs(trace[-1] - trace[-2]) < tol:
                converged = True
                break
    if not converged:
        warnings.warn(
            f"the exposure-normalised EM did not converge in {config.max_iter} iterations "
            f"(last gain {trace[-1] - trace[-2]:.2e} per waypoint, tol {tol})",
            ConvergenceWarning,
            stacklevel=2,
        )
    return FitResult(
        params=params.replace(exposure=np.ones(1)),
        trace=trace,
        n_iter=n_iter,
        converged=converged,
        n_waypoints=n,
        n_pairs=len(x.data.pairs),
        n_dropped=x.data.n_dropped,
        seconds=time.perf_counter() - began,
        safeguarded=refused,
    )
