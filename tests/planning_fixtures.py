"""A living room built so a robot can go around a TV watcher, and a model learned once."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from planit.affordance.params import AffordanceParams
from planit.planning.simulated_model import learned_on_living_rooms
from planit.preferences import get_preference
from planit.world import geometry
from planit.world.spec import EnvironmentSpec

#: A 7 m x 5 m living room: a TV on the west wall, one person on a chair in the middle of
#: the floor watching it, so there is room to pass behind them as well as in front.
WATCHING_ROOM: dict[str, Any] = {
    "id": "watching-room",
    "category": "living_room",
    "name": "Watching room",
    "room": {"outline": [[0, 0], [7, 0], [7, 5], [0, 5]]},
    "objects": [
        {
            "id": "door-1",
            "type": "door",
            "pose": {"x": 6.0, "y": 0.0, "theta": math.pi / 2},
            "width": 0.9,
            "depth": 0.05,
            "height": 2.05,
        },
        {
            "id": "stand-1",
            "type": "tv_stand",
            "pose": {"x": 0.25, "y": 2.5, "theta": 0.0},
            "width": 1.4,
            "depth": 0.45,
            "height": 0.5,
        },
        {
            "id": "tv-1",
            "type": "tv",
            "pose": {"x": 0.25, "y": 2.5, "theta": 0.0},
            "width": 1.1,
            "depth": 0.12,
            "height": 0.65,
            "on": "stand-1",
        },
        {
            "id": "chair-1",
            "type": "chair",
            "pose": {"x": 3.6, "y": 2.5, "theta": math.pi},
            "width": 0.5,
            "depth": 0.5,
            "height": 0.9,
        },
    ],
    "humans": [
        {
            "id": "watcher",
            "pose": {"x": 3.6, "y": 2.5, "theta": math.pi},
            "posture": "sitting",
            "seat": "chair-1",
        }
    ],
    "activities": [{"id": "watching-1", "type": "watching", "human": "watcher", "target": "tv-1"}],
}
#: A start and goal on either side of the watcher's line of sight (x = 0.25 ... 3.6 at
#: y = 2.5): the straight line between them crosses it at x = 2.02.
START = (2.02, 0.73)
GOAL = (2.02, 4.3)
#: Metres of detour one unit of the learned planning cost is worth in these tests.
WEIGHT = 5.0


def watching_room() -> EnvironmentSpec:
    return EnvironmentSpec.model_validate(WATCHING_ROOM)


@functools.cache
def learned() -> AffordanceParams:
    """EM on a simulated crowd's labels in the 8 generated living rooms of seed 0 (~10 s)."""
    return learned_on_living_rooms(8, seed=0)


def true_cost(path: np.ndarray, spec: EnvironmentSpec) -> float:
    """The simulator's true (``planit``) cost of a (K, >=2) path as its crowd judges one: the
    cost of its worst waypoint."""
    return float(get_preference("planit")(np.asarray(path, dtype=float), spec).max())


def crosses_line_of_sight(path: np.ndarray, spec: EnvironmentSpec) -> bool:
    """Whether a (K, >=2) path crosses the segment from a watcher to their TV."""
    for activity in spec.activities:
        if activity.type.value != "watching":
            continue
        human = spec.humans_by_id[activity.human].pose.xy[None]
        target = spec.target_position(activity)[None]
        if geometry.segments_cross(path[:-1, :2], path[1:, :2], human, target).any():
            return True
    return False
