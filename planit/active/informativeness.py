"""How much a label of each candidate trajectory would teach the model (docs/active.md).

Two scores, both higher for a more informative trajectory:

- :func:`committee_disagreement`: M committee members are fitted by EM on
  bootstrap resamples of the training data, each warm-started from the fitted
  parameters with a few iterations and one start. A candidate's disagreement is
  the standard deviation over the members of its normalised cost rank within
  its room (:func:`within_room_ranks`, the ranking that the misclassification
  metric judges). The bootstrap unit is the *room*: the k waypoints of a
  segment, and the segments of one room, share the room's instances and are
  strongly correlated, so resampling waypoints would understate what the model
  does not know; and held-out rooms are what evaluation generalises to. With
  fewer than :data:`MIN_BOOTSTRAP_ROOMS` rooms, the waypoints are resampled
  within each room instead.
- :func:`coverage`: how close a candidate passes to activity instances whose
  type and room have few labels, c(T) = max_i exp(-d_i(T)² / 2L²) u_i with
  u_i = (1/√(1 + n_type(i)) + 1/√(1 + n_room)) / 2, d_i(T) the closest approach of
  T's waypoints to instance i's human-target segment, n_type the labelled
  waypoints the fit attributes to the type and n_room those of the room.

A committee cannot disagree about what no member has seen: a type without
labels keeps its floored prior in every member. :func:`informativeness` with
method ``committee`` therefore adds ``scarcity_weight`` times the coverage term:
score = D(T) + λ c(T).

:func:`bands` turns scores into quantile bands, 0 the most informative.
Pure functions; every random draw comes from the ``rng`` passed in.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.stats import rankdata

from planit.affordance.densities import FloatArray
from planit.affordance.design import ONE
from planit.affordance.em import (
    ConvergenceWarning,
    EMConfig,
    NothingToLearn,
    e_step,
    fit,
    sufficient_statistics,
    training_set,
)
from planit.affordance.features import Instances
from planit.affordance.model import cost_map
from planit.affordance.params import AffordanceParams
from planit.evaluation.learned import PRODUCT_EPS, Aggregation, activity_to_background

Method = Literal["committee", "coverage"]
METHODS: tuple[Method, ...] = ("committee", "coverage")
#: Labelled waypoints of one room, as :func:`planit.affordance.em.training_set` takes them.
TrainingRoom = tuple[FloatArray, Instances]

#: Below this many labelled rooms the bootstrap resamples waypoints within rooms.
MIN_BOOTSTRAP_ROOMS = 5
#: λ: the weight of the coverage term in the committee's score (docs/active.md).
SCARCITY_WEIGHT = 0.5
#: L, metres: how far from an instance a waypoint still counts as passing it
#: (about a person's social zone, docs/environments.md).
COVERAGE_LENGTH_M = 1.0


@dataclass(frozen=True)
class CandidateRoom:
    """The candidate trajectories of one room."""

    instances: Instances
    #: Floor area, m² (the ``product`` aggregation's background).
    area: float
    #: Each trajectory's waypoints (T_j, >=2): x, y (then θ, t as stored; only x, y are read).
    paths: Sequence[FloatArray]
    #: Labelled (bad) waypoints of this room in the training data.
    n_labelled: float = 0.0


def _points(room: CandidateRoom) -> tuple[FloatArray, NDArray[np.intp]]:
    """All waypoints' x, y (N, 2) and where each path starts in them (n,)."""
    lengths = np.array([len(p) for p in room.paths], dtype=np.intp)
    if (lengths == 0).any():
        raise ValueError("a candidate trajectory has no waypoints")
    xy = np.concatenate([np.asarray(p, dtype=float)[:, :2] for p in room.paths])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.intp)
    return xy, starts


