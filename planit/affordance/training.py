"""From labelled segments to EM's training set (PLANIT_MODEL.md, "Training data").

:func:`segment_waypoints` takes k waypoints from a bad segment;
:func:`training_set` pairs every such waypoint with every activity instance of
its room and lays the pairs out for :mod:`planit.affordance.em`.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planit.affordance.densities import FloatArray
from planit.affordance.design import design_matrix
from planit.affordance.features import Instances, IntArray, PairFeatures, grid_features
from planit.affordance.params import N_TYPES

#: Default k: waypoints taken from each bad segment.
WAYPOINTS_PER_SEGMENT = 10


def segment_waypoints(
    waypoints: FloatArray, start_s: float, end_s: float, k: int = WAYPOINTS_PER_SEGMENT
) -> FloatArray:
    """Positions (n, 2), n <= k, of the waypoints ``[x, y, theta, t]`` timed in [start_s, end_s).

    When more than ``k`` fall in the segment, ``k`` evenly spaced ones (the
    first and the last included).
    """
    w = np.asarray(waypoints, dtype=float)
    inside = w[(w[:, 3] >= start_s) & (w[:, 3] < end_s), :2]
    if len(inside) > k:
        inside = inside[np.linspace(0, len(inside) - 1, k).round().astype(int)]
    return np.asarray(inside, dtype=float)


class NothingToLearn(ValueError):
    """No labelled waypoint that any parameters could explain: there is nothing to fit."""


@dataclass(frozen=True)
class Block:
    """Waypoints ``first_waypoint …`` (``n_waypoints`` of them), each with ``n_instances`` pairs,
    stored from pair ``first_pair`` on, instance by instance."""

    first_pair: int
    first_waypoint: int
    n_waypoints: int
    n_instances: int

    @property
    def pairs(self) -> slice:
        """The block's pairs; ``[pairs].reshape(n_instances, n_waypoints)``."""
        return slice(self.first_pair, self.first_pair + self.n_waypoints * self.n_instances)

    @property
    def waypoints(self) -> slice:
        return slice(self.first_waypoint, self.first_waypoint + self.n_waypoints)


@dataclass(frozen=True)
class TrainingSet:
    """Labelled waypoints W, each paired with every activity instance of its room (P pairs).

    Waypoints with the same number of instances are stored side by side
    (``blocks``), their pairs instance by instance, so per-waypoint sums are
    reshapes, not scatters; ``pairs``, ``waypoint`` and ``valid`` (P,) are in that order (an
    invalid pair can never be explained and gets no responsibility). Their
    design matrix (:mod:`planit.affordance.design`) is stored transposed and by
    type instead, so each type's products with its parameters are contiguous. ``type_counts`` (W, 7)
    counts the instances of each type in the waypoint's room, for the priors,
    stored once per distinct room (``count_rows``).
    """

    pairs: PairFeatures
    waypoint: IntArray
    valid: NDArray[np.bool_]
    #: The invalid pairs' indices.
    invalid: IntArray
    blocks: tuple[Block, ...]
    #: The pairs' features, transposed (9, P) and sorted by type: columns ``type_rows[a]``
    #: are type a's, column j is pair ``by_type[j]``, and pair i is column ``row_of_pair[i]``.
    design: FloatArray
    type_rows: tuple[slice, ...]
    by_type: IntArray
    row_of_pair: IntArray
    #: The distinct per-room instance counts by type (R, 7), and each waypoint's row (W,).
    count_rows: FloatArray
    count_row: IntArray
    #: Waypoints left out because no pair of theirs can be explained.
    n_dropped: int = 0
    #: log of the room's floor area (W,), for the optional uniform background component.
    log_area: FloatArray | None = None
    #: Weight of each waypoint (W,), e.g. its annotator's reliability; None: all 1.
    weight: FloatArray | None = None
    #: Where each stored pair was in the pairs given to :func:`assemble` (P,); None when the
    #: order is unchanged. Lets a caller carry per-pair facts (e.g. the instance) along.
    source: IntArray | None = None

    @property
    def n_waypoints(self) -> int:
        return len(self.count_row)

    @property
    def type_counts(self) -> FloatArray:
        """The instances of each type in each waypoint's room (W, 7)."""
        return self.count_rows[self.count_row]

    @property
    def weights(self) -> FloatArray:
        """Each waypoint's weight (W,)."""
        return np.ones(self.n_waypoints) if self.weight is None else self.weight

    @property
    def pair_source(self) -> IntArray:
        """Each stored pair's index among the pairs given to :func:`assemble` (P,)."""
        return np.arange(len(self.waypoint)) if self.source is None else self.source


