"""How well a simulated crowd's own true cost ranks its labels, aggregated each way.

A simulated annotator scores a trajectory by its worst segment
(:func:`planit.segments.trajectory_score`), and a segment is bad where the true
cost passes the annotator's threshold. So the labels say how bad a trajectory's
worst moment was, not how long it stayed near people, and an aggregation that
adds waypoints up misranks some pairs even when it is handed the true cost.
These rates measure that floor: the learned model's product cannot be expected
to come closer to its max than the truth's product comes to the truth's max.

The true waypoint costs are the crowd's preference (:mod:`planit.preferences`)
with no annotator noise; the scores are the labels' (:func:`protocol.truth`).
The paper form is Σ log(1 + c / c_bad), with c_bad the population's bad
threshold (:func:`planit.crowd_sim.thresholds`): the same shape as the
learned ``product`` (:mod:`planit.evaluation.learned`), whose background plays
c_bad's part, and a waypoint at the threshold adds log 2. Where that threshold
is 0 (a crowd whose cost is 0 at most waypoints, e.g. the proxemic rules in a
few sparse rooms), c_bad is the smallest positive cost instead; where no cost
is positive every aggregation ties, and c_bad is 1.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from planit.affordance.densities import FloatArray
from planit.crowd_sim import thresholds
from planit.evaluation.metrics import Summary, misclassification_rate, summarise
from planit.evaluation.protocol import Room, Settings, category_folds, truth
from planit.preferences import Preference

#: The true cost's aggregations: the worst waypoint, the mean, the plain sum, the paper form.
TRUE_AGGREGATIONS: tuple[str, ...] = ("max", "mean", "sum", "product")


def _aggregations(c_bad: float) -> dict[str, Callable[[FloatArray], float]]:
    return {
        "max": lambda c: float(c.max()),
        "mean": lambda c: float(c.mean()),
        "sum": lambda c: float(c.sum()),
        "product": lambda c: float(np.log1p(c / c_bad).sum()),
    }


def bad_scale(costs: Sequence[FloatArray]) -> float:
    """c_bad of the paper form for these waypoint costs (one (T_i,) array per trajectory):
    the population's bad threshold, or the smallest positive cost, or 1 (module docstring)."""
    c_bad, _ = thresholds(costs)
    if c_bad > 0:
        return float(c_bad)
    every = np.concatenate([np.asarray(c, dtype=float).ravel() for c in costs])
    positive = every[every > 0]
    return float(positive.min()) if len(positive) else 1.0


def true_cost_rates(
    rooms: Sequence[Room],
    preference: Preference,
    categories: Sequence[str],
    settings: Settings,
) -> dict[str, dict[str, Summary]]:
    """category -> aggregation (:data:`TRUE_AGGREGATIONS`) -> misclassification over rooms
    of ``preference``'s cost of each trajectory against the rooms' labels (scored as
    ``settings.aggregate`` says).

    Rooms come in the order of :func:`protocol.within_category`'s folds for
    ``settings`` (TooFewRooms if a category is short), so each rate pairs
    (:func:`planit.evaluation.metrics.paired_difference`) with the others and with
    the methods of a within-category run on the same rooms. No rooms: {}.
    """
    # Keyed by the Room object: folds hold the same objects, and ids need not be unique.
    costs = {id(r): [preference(t.waypoints, r.spec) for t in r.trajectories] for r in rooms}
    pooled = [c for per_room in costs.values() for c in per_room]
    if not pooled:
        return {}
    ways = _aggregations(bad_scale(pooled))
    out: dict[str, dict[str, Summary]] = {}
    for category in categories:
        rates: dict[str, list[float | None]] = {name: [] for name in TRUE_AGGREGATIONS}
        folds = category_folds(rooms, category, settings, settings.seed)
        for room in (r for fold in folds for r in fold):
            scores = [truth(t, settings.aggregate) for t in room.trajectories]
            for name, way in ways.items():
                cost = [way(np.asarray(c, dtype=float)) for c in costs[id(room)]]
                rates[name].append(misclassification_rate(cost, scores))
        out[category] = {name: summarise(v) for name, v in rates.items()}
    return out
