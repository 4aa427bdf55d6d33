"""How much to trust each annotator: agreement with the others, and the weights learning uses.

One annotator's score of a trajectory is the minimum over their segments
(bad 1, neutral 3, good 5; :func:`planit.evaluation.scores.annotator_score`).

- *Agreement with the others*: for every trajectory an annotator labelled
  alongside others, ``1 - |their score - the others' aggregate| / 4`` (scores
  run 1 to 5, so a full 4 points off is 0), averaged over those trajectories.
  "The others" are the trajectory's other labels (the median of their scores by
  default). An annotator who never labelled alongside anyone has no agreement.
- *Learning weights*: gold agreement where the annotator has gold scores,
  agreement with the others otherwise, :data:`DEFAULT_WEIGHT` if neither.

The service (``app.services.annotator_stats``, ``app.services.learning`` with
``PLANIT_LEARN_RELIABILITY_WEIGHTS``) and the evaluation's "reliability weights"
variant (:mod:`planit.evaluation.protocol`) both call these, so the report
measures what the service does.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping, Sequence
from typing import TypeVar

import numpy as np

from planit.evaluation.scores import Aggregate, aggregate_scores

A = TypeVar("A", bound=Hashable)

#: Weight of an annotator with neither gold scores nor a shared trajectory.
DEFAULT_WEIGHT = 0.5
#: Largest gap between two scores (5 - 1).
SCORE_RANGE = 4.0


def agreement_with_others(
    trajectories: Iterable[Sequence[tuple[A, float]]], how: Aggregate = "median"
) -> dict[A, float]:
    """Each annotator's mean agreement with the others, in [0, 1].

    ``trajectories``: per trajectory, its labels as ``(annotator, score)`` pairs
    (scores 1..5). For each label of a trajectory with at least one other label:
    ``1 - |score - aggregate(the other labels' scores)| / 4``; an annotator's
    value is the mean over their labels. Annotators who never labelled alongside
    anyone are absent from the result.
    """
    agreement: dict[A, list[float]] = {}
    for labels in trajectories:
        if len(labels) < 2:
            continue
        for i, (annotator, score) in enumerate(labels):
            others = [s for j, (_, s) in enumerate(labels) if j != i]
            gap = abs(score - aggregate_scores(others, how)) / SCORE_RANGE
            agreement.setdefault(annotator, []).append(1.0 - gap)
    return {a: float(np.mean(v)) for a, v in agreement.items()}


def learning_weights(
    gold: Mapping[A, float | None], others: Mapping[A, float], default: float = DEFAULT_WEIGHT
) -> dict[A, float]:
    """The weight of each annotator named in ``gold`` or ``others``.

    ``gold``: agreement with the gold tasks (None: no gold scored yet);
    ``others``: :func:`agreement_with_others`. Gold wins where there is one,
    then agreement with the others, then ``default``. An annotator named in
    neither mapping is not in the result: the caller gives them ``default``.
    """
    weights: dict[A, float] = {}
    for annotator in [*gold, *others]:
        mine = gold.get(annotator)
        weights[annotator] = float(mine) if mine is not None else others.get(annotator, default)
    return weights
