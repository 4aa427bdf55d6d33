"""Choosing a diverse trajectory set from the sampler's candidates.

Greedy farthest-first: keep a random candidate, then repeatedly the open
candidate farthest (symmetric Hausdorff distance) from all kept ones, where
"open" means at least ``min_distance_m`` from every kept one. Which candidates
a step may choose from:

* a **close-pass step** (close passes are paths planned through a via point
  beside a person or on an activity's line, :mod:`planit.planning.close_passes`)
  while fewer than half the set are close passes and some close pass passes a
  person or crosses a line no kept trajectory does, and otherwise often enough
  that ``close_pass_share`` of the set, spread over it, are close passes. It
  takes the close passes that add the most new people and lines, then of those
  the ones that add the most new sides of people (front, left, behind, right);
* a **plain step** otherwise: the candidates that are not close passes (close
  passes only when nothing else is open), preferring paths that cut through an
  activity while fewer than half the kept plain paths do, avoiders otherwise.
  Close passes, which all cut, are not counted there: they would fill the rest
  of the set with avoiders and so replace paths near people instead of adding
  to them.

Without close passes among the candidates this is the sampler's selection as it
was before them, step for step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol, TypeVar

import numpy as np

from planit.planning import paths
from planit.world.geometry import BoolArray, FloatArray


class Candidate(Protocol):
    """What the selection reads of a sampled trajectory."""

    @property
    def waypoints(self) -> FloatArray: ...  # (T, >=2)
    @property
    def cuts_activity(self) -> bool: ...
    @property
    def close_pass(self) -> str | None: ...
    @property
    def passes(self) -> frozenset[str]: ...  # people passed within 1 m, lines crossed
    @property
    def sides(self) -> frozenset[str]: ...  # "<human id> <side>" passed within 1 m


C = TypeVar("C", bound=Candidate)


def select_diverse(
    candidates: Sequence[C],
    n: int,
    min_distance_m: float,
    rng: np.random.Generator,
    *,
    close_pass_share: float = 0.0,
) -> list[C]:
    """Up to ``n`` candidates pairwise at least ``min_distance_m`` apart (module docstring)."""
    if not candidates:
        return []
    cuts = np.array([c.cuts_activity for c in candidates])
    is_close = np.array([c.close_pass is not None for c in candidates])
    covers = _coverage([c.passes for c in candidates])
    covers_side = _coverage([c.sides for c in candidates])
    reserve = math.ceil(close_pass_share * n) if is_close.any() else 0
    chosen = [int(rng.integers(len(candidates)))]
    # Only the rows of kept candidates are ever needed: n rows, not K.
    nearest = _hausdorff_row(candidates, chosen[0])
    covered, covered_side = covers[chosen[0]].copy(), covers_side[chosen[0]].copy()
    while len(chosen) < n:
        open_ = nearest >= min_distance_m
        open_[chosen] = False
        if not open_.any():
            break
        close_open = open_ & is_close
        gain = covers[:, ~covered].sum(axis=1)
        n_close = int(is_close[chosen].sum())
        wants_close = close_open.any() and (
            (n_close < n // 2 and gain[close_open].max() > 0)
            or n_close * n < reserve * (len(chosen) + 1)  # spread the reserve over the set
        )
        if wants_close:
            side_gain = covers_side[:, ~covered_side].sum(axis=1)
            pool = _most_gain(close_open, gain, side_gain)
        else:
            pool = _plain_pool(open_, is_close, cuts, chosen)
        pick = int(np.argmax(np.where(pool, nearest, -np.inf)))
        chosen.append(pick)
        nearest = np.minimum(nearest, _hausdorff_row(candidates, pick))
        covered |= covers[pick]
        covered_side |= covers_side[pick]
    return [candidates[i] for i in chosen]


def _most_gain(pool: BoolArray, gain: np.ndarray, side_gain: np.ndarray) -> BoolArray:
    """The (K,) ``pool`` narrowed to the most new people and lines, then the most new sides."""
    best = pool & (gain == gain[pool].max())
    result: BoolArray = best & (side_gain == side_gain[best].max())
    return result


def _plain_pool(
    open_: BoolArray, is_close: BoolArray, cuts: BoolArray, chosen: list[int]
) -> BoolArray:
    """The open (K,) candidates a plain step chooses from: cutters or avoiders, whichever
    the kept plain paths have fewer of."""
    plain = open_ & ~is_close if (open_ & ~is_close).any() else open_
    kept_plain = [i for i in chosen if not is_close[i]] or chosen
    want_cut = cuts[kept_plain].mean() < 0.5
    preferred = plain & (cuts == want_cut)
    return preferred if preferred.any() else plain


def _hausdorff_row(candidates: Sequence[Candidate], a: int) -> FloatArray:
    """Hausdorff distance from candidate ``a`` to every candidate -> (K,), 0 at ``a``."""
    row = np.zeros(len(candidates))
    for b, other in enumerate(candidates):
        if b != a:
            row[b] = paths.hausdorff(candidates[a].waypoints, other.waypoints)
    return row


def _coverage(passed: list[frozenset[str]]) -> BoolArray:
    """Which of all the subjects passed (people, lines or sides) each candidate passes
    -> (K, S)."""
    subjects = sorted(set().union(*passed))
    covers = np.array([[s in p for s in subjects] for p in passed], dtype=bool)
    return covers.reshape(len(passed), len(subjects))
