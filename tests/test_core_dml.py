"""Core writes of the crowd's hot path: rows as the ORM would have stored them, objects
persistent and clean, nothing written twice."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import Engine, inspect, select

from app.db import SessionFactory, transaction
from app.models import Assignment, AssignmentStatus, LabelingSession, SessionStatus
from app.services import annotators
from app.services.core_dml import insert_persistent
from tests.crowd_fixtures import open_session, seed_trajectories
from tests.helpers import recorded_statements

T0 = dt.datetime(2026, 12, 1, 12, 0, tzinfo=dt.UTC)


def first_words(statements: list[str]) -> list[str]:
    return [sql.split()[0].upper() for sql in statements]


def test_insert_persistent_gives_a_clean_persistent_object(
    engine: Engine, session_factory: SessionFactory
) -> None:
    [trajectory_id] = seed_trajectories(session_factory, 1)
    session_id, _token = open_session(session_factory, "core-dml")
    with transaction(session_factory) as session:
        labeling = session.get_one(LabelingSession, session_id)
        values = {
            "session_id": session_id,
            "annotator_id": labeling.annotator_id,
            "trajectory_id": trajectory_id,
            "position": 0,
            "status": AssignmentStatus.reserved,
            "reserved_at": T0,
            "expires_at": T0 + dt.timedelta(minutes=10),
        }
        with recorded_statements(engine) as seen:
            task = insert_persistent(session, Assignment, values)
            assert inspect(task).persistent
            assert not session.dirty
            assert not session.new
            # The column default the insert did not name came back from RETURNING.
            assert task.is_gold is False
            assert task.submitted_at is None
            assert session.get(Assignment, task.id) is task  # in the identity map
            session.flush()
        assert first_words(seen) == ["INSERT"]  # nothing flushed for it afterwards
        task_id = task.id
    with session_factory() as session:
        stored = session.get_one(Assignment, task_id)
        assert (stored.trajectory_id, stored.position, stored.is_gold) == (trajectory_id, 0, False)
        assert stored.status is AssignmentStatus.reserved
        assert stored.expires_at == T0 + dt.timedelta(minutes=10)


def test_complete_session_is_one_update_and_the_object_knows(
    engine: Engine, session_factory: SessionFactory
) -> None:
    session_id, _token = open_session(session_factory, "core-dml-complete")
    with transaction(session_factory) as session:
        labeling = session.get_one(LabelingSession, session_id)
        with recorded_statements(engine) as seen:
            annotators.complete_session(session, labeling, T0)
            annotators.complete_session(session, labeling, T0)  # already complete: nothing
            assert labeling.status is SessionStatus.completed
            assert labeling.completed_at == T0
            assert not session.dirty
            session.flush()
        assert first_words(seen) == ["UPDATE"]
    with session_factory() as session:
        status, completed_at = session.execute(
            select(LabelingSession.status, LabelingSession.completed_at).where(
                LabelingSession.id == session_id
            )
        ).one()
        assert status is SessionStatus.completed
        assert completed_at == T0
