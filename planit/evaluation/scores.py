"""Ground-truth trajectory scores from labels (PLANIT_MODEL.md, "Trajectory cost and ground truth").

One annotator's score of a trajectory is the minimum over their segments
(bad 1, neutral 3, good 5): a trajectory with one bad moment is bad. Several
annotators' scores are aggregated by the median (default), the paper's minimum,
or a reliability-weighted mean.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from planit.segments import Segment, trajectory_score

Aggregate = Literal["median", "min", "reliability"]


def annotator_score(segments: Sequence[Segment]) -> int:
    """The score one annotator gave a trajectory: the minimum of their segments' scores."""
    return trajectory_score(segments)


def aggregate_scores(
    scores: Sequence[float],
    how: Aggregate = "median",
    reliabilities: Sequence[float] | None = None,
) -> float:
    """Several annotators' scores of one trajectory as one number.

    ``reliability`` weights each score by its annotator's reliability in [0, 1]
    (unknown reliabilities count as 0.5; all-zero weights fall back to the mean).
    """
    if not scores:
        raise ValueError("no scores to aggregate")
    s = np.asarray(scores, dtype=float)
    if how == "median":
        return float(np.median(s))
    if how == "min":
        return float(s.min())
    if reliabilities is None or len(reliabilities) != len(s):
        raise ValueError("reliability aggregation needs one reliability per score")
    w = np.nan_to_num(np.asarray(reliabilities, dtype=float), nan=0.5)
    return float((w * s).sum() / w.sum()) if w.sum() > 0 else float(s.mean())
