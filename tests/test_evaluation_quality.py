"""A quality floor: the learned model must beat chance and every hand-made baseline.

The crowd is simulated with the reference preferences (PLANIT_MODEL.md) and no
spammers, so the learned model's family contains the truth: failing here means
learning or evaluation broke, not that people are hard to model. The rooms are
generated (16 living rooms, 6 trajectories each, the seed of
``tests/crowd_fixtures.py``) and labelled in memory; 4 folds train on 12 rooms.
"""

from __future__ import annotations

import numpy as np
import pytest

from planit.dataset import generate_rooms, sample_room
from planit.evaluation.metrics import paired_difference
from planit.evaluation.options import relabel
from planit.evaluation.protocol import HAND_MADE, Labelled, Room, Settings, within_category
from planit.planning.sampler import SamplerConfig

ROOMS, PER_ROOM, SEED = 16, 6, 5
#: How far below the best hand-made baseline the learned model must be. Measured with 4
#: crowd seeds: 0.12 to 0.23 (the paired se is about 0.09 on 16 rooms of 6 trajectories,
#: too wide for a floor stated in se's).
MIN_GAP = 0.05


@pytest.fixture(scope="module")
def crowd_rooms() -> list[Room]:
    rooms = []
    for generated in generate_rooms(0, ROOMS, seed=SEED):
        records = sample_room(generated.spec, SEED, SamplerConfig(n_trajectories=PER_ROOM))
        trajectories = [
            Labelled(r.id, r.environment_id, np.asarray(r.waypoints, dtype=float), [])
            for r in records
        ]
        rooms.append(Room(generated.spec, trajectories))
    return relabel(rooms, spammers=0.0, labels_per_trajectory=5, seed=0)


def test_learned_costs_beat_chance_and_the_hand_made_baselines(crowd_rooms: list[Room]) -> None:
    methods = ("chance", *HAND_MADE, "planit-max")
    results = within_category(crowd_rooms, "living_room", Settings(folds=4), methods=methods)
    rate = {m: results[m]["misclassification"] for m in methods}
    ours = rate["planit-max"]
    best = min(HAND_MADE, key=lambda m: rate[m].mean)
    assert ours.n > ROOMS // 2  # a room whose trajectories all score alike has no rate
    assert ours.mean < rate["chance"].mean, rate
    margin = paired_difference(rate[best], ours)
    assert margin.mean > MIN_GAP, (best, rate)
