"""Metrics on hand-worked examples and against scikit-learn; baselines in a hand-made room."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.metrics import ndcg_score

from planit.affordance.features import instances_of
from planit.affordance.model import cost_map
from planit.affordance.params import REFERENCE_PARAMS
from planit.evaluation.baselines import (
    hic_cost,
    hicmcc_cost,
    interference,
    mcc_cost,
    mcp_cost,
    nearest_object_distance,
    tpp_features,
    train_tpp,
)
from planit.evaluation.learned import (
    AGGREGATIONS,
    PRODUCT_EPS,
    REFERENCE_BACKGROUND_SHARE,
    Aggregation,
    trajectory_cost,
)
from planit.evaluation.metrics import evaluate, misclassification_rate, ndcg, summarise
from planit.evaluation.options import relabel
from planit.evaluation.protocol import Labelled, Room, annotator_reliability
from planit.evaluation.scores import aggregate_scores, annotator_score
from planit.segments import Segment
from planit.world.geometry import polygon_area
from planit.world.spec import EnvironmentSpec
from tests.world_fixtures import base_spec

# ---- metrics ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("costs", "scores", "expected"),
    [
        ([3, 2, 1], [1, 3, 5], 0.0),  # lower cost for every better trajectory
        ([1, 2, 3], [1, 3, 5], 1.0),  # exactly backwards
        ([1, 1, 1], [1, 3, 5], 0.5),  # all tied: each comparison counts one half
        # T0: S={T2}, cost 1 < 2: right (0). T1: S={T2}, tie (1/2). T2: nobody better.
        ([2, 1, 1], [1, 1, 5], 0.25),
        ([5, 1, 3, 2], [3, 3, 3, 3], None),  # nobody is better than anybody
    ],
)
def test_misclassification_by_hand(
    costs: list[float], scores: list[float], expected: float | None
) -> None:
    assert misclassification_rate(costs, scores) == expected


def test_ndcg_by_hand() -> None:
    assert ndcg([1, 2, 3], [5, 3, 1]) == 1.0
    backwards = (1 + 3 / math.log2(3) + 5 / 2) / (5 + 3 / math.log2(3) + 1 / 2)
    assert ndcg([3, 2, 1], [5, 3, 1]) == pytest.approx(backwards)
    assert ndcg([3, 2, 1], [5, 3, 1], k=1) == pytest.approx(1 / 5)
    # A tie in cost between the best and the worst: their gains are averaged over both places.
    tied = ((5 + 1) / 2 * (1 + 1 / math.log2(3)) + 3 / 2) / (5 + 3 / math.log2(3) + 1 / 2)
    assert ndcg([1, 2, 1], [5, 3, 1]) == pytest.approx(tied)


@pytest.mark.parametrize("k", [1, 3, 5, None])
def test_ndcg_agrees_with_scikit_learn(k: int | None) -> None:
    rng = np.random.default_rng(k or 0)
    for _ in range(200):
        n = int(rng.integers(2, 12))
        scores = rng.choice([1.0, 3.0, 5.0], n)
        costs = rng.integers(0, 4, n).astype(float)  # many ties
        expected = ndcg_score([scores], [-costs], k=k)
        assert ndcg(costs, scores, k) == pytest.approx(expected)


def test_summaries_over_environments() -> None:
    s = summarise([0.2, 0.4, None, 0.6])
    assert s.mean == pytest.approx(0.4)
    assert s.n == 3
    assert s.se == pytest.approx(0.2 / math.sqrt(3))
    metrics = evaluate([([1, 2, 3], [5, 3, 1]), ([3, 2, 1], [5, 3, 1])])
    assert metrics["misclassification"].mean == pytest.approx(0.5)
    assert set(metrics) == {"misclassification", "ndcg@1", "ndcg@3", "ndcg@5", "ndcg@all"}


def test_ground_truth_scores() -> None:
    assert annotator_score([Segment(0, 1, "good"), Segment(1, 2, "bad")]) == 1
    assert aggregate_scores([1, 3, 5, 5]) == 4.0
    assert aggregate_scores([1, 3, 5], "min") == 1.0
    assert aggregate_scores([1, 5], "reliability", [0.9, 0.1]) == pytest.approx(1.4)
    with pytest.raises(ValueError, match="one reliability per score"):
        aggregate_scores([1, 5], "reliability")


# ---- baselines in the hand-made room ------------------------------------------------------

ROOM = EnvironmentSpec.model_validate(base_spec())
#: Floor points of ROOM (6 m x 5 m) on a grid, (N, 2).
ROOM_GRID = np.stack(
    np.meshgrid(np.linspace(0.5, 5.5, 41), np.linspace(0.5, 4.5, 33)), axis=-1
).reshape(-1, 2)


def _line(x0: float, y0: float, x1: float, y1: float, n: int = 40) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return np.stack([x0 + (x1 - x0) * s, y0 + (y1 - y0) * s, np.zeros(n), s * 4.0], axis=1)


def test_nearest_object_distance_counts_people_from_their_edge() -> None:
    # 1 m right of talker-b's centre (3.5, 1.5): 1 - 0.25 m body radius.
    assert nearest_object_distance(np.array([[4.5, 1.5]]), ROOM)[0] == pytest.approx(0.75)


def test_mcp_prefers_the_path_with_more_clearance() -> None:
    open_path = _line(1.8, 3.2, 4.2, 3.2)
    by_the_sofa = _line(1.8, 3.8, 4.2, 3.8)
    assert mcp_cost(open_path, ROOM) < mcp_cost(by_the_sofa, ROOM)


def test_mcc_penalises_passing_within_a_metre() -> None:
    clear = _line(2.0, 3.0, 3.5, 3.0)  # at least 1 m from everything
    near_talkers = _line(2.0, 2.0, 3.5, 2.0)  # 0.25 m from their bodies
    assert mcc_cost(clear, ROOM) == 0.0
    assert mcc_cost(near_talkers, ROOM) > 0.3


def test_hic_counts_crossings_of_a_watchers_line_of_sight() -> None:
    # The watcher (3, 4.4) looks at the TV (0.25, 2.5): the line passes x = 1.5 at y = 3.36.
    across = _line(1.5, 2.9, 1.5, 3.9)
    short_of_it = _line(1.5, 2.9, 1.5, 3.2)
    back_and_forth = np.concatenate([across, across[::-1]])
    assert interference(across, ROOM).line_of_sight == 1
    assert interference(short_of_it, ROOM).line_of_sight == 0
    assert interference(back_and_forth, ROOM).line_of_sight == 2
    # Between the talkers: their line, and both personal spaces.
    between = interference(_line(2.75, 0.6, 2.75, 2.4), ROOM)
    assert (between.line_of_sight, between.personal_space) == (1, 2)
    # Behind the worker, who sits at (5.05, 2.5) facing the desk on +x.
    assert interference(_line(4.2, 1.6, 4.2, 3.4), ROOM).behind == 1
    assert hic_cost(across, ROOM) >= 1
    assert hicmcc_cost(across, ROOM) == hic_cost(across, ROOM) * mcc_cost(across, ROOM)


def test_tpp_learns_to_order_a_separable_set() -> None:
    rng = np.random.default_rng(0)
    phi = rng.normal(size=(80, 8))
    true_w = np.array([1.0, -2.0, 0.5, 0.0, 0.0, 3.0, 0.0, -1.0])
    cost = phi @ true_w
    pairs = [(i, j) for i in range(80) for j in range(80) if cost[i] < cost[j] - 0.5]
    train = [pairs[i] for i in rng.permutation(len(pairs))[: len(pairs) // 2]]
    model = train_tpp(list(phi), train, rng=rng)
    right = sum(model.cost(phi[b]) < model.cost(phi[w]) for b, w in pairs)
    assert right / len(pairs) > 0.97
    assert tpp_features(_line(1.5, 2.9, 1.5, 3.9), ROOM)[5] == 1  # the crossing feature


def test_learned_trajectory_cost_aggregations() -> None:
    path = _line(1.5, 2.9, 1.5, 3.9)
    instances = instances_of(ROOM)
    c = cost_map(path[:, :2], instances, REFERENCE_PARAMS)
    assert trajectory_cost(path, instances, REFERENCE_PARAMS, "max") == pytest.approx(c.max())
    assert trajectory_cost(path, instances, REFERENCE_PARAMS, "mean") == pytest.approx(c.mean())
    logsum = trajectory_cost(path, instances, REFERENCE_PARAMS, "logsum")
    assert logsum == pytest.approx(float(np.sum(np.log(c + PRODUCT_EPS))))
    area = polygon_area(ROOM.room.polygon)
    product = trajectory_cost(path, instances, REFERENCE_PARAMS, "product", area=area)
    c_bg = REFERENCE_BACKGROUND_SHARE / area
    eta_room = REFERENCE_PARAMS.eta[instances.type_index].sum()
    q = c * eta_room / (c * eta_room + c_bg)  # P(a bad label here is the activity's)
    assert product == pytest.approx(float(-np.log1p(-q).sum()))
    with pytest.raises(ValueError, match="area"):
        trajectory_cost(path, instances, REFERENCE_PARAMS, "product")
    # Crossing the watcher's line costs more than staying short of it, every way.
    short = _line(1.5, 2.9, 1.5, 3.2)
    for how in AGGREGATIONS:
        crossing = trajectory_cost(path, instances, REFERENCE_PARAMS, how, area=area)
        staying = trajectory_cost(short, instances, REFERENCE_PARAMS, how, area=area)
        assert crossing > staying, how


def test_the_product_is_cumulative() -> None:
    """Each waypoint adds a cost >= 0: a longer path never looks better for its length alone."""
    instances = instances_of(ROOM)
    area = polygon_area(ROOM.room.polygon)
    c = cost_map(ROOM_GRID, instances, REFERENCE_PARAMS)
    far, near = ROOM_GRID[np.argsort(c)[:40]], ROOM_GRID[np.argsort(c)[-5:]]
    waypoints = np.column_stack([far, np.zeros(len(far))])
    more = np.column_stack([np.r_[far, near], np.zeros(len(far) + 5)])

    def cost(w: np.ndarray, how: Aggregation) -> float:
        return trajectory_cost(w, instances, REFERENCE_PARAMS, how, area=area)

    assert cost(waypoints, "product") >= 0
    assert cost(more, "product") > cost(waypoints, "product")  # annoying waypoints add
    twice = np.r_[waypoints, waypoints]
    assert cost(twice, "product") - cost(waypoints, "product") < 0.05  # empty ones hardly do
    assert cost(twice, "logsum") < cost(waypoints, "logsum") - 10  # the literal form falls


def _labelled(tid: str, labels: list[tuple[str, str]]) -> Labelled:
    return Labelled(
        tid,
        ROOM.id,
        _line(1.5, 2.9, 1.5, 3.9),
        [(a, [Segment(0.0, 1.0, lab)]) for a, lab in labels],
    )


def test_annotators_who_disagree_are_less_reliable() -> None:
    room = Room(
        ROOM,
        [
            _labelled("t0", [("ann", "bad"), ("bob", "bad"), ("odd", "good")]),
            _labelled("t1", [("ann", "good"), ("bob", "good"), ("odd", "bad")]),
        ],
    )
    reliability = annotator_reliability([room])
    assert reliability["ann"] == reliability["bob"] > reliability["odd"]
    assert reliability["odd"] == pytest.approx(0.0)  # a full 4 points off the others, twice


def test_relabel_keeps_the_trajectories_and_adds_spammers() -> None:
    room = Room(ROOM, [_labelled(f"t{i}", [("x", "neutral")]) for i in range(6)])
    relabelled = relabel([room], spammers=0.5, n_annotators=4, labels_per_trajectory=2, seed=1)
    assert [t.id for t in relabelled[0].trajectories] == [t.id for t in room.trajectories]
    assert all(len(t.labels) == 2 for t in relabelled[0].trajectories)
    assert {a for t in relabelled[0].trajectories for a, _ in t.labels} <= {
        f"sim-{i:04d}" for i in range(4)
    }
