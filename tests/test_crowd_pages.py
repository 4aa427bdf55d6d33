"""The annotators' pages over HTTP: entry, consent, arrival ids, waiting, completion, weight."""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.api.deps import ANNOTATOR_COOKIE, SESSION_COOKIE
from app.db import SessionFactory
from app.main import create_app
from app.models import Annotator, LabelingSession
from app.settings import Settings
from tests.crowd_fixtures import seed_trajectories

#: The labeling page without its video: HTML, CSS and JS together (issue 5).
PAGE_BUDGET_BYTES = 150_000


def _client(settings: Settings, **crowd: object) -> TestClient:
    app = create_app(settings.model_copy(update={"crowd_tasks_per_session": 1, **crowd}))
    return TestClient(app, follow_redirects=False)


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    seed_trajectories(session_factory, 3)
    with _client(
        settings, crowd_completion_url="https://app.prolific.com/submissions/complete?cc={code}"
    ) as test_client:
        yield test_client


def csrf_token(client: TestClient, path: str = "/crowd") -> str:
    """The CSRF token in the form of ``path`` (which sets this client's form cookie)."""
    page = client.get(path)
    found = re.search(r'name="csrf_token" value="([0-9a-f]+)"', page.text)
    assert found, page.text
    return found.group(1)


def _start(client: TestClient, **form: str) -> None:
    data = {"consent": "yes", "csrf_token": csrf_token(client), **form}
    response = client.post("/crowd/start", data=data)
    assert response.status_code == 303, response.text
    assert response.headers["location"] == "/crowd/task"


def test_home_leads_to_the_entry_page(client: TestClient) -> None:
    assert client.get("/").headers["location"] == "/crowd"
    page = client.get("/crowd?PROLIFIC_PID=p-1&STUDY_ID=s-1&SESSION_ID=x-1&other=ignored")
    assert page.status_code == 200
    assert "Help a robot learn" in page.text
    assert "consent" in page.text
    for name, value in (("PROLIFIC_PID", "p-1"), ("STUDY_ID", "s-1"), ("SESSION_ID", "x-1")):
        assert f'name="{name}" value="{value}"' in page.text
    assert "other" not in re.findall(r'name="(\w+)"', page.text)


def test_no_consent_no_session(client: TestClient, session_factory: SessionFactory) -> None:
    response = client.post(
        "/crowd/start", data={"PROLIFIC_PID": "p-1", "csrf_token": csrf_token(client)}
    )
    assert response.status_code == 422
    assert "tick the box" in response.text
    assert 'name="PROLIFIC_PID" value="p-1"' in response.text  # kept for the retry
    with session_factory() as session:
        assert session.scalar(select(func.count()).select_from(LabelingSession)) == 0


def test_an_overlong_platform_id_is_refused(client: TestClient) -> None:
    response = client.post(
        "/crowd/start",
        data={"consent": "yes", "PROLIFIC_PID": "p" * 300, "csrf_token": csrf_token(client)},
    )
    assert response.status_code == 422
    assert "PROLIFIC_PID is 300 characters long" in response.text


def test_arrivals_are_attributed(client: TestClient, session_factory: SessionFactory) -> None:
    _start(client)  # anonymous: a signed cookie id
    anonymous_id = client.cookies[ANNOTATOR_COOKIE].rpartition(".")[0]
    _start(client)  # the same browser again: the same annotator
    _start(client, workerId="mturk-9", assignmentId="hit-3")
    _start(client, PROLIFIC_PID="p-7", STUDY_ID="s-2", SESSION_ID="x-5")
    with session_factory() as session:
        annotators = sorted(
            (a.source.value, a.external_id) for a in session.scalars(select(Annotator))
        )
        sessions = session.scalars(select(LabelingSession).order_by(LabelingSession.id)).all()
    assert annotators == [("anonymous", anonymous_id), ("generic", "mturk-9"), ("prolific", "p-7")]
    assert sessions[0].annotator_id == sessions[1].annotator_id
    assert sessions[2].platform_assignment_id == "hit-3"
    assert (sessions[3].study_id, sessions[3].platform_session_id) == ("s-2", "x-5")
    assert all(s.token_hash and len(s.token_hash) == 64 for s in sessions)


def test_without_a_session_the_pages_lead_back_to_the_entry(client: TestClient) -> None:
    for path in ("/crowd/task", "/crowd/done"):
        assert client.get(path).headers["location"] == "/crowd"
    client.cookies.set(SESSION_COOKIE, "forged-token")
    assert client.get("/crowd/task").headers["location"] == "/crowd"


def test_the_labeling_page_fits_its_budget(client: TestClient) -> None:
    _start(client)
    page = client.get("/crowd/task")
    assert page.status_code == 200
    assets = re.findall(r'(?:href|src)="(/static/[^"?]+)\?v=\w+"', page.text)
    assert any(a.endswith(".js") for a in assets)
    assert any(a.endswith(".css") for a in assets)
    sizes = {"page": len(page.content)}
    for asset in assets:
        response = client.get(asset)
        assert response.status_code == 200
        sizes[asset] = len(response.content)
    total = sum(sizes.values())
    print(f"labeling page weight without the video: {total} bytes {sizes}")
    assert total <= PAGE_BUDGET_BYTES
    # Everything it loads comes from this server.
    assert not re.findall(r'(?:href|src)="(?:https?:)?//', page.text)


def test_done_shows_the_code_and_the_return_link(
    client: TestClient, session_factory: SessionFactory
) -> None:
    _start(client)
    assert client.get("/crowd/done").headers["location"] == "/crowd/task"
    task = client.get("/api/v1/crowd/progress").json()["task"]
    submitted = client.post(
        "/api/v1/labels",
        json={
            "client_submission_id": "page-test-0001",
            "assignment_id": task["assignment_id"],
            "trajectory_id": task["trajectory_id"],
            "segments": [{"start_s": 0.0, "end_s": 1.0, "label": "neutral"}],
        },
    )
    assert submitted.status_code == 201, submitted.text
    assert client.get("/crowd/task").headers["location"] == "/crowd/done"
    done = client.get("/crowd/done")
    with session_factory() as session:
        code = session.scalars(select(LabelingSession.completion_code)).one()
    assert code
    assert code in done.text
    assert f"https://app.prolific.com/submissions/complete?cc={code}" in done.text


def test_waiting_for_videos(settings: Settings, session_factory: SessionFactory) -> None:
    seed_trajectories(session_factory, 2, with_video=False)
    with _client(settings) as client:
        entry = client.get("/crowd")
        assert "still being prepared" in entry.text
        _start(client)
        waiting = client.get("/crowd/task")
        assert waiting.status_code == 200
        assert 'http-equiv="refresh"' in waiting.text
        assert "Finish now" not in waiting.text


def test_back_on_the_entry_page_leads_first_to_the_session_in_progress(
    client: TestClient,
) -> None:
    # Back from a labeling page lands here: Continue comes before the form that would
    # start a new session (and leave the labelled videos in the old one).
    assert 'id="resume"' not in client.get("/crowd").text
    _start(client)
    page = client.get("/crowd").text
    resume = re.search(r'<a class="primary button" href="/crowd/task" id="resume">', page)
    assert resume, page
    assert resume.start() < page.index('action="/crowd/start"')
    assert "new session" in page[page.index('action="/crowd/start"') :]