def assemble(
    pairs: PairFeatures,
    waypoint: IntArray,
    type_counts: FloatArray,
    *,
    log_area: FloatArray | None = None,
    weight: FloatArray | None = None,
    n_dropped: int = 0,
) -> TrainingSet:
    """A training set from pairs grouped by waypoint (``waypoint`` (P,) non-decreasing, 0 … W-1).

    ``type_counts`` (W, 7), ``log_area`` and ``weight`` (W,) are per waypoint.
    Waypoints without any explainable pair are dropped (added to ``n_dropped``,
    the waypoints the caller left out already); raises :class:`NothingToLearn` when none is left.
    """
    design, valid = design_matrix(pairs)
    n = len(type_counts)
    n_pairs = np.bincount(waypoint, minlength=n)
    keep = np.bincount(waypoint, weights=valid, minlength=n) > 0
    if not keep.any():
        raise NothingToLearn(
            f"none of the {n} labelled waypoints can be explained by any activity "
            "(each lies beyond the ends of every human-target edge of its room)"
        )
    kept = np.flatnonzero(keep)
    order = kept[np.argsort(n_pairs[kept], kind="stable")]
    counts = n_pairs[order]
    first = np.concatenate([[0], np.cumsum(n_pairs)[:-1]])[order]
    edges = np.flatnonzero(np.r_[True, counts[1:] != counts[:-1], True])
    blocks: list[Block] = []
    take: list[IntArray] = []
    new_waypoint: list[IntArray] = []
    for a, b in itertools.pairwise(edges):
        m = int(counts[a])
        blocks.append(Block(sum(len(t) for t in take), int(a), int(b - a), m))
        # Instance-major inside a block: row i of the (m, n) reshape is every waypoint's
        # i-th pair, so reductions over a waypoint's pairs run along contiguous rows.
        take.append((first[a:b][None, :] + np.arange(m)[:, None]).ravel())
        new_waypoint.append(np.tile(np.arange(a, b, dtype=np.int64), m))
    index = np.concatenate(take).astype(np.int64)
    identity = len(index) == len(pairs) and bool(np.array_equal(index, np.arange(len(index))))
    types = pairs.type_index[index]
    by_type = np.argsort(types, kind="stable").astype(np.int64)
    row_of_pair = np.empty_like(by_type)
    row_of_pair[by_type] = np.arange(len(by_type))
    bounds = np.concatenate([[0], np.cumsum(np.bincount(types, minlength=N_TYPES))])
    room_counts, room_of = np.unique(type_counts[order], axis=0, return_inverse=True)
    valid = valid if identity else valid[index]
    return TrainingSet(
        pairs=pairs if identity else pairs.take(index),
        waypoint=np.concatenate(new_waypoint),
        valid=valid,
        invalid=np.flatnonzero(~valid),
        blocks=tuple(blocks),
        design=np.ascontiguousarray(design[index[by_type]].T),
        type_rows=tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)),
        by_type=by_type,
        row_of_pair=row_of_pair,
        count_rows=room_counts,
        count_row=room_of.ravel().astype(np.int64),
        n_dropped=n_dropped + n - len(order),
        log_area=None if log_area is None else log_area[order],
        weight=None if weight is None else weight[order],
        source=None if identity else index,
    )


def training_set(
    rooms: Sequence[tuple[FloatArray, Instances]],
    *,
    areas: Sequence[float] | None = None,
    weights: Sequence[FloatArray] | None = None,
) -> TrainingSet:
    """Pairs of every labelled waypoint (N_r, 2) with every instance of its room.

    ``areas`` (m², one per room) enable the background component; ``weights``
    (one array (N_r,) per room) weight each waypoint in the fit. Raises
    :class:`NothingToLearn` when no waypoint can be explained.
    """
    features: list[PairFeatures] = []
    waypoint: list[IntArray] = []
    counts: list[FloatArray] = []
    log_area: list[FloatArray] = []
    weight: list[FloatArray] = []
    offset = skipped = 0
    for r, (points, instances) in enumerate(rooms):
        n, m = len(points), len(instances)
        if m == 0:
            skipped += n  # a room without activities explains nothing
            continue
        if n == 0:
            continue
        features.append(grid_features(np.asarray(points, dtype=float), instances))
        waypoint.append(offset + np.repeat(np.arange(n, dtype=np.int64), m))
        per_room = np.bincount(instances.type_index, minlength=N_TYPES).astype(float)
        counts.append(np.tile(per_room, (n, 1)))
        log_area.append(np.full(n, np.log(areas[r]) if areas is not None else 0.0))
        weight.append(np.asarray(weights[r], dtype=float) if weights is not None else np.ones(n))
        offset += n
    if not features:
        raise NothingToLearn("no labelled waypoint lies in a room with an activity")
    return assemble(
        concat_pairs(features),
        np.concatenate(waypoint),
        np.concatenate(counts),
        log_area=np.concatenate(log_area) if areas is not None else None,
        weight=np.concatenate(weight) if weights is not None else None,
        n_dropped=skipped,
    )


def concat_pairs(parts: Sequence[PairFeatures]) -> PairFeatures:
    """The pairs of ``parts`` one after the other."""
    return PairFeatures(
        np.concatenate([p.type_index for p in parts]),
        np.concatenate([p.xh for p in parts]),
        np.concatenate([p.xo for p in parts]),
        np.concatenate([p.dbar for p in parts]),
        np.concatenate([p.r for p in parts]),
        np.concatenate([p.lateral for p in parts]),
    )
