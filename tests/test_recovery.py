"""Recovery measures on predictions, and coverage weights."""

from __future__ import annotations

import numpy as np
import pytest

from planit.affordance.em import random_params
from planit.affordance.params import REFERENCE_PARAMS, TYPE_INDEX
from planit.evaluation.recovery import (
    activity_correlation,
    activity_grid,
    free_cells,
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
        assert activity_correlation(REFERENCE_PARAMS, REFERENCE_PARAMS, i, 2.0) == pytest.approx(1)
        assert activity_correlation(other, REFERENCE_PARAMS, i, 2.0) < 0.99
    assert room_correlation(ROOM, REFERENCE_PARAMS, planit_cost) == pytest.approx(1.0)
    assert room_correlation(ROOM, REFERENCE_PARAMS, proxemic_cost) < 0.99


def test_grids_hold_only_cells_the_robot_can_reach() -> None:
    points, _ = activity_grid(TYPE_INDEX[ActivityType.sitting], 0.5, seated=True)
    assert np.hypot(points[:, 0], points[:, 1]).min() >= 0.35 + INSCRIBED_RADIUS_M
    cells = free_cells(ROOM)
    assert len(cells) > 100
    assert CollisionWorld.from_spec(ROOM).clearance_at(cells).min() >= INSCRIBED_RADIUS_M - 1e-9
