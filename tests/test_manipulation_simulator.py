"""The manipulation crowd simulator, the baselines and their evaluation, the heat clouds."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planit.evaluation.metrics import misclassification_rate
from planit.manipulation.baselines import (
    BASELINES,
    RULE_RADIUS_M,
    distance_cost,
    distance_people_cost,
    evaluate_methods,
    learned_method,
    rule_cost,
    split_scenes,
)
from planit.manipulation.heatcloud import CLOUD_SIZE, cloud_image, cost_grid, project, slices_image
from planit.manipulation.model import cost, instances_of
from planit.manipulation.pipeline import bad_training_set, simulate_study
from planit.manipulation.simulator import (
    TRUE_PARAMS,
    clearance_cost,
    pair_cost,
    simulate_labels,
    true_scores,
)
from planit.manipulation.spec import targets
from tests.manipulation_fixtures import scene_with, straight_path

HEAD = (0.8, 0.0, 1.2)


def test_the_truths_dislike_a_knife_pointing_at_a_face() -> None:
    scene = scene_with("knife")
    near_at = straight_path((0.45, 0.0, 1.2), (0.5, 0.0, 1.2), (1.0, 0.0, 0.0))
    near_away = straight_path((0.45, 0.0, 1.2), (0.5, 0.0, 1.2), (-1.0, 0.0, 0.0))
    far = straight_path((-0.5, -0.3, 1.0), (-0.45, -0.3, 1.0), (1.0, 0.0, 0.0))
    for truth in (pair_cost, clearance_cost):
        assert (
            truth(scene, near_at).mean() > truth(scene, near_away).mean() > truth(scene, far).mean()
        )
    assert TRUE_PARAMS.eta.sum() == pytest.approx(1.0)


def test_the_clearance_rule_dislikes_water_above_a_laptop() -> None:
    scene = scene_with("glass_of_water")
    laptop = scene.objects[0]
    x, y, z = laptop.position
    top = z + laptop.size[2]
    above = straight_path((x, y, top + 0.1), (x + 0.02, y, top + 0.1), (0.0, 0.0, 1.0))
    beside = straight_path((x + 0.35, y, top + 0.1), (x + 0.37, y, top + 0.1), (0.0, 0.0, 1.0))
    assert clearance_cost(scene, above).min() > clearance_cost(scene, beside).max()
    knife = scene_with("knife")
    # A knife near a laptop breaks only the small clearance rule; it has no "above" term.
    assert clearance_cost(knife, above).max() < clearance_cost(scene, above).min()


def test_simulated_labels_mark_the_costly_stretches_bad() -> None:
    study = simulate_study(np.random.default_rng(0), n_scenes=9, paths_per_scene=4, noise=0.0)
    assert len(study.labelled) == 9 * 4
    bad: list[np.ndarray] = []
    other: list[np.ndarray] = []
    for item in study.labelled:
        c = study.costs[item.scene][study.paths[item.scene].index(item.path)]
        times = np.asarray(item.path.times)
        assert len(item.labels) == 3
        for _, segments in item.labels:
            assert segments[0].start_s == 0.0
            assert all(a.end_s == b.start_s for a, b in itertools.pairwise(segments))
            for seg in segments:
                inside = (times >= seg.start_s) & (times < seg.end_s)
                (bad if seg.label == "bad" else other).append(c[inside])
    assert np.concatenate(bad).mean() > 3 * np.concatenate(other).mean()
    scores = study.scores
    assert [len(s) for s in scores] == [4] * 9
    assert set(np.concatenate(scores).tolist()) <= {1, 3, 5}
    data = bad_training_set(study, range(9))
    assert data.n_waypoints > 0


def test_labels_follow_their_costs() -> None:
    rng = np.random.default_rng(1)
    scene = scene_with("knife")
    paths = [straight_path((0.0, -0.2, 1.0), (0.5, 0.0, 1.2), (1.0, 0.0, 0.0), n=30)]
    costs = [[np.repeat([0.0, 1.0], 15)]]  # fine, then bad for 1.5 s
    labelled = simulate_labels(
        [scene], [paths], costs, rng, annotators=5, labels_per_path=5, noise=0.0
    )
    for _, segments in labelled[0].labels:
        assert segments[-1].label == "bad"  # the costliest end
    assert true_scores(costs)[0].tolist() == [1]


def test_baselines_against_plain_computations() -> None:
    scene = scene_with("knife")
    path = straight_path((0.0, 0.0, 1.2), (0.6, 0.0, 1.2), (1.0, 0.0, 0.0))
    positions, _, _ = path.arrays()
    every = np.array([t.position for t in targets(scene)])
    people = np.array([t.position for t in targets(scene) if t.is_human])
    nearest = min(np.linalg.norm(p - q) for p in positions for q in every)
    assert distance_cost(scene, path) == pytest.approx(-nearest)
    assert distance_people_cost(scene, path) == pytest.approx(
        -min(np.linalg.norm(p - q) for p in positions for q in people)
    )
    # The last waypoints come within RULE_RADIUS_M of the head or point at it from close by.
    head = np.asarray(HEAD)
    close = np.linalg.norm(positions - head, axis=1)
    assert rule_cost(scene, path) >= (close < RULE_RADIUS_M).sum()
    assert rule_cost(scene, path) == (close < 0.6).sum()  # all point at the head along +x
    away = straight_path((-0.5, -0.3, 1.0), (-0.4, -0.3, 1.0), (-1.0, 0.0, 0.0))
    assert rule_cost(scene, away) == 0.0


def test_evaluation_on_held_out_scenes() -> None:
    train, test = split_scenes(10, 0.3, np.random.default_rng(0))
    assert sorted(train + test) == list(range(10))
    assert len(test) == 3
    study = simulate_study(np.random.default_rng(2), n_scenes=6, paths_per_scene=5)
    truth = learned_method(TRUE_PARAMS, "max")
    report = evaluate_methods(
        study.scenes, study.paths, study.scores, {"truth": truth, **BASELINES}
    )
    # The noise-free scores are the truth's own waypoint levels: its max cost never misranks.
    assert report["truth"]["misclassification"].mean == 0.0
    for name in BASELINES:
        m = report[name]["misclassification"]
        values = [
            misclassification_rate([BASELINES[name](sc, p) for p in ps], s)
            for sc, ps, s in zip(study.scenes, study.paths, study.scores, strict=True)
        ]
        defined = [v for v in values if v is not None]
        assert m.mean == pytest.approx(np.mean(defined))


def test_heat_cloud_grid_and_pictures() -> None:
    scene = scene_with("knife")
    grid = cost_grid(scene, TRUE_PARAMS, (1.0, 0.0, 0.0), cell_m=0.1)
    assert grid.values.shape == tuple(len(t) for t in grid.ticks) == grid.reachable.shape
    points = grid.points()
    axes = np.tile([1.0, 0.0, 0.0], (len(points), 1))
    np.testing.assert_allclose(
        grid.values.ravel(), cost(points, axes, instances_of(scene), TRUE_PARAMS)
    )
    image = slices_image(scene, grid, (1.0, 0.0, 0.0), (1.0, 1.2))
    assert image.ndim == 3
    assert image.dtype == np.uint8
    assert (image != 255).any()
    cloud = cloud_image(scene, grid, quantile=0.9)
    assert cloud.shape == (CLOUD_SIZE[1], CLOUD_SIZE[0], 3)
    # The camera looks at the workspace's centre: it lands in the middle of the picture.
    lo, hi = (np.asarray(c) for c in scene.workspace)
    uv, depth = project(scene, ((lo + hi) / 2)[None])
    np.testing.assert_allclose(uv[0], np.array(CLOUD_SIZE) / 2, atol=1e-6)
    assert depth[0] > 0
    # Coloured (non-grey) points are drawn: the costly cells.
    colour = np.ptp(cloud.astype(int), axis=2) > 30
    assert colour.sum() > 100
