"""The two options beyond the paper, measured against the plain model on noisier crowds.

The rooms' trajectories are labelled again, in memory, by simulated crowds
(:mod:`planit.crowd_sim`) with 0 %, 10 % and 30 % spammers, and each crowd's
labels are evaluated within category with the plain model, the background
component, and reliability weights.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from planit.affordance.params import REFERENCE_PARAMS, AffordanceParams
from planit.crowd_sim import judge, make_crowd, thresholds, waypoint_costs
from planit.evaluation.metrics import Summary
from planit.evaluation.protocol import Labelled, Room, Settings, within_category

SPAMMER_SHARES: tuple[float, ...] = (0.0, 0.1, 0.3)
#: name -> (background component, reliability weights)
VARIANTS: dict[str, tuple[bool, bool]] = {
    "plain": (False, False),
    "background": (True, False),
    "reliability weights": (False, True),
}


def relabel(
    rooms: Sequence[Room],
    *,
    spammers: float,
    preference: str = "planit",
    truth: AffordanceParams = REFERENCE_PARAMS,
    n_annotators: int = 30,
    labels_per_trajectory: int = 3,
    noise: float = 0.1,
    fps: float = 10.0,
    seed: int = 0,
) -> list[Room]:
    """The same rooms and trajectories, labelled by a new simulated crowd.

    ``preference`` is what the crowd dislikes: "planit" (the cost map of ``truth``).
    """
    if preference != "planit":
        raise ValueError(f"unknown crowd preference {preference!r}: the only one is 'planit'")
    rng = np.random.default_rng(seed)
    costs = [
        [waypoint_costs(t.waypoints, room.instances, truth) for t in room.trajectories]
        for room in rooms
    ]
    bad_above, good_below = thresholds([c for per_room in costs for c in per_room])
    crowd = make_crowd(n_annotators, noise=noise, spammers=spammers, rng=rng)
    out = []
    for room, room_costs in zip(rooms, costs, strict=True):
        trajectories = []
        for t, c in zip(room.trajectories, room_costs, strict=True):
            duration = float(t.waypoints[-1, 3])
            chosen = rng.choice(len(crowd), size=labels_per_trajectory, replace=False)
            labels = [
                (
                    crowd[int(i)].id,
                    judge(
                        t.waypoints, c, crowd[int(i)], bad_above=bad_above,
                        good_below=good_below, duration_s=duration, fps=fps, rng=rng,
                    ),
                )
                for i in chosen
            ]  # fmt: skip
            trajectories.append(Labelled(t.id, t.environment_id, t.waypoints, labels))
        out.append(Room(room.spec, trajectories))
    return out


def compare(
    rooms: Sequence[Room],
    categories: Sequence[str],
    settings: Settings,
    *,
    method: str = "planit-max",
    tick: Callable[[], None] | None = None,
) -> dict[float, dict[str, dict[str, Summary]]]:
    """Misclassification by spammer share -> variant -> category."""
    results: dict[float, dict[str, dict[str, Summary]]] = {}
    for share in SPAMMER_SHARES:
        crowd_rooms = relabel(rooms, spammers=share, seed=settings.seed)
        for variant, (background, weights) in VARIANTS.items():
            variant_settings = replace(settings, background=background, reliability_weights=weights)
            for category in categories:
                metrics = within_category(
                    crowd_rooms, category, variant_settings, methods=[method], seed=settings.seed
                )
                results.setdefault(share, {}).setdefault(variant, {})[category] = metrics[method][
                    "misclassification"
                ]
                if tick:
                    tick()
    return results
