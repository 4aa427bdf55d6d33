"""Sampled trajectories: collision-free for the PR2 footprint, diverse, timed, reproducible."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from planit.dataset import generate_rooms, sample_room
from planit.planning import close_passes, paths
from planit.planning.close_passes import CLOSE_PASS_M, ViaPoint
from planit.planning.collision import CollisionWorld
from planit.planning.robot import FOOTPRINT_SIDE_M, INSCRIBED_RADIUS_M
from planit.planning.sampler import SampledTrajectory, SamplerConfig, sample_trajectories
from planit.planning.selection import select_diverse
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


def test_sets_include_close_passes_that_stay_collision_free(
    sampled: list[tuple[EnvironmentSpec, list[SampledTrajectory]]],
) -> None:
    """The collision test above covers close passes only if the sets hold some."""
    for room, trajectories in sampled:
        planned = [t for t in trajectories if t.close_pass is not None]
        assert len(planned) >= np.ceil(CONFIG.close_pass_share * CONFIG.n_trajectories), room.id
        for t in planned:
            assert t.passes == close_passes.passed_by(t.waypoints, room)


def test_every_person_with_room_beside_them_is_passed_within_a_metre(
    sampled: list[tuple[EnvironmentSpec, list[SampledTrajectory]]],
) -> None:
    for room, trajectories in sampled:
        world = CollisionWorld.from_spec(room)
        reachable = {via.label.split()[0] for via in close_passes.via_points(room, world)}
        for human in room.humans:
            closest = min(_closest_approach(t, human.pose.xy) for t in trajectories)
            if human.id in reachable:
                assert closest < CLOSE_PASS_M, (room.id, human.id, closest)
            # Never closer than the footprint allows: the robot's disk beside the person's.
            assert closest >= human.radius + INSCRIBED_RADIUS_M - 0.02, (room.id, human.id)


def test_the_switch_gives_the_sampler_without_close_passes() -> None:
    room = generate_rooms(1, 0, seed=4)[0].spec
    config = SamplerConfig(n_trajectories=8, close_passes=False)
    before = sample_trajectories(room, np.random.default_rng(2), config)
    assert len(before) == 8
    assert all(t.close_pass is None for t in before)
    # Without close passes to give a share to, the share changes nothing.
    unshared = SamplerConfig(n_trajectories=8, close_passes=False, close_pass_share=0.0)
    again = sample_trajectories(room, np.random.default_rng(2), unshared)
    assert [t.waypoints.tolist() for t in before] == [t.waypoints.tolist() for t in again]
    after = sample_trajectories(room, np.random.default_rng(2), SamplerConfig(n_trajectories=8))
    assert any(t.close_pass is not None for t in after)
    world = CollisionWorld.from_spec(room)
    for t in after:
        assert not world.footprint_collisions(t.waypoints).any()


def test_via_points_of_the_hand_made_room() -> None:
    """Talker-a stands in the open; the worker sits at a desk; the talkers are 1.5 m apart."""
    room = EnvironmentSpec.model_validate(base_spec())
    vias = {v.label: v for v in close_passes.via_points(room, CollisionWorld.from_spec(room))}
    talker = room.humans_by_id["talker-a"].pose.xy
    for side in ("front", "left", "behind", "right"):
        # The nearest fit: person radius 0.25 + footprint 0.384 + margin 0.03, on a 2 cm step.
        distance = np.linalg.norm(vias[f"talker-a {side}"].xy - talker)
        assert 0.64 <= distance <= 0.70, side
    assert "worker front" not in vias  # the desk
    worker = room.humans_by_id["worker"].pose.xy
    assert 0.74 <= np.linalg.norm(vias["worker behind"].xy - worker) <= 0.82
    # Between the talkers only the middle (2.75, 1.5) leaves room for the footprint, and
    # talker-a's front pass already goes through it: one via point for both.
    assert not any(label.startswith("interacting-1") for label in vias)
    assert np.allclose(vias["talker-a front"].xy, [2.66, 1.5], atol=0.02)
    # The watcher's line to the TV is open but where it leaves the sofa.
    assert "watching-1 across 0.25" not in vias
    assert "watching-1 across 0.50" in vias
    assert "watching-1 across 0.75" in vias


def test_crossings_join_endpoints_on_either_side_of_the_line() -> None:
    line = np.array([[0.0, 0.0], [2.0, 0.0]])
    via = ViaPoint(np.array([1.0, 0.0]), "a across 0.50", 0, line)
    ends = np.array([[1.0, 1.0], [1.0, -1.0], [3.0, 1.0], [-1.0, 1.0], [1.2, -2.0]])
    pairs = np.array([[0, 1], [0, 2], [2, 3], [0, 4], [3, 4]])
    through = close_passes.endpoint_pairs_through(via, ends, pairs, max_length_m=7.0)
    # Only pairs across the line; the straighter one first.
    assert through.tolist() == [[0, 1], [0, 4], [3, 4]]
    assert close_passes.endpoint_pairs_through(via, ends, pairs, max_length_m=2.5).tolist() == [
        [0, 1]
    ]


def test_selection_reserves_a_share_for_close_passes() -> None:
    """Twelve parallel lines 1 m apart; six (even k) are close passes."""
    apart = _parallel_lines({k: f"person-{k}" for k in range(0, 12, 2)})
    same = _parallel_lines(dict.fromkeys(range(0, 12, 2), "person-0"))
    for seed in range(4):
        # Six people to pass: close passes take up to half the set while someone is not passed.
        kept = select_diverse(apart, 8, 0.35, np.random.default_rng(seed), close_pass_share=0.3)
        assert sum(t.close_pass is not None for t in kept) == 4
        # One person, passed by the first: then only the share (ceil(0.3 * 8) = 3).
        kept = select_diverse(same, 8, 0.35, np.random.default_rng(seed), close_pass_share=0.3)
        assert sum(t.close_pass is not None for t in kept) == 3
        # Beyond that, close passes only when nothing else is left (6 plain lines).
        kept = select_diverse(same, 11, 0.35, np.random.default_rng(seed), close_pass_share=0.3)
        assert sum(t.close_pass is not None for t in kept) == 5


def test_close_passes_are_chosen_for_the_sides_they_add() -> None:
    """Three close passes of one person, two on their left (lines 0 and 6), one behind
    (line 1, near line 0): the two kept pass both sides, not the two farthest apart."""
    lines = _parallel_lines(dict.fromkeys((0, 1, 6), "person-0"))
    sides = {0: "left", 1: "behind", 6: "left"}
    lines = [
        dataclasses.replace(t, sides=frozenset({f"person-0 {sides[k]}"})) if k in sides else t
        for k, t in enumerate(lines)
    ]
    for seed in range(6):
        kept = select_diverse(lines, 6, 0.35, np.random.default_rng(seed), close_pass_share=0.3)
        assert set().union(*(t.sides for t in kept)) == {"person-0 left", "person-0 behind"}


def test_passed_by_and_sides_against_hand_values() -> None:
    room = EnvironmentSpec.model_validate(base_spec())
    # Talker-a at (2, 1.5) faces +x towards talker-b at (3.5, 1.5).
    across = np.array([[2.8, 0.62], [2.8, 2.42]])  # crosses their line 0.8 m in front of a
    behind = np.array([[1.2, 0.5], [1.2, 2.5]])  # 0.8 m behind a, 2.3 m from b
    waypoints = np.vstack([paths.resample(across, 0.05), paths.resample(behind, 0.05)[::-1]])
    assert close_passes.passed_by(paths.resample(across, 0.05), room) == {
        "talker-a",
        "talker-b",
        "interacting-1",
    }
    assert close_passes.passed_by(paths.resample(behind, 0.05), room) == {"talker-a"}
    sides = close_passes.sides_passed(paths.resample(behind, 0.05), room)
    assert sides == {"talker-a behind"}  # within 1 m it stays within 37° of straight behind
    assert "talker-b front" in close_passes.sides_passed(waypoints, room)


def _parallel_lines(close: dict[int, str]) -> list[SampledTrajectory]:
    """Lines y = k, k = 0..11, 3 m long; line k passes ``close[k]`` if it is there."""
    x = np.linspace(0.0, 3.0, 31)
    return [
        SampledTrajectory(
            np.column_stack([x, np.full_like(x, float(k)), np.zeros_like(x), x / 0.5]),
            cuts_activity=k in close,
            length_m=3.0,
            close_pass=f"{close[k]} left" if k in close else None,
            passes=frozenset({close[k]}) if k in close else frozenset(),
        )
        for k in range(12)
    ]


def _closest_approach(trajectory: SampledTrajectory, point: np.ndarray) -> float:
    return float(np.linalg.norm(trajectory.waypoints[:, :2] - point, axis=1).min())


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
    # The default config plans close passes, so the check above covers them.
    rng = np.random.default_rng(9)
    assert any(t.close_pass for t in sample_trajectories(room, rng, config))


def test_resample_and_hausdorff_against_hand_values() -> None:
    line = np.array([[0.0, 0.0], [1.0, 0.0]])
    pts = paths.resample(line, 0.3)
    assert np.allclose(pts[:, 0], [0.0, 0.3, 0.6, 1.0])
    other = np.array([[0.0, 0.5], [1.0, 0.5]])
    assert paths.hausdorff(paths.resample(line, 0.1), paths.resample(other, 0.1)) == pytest.approx(
        0.5
    )
