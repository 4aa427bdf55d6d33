"""``POST /api/v1/labels``: bad submissions refused with a named problem, retries stored once."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.db import SessionFactory
from app.main import create_app
from app.models import (
    Annotator,
    Assignment,
    LabelingSession,
    LabelSegment,
    LabelSubmission,
    SessionStatus,
)
from app.settings import Settings
from tests.crowd_fixtures import VIDEO_DURATION_S, seed_trajectories

Body = dict[str, Any]


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    seed_trajectories(session_factory, 6, n_gold=1)
    crowd = settings.model_copy(
        update={"crowd_gold_rate": 0.0, "crowd_tasks_per_session": 2, "crowd_max_segments": 100}
    )
    with TestClient(create_app(crowd)) as test_client:
        yield test_client


def start(client: TestClient, worker: str) -> tuple[dict[str, str], Body]:
    """A session for ``worker``; returns its auth header and its current task."""
    response = client.post("/api/v1/crowd/sessions", json={"consent": True, "worker_id": worker})
    assert response.status_code == 201, response.text
    client.cookies.clear()  # each annotator authenticates with their own header
    auth = {"Authorization": f"Bearer {response.json()['token']}"}
    progress = client.get("/api/v1/crowd/progress", headers=auth)
    assert progress.status_code == 200, progress.text
    return auth, progress.json()["task"]


def body_for(task: Body, **changes: Any) -> Body:
    body: Body = {
        "client_submission_id": f"client-{task['assignment_id']:06d}",
        "assignment_id": task["assignment_id"],
        "trajectory_id": task["trajectory_id"],
        "segments": [
            {"start_s": 0.0, "end_s": 0.8, "label": "good"},
            {"start_s": 0.8, "end_s": 1.6, "label": "bad"},
        ],
    }
    body.update(changes)
    return body


def one(start_s: Any = 0.0, end_s: Any = 1.0, label: Any = "bad") -> list[Body]:
    return [{"start_s": start_s, "end_s": end_s, "label": label}]


def db_state(factory: SessionFactory) -> tuple[Any, ...]:
    """Everything a submission could change."""
    with factory() as session:
        return (
            session.scalar(select(func.count()).select_from(LabelSubmission)),
            session.scalar(select(func.count()).select_from(LabelSegment)),
            sorted(tuple(r) for r in session.execute(select(Assignment.id, Assignment.status))),
            sorted(
                tuple(r)
                for r in session.execute(select(LabelingSession.id, LabelingSession.status))
            ),
            sorted(
                tuple(r)
                for r in session.execute(
                    select(Annotator.id, Annotator.reliability, Annotator.n_gold_scored)
                )
            ),
        )


BadCase = tuple[str, Callable[[Body, Body], Body | str | bytes], int, str]

BAD_SUBMISSIONS: list[BadCase] = [
    (
        "end before start",
        lambda t, o: body_for(t, segments=one(1.5, 0.5)),
        422,
        "segments[0].end_s",
    ),
    (
        "beyond the duration",
        lambda t, o: body_for(t, segments=one(0.0, 9.0)),
        422,
        "after the video ends",
    ),
    ("NaN", lambda t, o: json.dumps(body_for(t, segments=one(float("nan"), 1.0))), 422, "finite"),
    (
        "Infinity",
        lambda t, o: json.dumps(body_for(t, segments=one(0.0, float("inf")))),
        422,
        "finite",
    ),
    ("negative", lambda t, o: body_for(t, segments=one(-0.5, 1.0)), 422, "segments[0].start_s"),
    (
        "overlapping",
        lambda t, o: body_for(t, segments=[*one(0.0, 1.0), *one(0.5, 1.5, "good")]),
        422,
        "overlap",
    ),
    (
        "unknown label",
        lambda t, o: body_for(t, segments=one(label="awful")),
        422,
        "segments[0].label",
    ),
    ("null label", lambda t, o: body_for(t, segments=one(label=None)), 422, "segments[0].label"),
    ("shorter than a frame", lambda t, o: body_for(t, segments=one(0.50, 0.52)), 422, "one frame"),
    (
        "unknown trajectory",
        lambda t, o: body_for(t, trajectory_id="no-such-room-t00"),
        404,
        "no-such-room-t00",
    ),
    (
        "unassigned trajectory",
        lambda t, o: body_for(t, trajectory_id=o["trajectory_id"]),
        409,
        "is not for trajectory",
    ),
    (
        "another annotator's assignment",
        lambda t, o: body_for(o),
        404,
        "is not a task of this labeling session",
    ),
    (
        "unknown assignment",
        lambda t, o: body_for(t, assignment_id=987654),
        404,
        "assignment 987654",
    ),
    ("empty list", lambda t, o: body_for(t, segments=[]), 422, "at least one segment"),
    (
        "10,000 segments",
        lambda t, o: body_for(
            t, segments=[{"start_s": 0.0, "end_s": 0.1, "label": "bad"}] * 10_000
        ),
        422,
        "at most 100",
    ),
    ("oversized body", lambda t, o: body_for(t, padding="x" * 2_000_000), 413, "bytes"),
    (
        "time as text",
        lambda t, o: body_for(t, segments=one("abc", 1.0)),
        422,
        "segments[0].start_s",
    ),
    (
        "time as a boolean",
        lambda t, o: body_for(t, segments=one(True, 1.0)),
        422,
        "segments[0].start_s",
    ),
    (
        "assignment id as text",
        lambda t, o: body_for(t, assignment_id=str(t["assignment_id"])),
        422,
        "assignment_id",
    ),
    ("segments not a list", lambda t, o: body_for(t, segments={"start_s": 0}), 422, "segments"),
    (
        "a segment missing its end",
        lambda t, o: body_for(t, segments=[{"start_s": 0.0, "label": "bad"}]),
        422,
        "segments[0].end_s",
    ),
    (
        "no submission id",
        lambda t, o: {k: v for k, v in body_for(t).items() if k != "client_submission_id"},
        422,
        "client_submission_id",
    ),
    (
        "malformed submission id",
        lambda t, o: body_for(t, client_submission_id="x"),
        422,
        "client_submission_id",
    ),
    ("unknown field", lambda t, o: body_for(t, annotator_id=1), 422, "annotator_id"),
    ("not JSON", lambda t, o: b"segments=0-1:bad", 422, "JSON"),
    ("a list instead of an object", lambda t, o: json.dumps([body_for(t)]), 422, "body"),
]


@pytest.mark.parametrize(
    ("case", "make", "status", "named"), BAD_SUBMISSIONS, ids=[c[0] for c in BAD_SUBMISSIONS]
)
def test_bad_submissions_are_refused_and_change_nothing(
    client: TestClient,
    session_factory: SessionFactory,
    case: str,
    make: Callable[[Body, Body], Body | str | bytes],
    status: int,
    named: str,
) -> None:
    auth, task = start(client, "alice")
    _, other = start(client, "bob")
    before = db_state(session_factory)
    payload = make(task, other)
    if isinstance(payload, dict):
        response = client.post("/api/v1/labels", json=payload, headers=auth)
    else:
        response = client.post(
            "/api/v1/labels",
            content=payload,
            headers=auth | {"Content-Type": "application/json"},
        )
    assert response.status_code == status, response.text
    assert named in response.json()["detail"], response.json()
    assert db_state(session_factory) == before, f"{case} changed the database"


def test_refusals_that_need_a_stored_submission(
    client: TestClient, session_factory: SessionFactory
) -> None:
    auth, task = start(client, "alice")
    bob, bobs_task = start(client, "bob")
    assert client.post("/api/v1/labels", json=body_for(task), headers=auth).status_code == 201
    before = db_state(session_factory)
    refusals = [
        # Nobody is signed in.
        (client.post("/api/v1/labels", json=body_for(bobs_task)), 401, "no labeling session"),
        # The same task again under a new id.
        (
            client.post(
                "/api/v1/labels",
                json=body_for(task, client_submission_id="another-id-123"),
                headers=auth,
            ),
            409,
            "already submitted",
        ),
        # Bob reuses Alice's submission id for his own task.
        (
            client.post(
                "/api/v1/labels",
                json=body_for(
                    bobs_task, client_submission_id=body_for(task)["client_submission_id"]
                ),
                headers=bob,
            ),
            409,
            "already used",
        ),
    ]
    for response, status, named in refusals:
        assert response.status_code == status, response.text
        assert named in response.json()["detail"]
    assert db_state(session_factory) == before


def test_a_repeated_submission_is_stored_once(
    client: TestClient, session_factory: SessionFactory
) -> None:
    auth, task = start(client, "alice")
    body = body_for(task, segments=[*one(0.04, 0.96, "good"), *one(1.02, 2.1, "bad")])
    first = client.post("/api/v1/labels", json=body, headers=auth)
    again = client.post("/api/v1/labels", json=body, headers=auth)
    assert first.status_code == again.status_code == 201
    assert first.json() == again.json()
    assert (first.headers["Idempotent-Replayed"], again.headers["Idempotent-Replayed"]) == (
        "false",
        "true",
    )
    # Stored snapped to the 10 fps frame boundaries, as the answer says.
    assert [(s["start_s"], s["end_s"]) for s in first.json()["segments"]] == [
        (0.0, 1.0),
        (1.0, pytest.approx(VIDEO_DURATION_S)),
    ]
    assert db_state(session_factory)[:2] == (1, 2)


def test_the_session_completes_after_its_tasks(
    client: TestClient, session_factory: SessionFactory
) -> None:
    auth, first = start(client, "alice")
    task: Body | None = first
    seen = []
    while task is not None:
        seen.append(task["trajectory_id"])
        assert client.post("/api/v1/labels", json=body_for(task), headers=auth).status_code == 201
        progress = client.get("/api/v1/crowd/progress", headers=auth).json()
        task = progress["task"]
    assert len(seen) == len(set(seen)) == 2
    assert progress["completed"]
    assert progress["n_done"] == 2
    assert progress["completion_code"]
    assert len(progress["completion_code"]) == 8
    with session_factory() as session:
        assert (
            session.scalars(select(LabelingSession.status)).all().count(SessionStatus.completed)
            == 1
        )


def test_gold_answers_set_the_annotators_reliability(
    settings: Settings, session_factory: SessionFactory
) -> None:
    seed_trajectories(session_factory, 3, n_gold=3)  # every task is gold: bad over [0.5, 1.5)
    crowd = settings.model_copy(update={"crowd_gold_rate": 1.0, "crowd_tasks_per_session": 2})
    with TestClient(create_app(crowd)) as client:
        auth, task = start(client, "carol")
        exact = body_for(task, segments=one(0.5, 1.5, "bad"))
        assert client.post("/api/v1/labels", json=exact, headers=auth).status_code == 201
        task = client.get("/api/v1/crowd/progress", headers=auth).json()["task"]
        half = body_for(task, segments=one(0.0, 1.0, "bad"))
        assert client.post("/api/v1/labels", json=half, headers=auth).status_code == 201
    with session_factory() as session:
        carol = session.scalars(select(Annotator).where(Annotator.external_id == "carol")).one()
        agreements = sorted(
            a or 0.0 for a in session.scalars(select(LabelSubmission.gold_agreement))
        )
    assert agreements == [0.5, 1.0]
    assert carol.n_gold_scored == 2
    assert carol.reliability == pytest.approx(0.75)
