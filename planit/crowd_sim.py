"""A simulated crowd: annotators who judge trajectories under a "true" preference.

An annotator watches a trajectory, that is, reads a preference's cost
(:mod:`planit.preferences`) at its waypoints, and marks the stretches where the
cost is high as bad, clearly low as good, the rest neutral. The population's
thresholds are quantiles of every judged waypoint's cost: the top
``BAD_SHARE`` = 20 % are bad, the lowest ``GOOD_SHARE`` = 40 % good
(:func:`thresholds`). A trajectory's *noise-free* score is the minimum over its
waypoints of their levels at those thresholds (bad 1, neutral 3, good 5;
:func:`noise_free_scores`): the truth a ranking is measured against.

Real annotators differ from it and from each other. Each
:class:`SimulatedAnnotator` carries their own

- thresholds: ``bad_shift`` and ``good_shift`` are added to the population's
  shares (a harsh annotator has a larger bad share);
- reaction delay ``delay_s``: every segment edge lands that much late;
- timing jitter: each edge moves by N(0, ``boundary_sd_s``);
- label flips: each segment's label is replaced by another with probability
  ``noise``;
- or is a ``spammer``, who marks random stretches with random labels.

:func:`make_crowd` draws them from :class:`Quirks` (defaults in the class;
:data:`NO_QUIRKS` gives every annotator the crowd's ``noise``, 0.2 s jitter and
nothing else, this simulator's behaviour before annotators had quirks).
Segments tile the video: consecutive segments share their edge, which lands on
a frame boundary; edges pushed past each other collapse, so a stretch shorter
than the jitter may go unmarked, as it would by a person.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planit.affordance.densities import FloatArray
from planit.affordance.features import Instances
from planit.affordance.model import cost_map
from planit.affordance.params import AffordanceParams
from planit.segments import LABEL_SCORE, LABELS, Segment

#: Share of all judged waypoints that the population calls bad (the costliest) and good.
BAD_SHARE = 0.2
GOOD_SHARE = 0.4
#: A personal share stays this far inside (0, 1), and good below bad.
SHARE_MARGIN = 0.01
#: Indices into LABELS.
BAD, NEUTRAL, GOOD = (LABELS.index(x) for x in ("bad", "neutral", "good"))
LEVEL_SCORES = np.array([LABEL_SCORE[x] for x in LABELS])

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class SimulatedAnnotator:
    id: str
    noise: float = 0.0
    boundary_sd_s: float = 0.2
    spammer: bool = False
    bad_shift: float = 0.0
    good_shift: float = 0.0
    delay_s: float = 0.0


@dataclass(frozen=True)
class Quirks:
    """How the annotators of one crowd differ (each one's values drawn by :func:`make_crowd`).

    ``threshold_sd``: SD of each personal share shift (bad and good, independent).
    ``boundary_sd_s``: the crowd's typical edge jitter, seconds. ``delay_mean_s``,
    ``delay_sd_s``: reaction delay, N(mean, SD) floored at 0; a visual reaction
    takes 0.2-0.3 s, finding the spot on the timeline a little more.
    ``spread``: each annotator's flip rate and jitter are the crowd's times a
    log-normal factor of mean 1 and this log-SD (careful and sloppy workers).
    """

    threshold_sd: float = 0.05
    boundary_sd_s: float = 0.2
    delay_mean_s: float = 0.3
    delay_sd_s: float = 0.1
    spread: float = 0.5


DEFAULT_QUIRKS = Quirks()
NO_QUIRKS = Quirks(threshold_sd=0.0, delay_mean_s=0.0, delay_sd_s=0.0, spread=0.0)


def _mean_one(rng: np.random.Generator, sigma: float, n: int) -> FloatArray:
    """``n`` log-normal factors with mean 1 and log-SD ``sigma``; (n,)."""
    return np.exp(rng.normal(-(sigma**2) / 2, sigma, n))


def make_crowd(
    n: int,
    *,
    noise: float,
    spammers: float,
    rng: np.random.Generator,
    prefix: str = "sim",
    quirks: Quirks = DEFAULT_QUIRKS,
) -> list[SimulatedAnnotator]:
    """``n`` annotators with flip rate ``noise`` on average and their own :class:`Quirks`;
    a share ``spammers`` of them (rounded) answer at random."""
    n_spam = round(n * spammers)
    spam = set(rng.choice(n, size=n_spam, replace=False).tolist()) if n_spam else set()
    flips = np.clip(noise * _mean_one(rng, quirks.spread, n), 0.0, 1.0)
    jitter = quirks.boundary_sd_s * _mean_one(rng, quirks.spread, n)
    shifts = rng.normal(0.0, quirks.threshold_sd, (n, 2))
    delays = np.maximum(rng.normal(quirks.delay_mean_s, quirks.delay_sd_s, n), 0.0)
    return [
        SimulatedAnnotator(
            f"{prefix}-{i:04d}",
            noise=float(flips[i]),
            boundary_sd_s=float(jitter[i]),
            spammer=i in spam,
            bad_shift=float(shifts[i, 0]),
            good_shift=float(shifts[i, 1]),
            delay_s=float(delays[i]),
        )
        for i in range(n)
    ]


def waypoint_costs(
    waypoints: FloatArray, instances: Instances, truth: AffordanceParams
) -> FloatArray:
    """The PlanIt cost c(t | E) with ``truth`` at waypoints ``[x, y, theta, t]`` (T, 4); (T,)."""
    return cost_map(np.asarray(waypoints, dtype=float)[:, :2], instances, truth)


def _pooled(costs: Sequence[FloatArray]) -> FloatArray:
    return np.concatenate([np.asarray(c, dtype=float) for c in costs])


def personal_thresholds(
    costs: Sequence[FloatArray],
    annotators: Sequence[SimulatedAnnotator],
    *,
    bad_share: float = BAD_SHARE,
    good_share: float = GOOD_SHARE,
) -> list[tuple[float, float]]:
    """(bad_above, good_below) of each annotator: quantiles of the pooled ``costs`` at the
    population's shares plus the annotator's shifts."""
    bad = np.clip(
        [bad_share + a.bad_shift for a in annotators], SHARE_MARGIN, 1.0 - 2 * SHARE_MARGIN
    )
    good = np.clip(
        [good_share + a.good_shift for a in annotators], SHARE_MARGIN, 1.0 - bad - SHARE_MARGIN
    )
    cuts = np.quantile(_pooled(costs), np.concatenate([1.0 - bad, good]))
    k = len(annotators)
    return [(float(cuts[i]), float(cuts[k + i])) for i in range(k)]


def thresholds(
    costs: Sequence[FloatArray], *, bad_share: float = BAD_SHARE, good_share: float = GOOD_SHARE
) -> tuple[float, float]:
    """The population's (bad_above, good_below): the top ``bad_share`` of the costs are bad,
    the lowest ``good_share`` good."""
    every = _pooled(costs)
    return float(np.quantile(every, 1.0 - bad_share)), float(np.quantile(every, good_share))


def levels(costs: FloatArray, *, bad_above: float, good_below: float) -> IntArray:
    """Each waypoint's level (T,) as an index into LABELS. Bad needs a cost above
    ``good_below`` too, so a pool that is mostly zeros does not make zero bad."""
    c = np.asarray(costs, dtype=float)
    bad = (c >= bad_above) & (c > good_below)
    return np.where(bad, BAD, np.where(c <= good_below, GOOD, NEUTRAL)).astype(np.int64)


def noise_free_scores(
    costs: Sequence[FloatArray], *, bad_share: float = BAD_SHARE, good_share: float = GOOD_SHARE
) -> IntArray:
    """Each trajectory's score (N,) with no annotator noise: the minimum over its waypoints
    of their levels' scores (bad 1, neutral 3, good 5) at the population's thresholds of
    these ``costs`` (one (T_i,) array per trajectory)."""
    bad_above, good_below = thresholds(costs, bad_share=bad_share, good_share=good_share)
    scores = LEVEL_SCORES[levels(_pooled(costs), bad_above=bad_above, good_below=good_below)]
    starts = np.cumsum([0] + [len(c) for c in costs[:-1]])
    return np.asarray(np.minimum.reduceat(scores, starts), dtype=np.int64)


def _spam(duration_s: float, fps: float, rng: np.random.Generator) -> list[Segment]:
    """One to three stretches at random places with random labels."""
    last = int(duration_s * fps)
    cuts = np.unique(
        np.clip(np.round(rng.uniform(0.0, duration_s, int(rng.integers(1, 4)) * 2) * fps), 0, last)
    ).astype(int)
    segments = [
        Segment(float(a / fps), float(b / fps), str(rng.choice(LABELS)))
        for a, b in zip(cuts[::2], cuts[1::2], strict=False)
        if b > a
    ]
    return segments or [Segment(0.0, last / fps, str(rng.choice(LABELS)))]


def _flipped(run_levels: IntArray, noise: float, rng: np.random.Generator) -> IntArray:
    """Each run's level, replaced by one of the two others with probability ``noise``."""
    flip = rng.uniform(size=len(run_levels)) < noise
    other = (run_levels + rng.integers(1, len(LABELS), size=len(run_levels))) % len(LABELS)
    return np.where(flip, other, run_levels)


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
    """The segments ``annotator`` marks on a trajectory with ``costs`` (T,) at its waypoints
    ``[x, y, theta, t]`` (T, 4), applying thresholds ``bad_above`` and ``good_below``.

    A run of waypoints of one level becomes one segment; the edge between two runs
    falls midway between their waypoints, late by ``delay_s``, moved by the
    jitter, on a frame boundary ``k / fps`` in [0, duration_s], as the labeling
    page would send it. Segments come back in time order, touching, each at
    least one frame long, adjacent ones with different labels.
    """
    if annotator.spammer:
        return _spam(duration_s, fps, rng)
    times = np.asarray(waypoints, dtype=float)[:, 3]
    level = levels(costs, bad_above=bad_above, good_below=good_below)
    change = np.flatnonzero(np.diff(level)) + 1  # first waypoint of each later run
    run_levels = _flipped(level[np.concatenate([[0], change])], annotator.noise, rng)
    edges_s = (times[change - 1] + times[change]) / 2.0 + annotator.delay_s
    edges_s = edges_s + rng.normal(0.0, annotator.boundary_sd_s, len(change))
    last = int(duration_s * fps)
    inner = np.maximum.accumulate(np.clip(np.round(edges_s * fps), 0, last).astype(np.int64))
    frames = np.concatenate([[0], inner, [last]])
    keep = np.flatnonzero(frames[1:] > frames[:-1])
    if not len(keep):
        return [Segment(0.0, last / fps, LABELS[int(run_levels[0])])]
    # Where a collapsed run leaves two runs of one label side by side, they merge.
    labels, starts, ends = run_levels[keep], frames[keep], frames[keep + 1]
    firsts = np.flatnonzero(np.concatenate([[True], labels[1:] != labels[:-1]]))
    lasts = np.concatenate([firsts[1:], [len(keep)]]) - 1
    return [
        Segment(float(starts[a] / fps), float(ends[b] / fps), LABELS[int(labels[a])])
        for a, b in zip(firsts, lasts, strict=True)
    ]


@dataclass(frozen=True)
class Crowd:
    """Annotators and the (bad_above, good_below) each of them applies to one pool of costs."""

    annotators: list[SimulatedAnnotator]
    cuts: list[tuple[float, float]]

    @classmethod
    def judging(cls, annotators: list[SimulatedAnnotator], costs: Sequence[FloatArray]) -> Crowd:
        """``annotators`` with their personal thresholds of the pooled ``costs``."""
        return cls(annotators, personal_thresholds(costs, annotators))

    def label(
        self,
        waypoints: FloatArray,
        costs: FloatArray,
        *,
        k: int,
        duration_s: float,
        fps: float,
        rng: np.random.Generator,
    ) -> list[tuple[SimulatedAnnotator, list[Segment]]]:
        """``k`` different annotators, drawn at random, each judging one trajectory."""
        chosen = rng.choice(len(self.annotators), size=min(k, len(self.annotators)), replace=False)
        return [
            (
                self.annotators[int(i)],
                self.judge_one(int(i), waypoints, costs, duration_s=duration_s, fps=fps, rng=rng),
            )
            for i in chosen
        ]

    def judge_one(
        self,
        index: int,
        waypoints: FloatArray,
        costs: FloatArray,
        *,
        duration_s: float,
        fps: float,
        rng: np.random.Generator,
    ) -> list[Segment]:
        """What annotator ``index`` of the crowd marks on one trajectory (:func:`judge`)."""
        bad_above, good_below = self.cuts[index]
        return judge(
            waypoints,
            costs,
            self.annotators[index],
            bad_above=bad_above,
            good_below=good_below,
            duration_s=duration_s,
            fps=fps,
            rng=rng,
        )
