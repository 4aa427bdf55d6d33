"""Informativeness scores (planit.active.informativeness) against naive references."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planit.active import informativeness as inf
from planit.active.informativeness import CandidateRoom
from planit.affordance.em import EMConfig, fit, training_set
from planit.affordance.features import Instances
from planit.affordance.model import cost_map
from planit.affordance.params import REFERENCE_PARAMS, TYPE_INDEX, AffordanceParams
from planit.affordance.starts import random_params
from planit.evaluation.learned import AGGREGATIONS, trajectory_cost

WALKING, WATCHING = TYPE_INDEX["walking"], TYPE_INDEX["watching"]
CONFIG = EMConfig(max_iter=500, n_restarts=1, background=True)


def _instances(*rows: tuple[int, tuple[float, float], tuple[float, float]]) -> Instances:
    types, human, target = zip(*rows, strict=True)
    h, t = np.array(human, dtype=float), np.array(target, dtype=float)
    facing = np.arctan2(t[:, 1] - h[:, 1], t[:, 0] - h[:, 0])
    return Instances(np.array(types, dtype=np.int64), h, t, facing)


def _line(a: tuple[float, float], b: tuple[float, float], n: int = 30) -> np.ndarray:
    """A straight path from a to b as stored: x, y, θ, t (n, 4)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    xy = (1 - s) * np.array(a) + s * np.array(b)
    theta = np.full((n, 1), np.arctan2(b[1] - a[1], b[0] - a[0]))
    return np.hstack([xy, theta, s * 10.0])


def _walking_room(rng: np.random.Generator, n: int, shift: float = 0.0) -> inf.TrainingRoom:
    """A walking instance and ``n`` bad-labelled waypoints on its human-target line."""
    inst = _instances((WALKING, (shift, 0.0), (shift + 3.0, 0.0)))
    points = np.column_stack([shift + rng.uniform(0.5, 2.5, n), rng.normal(0.0, 0.2, n)])
    return points, inst


def _fitted(training: list[inf.TrainingRoom], areas: list[float]) -> AffordanceParams:
    data = training_set(training, areas=areas)
    return fit(data, np.random.default_rng(0), CONFIG, init=REFERENCE_PARAMS).params


def _rank_naive(costs: np.ndarray) -> np.ndarray:
    n = len(costs)
    if n == 1:
        return np.array([0.5])
    out = []
    for i in range(n):
        less = sum(1 for j in range(n) if costs[j] < costs[i])
        same = sum(1 for j in range(n) if j != i and costs[j] == costs[i])
        out.append((less + 0.5 * same) / (n - 1))
    return np.array(out)


def test_bands_against_a_naive_sort() -> None:
    rng = np.random.default_rng(4)
    for n, n_bands in [(1, 3), (7, 3), (30, 4), (100, 3), (5, 1), (3, 5)]:
        scores = rng.integers(0, 4, n).astype(float)  # many ties
        order = sorted(range(n), key=lambda i: (-scores[i], i))
        naive = np.empty(n, dtype=np.int64)
        for position, i in enumerate(order):
            naive[i] = position * n_bands // n
        got = inf.bands(scores, n_bands)
        assert got.tolist() == naive.tolist()
        counts = np.bincount(got, minlength=n_bands)
        assert counts.max() - counts[counts > 0].min() <= 1
        if n >= n_bands:
            assert set(got.tolist()) == set(range(n_bands))
    assert inf.bands(np.array([1.0, 3.0, 2.0]), 3).tolist() == [2, 0, 1]  # 0: the highest
    assert inf.bands(np.array([np.nan, 0.0]), 2).tolist() == [1, 0]
    assert inf.bands(np.zeros(0), 3).tolist() == []
    with pytest.raises(ValueError, match="n_bands"):
        inf.bands(np.ones(2), 0)


def test_within_room_ranks_against_a_naive_count() -> None:
    rng = np.random.default_rng(5)
    for n in (1, 2, 5, 12):
        costs = rng.integers(0, 3, n).astype(float)
        np.testing.assert_allclose(inf.within_room_ranks(costs), _rank_naive(costs))


def _candidate_rooms(rng: np.random.Generator) -> list[CandidateRoom]:
    inst = _instances((WALKING, (0.0, 0.0), (3.0, 0.0)), (WATCHING, (0.0, 3.0), (3.0, 4.0)))
    paths = [_line(tuple(rng.uniform(-1, 4, 2)), tuple(rng.uniform(-1, 4, 2))) for _ in range(6)]
    single = CandidateRoom(inst, 20.0, [_line((0, -1), (3, 1))])
    return [CandidateRoom(inst, 25.0, paths), single]


def test_path_costs_match_trajectory_cost() -> None:
    for room in _candidate_rooms(np.random.default_rng(6)):
        for how in AGGREGATIONS:
            expected = [
                trajectory_cost(p, room.instances, REFERENCE_PARAMS, how, area=room.area)
                for p in room.paths
            ]
            got = inf.path_costs(room, REFERENCE_PARAMS, how)
            np.testing.assert_allclose(got, expected, rtol=1e-10)


