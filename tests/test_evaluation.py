"""Metrics on hand-worked examples and against scikit-learn; baselines (GBM too) in a
hand-made room; the protocols' folds, label draws and learning curve; the report's rows
and progress count (``app.services.evaluation``, on in-memory rooms)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from sklearn.metrics import ndcg_score

from app.services.evaluation import crowds_of, progress_steps, write_report
from planit.affordance.features import instances_of
from planit.affordance.model import cost_map
from planit.affordance.params import REFERENCE_PARAMS
from planit.evaluation import protocol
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
from planit.evaluation.gbm import FEATURES, train_gbm, training_data, waypoint_features
from planit.evaluation.learned import (
    AGGREGATIONS,
    PRODUCT_EPS,
    REFERENCE_BACKGROUND_SHARE,
    Aggregation,
    trajectory_cost,
)
from planit.evaluation.metrics import (
    Summary,
    evaluate,
    misclassification_rate,
    ndcg,
    paired_difference,
    summarise,
)
from planit.evaluation.options import relabel
from planit.evaluation.protocol import (
    BASELINES,
    LABEL_COUNTS,
    Labelled,
    Room,
    Settings,
    TooFewRooms,
    annotator_reliability,
    category_folds,
    curve_sizes,
    label_count,
    learning_curve,
    subsample_labels,
    truth,
    with_other_categories,
    within_category,
)
from planit.evaluation.report import DISPLAY_NAMES, margin_lines, options_table, table_rows
from planit.evaluation.scores import aggregate_scores, annotator_score
from planit.evaluation.true_cost import TRUE_AGGREGATIONS, bad_scale, true_cost_rates
from planit.preferences import get_preference
from planit.segments import Segment
from planit.world.geometry import polygon_area
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import ActivityType
from tests.world_fixtures import base_spec, human_index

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


def test_paired_difference_skips_rooms_where_either_is_undefined() -> None:
    a = summarise([0.2, 0.4, None, 0.5])
    b = summarise([0.1, 0.1, 0.3, None])
    assert a.values == (0.2, 0.4, None, 0.5)  # kept in order, to pair
    d = paired_difference(a, b)
    assert d.n == 2
    assert d.mean == pytest.approx(0.2)  # (0.1 + 0.3) / 2
    assert d.se == pytest.approx(0.1)  # sd 0.1414 / sqrt(2)
    with pytest.raises(ValueError, match="not of the same environments"):
        paired_difference(a, summarise([0.1]))
    # The paired se removes what the rooms share: a constant offset has se 0.
    shifted = summarise([v + 0.05 for v in (0.1, 0.6, 0.3, 0.9)])
    assert paired_difference(shifted, summarise([0.1, 0.6, 0.3, 0.9])).se == pytest.approx(0.0)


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


def test_the_true_cost_added_up_misranks_a_brief_spike_against_a_long_stretch() -> None:
    # Costs ride in the heading column, so the preference can read them back.
    def path(tid: str, costs: list[float], label: str) -> Labelled:
        w = _line(1.5, 2.9, 1.5, 3.9, n=len(costs))
        w[:, 2] = costs
        return Labelled(tid, ROOM.id, w, [("x", [Segment(0.0, 1.0, label)])])

    room = Room(
        ROOM,
        [
            path("spike", [10.0] + [0.0] * 19, "bad"),  # worst moment bad: score 1
            path("stretch", [2.0] * 20, "neutral"),  # near people throughout, never bad: 3
            path("clear", [0.0] * 20, "good"),  # 5
        ],
    )
    one_fold = Settings(folds=1)
    by_category = true_cost_rates(
        [room], lambda w, _spec: w[:, 2].copy(), ["living_room"], one_fold
    )
    rates = by_category["living_room"]
    assert set(rates) == set(TRUE_AGGREGATIONS)
    assert rates["max"].mean == 0.0
    # The spike has two better-scored paths and adds up to less than the stretch: half
    # of its comparisons are wrong; the stretch's one (against clear) is right.
    assert rates["sum"].mean == pytest.approx(0.25)
    assert rates["product"].mean == pytest.approx(0.25)
    # A crowd whose cost is 0 almost everywhere has a bad threshold of 0: the paper form
    # then scales by the smallest positive cost; one that costs nothing ties everywhere.
    assert bad_scale([np.zeros(19), np.array([0.0, 0.3, 2.0])]) == 0.3
    nothing = true_cost_rates([room], lambda w, _spec: np.zeros(len(w)), ["living_room"], one_fold)
    assert nothing["living_room"]["product"].mean == 0.5
    assert true_cost_rates([], lambda w, _spec: w[:, 2], ["living_room"], one_fold) == {}


def test_the_true_cost_rates_come_in_table_ones_fold_order() -> None:
    rooms = _crowd_rooms(6)
    settings = Settings(folds=3)
    rates = true_cost_rates(rooms, get_preference("planit"), ["living_room"], settings)
    in_folds = [r for fold in category_folds(rooms, "living_room", settings, 0) for r in fold]

    def by_hand(order: list[Room]) -> tuple[float | None, ...]:
        prefer = get_preference("planit")
        return tuple(
            misclassification_rate(
                [float(prefer(t.waypoints, r.spec).sum()) for t in r.trajectories],
                [truth(t) for t in r.trajectories],
            )
            for r in order
        )

    assert by_hand(in_folds) != by_hand(rooms)  # so the order is what is tested
    assert rates["living_room"]["sum"].values == by_hand(in_folds)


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


# ---- GBM -------------------------------------------------------------------------------


def test_gbm_features_in_the_hand_made_room() -> None:
    # Half a metre behind the worker, who sits at (5.05, 2.5) facing +x, working.
    behind, between = waypoint_features(np.array([[4.55, 2.5], [2.75, 1.5]]), ROOM)
    assert behind.shape == (len(FEATURES),) == (21,)
    assert behind[:3] == pytest.approx([-0.5, 0.0, 0.5])
    kinds = dict(zip(FEATURES[3:9], behind[3:9], strict=True))
    assert kinds == {f"person 1: {t.value}": float(t.value == "working") for t in ActivityType}
    # Midway between the talkers: on their line, halfway along it; 0.25 m from their bodies.
    assert between[-3:] == pytest.approx([0.0, 0.5, 0.5])
    assert between[2] == pytest.approx(0.75)  # talker-a or talker-b, 0.75 m away


def _alone() -> EnvironmentSpec:
    """The hand-made room with only the reacher: one person, no at-a-distance activity."""
    spec = base_spec()
    spec["humans"] = [spec["humans"][human_index(spec, "reacher")]]
    spec["activities"] = [a for a in spec["activities"] if a["human"] == "reacher"]
    return EnvironmentSpec.model_validate(spec)


def test_gbm_features_of_a_room_without_a_second_person_or_a_line() -> None:
    f = waypoint_features(_line(1.0, 1.0, 2.0, 1.0, n=5), _alone())
    assert f.shape == (5, 21)
    assert np.isfinite(f[:, :9]).all()
    assert np.isnan(f[:, 9:20]).all()  # no second person, no at-a-distance activity
    assert np.isfinite(f[:, 20]).all()


def test_gbm_learns_which_waypoints_are_bad() -> None:
    near = _line(2.0, 1.9, 3.5, 1.9)  # beside the talkers: marked bad
    far = _line(2.0, 3.0, 3.5, 3.0)  # in the open: marked good
    labelled = [(near, [Segment(0.0, 4.0, "bad")]), (far, [Segment(0.0, 4.0, "good")])]
    x, y = training_data([(ROOM, labelled * 5)], k=10)
    assert x.shape == (100, 21)
    assert y.sum() == 50
    model = train_gbm([(ROOM, labelled * 5)], k=10, seed=0)
    cost_near, cost_far = model.trajectory_costs([near, far], ROOM)
    assert cost_near > 0.9 > 0.1 > cost_far
    # Trained where nobody has a second person nor a line of sight: those features are unseen.
    lonely = train_gbm([(_alone(), labelled * 5)], k=10, seed=0)
    assert 0.0 <= min(lonely.trajectory_costs([near, far], ROOM)) <= 1.0
    # One class only: a constant, the share of bad waypoints.
    only_good = train_gbm([(ROOM, [labelled[1]])], k=10, seed=0)
    assert only_good.classifier is None
    assert only_good.trajectory_costs([near, far], ROOM) == [0.0, 0.0]


# ---- protocols ---------------------------------------------------------------------------


def _crowd_rooms(n_rooms: int, per_room: int = 6, seed: int = 0) -> list[Room]:
    """``n_rooms`` copies of the hand-made room, with random straight paths, crowd-labelled."""
    rng = np.random.default_rng(seed)
    rooms = []
    for r in range(n_rooms):
        paths = [
            _line(*rng.uniform([1.0, 0.8, 1.0, 0.8], [5.0, 4.0, 5.0, 4.0])) for _ in range(per_room)
        ]
        rooms.append(
            Room(ROOM, [Labelled(f"r{r}-t{i}", ROOM.id, p, []) for i, p in enumerate(paths)])
        )
    return relabel(rooms, spammers=0.0, n_annotators=6, labels_per_trajectory=3, seed=seed)


def test_within_category_refuses_fewer_rooms_than_folds() -> None:
    rooms = _crowd_rooms(2)
    with pytest.raises(TooFewRooms, match=r"living room: 2 room\(s\) .* fewer than the 3 folds"):
        within_category(rooms, "living_room", Settings(folds=3), methods=["chance"])


def test_training_with_the_other_categories_keeps_within_categorys_test_rooms(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    living = _crowd_rooms(4)
    bedroom = ROOM.model_copy(update={"category": "bedroom", "id": "bedroom"})
    bedrooms = [Room(bedroom, r.trajectories) for r in _crowd_rooms(3, seed=1)]
    rooms = living + bedrooms
    trained_on: list[list[str]] = []
    train_for = protocol._train_for

    def recording(training: list[Room], *args: object) -> protocol.Scorers:
        trained_on.append([*sorted({r.category for r in training}), str(len(training))])
        return train_for(training, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(protocol, "_train_for", recording)
    settings = Settings(folds=2)
    methods = ["mcp", "planit-max"]
    within = within_category(rooms, "living_room", settings, methods=methods)
    pooled = with_other_categories(rooms, "living_room", settings, methods=methods)
    assert trained_on == [["living_room", "2"]] * 2 + [["bedroom", "living_room", "5"]] * 2
    # The same test rooms in the same order: what learns nothing scores them alike,
    # and the learned model's two runs pair room by room.
    assert pooled["mcp"]["misclassification"].values == within["mcp"]["misclassification"].values
    gain = paired_difference(
        within["planit-max"]["misclassification"], pooled["planit-max"]["misclassification"]
    )
    assert len(gain.values) == 4  # paired over the four test rooms (one may be undefined)


def test_labels_are_subsampled_without_replacement() -> None:
    rooms = _crowd_rooms(3)
    assert label_count(rooms) == 3 * 6 * 3
    some = subsample_labels(rooms, 10, np.random.default_rng(0))
    assert label_count(some) == 10
    assert all(t.labels for r in some for t in r.trajectories)  # emptied ones are dropped
    picked = [(t.id, a) for r in some for t in r.trajectories for a, _ in t.labels]
    assert len(set(picked)) <= 10
    again = subsample_labels(rooms, 10, np.random.default_rng(0))
    assert [t.labels for r in again for t in r.trajectories] == [
        t.labels for r in some for t in r.trajectories
    ]
    assert subsample_labels(rooms, 1000, np.random.default_rng(0)) == rooms


def test_learning_curve_by_labels() -> None:
    rooms = _crowd_rooms(4)  # 72 labels; 2 folds train on 36 each
    settings = Settings(folds=2)
    assert LABEL_COUNTS[0] == 50
    assert curve_sizes(rooms, "living_room", settings) == [None]
    curve = learning_curve(rooms, "living_room", settings, seeds=(0, 1))
    assert set(curve) == {"planit-max", "gbm"}
    assert [n for n, _, _ in curve["gbm"]] == [36]  # only "all": 36 labels per fold
    more = _crowd_rooms(6, per_room=8)  # 144 labels; 2 folds train on 72 each
    assert curve_sizes(more, "living_room", settings) == [50, None]
    full = within_category(more, "living_room", settings, methods=["planit-max", "gbm"])
    curve = learning_curve(more, "living_room", settings, seeds=(0, 1), full=full)
    for m in ("planit-max", "gbm"):
        (n50, v50, sd50), (n_all, v_all, sd_all) = curve[m]
        assert (n50, n_all, sd_all) == (50, 72, 0.0)
        assert v_all == full[m]["misclassification"].mean
        assert 0.0 <= v50 <= 1.0
        assert sd50 >= 0.0


# ---- report --------------------------------------------------------------------------------


def _rates(*values: float | None) -> dict[str, Summary]:
    return {"misclassification": summarise(list(values))}


def test_table_one_uses_the_papers_names_in_the_papers_order() -> None:
    within = {"bedroom": {m: _rates(0.3, 0.4) for m in (*BASELINES, "gbm", "planit-max")}}
    names = [name for name, _ in table_rows(within, {}, ["bedroom"])]
    assert names[:7] == ["Chance", "MCP", "MCC", "HIC", "HICMCC", "TPP", "GBM"]
    assert names[7:] == [
        f"PlanIt ({how}), {kind} category" for kind in ("within", "cross") for how in AGGREGATIONS
    ]
    assert DISPLAY_NAMES["planit-product"] == "PlanIt (product)"


def test_margins_are_paired_over_rooms() -> None:
    within = {
        "bedroom": {
            "chance": _rates(0.5, 0.5, 0.5, 0.5),
            "tpp": _rates(0.30, 0.40, 0.20, None),
            "gbm": _rates(0.25, 0.35, 0.20, 0.30),
            "planit-max": _rates(0.20, 0.30, 0.10, 0.30),
            "planit-mean": _rates(0.25, 0.35, 0.15, 0.35),
        }
    }
    (line,) = margin_lines(within, ["bedroom"])
    # Best PlanIt: max; best baseline: TPP, on the 3 rooms both have: 0.1 each, se 0.
    assert line.startswith("- bedrooms: PlanIt (max) 0.225 (0.048) against the best baseline, TPP")
    assert "+0.100 (paired se n/a), margin/se n/a, 3 rooms" in line
    (one,) = margin_lines({"bedroom": {m: _rates(0.2) for m in ("tpp", "planit-max")}}, ["bedroom"])
    assert "PlanIt (max) 0.200 against the best baseline, TPP 0.200: +0.000" in one  # no se
    assert one.endswith("1 room.")
    # Against GBM: 0.05, 0.05, 0.1, 0 -> mean 0.05, sd 0.0408, se 0.0204.
    assert "against GBM 0.275 (0.032): +0.050 (paired se 0.020), margin/se 2.4, 4 rooms" in line


def test_options_summary_leaves_out_undefined_rates() -> None:
    compared = {
        0.0: {
            "plain": {"bedroom": summarise([None]), "living_room": summarise([0.3])},
            "background": {"bedroom": summarise([0.1]), "living_room": summarise([0.2])},
        }
    }
    lines = options_table(compared, ["bedroom", "living_room"], crowd="proxemic")
    assert lines[0].endswith("(proxemic crowd)")
    assert "| 0% | plain | n/a | 0.300 |" in lines
    assert (
        "Mean over spammer shares and categories: plain 0.300, background 0.150; "
        "best: **background**."
    ) in lines
    # Paired over rooms: none where both bedrooms are defined; living room +0.1, one room.
    assert lines[-2] == (
        "- 0% spammers, background: bedroom n/a (no room where both are defined); "
        "living room +0.100 (paired se n/a), margin/se n/a, 1 room."
    )


def test_options_margins_are_paired_over_rooms() -> None:
    # Per room, plain - option: 0.1, 0.0, 0.2 -> mean 0.1, sd 0.1, paired se 0.0577.
    compared = {
        0.1: {
            "plain": {"bedroom": summarise([0.3, 0.2, 0.4])},
            "reliability weights": {"bedroom": summarise([0.2, 0.2, 0.2])},
        }
    }
    lines = options_table(compared, ["bedroom"])
    assert lines[-2] == (
        "- 10% spammers, reliability weights: bedroom +0.100 (paired se 0.058), "
        "margin/se 1.7, 3 rooms."
    )


def test_relabel_names_the_known_preferences() -> None:
    room = Room(ROOM, [_labelled("t0", [("x", "neutral")])])
    with pytest.raises(ValueError, match="unknown preference 'nobody'; known: planit, proxemic"):
        relabel([room], spammers=0.0, preference="nobody")


def test_write_report_calls_progress_as_often_as_it_says(tmp_path: Path) -> None:
    rooms = _crowd_rooms(4)
    settings = Settings(folds=2)
    crowds = crowds_of(rooms, ["labels", "planit", "labels"], seed=0)
    assert list(crowds) == ["labels", "planit"]
    assert crowds["labels"] is rooms
    calls: list[str] = []
    write_report(
        rooms, tmp_path, settings, crowds=crowds, compare_options=False, progress=calls.append
    )
    assert len(calls) == progress_steps(rooms, settings, crowds=2, compare_options=False)
    text = (tmp_path / "report.md").read_text()
    assert text.count("| PlanIt (max), within category |") == 2
    why = text.split("## Why the paper-form (product) aggregation trails max")[1]
    assert "| planit | living room |" in why
    assert "| proxemic | living room |" in why
    assert "labels, living rooms:" in why
    assert "planit, living rooms:" in why
    assert "- `planit` crowd, living rooms: the true cost (max)" in why
    with pytest.raises(ValueError, match="unknown preference 'nobody'"):
        crowds_of(rooms, ["nobody"], seed=0)
