"""The learn job's informativeness scores and bands under active assignment (docs/active.md)."""

from __future__ import annotations

from collections import Counter

import pytest
from sqlalchemy import delete, select, update

from app.db import SessionFactory, transaction
from app.models import (
    GoldSegment,
    SegmentLabel,
    TrajectoryInformativeness,
    TrajectoryLoad,
    Video,
)
from app.services import informativeness, learning, model_versions, simulation
from app.settings import Settings
from tests.crowd_fixtures import seed_sampled_rooms

pytestmark = pytest.mark.slow


@pytest.fixture
def rooms(session_factory: SessionFactory) -> list[str]:
    """20 trajectories in four rooms; the first is gold, the second has no video."""
    ids = seed_sampled_rooms(session_factory)
    with transaction(session_factory) as session:
        session.add(
            GoldSegment(trajectory_id=ids[0], start_s=0.5, end_s=1.5, label=SegmentLabel.bad)
        )
        session.execute(delete(Video).where(Video.trajectory_id == ids[1]))
    return ids


def _settings(settings: Settings, assignment: str) -> Settings:
    return settings.model_copy(
        update={
            "learn_delay_s": 0.2,
            "learn_restarts": 2,
            "crowd_assignment": assignment,
            "crowd_active_method": "committee",
            "crowd_active_bands": 3,
            "crowd_active_committee": 3,
        }
    )


def _stored(factory: SessionFactory) -> tuple[dict[str, tuple[int, int]], dict[str, int]]:
    """(trajectory id -> (version, band)) of the scores, and every trajectory's load band."""
    with factory() as session:
        rows = session.execute(
            select(
                TrajectoryInformativeness.trajectory_id,
                TrajectoryInformativeness.model_version_id,
                TrajectoryInformativeness.band,
            )
        ).all()
        loads = dict(
            session.execute(select(TrajectoryLoad.trajectory_id, TrajectoryLoad.band)).all()
        )
    return {t: (v, b) for t, v, b in rows}, loads


def _check_bands(factory: SessionFactory, version: int, candidates: list[str]) -> None:
    scores, loads = _stored(factory)
    assert sorted(scores) == sorted(candidates)
    assert {v for v, _ in scores.values()} == {version}
    counts = Counter(b for _, b in scores.values())
    assert sorted(counts) == [0, 1, 2]
    assert max(counts.values()) - min(counts.values()) <= 1
    assert {t: b for t, (_, b) in scores.items()} == {t: b for t, b in loads.items() if t in scores}
    assert all(b == informativeness.unscored_band(3) for t, b in loads.items() if t not in scores)


def test_an_active_learn_scores_every_video_trajectory_and_a_second_replaces_them(
    session_factory: SessionFactory, settings: Settings, rooms: list[str]
) -> None:
    active = _settings(settings, "active")
    simulation.simulate_crowd(session_factory, active, simulation.CrowdSpec(n_annotators=4, seed=2))
    first = learning.learn(session_factory, active)
    candidates = rooms[2:]  # not the gold one, not the one without a video
    assert first["scored"] == len(candidates)
    assert first["scoring_seconds"] >= 0
    _check_bands(session_factory, first["model_version"], candidates)

    simulation.simulate_crowd(session_factory, active, simulation.CrowdSpec(n_annotators=4, seed=3))
    second = learning.learn(session_factory, active)
    assert second["model_version"] != first["model_version"]
    _check_bands(session_factory, second["model_version"], candidates)


def test_coverage_scores_too(
    session_factory: SessionFactory, settings: Settings, rooms: list[str]
) -> None:
    coverage = _settings(settings, "active").model_copy(update={"crowd_active_method": "coverage"})
    simulation.simulate_crowd(
        session_factory, coverage, simulation.CrowdSpec(n_annotators=3, seed=2)
    )
    summary = learning.learn(session_factory, coverage)
    _check_bands(session_factory, summary["model_version"], rooms[2:])


