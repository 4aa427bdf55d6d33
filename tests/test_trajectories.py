"""Sampled trajectories: collision-free for the PR2 footprint, diverse, timed, reproducible."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planit.dataset import generate_rooms, sample_room
from planit.planning import paths
from planit.planning.collision import CollisionWorld
from planit.planning.robot import FOOTPRINT_SIDE_M
from planit.planning.sampler import SampledTrajectory, SamplerConfig, sample_trajectories
from planit.world.spec import EnvironmentSpec
from tests.world_fixtures import base_spec

CONFIG = SamplerConfig(n_trajectories=12)


@pytest.fixture(scope="module")
def sampled() -> list[tuple[EnvironmentSpec, list[SampledTrajectory]]]:
    rooms = [r.spec for r in generate_rooms(2, 2, seed=3)]
    return [(room, sample_trajectories(room, np.random.default_rng(7), CONFIG)) for room in rooms]


def test_every_waypoint_is_collision_free(
    sampled: list[tuple[EnvironmentSpec, list[SampledTrajectory]]],
) -> None:
    for room, trajectories in sampled:
        world = CollisionWorld.from_spec(room)
        assert trajectories
        for trajectory in trajectories:
            assert not world.footprint_collisions(trajectory.waypoints).any(), room.id


def test_the_footprint_check_sees_collisions() -> None:
    room = EnvironmentSpec.model_validate(base_spec())
    world = CollisionWorld.from_spec(room)
    poses = np.array(
        [
            [3.0, 2.8, 0.0],  # open floor
            [3.0, 4.5, 0.0],  # on the sofa
            [0.3, 1.0, 0.0],  # half through the west wall
            [2.5, 1.5, 0.0],  # between the two talkers, touching one
            [5.68, 2.5, 0.5],  # on the desk
            [3.0, 3.75, 0.0],  # its edge (0.384 m from the centre) reaches the sofa
        ]
    )
    assert world.footprint_collisions(poses).tolist() == [False, True, True, True, True, True]
    # Turned by 45°, the square's corner reaches 0.54 m: (3.0, 3.6) then touches the sofa too.
    turned = world.footprint_collisions(np.array([[3.0, 3.6, 0.0], [3.0, 3.6, np.pi / 4]]))
    assert turned.tolist() == [False, True]
    assert FOOTPRINT_SIDE_M / 2 * np.sqrt(2) > 4.07 - 3.6


def test_sets_are_diverse(sampled: list[tuple[EnvironmentSpec, list[SampledTrajectory]]]) -> None:
    for room, trajectories in sampled:
        assert len(trajectories) == CONFIG.n_trajectories, room.id
        for a, b in itertools.combinations(trajectories, 2):
            assert paths.hausdorff(a.waypoints, b.waypoints) >= CONFIG.min_distance_m


def test_sets_mix_paths_through_and_around_activities(
    sampled: list[tuple[EnvironmentSpec, list[SampledTrajectory]]],
) -> None:
    mixed = [
        any(t.cuts_activity for t in trajectories)
        and not all(t.cuts_activity for t in trajectories)
        for _, trajectories in sampled
    ]
    assert sum(mixed) >= len(sampled) - 1
    for room, trajectories in sampled:
        for t in trajectories:
            assert t.cuts_activity == paths.cuts_through_activity(t.waypoints, room)


def test_timing(sampled: list[tuple[EnvironmentSpec, list[SampledTrajectory]]]) -> None:
    for _, trajectories in sampled:
        for t in trajectories:
            w = t.waypoints
            assert w[0, 3] == 0
            assert (np.diff(w[:, 3]) > 0).all()
            assert t.duration_s <= CONFIG.max_duration_s
            # Stations every spacing_m of arc, timed at the speed; a chord is never longer.
            dt = np.diff(w[:, 3])
            assert np.allclose(dt[:-1], CONFIG.spacing_m / CONFIG.speed_mps, atol=2e-4)
            steps = np.linalg.norm(np.diff(w[:, :2], axis=0), axis=1)
            assert (steps <= dt * CONFIG.speed_mps + 2e-4).all()
            assert steps[:-1].mean() > 0.97 * CONFIG.spacing_m


def test_same_seed_same_trajectories() -> None:
    room = generate_rooms(1, 0, seed=4)[0].spec
    config = SamplerConfig(n_trajectories=4)
    first = sample_room(room, 9, config)
    again = sample_room(room, 9, config)
    other = sample_room(room, 10, config)
    assert [t.waypoints for t in first] == [t.waypoints for t in again]
    assert [t.waypoints for t in first] != [t.waypoints for t in other]
    assert [t.id for t in first] == [f"{room.id}-t{i:02d}" for i in range(4)]


def test_resample_and_hausdorff_against_hand_values() -> None:
    line = np.array([[0.0, 0.0], [1.0, 0.0]])
    pts = paths.resample(line, 0.3)
    assert np.allclose(pts[:, 0], [0.0, 0.3, 0.6, 1.0])
    other = np.array([[0.0, 0.5], [1.0, 0.5]])
    assert paths.hausdorff(paths.resample(line, 0.1), paths.resample(other, 0.1)) == pytest.approx(
        0.5
    )
