"""Misclassification rate and nDCG, within one environment, then averaged over environments.

Lower cost means a better trajectory; higher score means people judged it better.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

#: The nDCG cut-offs reported; None is the full list.
NDCG_CUTOFFS: tuple[int | None, ...] = (1, 3, 5, None)


def misclassification_rate(costs: ArrayLike, scores: ArrayLike) -> float | None:
    """The share of better-scored trajectories the costs rank worse, averaged over trajectories.

    For each T_i with S_i = {T_j : score_j > score_i} non-empty, the fraction of
    S_i with cost_j > cost_i (a tie in cost counts one half); the mean over
    those i. None when every trajectory has the same score.
    """
    c = np.asarray(costs, dtype=float)
    s = np.asarray(scores, dtype=float)
    better = s[None, :] > s[:, None]  # better[i, j]: T_j scored above T_i
    worse_cost = (c[None, :] > c[:, None]) + 0.5 * (c[None, :] == c[:, None])
    counts = better.sum(axis=1)
    rows = counts > 0
    if not rows.any():
        return None
    rates = (better * worse_cost).sum(axis=1)[rows] / counts[rows]
    return float(rates.mean())


def _discounts(n: int) -> np.ndarray:
    return np.asarray(1.0 / np.log2(np.arange(n) + 2.0))


def dcg(costs: ArrayLike, gains: ArrayLike, k: int | None = None) -> float:
    """DCG of the ranking by ascending cost, ties in cost averaged (as scikit-learn does)."""
    c = np.asarray(costs, dtype=float)
    g = np.asarray(gains, dtype=float)
    n = len(c)
    discount = _discounts(n)
    if k is not None:
        discount[k:] = 0.0
    order = np.argsort(c, kind="stable")
    sorted_costs, sorted_gains = c[order], g[order]
    total = 0.0
    start = 0
    while start < n:
        end = start + 1
        while end < n and sorted_costs[end] == sorted_costs[start]:
            end += 1
        total += float(sorted_gains[start:end].mean() * discount[start:end].sum())
        start = end
    return total


def ndcg(costs: ArrayLike, scores: ArrayLike, k: int | None = None) -> float | None:
    """nDCG@k of the ascending-cost ranking with gain = score; None if every gain is 0."""
    g = np.asarray(scores, dtype=float)
    ideal = dcg(-g, g, k)
    return None if ideal == 0 else dcg(costs, g, k) / ideal


@dataclass(frozen=True)
class Summary:
    """A metric averaged over environments, with its standard error.

    ``values`` keeps each environment's value in the order given (None where it
    is undefined), so two methods scored on the same environments can be paired.
    """

    mean: float
    se: float
    n: int
    values: tuple[float | None, ...] = field(default=(), repr=False, compare=False)

    def __str__(self) -> str:
        return f"{self.mean:.3f} ({self.se:.3f})"


def summarise(values: Sequence[float | None]) -> Summary:
    """Mean and standard error (sample sd / sqrt(n)) of the defined values."""
    kept = tuple(None if x is None else float(x) for x in values)
    v = np.asarray([x for x in kept if x is not None], dtype=float)
    if len(v) == 0:
        return Summary(math.nan, math.nan, 0, kept)
    se = float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else math.nan
    return Summary(float(v.mean()), se, len(v), kept)


def paired_difference(a: Summary, b: Summary) -> Summary:
    """``a`` minus ``b``, environment by environment, skipping those where either is undefined.

    Its se is the paired standard error: the sample sd of the per-environment
    differences over sqrt(n). Both must hold the values of the same environments
    in the same order.
    """
    if len(a.values) != len(b.values):
        raise ValueError(
            f"cannot pair {len(a.values)} environments with {len(b.values)}: "
            "the two summaries are not of the same environments"
        )
    return summarise(
        [None if x is None or y is None else x - y for x, y in zip(a.values, b.values, strict=True)]
    )


def evaluate(groups: Sequence[tuple[ArrayLike, ArrayLike]]) -> dict[str, Summary]:
    """Every metric over environments; ``groups`` holds each environment's (costs, scores)."""
    out = {"misclassification": summarise([misclassification_rate(c, s) for c, s in groups])}
    for k in NDCG_CUTOFFS:
        out[f"ndcg@{k or 'all'}"] = summarise([ndcg(c, s, k) for c, s in groups])
    return out