def test_rank_disagreement_against_a_naive_reference() -> None:
    rng = np.random.default_rng(7)
    members = [REFERENCE_PARAMS, *(random_params(rng) for _ in range(3))]
    members = [m.replace(eta=m.eta / m.eta.sum()) for m in members]
    rooms = _candidate_rooms(rng)
    got = inf.rank_disagreement(members, rooms, "max")
    for room, scores in zip(rooms, got, strict=True):
        ranks = []
        for m in members:
            costs = np.array([trajectory_cost(p, room.instances, m, "max") for p in room.paths])
            ranks.append(_rank_naive(costs))
        naive = [
            np.sqrt(np.mean((np.array(r) - np.mean(r)) ** 2)) for r in zip(*ranks, strict=True)
        ]
        np.testing.assert_allclose(scores, naive, atol=1e-12)
    assert got[1].tolist() == [0.0]  # a lone trajectory: every member ranks it the same


def _study(rng: np.random.Generator) -> tuple[list[inf.TrainingRoom], list[float]]:
    training = [_walking_room(rng, 40, shift=float(s)) for s in range(6)]
    return training, [30.0] * len(training)


def test_the_bootstrap_draws_rooms_or_waypoints() -> None:
    rng = np.random.default_rng(8)
    training, _ = _study(rng)
    drawn, index, weights = inf._resample(training, None, rng)
    assert len(drawn) == len(index) == len(weights)
    assert sum(float(w[0]) for w in weights) == len(training)  # rooms drawn with replacement
    assert all(np.all(w == w[0]) for w in weights)
    few = training[:2]
    drawn, index, weights = inf._resample(few, None, rng)
    assert index == [0, 1]  # too few rooms: waypoints drawn within each
    assert [float(w.sum()) for w in weights] == [40.0, 40.0]


def _scores(method: inf.Method, seed: int, **kwargs: Any) -> list[np.ndarray]:
    training, areas = _study(np.random.default_rng(1))
    params = _fitted(training, areas)
    rooms = _candidate_rooms(np.random.default_rng(2))
    return inf.informativeness(
        method, training, params, rooms, np.random.default_rng(seed), CONFIG, areas=areas, **kwargs
    )


def test_scores_are_deterministic_for_a_seed() -> None:
    for method in inf.METHODS:
        first, again = _scores(method, 3), _scores(method, 3)
        for a, b in zip(first, again, strict=True):
            assert a.tolist() == b.tolist()
    other = _scores("committee", 4)
    assert any(
        a.tolist() != b.tolist() for a, b in zip(_scores("committee", 3), other, strict=True)
    )


@pytest.mark.parametrize("method", inf.METHODS)
def test_a_path_past_an_unlabelled_activity_scores_higher(method: inf.Method) -> None:
    """Labels in six rooms are all on walking; a new room has walking and watching. The path
    past the watching person (no label of that type anywhere) beats the one along the walk."""
    training, areas = _study(np.random.default_rng(1))
    params = _fitted(training, areas)
    inst = _instances((WALKING, (0.0, 0.0), (3.0, 0.0)), (WATCHING, (8.0, 0.0), (11.0, 0.0)))
    along_walk = _line((0.5, -0.5), (2.5, 0.5))
    past_watching = _line((8.5, -0.5), (10.5, 0.5))
    elsewhere = _line((4.0, 6.0), (6.0, 6.0))
    room = CandidateRoom(inst, 60.0, [along_walk, past_watching, elsewhere])
    [scores] = inf.informativeness(
        method, training, params, [room], np.random.default_rng(0), CONFIG, areas=areas
    )
    assert scores[1] > scores[0]
    assert scores[1] > scores[2]
    # The same layout in a labelled room scores lower than in a room without labels.
    labelled = CandidateRoom(inst, 60.0, room.paths, n_labelled=200.0)
    [in_labelled] = inf.informativeness(
        method, training, params, [labelled], np.random.default_rng(0), CONFIG, areas=areas
    )
    assert in_labelled[1] < scores[1]


def test_the_cost_grows_with_members_and_rooms_not_with_trajectories(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """One cost map per room and member, however many trajectories a room has, and one
    warm-started EM fit of at most ``member_iter`` iterations per member."""
    maps: list[int] = []
    fits: list[int] = []

    def counting_map(points: np.ndarray, *args: Any) -> np.ndarray:
        maps.append(len(points))
        return cost_map(points, *args)

    def counting_fit(data: Any, rng: Any, config: EMConfig, init: Any = None) -> Any:
        result = fit(data, rng, config, init=init)
        assert config.n_restarts == 1
        assert init is not None
        fits.append(result.n_iter)
        return result

    monkeypatch.setattr(inf, "cost_map", counting_map)
    monkeypatch.setattr(inf, "fit", counting_fit)
    training, areas = _study(np.random.default_rng(1))
    params = _fitted(training, areas)
    inst = _instances((WALKING, (0.0, 0.0), (3.0, 0.0)))
    for n_paths in (3, 40):
        maps.clear()
        fits.clear()
        paths = [_line((0, -1), (3, i / n_paths)) for i in range(n_paths)]
        rooms = [CandidateRoom(inst, 20.0, paths)] * 5
        inf.informativeness(
            "committee",
            training,
            params,
            rooms,
            np.random.default_rng(0),
            CONFIG,
            areas=areas,
            n_members=3,
            member_iter=4,
        )
        assert len(maps) == 3 * 5
        assert sum(maps) == 3 * 5 * 30 * n_paths  # every waypoint once per member
        assert len(fits) == 3
        assert max(fits) <= 4
