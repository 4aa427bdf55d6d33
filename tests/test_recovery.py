"""Recovery measures on predictions, and coverage weights."""

from __future__ import annotations

import numpy as np
import pytest

from planit.affordance.em import random_params
from planit.affordance.params import REFERENCE_PARAMS, TYPE_INDEX
from planit.evaluation.recovery import (
    activity_correlation,
    free_cells,
    local_grid,
    reachable_cells,
    room_correlation,
)
from planit.planning.collision import CollisionWorld
from planit.planning.robot import INSCRIBED_RADIUS_M
from planit.preferences import planit_cost
from planit.proxemics import proxemic_cost
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import ActivityType
from tests.world_fixtures import base_spec

ROOM = EnvironmentSpec.model_validate(base_spec())


def test_the_truth_correlates_with_itself_and_a_random_model_less() -> None:
    other = random_params(np.random.default_rng(0))
    for kind in ActivityType:
        i = TYPE_INDEX[kind]
        cells = reachable_cells(i, [ROOM])
        assert activity_correlation(REFERENCE_PARAMS, REFERENCE_PARAMS, i, 2.0, cells) == (
            pytest.approx(1.0)
        )
        assert activity_correlation(other, REFERENCE_PARAMS, i, 2.0, cells) < 0.99
    assert room_correlation(ROOM, REFERENCE_PARAMS, planit_cost) == pytest.approx(1.0)
    assert room_correlation(ROOM, REFERENCE_PARAMS, proxemic_cost) < 0.99


def test_grids_hold_only_cells_the_robot_can_reach() -> None:
    working = TYPE_INDEX[ActivityType.working]
    cells = local_grid()[reachable_cells(working, [ROOM])]
    assert 0 < len(cells) < len(local_grid())
    # Never within a person's radius plus the robot's (less a collision-grid cell).
    assert np.hypot(cells[:, 0], cells[:, 1]).min() >= 0.25 + INSCRIBED_RADIUS_M - 0.03
    walking = TYPE_INDEX[ActivityType.walking]  # no walker in ROOM: only the disc is out
    assert reachable_cells(walking, [ROOM]).sum() > len(cells)
    cells = free_cells(ROOM)
    assert len(cells) > 100
    assert CollisionWorld.from_spec(ROOM).clearance_at(cells).min() >= INSCRIBED_RADIUS_M - 1e-9
