"""The two options beyond the paper, measured against the plain model on noisier crowds.

The rooms' trajectories are labelled again, in memory, by simulated crowds
(:mod:`planit.crowd_sim`, under a preference of :mod:`planit.preferences`)
with 0 %, 10 % and 30 % spammers, and each crowd's
labels are evaluated within category with the plain model, the background
component, and reliability weights.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from planit.crowd_sim import Crowd, make_crowd
from planit.evaluation.metrics import Summary
from planit.evaluation.protocol import Labelled, Room, Settings, within_category
from planit.preferences import DEFAULT_PREFERENCE, get_preference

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
    preference: str = DEFAULT_PREFERENCE,
    n_annotators: int = 30,
    labels_per_trajectory: int = 3,
    noise: float = 0.1,
    fps: float = 10.0,
    seed: int = 0,
) -> list[Room]:
    """The same rooms and trajectories, labelled by a new simulated crowd that judges by
    the preference named ``preference`` (:class:`planit.preferences.UnknownPreference`
    if there is none)."""
    prefer = get_preference(preference)
    rng = np.random.default_rng(seed)
    costs = [[prefer(t.waypoints, room.spec) for t in room.trajectories] for room in rooms]
    people = make_crowd(n_annotators, noise=noise, spammers=spammers, rng=rng)
    crowd = Crowd.judging(people, [c for per_room in costs for c in per_room])
    out = []
    for room, room_costs in zip(rooms, costs, strict=True):
        trajectories = []
        for t, c in zip(room.trajectories, room_costs, strict=True):
            judged = crowd.label(
                t.waypoints,
                c,
                k=labels_per_trajectory,
                duration_s=float(t.waypoints[-1, 3]),
                fps=fps,
                rng=rng,
            )
            labels = [(person.id, segments) for person, segments in judged]
            trajectories.append(Labelled(t.id, t.environment_id, t.waypoints, labels))
        out.append(Room(room.spec, trajectories))
    return out


def compare(
    rooms: Sequence[Room],
    categories: Sequence[str],
    settings: Settings,
    *,
    method: str = "planit-max",
    preference: str = DEFAULT_PREFERENCE,
    tick: Callable[[], None] | None = None,
) -> dict[float, dict[str, dict[str, Summary]]]:
    """Misclassification by spammer share -> variant -> category, the crowds judging by
    the preference named ``preference``. The variants are scored on the same rooms, so
    each one's per-room values pair with the plain model's (``Summary.values``)."""
    results: dict[float, dict[str, dict[str, Summary]]] = {}
    for share in SPAMMER_SHARES:
        crowd_rooms = relabel(rooms, spammers=share, preference=preference, seed=settings.seed)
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
