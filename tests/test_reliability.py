"""Annotator agreement and learning weights (``planit.reliability``) against naive references,
and the evaluation protocol's "reliability weights" variant computing exactly the same."""

from __future__ import annotations

import statistics
from dataclasses import replace

import numpy as np
import pytest

from planit.affordance.em import fit, training_set
from planit.affordance.features import instances_of
from planit.affordance.params import params_to_json
from planit.affordance.training import segment_waypoints
from planit.evaluation.protocol import Labelled, Room, Settings, annotator_reliability, fit_rooms
from planit.evaluation.scores import Aggregate, annotator_score
from planit.reliability import DEFAULT_WEIGHT, agreement_with_others, learning_weights
from planit.segments import Segment
from planit.world.geometry import polygon_area
from planit.world.spec import EnvironmentSpec
from tests.world_fixtures import base_spec

ROOM = EnvironmentSpec.model_validate(base_spec())
SCORE = {"bad": 1, "neutral": 3, "good": 5}


def naive_agreement(
    trajectories: list[list[tuple[str, float]]], how: str = "median"
) -> dict[str, float]:
    """The definition spelled out: per label, the others' median (or min), the gap, the mean."""
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for labels in trajectories:
        for i in range(len(labels)):
            others = [labels[j][1] for j in range(len(labels)) if j != i]
            if not others:
                continue
            centre = statistics.median(others) if how == "median" else min(others)
            annotator = labels[i][0]
            sums[annotator] = sums.get(annotator, 0.0) + 1 - abs(labels[i][1] - centre) / 4
            counts[annotator] = counts.get(annotator, 0) + 1
    return {a: sums[a] / counts[a] for a in sums}


def _random_crowd(rng: np.random.Generator, n: int) -> list[list[tuple[str, float]]]:
    return [
        [(f"a{rng.integers(8)}", float(rng.choice([1, 3, 5]))) for _ in range(rng.integers(0, 6))]
        for _ in range(n)
    ]


@pytest.mark.parametrize("how", ["median", "min"])
def test_agreement_matches_the_naive_reference(how: Aggregate) -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        crowd = _random_crowd(rng, int(rng.integers(1, 20)))
        got = agreement_with_others(crowd, how)
        expected = naive_agreement(crowd, how)
        assert got.keys() == expected.keys()
        for a, value in expected.items():
            assert got[a] == pytest.approx(value, abs=1e-12)
            assert 0.0 <= got[a] <= 1.0


def test_agreement_by_hand() -> None:
    crowd = [
        [("ann", 1), ("bob", 1), ("odd", 5)],  # ann, bob: others' median 3 -> 0.5; odd: 0
        [("ann", 5), ("bob", 5), ("odd", 1)],
        [("solo", 3)],  # nobody alongside: no agreement at all
    ]
    assert agreement_with_others(crowd) == {"ann": 0.5, "bob": 0.5, "odd": 0.0}
    assert agreement_with_others([]) == {}


def test_learning_weights_prefer_gold_then_others_then_the_default() -> None:
    gold = {1: 0.9, 2: None, 3: None}
    others = {1: 0.1, 2: 0.7, 4: 0.2}
    assert learning_weights(gold, others) == {1: 0.9, 2: 0.7, 3: DEFAULT_WEIGHT, 4: 0.2}
    assert learning_weights(gold, others, default=0.0)[3] == 0.0
    assert learning_weights({}, others) == others
    assert learning_weights({5: 0.0}, {5: 1.0}) == {5: 0.0}  # a gold 0 is still gold


def _labelled(tid: str, y: float, labels: list[tuple[str, str]]) -> Labelled:
    s = np.linspace(0.0, 1.0, 40)
    waypoints = np.stack([1.0 + 4.0 * s, np.full(40, y), np.zeros(40), s * 4.0], axis=1)
    return Labelled(tid, ROOM.id, waypoints, [(a, [Segment(0.0, 2.0, lab)]) for a, lab in labels])


def _rooms(rng: np.random.Generator) -> list[Room]:
    trajectories = [
        _labelled(
            f"t{i}",
            1.0 + 0.3 * i,
            [(f"a{rng.integers(6)}", str(rng.choice(list(SCORE)))) for _ in range(3)],
        )
        for i in range(10)
    ]
    return [Room(ROOM, trajectories)]


def test_the_protocols_reliability_is_the_agreement_with_others() -> None:
    rooms = _rooms(np.random.default_rng(3))
    crowd = [
        [(a, float(SCORE[segs[0].label])) for a, segs in t.labels] for t in rooms[0].trajectories
    ]
    assert annotator_reliability(rooms) == pytest.approx(naive_agreement(crowd))
    assert annotator_score([Segment(0, 1, "good"), Segment(1, 2, "neutral")]) == 3


def test_the_reliability_weights_variant_fits_with_these_weights() -> None:
    """fit_rooms(reliability_weights=True) is EM with each waypoint weighted by the naive
    reference's agreement of its annotator (0.5 for one who labelled alone)."""
    rooms = _rooms(np.random.default_rng(5))
    rooms[0].trajectories.append(_labelled("alone", 4.5, [("loner", "bad")]))
    # The paper's mixture alone: this is about the weights reaching EM (the exposure refit
    # takes them too, tests/test_exposure.py).
    settings = Settings(
        reliability_weights=True, em=replace(Settings().em, n_restarts=1), exposure=False
    )
    crowd = [
        [(a, float(SCORE[segs[0].label])) for a, segs in t.labels] for t in rooms[0].trajectories
    ]
    reference = naive_agreement(crowd)
    assert "loner" not in reference
    points, weights = [], []
    for t in rooms[0].trajectories:
        for annotator, segments in t.labels:
            for s in segments:
                if s.label == "bad":
                    part = segment_waypoints(t.waypoints, s.start_s, s.end_s, settings.k)
                    points.append(part)
                    weights.append(np.full(len(part), reference.get(annotator, 0.5)))
    training = training_set(
        [(np.concatenate(points), instances_of(ROOM, presence=settings.presence))],
        areas=[polygon_area(ROOM.room.polygon)],
        weights=[np.concatenate(weights)],
    )
    config = replace(
        settings.em,
        background=settings.background,
        corridor=settings.corridor,
        planar_distance=settings.planar_distance,
    )
    expected = fit(training, np.random.default_rng(0), config).params
    got = fit_rooms(rooms, settings, seed=0)
    assert params_to_json(got) == params_to_json(expected)
    # The weights matter: without them the fit differs.
    plain = fit_rooms(rooms, replace(settings, reliability_weights=False), seed=0)
    assert params_to_json(plain) != params_to_json(got)
