"""The crowd's rate limits and the per-address reservation cap (issue 14, "Pool exhaustion").

Session starts, hand-outs and submissions are limited per client address and
per labeling session (429 with ``Retry-After``: JSON under ``/api/``, a page
elsewhere); sessions from one address hold a bounded number of live
reservations; ``PLANIT_RATE_LIMITS=off`` lifts all of it.
"""

from __future__ import annotations

import hashlib
import hmac
import re
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.db import SessionFactory
from app.main import create_app
from app.models import Assignment, AssignmentStatus, LabelingSession
from app.settings import Settings
from tests.crowd_fixtures import seed_trajectories

#: The address of the test clients that stand for an attacker and for a real participant.
ATTACKER = "198.51.100.66"
PARTICIPANT = "203.0.113.9"


def _app(settings: Settings, **update: Any) -> FastAPI:
    return create_app(settings.model_copy(update={"crowd_gold_rate": 0.0, **update}))


def _client(app: FastAPI, address: str) -> TestClient:
    return TestClient(app, client=(address, 50000), follow_redirects=False)


@pytest.fixture
def seeded(session_factory: SessionFactory) -> list[str]:
    return seed_trajectories(session_factory, 10)


def _start(client: TestClient, **body: Any) -> Any:
    response = client.post("/api/v1/crowd/sessions", json={"consent": True, **body})
    client.cookies.clear()
    return response


def _live_reservations(factory: SessionFactory) -> int:
    with factory() as session:
        return (
            session.scalar(
                select(func.count())
                .select_from(Assignment)
                .where(Assignment.status == AssignmentStatus.reserved)
            )
            or 0
        )


def _assert_429(response: Any) -> None:
    assert response.status_code == 429, response.text
    assert int(response.headers["Retry-After"]) >= 1


def test_the_pool_exhaustion_attack_no_longer_reserves_the_pool(
    settings: Settings, session_factory: SessionFactory, seeded: list[str]
) -> None:
    """The issue's attack: 128 quick unauthenticated starts and hand-outs from one address."""
    app = _app(settings)  # the default limits
    pool = len(seeded) * settings.crowd_labels_per_trajectory  # 30 slots
    with _client(app, ATTACKER) as attacker:
        outcomes = []
        for _ in range(128):
            started = _start(attacker)
            if started.status_code != 201:
                outcomes.append(started.status_code)
                continue
            auth = {"Authorization": f"Bearer {started.json()['token']}"}
            outcomes.append(attacker.get("/api/v1/crowd/progress", headers=auth).status_code)
        assert outcomes.count(200) == settings.crowd_max_reservations_per_address
        assert set(outcomes) == {200, 429}
        live = _live_reservations(session_factory)
        assert live == settings.crowd_max_reservations_per_address < pool
        # A real participant from another address still gets a task.
        participant = _client(app, PARTICIPANT)
        started = _start(participant, PROLIFIC_PID="real-participant")
        assert started.status_code == 201
        auth = {"Authorization": f"Bearer {started.json()['token']}"}
        progress = participant.get("/api/v1/crowd/progress", headers=auth)
        assert progress.status_code == 200
        assert progress.json()["task"] is not None


def test_session_starts_are_limited_per_address(
    settings: Settings, session_factory: SessionFactory, seeded: list[str]
) -> None:
    app = _app(settings, crowd_starts_per_minute=3)
    with _client(app, ATTACKER) as client:
        assert [_start(client).status_code for _ in range(3)] == [201, 201, 201]
        refused = _start(client)
        _assert_429(refused)
        assert refused.json()["detail"].startswith("rate limit of 3 session starts")
        page = client.post("/crowd/start", data={"consent": "yes"})
        _assert_429(page)
        assert page.headers["content-type"].startswith("text/html")
        assert "Please wait a moment" in page.text
        assert f"try again in {page.headers['Retry-After']} seconds" in page.text
        # Another address has a bucket of its own.
        assert _start(_client(app, PARTICIPANT)).status_code == 201
    with session_factory() as session:
        assert session.scalar(select(func.count()).select_from(LabelingSession)) == 4


def test_handouts_are_limited_per_session(settings: Settings, seeded: list[str]) -> None:
    app = _app(settings, crowd_handouts_per_minute=2)
    with _client(app, ATTACKER) as client:
        token = _start(client).json()["token"]
        auth = {"Authorization": f"Bearer {token}"}
        assert [client.get("/api/v1/crowd/progress", headers=auth).status_code for _ in "ab"] == [
            200,
            200,
        ]
        refused = client.get("/api/v1/crowd/progress", headers=auth)
        _assert_429(refused)
        assert "task requests of one session" in refused.json()["detail"]
        client.cookies.set("planit_session", token)
        page = client.get("/crowd/task")
        _assert_429(page)
        assert 'href="/crowd/task"' in page.text
        # Another session from the same address is not held back by this one's bucket.
        other = {"Authorization": f"Bearer {_start(client).json()['token']}"}
        assert client.get("/api/v1/crowd/progress", headers=other).status_code == 200


def test_submissions_are_limited_per_session(settings: Settings, seeded: list[str]) -> None:
    app = _app(settings, crowd_submissions_per_minute=1, crowd_tasks_per_session=3)
    with _client(app, ATTACKER) as client:
        auth = {"Authorization": f"Bearer {_start(client).json()['token']}"}
        task = client.get("/api/v1/crowd/progress", headers=auth).json()["task"]
        body = {
            "client_submission_id": "limits-1",
            "assignment_id": task["assignment_id"],
            "trajectory_id": task["trajectory_id"],
            "segments": [{"start_s": 0.0, "end_s": 1.0, "label": "bad"}],
        }
        assert client.post("/api/v1/labels", json=body, headers=auth).status_code == 201
        refused = client.post("/api/v1/labels", json=body, headers=auth)
        _assert_429(refused)
        assert "label submissions of one session" in refused.json()["detail"]