def path_costs(
    room: CandidateRoom, params: AffordanceParams, how: Aggregation = "max"
) -> FloatArray:
    """The cost of each of the room's paths (n,), as
    :func:`planit.evaluation.learned.trajectory_cost`, from one cost-map call."""
    if not room.paths:
        return np.zeros(0)
    xy, starts = _points(room)
    c = cost_map(xy, room.instances, params)
    if how == "max":
        return np.asarray(np.maximum.reduceat(c, starts), dtype=float)
    if how == "mean":
        lengths = np.diff(np.append(starts, len(c)))
        return np.asarray(np.add.reduceat(c, starts) / lengths, dtype=float)
    if how == "logsum":
        return np.asarray(np.add.reduceat(np.log(c + PRODUCT_EPS), starts), dtype=float)
    if len(room.instances) == 0:
        return np.zeros(len(room.paths))
    ratio = activity_to_background(c, room.instances, params, room.area)
    return np.asarray(np.add.reduceat(np.log1p(ratio), starts), dtype=float)


def within_room_ranks(costs: FloatArray) -> FloatArray:
    """Each cost's rank among ``costs`` (n,) scaled to [0, 1] (0 the cheapest; ties share
    their mean rank; a lone trajectory gets 0.5)."""
    n = len(costs)
    if n == 1:
        return np.array([0.5])
    return np.asarray((rankdata(costs, method="average") - 1.0) / max(n - 1, 1), dtype=float)


def _resample(
    rooms: Sequence[TrainingRoom],
    weights: Sequence[FloatArray] | None,
    rng: np.random.Generator,
) -> tuple[list[TrainingRoom], list[int], list[FloatArray]]:
    """One bootstrap resample: the rooms drawn (each once), their indices, and the waypoints'
    weights (multiplicity times the given weight)."""
    usable = [r for r, (points, inst) in enumerate(rooms) if len(points) and len(inst)]
    base = [
        np.ones(len(p)) if weights is None else np.asarray(weights[r])
        for r, (p, _) in enumerate(rooms)
    ]
    chosen: list[int] = []
    out: list[FloatArray] = []
    if len(usable) >= MIN_BOOTSTRAP_ROOMS:
        counts = rng.multinomial(len(usable), np.full(len(usable), 1.0 / len(usable)))
        for r, k in zip(usable, counts, strict=True):
            if k:
                chosen.append(r)
                out.append(k * base[r])
    else:
        for r in usable:
            n = len(rooms[r][0])
            counts = rng.multinomial(n, np.full(n, 1.0 / n)).astype(float)
            chosen.append(r)
            out.append(counts * base[r])
    return [rooms[r] for r in chosen], chosen, out


def committee_params(
    training: Sequence[TrainingRoom],
    params: AffordanceParams,
    rng: np.random.Generator,
    config: EMConfig,
    *,
    areas: Sequence[float] | None = None,
    weights: Sequence[FloatArray] | None = None,
    n_members: int = 4,
    member_iter: int = 5,
) -> list[AffordanceParams]:
    """The committee: ``n_members`` EM fits on bootstrap resamples of ``training`` (the module
    docstring), each one start warm from ``params`` and at most ``member_iter`` iterations."""
    member_config = replace(config, n_restarts=1, max_iter=member_iter, nearest_start=False)
    members = []
    for _ in range(n_members):
        drawn, index, drawn_weights = _resample(training, weights, rng)
        # Waypoints drawn zero times (the within-room bootstrap) weigh nothing: leave them out.
        kept = [w > 0 for w in drawn_weights]
        rooms = [(p[k], inst) for (p, inst), k in zip(drawn, kept, strict=True)]
        try:
            data = training_set(
                rooms,
                areas=None if areas is None else [areas[r] for r in index],
                weights=[w[k] for w, k in zip(drawn_weights, kept, strict=True)],
            )
        except NothingToLearn:
            members.append(params.copy())
            continue
        with warnings.catch_warnings():
            # Few iterations on purpose: a member need not converge, only move.
            warnings.simplefilter("ignore", ConvergenceWarning)
            members.append(fit(data, rng, member_config, init=params).params)
    return members


def rank_disagreement(
    members: Sequence[AffordanceParams], rooms: Sequence[CandidateRoom], how: Aggregation = "max"
) -> list[FloatArray]:
    """Per room, each path's standard deviation over ``members`` of its within-room
    normalised cost rank (n_r,)."""
    out = []
    for room in rooms:
        ranks = np.stack([within_room_ranks(path_costs(room, m, how)) for m in members])
        out.append(np.asarray(ranks.std(axis=0), dtype=float))
    return out


