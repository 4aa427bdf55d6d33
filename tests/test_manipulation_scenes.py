"""Manipulation scenes and held-object paths: the generator's promises, reachability, diversity."""

from __future__ import annotations

import numpy as np
import pytest

from planit.manipulation.densities import H_MAX_M
from planit.manipulation.generator import HELD_KINDS, generate_scene, generate_scenes
from planit.manipulation.spec import Attribute, HeldPath
from planit.manipulation.trajectories import (
    DURATION_S,
    RATE_HZ,
    REACH_MAX_M,
    in_workspace,
    path_distance,
    reachable_mask,
    sample_path,
    sample_paths,
    shoulder,
    shoulder_reach,
)


def test_scenes_keep_their_promises() -> None:
    rng = np.random.default_rng(0)
    for scene in generate_scenes(rng, 40):
        s = scene.surface
        hx, hy = s.size[0] / 2, s.size[1] / 2
        assert 2 <= len(scene.objects) <= 5
        assert 1 <= len(scene.people) <= 2
        for o in scene.objects:
            x, y, z = o.position
            assert abs(x) + o.size[0] / 2 <= hx
            assert abs(y) + o.size[1] / 2 <= hy
            assert z == s.height
        for a, b in [(a, b) for i, a in enumerate(scene.objects) for b in scene.objects[i + 1 :]]:
            apart_x = abs(a.position[0] - b.position[0]) >= (a.size[0] + b.size[0]) / 2
            apart_y = abs(a.position[1] - b.position[1]) >= (a.size[1] + b.size[1]) / 2
            assert apart_x or apart_y, (a.id, b.id)
        # Nobody stands on the robot's side (-y), and everyone is off the table.
        assert scene.robot.y < -hy
        for person in scene.people:
            px, py = person.position
            assert py > -hy
            assert abs(px) > hx or abs(py) > hy
            if s.kind == "counter":
                assert person.posture == "standing"
        lo, hi = scene.workspace
        assert lo[2] > s.height
        assert hi[2] < H_MAX_M
        assert scene.held.attributes == HELD_KINDS[scene.held.kind][0]


def test_scenes_are_seeded_and_held_kinds_checked() -> None:
    a = generate_scene(np.random.default_rng(7), "glass_of_water")
    b = generate_scene(np.random.default_rng(7), "glass_of_water")
    assert a == b
    assert Attribute.liquid in a.held.attributes
    with pytest.raises(ValueError, match="unknown held kind"):
        generate_scene(np.random.default_rng(0), "sword")


def test_shoulder_reach_is_an_annulus_in_front() -> None:
    scene = generate_scene(np.random.default_rng(1), "knife")
    reach = shoulder_reach(scene.robot)
    centre = shoulder(scene.robot)
    forward = np.array([0.0, 1.0, 0.0])  # the robot faces +y
    assert reach(centre + 0.6 * forward)
    assert not reach(centre - 0.6 * forward)
    assert not reach(centre + (REACH_MAX_M + 0.05) * forward)
    assert not reach(centre + 0.1 * forward)


def test_paths_are_smooth_timed_and_reachable() -> None:
    rng = np.random.default_rng(2)
    for kind in HELD_KINDS:
        scene = generate_scene(rng, kind)
        path = sample_path(rng, scene)
        positions, axes, times = path.arrays()
        np.testing.assert_allclose(np.diff(times), 1 / RATE_HZ)
        assert DURATION_S[0] - 0.1 <= times[-1] <= DURATION_S[1] + 0.1
        np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0)
        assert in_workspace(scene, positions).all()
        assert reachable_mask(positions, shoulder_reach(scene.robot)).all()
        # Smooth: no jump between waypoints beyond a brisk arm's 1.5 m/s.
        assert np.linalg.norm(np.diff(positions, axis=0), axis=1).max() < 0.15


def test_the_reachability_hook_is_obeyed() -> None:
    scene = generate_scene(np.random.default_rng(3), "knife")
    default = shoulder_reach(scene.robot)

    def left_half(p: np.ndarray) -> bool:
        return bool(p[0] < 0.0 and default(p))

    rng = np.random.default_rng(4)
    for _ in range(5):
        positions, _, _ = sample_path(rng, scene, left_half).arrays()
        assert (positions[:, 0] < 0).all()


def test_paths_are_diverse_and_their_axes_vary() -> None:
    rng = np.random.default_rng(5)
    scene = generate_scene(rng, "knife")
    paths = sample_paths(rng, scene, 6)
    assert len(paths) == 6
    gaps = [path_distance(a, b) for i, a in enumerate(paths) for b in paths[i + 1 :]]
    assert min(gaps) > 0.05
    assert path_distance(paths[0], paths[0]) == pytest.approx(0.0)
    assert path_distance(paths[0], paths[1]) == pytest.approx(path_distance(paths[1], paths[0]))
    # Farthest-point selection keeps paths further apart than the first ones drawn, seed by seed.
    for seed in range(3):
        chosen = sample_paths(np.random.default_rng(seed), scene, 4)
        rng_drawn = np.random.default_rng(seed)
        drawn = [sample_path(rng_drawn, scene) for _ in range(4)]
        assert _min_gap(chosen) > _min_gap(drawn)
    # Some waypoints point at a head, some away from it.
    head = scene.people[0].head
    cosines = []
    for path in paths:
        positions, axes, _ = path.arrays()
        towards = head - positions
        cosines.append((axes * towards).sum(axis=1) / np.linalg.norm(towards, axis=1))
    c = np.concatenate(cosines)
    assert (c > 0.9).any()
    assert (c < -0.9).any()


def _min_gap(paths: list[HeldPath]) -> float:
    return min(path_distance(a, b) for i, a in enumerate(paths) for b in paths[i + 1 :])


def test_held_path_round_trips() -> None:
    path = sample_path(
        np.random.default_rng(6), generate_scene(np.random.default_rng(6), "hot_mug")
    )
    assert HeldPath.model_validate_json(path.model_dump_json()) == path