def test_a_balanced_learn_scores_nothing(
    session_factory: SessionFactory, settings: Settings, rooms: list[str]
) -> None:
    balanced = _settings(settings, "balanced")
    simulation.simulate_crowd(
        session_factory, balanced, simulation.CrowdSpec(n_annotators=3, seed=2)
    )
    summary = learning.learn(session_factory, balanced)
    assert "scored" not in summary
    scores, loads = _stored(session_factory)
    assert scores == {}
    assert set(loads.values()) == {0}


def test_a_version_made_current_again_without_scores_clears_the_bands(
    session_factory: SessionFactory, settings: Settings, rooms: list[str]
) -> None:
    active = _settings(settings, "active")
    simulation.simulate_crowd(session_factory, active, simulation.CrowdSpec(n_annotators=3, seed=2))
    first = learning.learn(session_factory, active)["model_version"]
    simulation.simulate_crowd(session_factory, active, simulation.CrowdSpec(n_annotators=3, seed=3))
    learning.learn(session_factory, active)
    assert _stored(session_factory)[0]  # the second version's scores
    with transaction(session_factory) as session:
        model_versions.make_current(session, first)  # an admin rolls back
    scores, loads = _stored(session_factory)
    assert scores == {}
    assert set(loads.values()) == {0}


def test_a_balanced_learn_forgets_an_active_one_s_bands(
    session_factory: SessionFactory, settings: Settings, rooms: list[str]
) -> None:
    simulation.simulate_crowd(session_factory, settings, simulation.CrowdSpec(n_annotators=3))
    learning.learn(session_factory, _settings(settings, "active"))
    assert _stored(session_factory)[0]
    simulation.simulate_crowd(
        session_factory, settings, simulation.CrowdSpec(n_annotators=3, seed=5)
    )
    learning.learn(session_factory, _settings(settings, "balanced"))
    scores, loads = _stored(session_factory)
    assert scores == {}
    assert set(loads.values()) == {0}


def test_store_scores_resets_the_bands_of_trajectories_not_scored(
    session_factory: SessionFactory, settings: Settings, rooms: list[str]
) -> None:
    simulation.simulate_crowd(session_factory, settings, simulation.CrowdSpec(n_annotators=2))
    version = learning.learn(session_factory, _settings(settings, "balanced"))["model_version"]
    with transaction(session_factory) as session:
        session.execute(update(TrajectoryLoad).values(band=5))
        scores = {t: float(i) for i, t in enumerate(rooms[:4])}
        informativeness.store_scores(session, version, scores, 2)
    stored, loads = _stored(session_factory)
    assert {t: b for t, (_, b) in stored.items()} == {
        rooms[3]: 0,
        rooms[2]: 0,
        rooms[1]: 1,
        rooms[0]: 1,
    }
    assert {t: b for t, b in loads.items() if t not in scores} == dict.fromkeys(rooms[4:], 0)
    assert {t: loads[t] for t in scores} == {t: b for t, (_, b) in stored.items()}


def test_the_bands_change_with_the_current_model(
    session_factory: SessionFactory, settings: Settings, rooms: list[str]
) -> None:
    """prepare scores; only its switch (the job's completion transaction) stores them."""
    active = _settings(settings, "active")
    simulation.simulate_crowd(session_factory, active, simulation.CrowdSpec(n_annotators=3, seed=4))
    outcome = learning.prepare(session_factory, active)
    assert outcome.result["scored"] == len(rooms) - 2
    assert _stored(session_factory)[0] == {}
    with session_factory() as session:
        assert learning.current_version(session) is None
    assert outcome.effects is not None
    with transaction(session_factory) as session:
        outcome.effects(session)
    with session_factory() as session:
        current = learning.current_version(session)
    assert current is not None
    assert current.id == outcome.result["model_version"]
    _check_bands(session_factory, current.id, rooms[2:])
