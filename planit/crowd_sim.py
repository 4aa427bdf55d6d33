"""A simulated crowd: annotators who judge trajectories under "true" preferences.

An annotator watches a trajectory, that is, evaluates the true cost map
c(t | E) at its waypoints, and marks the stretches where the cost is high as
bad, clearly low as good, and the rest neutral. Thresholds are given as costs
(``bad_above``, ``good_below``); :func:`thresholds` derives them from quantiles
of the costs of the trajectories being judged. Each annotator has their own
noise: a segment's label is replaced by another with probability ``noise``,
segment edges move by a Gaussian of ``boundary_sd_s`` seconds, and a spammer
ignores the video and answers at random.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planit.affordance.densities import FloatArray
from planit.affordance.features import Instances
from planit.affordance.model import cost_map
from planit.affordance.params import AffordanceParams
from planit.segments import LABELS, Segment


@dataclass(frozen=True)
class SimulatedAnnotator:
    id: str
    noise: float = 0.0
    boundary_sd_s: float = 0.2
    spammer: bool = False


def make_crowd(
    n: int, *, noise: float, spammers: float, rng: np.random.Generator, prefix: str = "sim"
) -> list[SimulatedAnnotator]:
    """``n`` annotators; a share ``spammers`` of them (rounded) answer at random."""
    n_spam = round(n * spammers)
    spam = set(rng.choice(n, size=n_spam, replace=False).tolist()) if n_spam else set()
    return [SimulatedAnnotator(f"{prefix}-{i:04d}", noise, 0.2, i in spam) for i in range(n)]


def waypoint_costs(
    waypoints: FloatArray, instances: Instances, truth: AffordanceParams
) -> FloatArray:
    """True cost c(t | E) at each waypoint ``[x, y, theta, t]`` (T, 4); shape (T,)."""
    return cost_map(np.asarray(waypoints, dtype=float)[:, :2], instances, truth)


def thresholds(
    costs: Sequence[FloatArray], *, bad_share: float = 0.2, good_share: float = 0.4
) -> tuple[float, float]:
    """(bad_above, good_below): the top ``bad_share`` of the costs are bad, the lowest
    ``good_share`` good."""
    every = np.concatenate([np.asarray(c, dtype=float) for c in costs])
    return float(np.quantile(every, 1.0 - bad_share)), float(np.quantile(every, good_share))


def _runs(levels: list[str]) -> list[tuple[int, int, str]]:
    """Maximal runs ``(first, last + 1, level)`` of equal consecutive entries."""
    runs: list[tuple[int, int, str]] = []
    start = 0
    for i in range(1, len(levels) + 1):
        if i == len(levels) or levels[i] != levels[start]:
            runs.append((start, i, levels[start]))
            start = i
    return runs


def judge(
    waypoints: FloatArray,
    costs: FloatArray,
    annotator: SimulatedAnnotator,
    *,
    bad_above: float,
    good_below: float,
    duration_s: float,
    fps: float,
    rng: np.random.Generator,
) -> list[Segment]:
    """The segments ``annotator`` marks on a trajectory with ``costs`` at its waypoints.

    Segment edges fall midway between waypoints, moved by the annotator's
    sloppiness, and land on frame boundaries ``k / fps`` in [0, duration_s], as
    the labeling page would send them; segments come back in time order,
    non-overlapping, each at least one frame long.
    """

    def frame(t: float) -> int:
        return int(np.clip(round(t * fps), 0, int(duration_s * fps)))

    times = np.asarray(waypoints, dtype=float)[:, 3]
    last = frame(duration_s)
    if annotator.spammer:
        cuts = np.unique(
            [frame(t) for t in rng.uniform(0.0, duration_s, int(rng.integers(1, 4)) * 2)]
        )
        return [
            Segment(a / fps, b / fps, str(rng.choice(LABELS)))
            for a, b in zip(cuts[::2], cuts[1::2], strict=False)
            if b > a
        ] or [Segment(0.0, last / fps, str(rng.choice(LABELS)))]
    levels = ["bad" if c >= bad_above else "good" if c <= good_below else "neutral" for c in costs]
    mids = np.concatenate([[0.0], (times[1:] + times[:-1]) / 2.0, [duration_s]])
    segments: list[Segment] = []
    previous_end = 0
    for begin, stop, level in _runs(levels):
        start = frame(mids[begin] + rng.normal(0.0, annotator.boundary_sd_s)) if begin else 0
        end = frame(mids[stop] + rng.normal(0.0, annotator.boundary_sd_s))
        start, end = max(start, previous_end), min(end, last)
        label = level
        if rng.uniform() < annotator.noise:
            label = str(rng.choice([x for x in LABELS if x != level]))
        if end > start:
            segments.append(Segment(start / fps, end / fps, label))
            previous_end = end
    return segments or [Segment(0.0, last / fps, levels[0])]