def type_label_counts(
    training: Sequence[TrainingRoom],
    params: AffordanceParams,
    *,
    areas: Sequence[float] | None = None,
    weights: Sequence[FloatArray] | None = None,
) -> FloatArray:
    """Labelled waypoints the fit attributes to each type (7,): the summed responsibilities."""
    try:
        data = training_set(training, areas=areas, weights=weights)
    except NothingToLearn:
        return np.zeros(len(params.eta))
    resp, _ = e_step(data, params)
    return np.asarray(sufficient_statistics(data, resp)[:, ONE], dtype=float)


def _segment_distance(xy: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance of each point (N, 2) to the segment a-b (N,)."""
    ab = b - a
    length2 = float(ab @ ab)
    t = np.zeros(len(xy)) if length2 == 0 else np.clip((xy - a) @ ab / length2, 0.0, 1.0)
    return np.asarray(np.hypot(*(xy - a - t[:, None] * ab).T), dtype=float)


def coverage(
    rooms: Sequence[CandidateRoom],
    type_counts: FloatArray,
    *,
    length_m: float = COVERAGE_LENGTH_M,
) -> list[FloatArray]:
    """Per room, each path's coverage term c(T) (n_r,) in [0, 1] (the module docstring);
    ``type_counts`` (7,) as :func:`type_label_counts`."""
    out = []
    for room in rooms:
        inst = room.instances
        if not room.paths or len(inst) == 0:
            out.append(np.zeros(len(room.paths)))
            continue
        xy, starts = _points(room)
        scarce_room = 1.0 / np.sqrt(1.0 + room.n_labelled)
        terms = np.empty((len(room.paths), len(inst)))
        for i, t in enumerate(inst.type_index):
            d = np.minimum.reduceat(_segment_distance(xy, inst.human[i], inst.target[i]), starts)
            u = 0.5 * (1.0 / np.sqrt(1.0 + type_counts[t]) + scarce_room)
            terms[:, i] = np.exp(-0.5 * (d / length_m) ** 2) * u
        out.append(np.asarray(terms.max(axis=1), dtype=float))
    return out


def informativeness(
    method: Method,
    training: Sequence[TrainingRoom],
    params: AffordanceParams,
    rooms: Sequence[CandidateRoom],
    rng: np.random.Generator,
    config: EMConfig,
    *,
    areas: Sequence[float] | None = None,
    weights: Sequence[FloatArray] | None = None,
    n_members: int = 4,
    member_iter: int = 5,
    scarcity_weight: float = SCARCITY_WEIGHT,
    how: Aggregation = "max",
) -> list[FloatArray]:
    """Per room, each candidate's score (n_r,) by ``method`` (the module docstring)."""
    counts = type_label_counts(training, params, areas=areas, weights=weights)
    scarcity = coverage(rooms, counts)
    if method == "coverage":
        return scarcity
    members = committee_params(
        training,
        params,
        rng,
        config,
        areas=areas,
        weights=weights,
        n_members=n_members,
        member_iter=member_iter,
    )
    disagreement = rank_disagreement(members, rooms, how)
    return [d + scarcity_weight * s for d, s in zip(disagreement, scarcity, strict=True)]


def bands(scores: FloatArray, n_bands: int) -> NDArray[np.int64]:
    """Quantile bands of ``scores`` (n,): 0 for the highest ``n / n_bands``, …, ``n_bands - 1``
    for the lowest. Equal scores are ordered by position, so bands have equal sizes (±1) and
    the same input gives the same bands; NaN counts as the lowest score."""
    if n_bands < 1:
        raise ValueError(f"n_bands must be at least 1, got {n_bands}")
    s = np.nan_to_num(np.asarray(scores, dtype=float), nan=-np.inf)
    n = len(s)
    order = np.lexsort((np.arange(n), -s))
    position = np.empty(n, dtype=np.int64)
    position[order] = np.arange(n)
    return position * n_bands // max(n, 1)