def test_one_address_is_limited_over_its_sessions(settings: Settings, seeded: list[str]) -> None:
    app = _app(settings, crowd_address_requests_per_minute=3)
    with _client(app, ATTACKER) as client:
        tokens = [_start(client).json()["token"] for _ in range(4)]
        codes = [
            client.get(
                "/api/v1/crowd/progress", headers={"Authorization": f"Bearer {t}"}
            ).status_code
            for t in tokens
        ]
        assert codes == [200, 200, 200, 429]
        other = _client(app, PARTICIPANT)
        auth = {"Authorization": f"Bearer {_start(other).json()['token']}"}
        assert other.get("/api/v1/crowd/progress", headers=auth).status_code == 200


def test_the_reservation_cap_answers_429_and_keeps_held_tasks(
    settings: Settings, session_factory: SessionFactory, seeded: list[str]
) -> None:
    app = _app(settings, crowd_max_reservations_per_address=2)
    with _client(app, ATTACKER) as client:
        tokens = [_start(client).json()["token"] for _ in range(3)]
        auths = [{"Authorization": f"Bearer {t}"} for t in tokens]
        first = client.get("/api/v1/crowd/progress", headers=auths[0]).json()["task"]
        assert client.get("/api/v1/crowd/progress", headers=auths[1]).status_code == 200
        capped = client.get("/api/v1/crowd/progress", headers=auths[2])
        _assert_429(capped)
        assert "unfinished tasks" in capped.json()["detail"]
        # Retry-After: when the first of the address's reservations expires.
        assert 1 <= int(capped.headers["Retry-After"]) <= settings.crowd_reservation_s
        # A session that holds a reservation still gets it back.
        again = client.get("/api/v1/crowd/progress", headers=auths[0]).json()["task"]
        assert again["assignment_id"] == first["assignment_id"]
        # The labeling page says so politely.
        client.cookies.set("planit_session", tokens[2])
        page = client.get("/crowd/task")
        _assert_429(page)
        assert "Please wait a moment" in page.text
        # Submitting one frees a slot for the address.
        body = {
            "client_submission_id": "cap-submission-1",
            "assignment_id": first["assignment_id"],
            "trajectory_id": first["trajectory_id"],
            "segments": [{"start_s": 0.0, "end_s": 1.0, "label": "bad"}],
        }
        client.cookies.clear()
        assert client.post("/api/v1/labels", json=body, headers=auths[0]).status_code == 201
        assert client.get("/api/v1/crowd/progress", headers=auths[2]).status_code == 200
    assert _live_reservations(session_factory) == 2  # the second session's and the third's


def test_only_a_keyed_hash_of_the_address_is_stored(
    settings: Settings, session_factory: SessionFactory, seeded: list[str]
) -> None:
    app = _app(settings)
    with _client(app, PARTICIPANT) as client:
        assert _start(client).status_code == 201
        entry = client.get("/crowd").text
        token = re.search(r'name="csrf_token" value="([0-9a-f]+)"', entry)
        assert token, entry
        form = {"consent": "yes", "csrf_token": token.group(1)}
        assert client.post("/crowd/start", data=form).status_code == 303
    key = settings.resolved_secret_key().encode()
    expected = hmac.new(key, PARTICIPANT.encode(), hashlib.sha256).hexdigest()
    with session_factory() as session:
        stored = session.scalars(select(LabelingSession.address_hash)).all()
    assert stored == [expected, expected]
    assert expected != hashlib.sha256(PARTICIPANT.encode()).hexdigest()  # keyed, not a bare hash


def test_rate_limits_off_lifts_every_limit_and_the_cap(
    settings: Settings, session_factory: SessionFactory, seeded: list[str]
) -> None:
    app = _app(
        settings,
        rate_limits=False,
        crowd_starts_per_minute=1,
        crowd_handouts_per_minute=1,
        crowd_address_requests_per_minute=1,
        crowd_max_reservations_per_address=1,
        api_anonymous_rate_limit=1,
    )
    with _client(app, ATTACKER) as client:
        for _ in range(5):
            started = _start(client)
            assert started.status_code == 201
            auth = {"Authorization": f"Bearer {started.json()['token']}"}
            for _ in range(2):
                progress = client.get("/api/v1/crowd/progress", headers=auth)
                assert progress.status_code == 200
                assert progress.json()["task"] is not None
        # The research API's anonymous limit is off too.
        assert [client.get("/api/v1/environments").status_code for _ in range(3)] == [200] * 3
    assert _live_reservations(session_factory) == 5


def test_the_research_api_limit_still_holds_when_on(settings: Settings, seeded: list[str]) -> None:
    app = _app(settings, api_anonymous_rate_limit=1)
    with _client(app, ATTACKER) as client:
        assert client.get("/api/v1/environments").status_code == 200
        _assert_429(client.get("/api/v1/environments"))


def test_the_rate_limits_setting_reads_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PLANIT_RATE_LIMITS", "off")
    assert Settings(_env_file=None).rate_limits is False
    monkeypatch.setenv("PLANIT_RATE_LIMITS", "on")
    assert Settings(_env_file=None).rate_limits is True
