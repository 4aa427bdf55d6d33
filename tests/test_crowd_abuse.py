"""The crowd flow's abuse cases (issue 14), each refused without leaking anything.

Task takeover by a second session of the same annotator, an early completion code,
labels into a completed session, a tampered or echoed annotator cookie, cross-site
form and JSON posts, control characters in ids, integers past the database's,
platform ids in the access log, and scripts injected through platform ids
(in Chromium). Every test runs on SQLite and PostgreSQL.
"""

from __future__ import annotations

import json
import re
import signal
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.api.deps import ANNOTATOR_COOKIE
from app.db import SessionFactory, transaction
from app.logs import REDACTED, REDACTED_PARAMS
from app.main import create_app
from app.models import (
    Annotator,
    LabelingSession,
    LabelSubmission,
    SessionStatus,
    utcnow,
)
from app.services import annotators
from app.settings import Settings
from tests.crowd_fixtures import seed_trajectories
from tests.helpers import CHROMIUM, free_port, serving, start_server, wait_for_http

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Dialog

Body = dict[str, Any]
EVIL = "https://evil.example"


def _client(settings: Settings, **crowd: object) -> TestClient:
    update = {"crowd_gold_rate": 0.0, "crowd_reservation_s": 600.0, **crowd}
    return TestClient(create_app(settings.model_copy(update=update)), follow_redirects=False)


def _api_session(client: TestClient, **ids: str) -> dict[str, str]:
    """A session started over the API; its Bearer header (the client keeps no cookie)."""
    response = client.post("/api/v1/crowd/sessions", json={"consent": True, **ids})
    assert response.status_code == 201, response.text
    client.cookies.clear()
    return {"Authorization": f"Bearer {response.json()['token']}"}


def _task(client: TestClient, auth: dict[str, str]) -> Body:
    response = client.get("/api/v1/crowd/progress", headers=auth)
    assert response.status_code == 200, response.text
    task: Body = response.json()["task"]
    return task


def _labels(task: Body, submission_id: str | None = None, **changes: Any) -> Body:
    body: Body = {
        "client_submission_id": submission_id or f"abuse-{task['assignment_id']:06d}",
        "assignment_id": task["assignment_id"],
        "trajectory_id": task["trajectory_id"],
        "segments": [{"start_s": 0.0, "end_s": 1.0, "label": "bad"}],
    }
    return body | changes


def _csrf(client: TestClient, path: str = "/crowd") -> str:
    found = re.search(r'name="csrf_token" value="([0-9a-f]+)"', client.get(path).text)
    assert found, f"no CSRF token in {path}"
    return found.group(1)


def _count(factory: SessionFactory, model: type[Any]) -> int:
    with factory() as session:
        return session.scalar(select(func.count()).select_from(model)) or 0


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    seed_trajectories(session_factory, 6)
    with _client(settings, crowd_tasks_per_session=3) as test_client:
        yield test_client


# ---- 1. task takeover, and errors that name nothing else ------------------------------


def test_a_second_session_of_the_same_annotator_cannot_take_the_first_ones_task(
    client: TestClient, session_factory: SessionFactory
) -> None:
    first = _api_session(client, PROLIFIC_PID="victim-pid")
    victims_task = _task(client, first)
    thief = _api_session(client, PROLIFIC_PID="victim-pid")  # who knows the PID
    thiefs_task = _task(client, thief)

    taken = client.post("/api/v1/labels", json=_labels(victims_task), headers=thief)
    assert taken.status_code == 404, taken.text
    assert taken.json()["detail"] == (
        f"assignment {victims_task['assignment_id']} is not a task of this labeling session"
    )
    # A made-up id reads the same: nothing says whether the assignment exists.
    made_up = client.post(
        "/api/v1/labels", json=_labels(victims_task, assignment_id=999_999), headers=thief
    )
    assert made_up.status_code == 404
    assert made_up.json()["detail"].endswith("is not a task of this labeling session")
    # The wrong trajectory for one's own task: the answer does not name the right one.
    wrong = client.post(
        "/api/v1/labels",
        json=_labels(thiefs_task, trajectory_id=victims_task["trajectory_id"]),
        headers=thief,
    )
    assert wrong.status_code == 409
    assert thiefs_task["trajectory_id"] not in wrong.text
    assert _count(session_factory, LabelSubmission) == 0

    # The victim's own submission goes through, and only the victim can replay it.
    mine = client.post("/api/v1/labels", json=_labels(victims_task), headers=first)
    assert mine.status_code == 201, mine.text
    replay = client.post("/api/v1/labels", json=_labels(victims_task), headers=thief)
    assert replay.status_code == 409
    assert "already used" in replay.json()["detail"]
    assert victims_task["trajectory_id"] not in replay.text
    assert "segments" not in replay.json()
    assert _count(session_factory, LabelSubmission) == 1


def test_refusals_of_a_submission_name_no_other_task(client: TestClient) -> None:
    alice = _api_session(client, worker_id="alice")
    bob = _api_session(client, worker_id="bob")
    task, bobs = _task(client, alice), _task(client, bob)
    attempts = [
        _labels(bobs),  # bob's task
        _labels(task, trajectory_id=bobs["trajectory_id"]),  # alice's, the wrong trajectory
        _labels(task, trajectory_id="no-such-room-t00"),
        _labels(task, assignment_id=987_654),
    ]
    for body in attempts:
        response = client.post("/api/v1/labels", json=body, headers=alice)
        assert response.status_code in (404, 409), response.text
        detail = response.json()["detail"]
        # Only what the caller sent comes back: never the other ids of either task.
        for other in (task["trajectory_id"], bobs["trajectory_id"]):
            assert other not in detail or other == body["trajectory_id"], detail
        for other in (task["assignment_id"], bobs["assignment_id"]):
            assert f"assignment {other} " not in detail or other == body["assignment_id"], detail


# ---- 2. finish now, and a completed session --------------------------------------------


def _page_session(client: TestClient, **ids: str) -> None:
    response = client.post(
        "/crowd/start", data={"consent": "yes", "csrf_token": _csrf(client), **ids}
    )
    assert response.status_code == 303, response.text


def test_finish_now_is_refused_while_a_task_can_be_given(
    client: TestClient, session_factory: SessionFactory
) -> None:
    _page_session(client)
    task = _task(client, {})
    assert client.post("/api/v1/labels", json=_labels(task)).status_code == 201
    # Two of three videos to go and both are free: no code yet, on the page or the API.
    page = client.post("/crowd/finish", data={"csrf_token": _csrf(client, "/crowd")})
    assert page.status_code == 409, page.text
    assert "a video is ready for this session" in page.text
    assert 'href="/crowd/task"' in page.text
    api = client.post("/api/v1/crowd/finish", json={})
    assert api.status_code == 409
    assert "a video is ready" in api.json()["detail"]
    with session_factory() as session:
        labeling = session.scalars(select(LabelingSession)).one()
        assert labeling.status is SessionStatus.active
        code = labeling.completion_code
    assert code
    assert code not in page.text
    assert code not in api.text
    assert client.get("/crowd/done").headers["location"] == "/crowd/task"


def test_finish_now_when_no_task_can_be_given(
    settings: Settings, session_factory: SessionFactory
) -> None:
    seed_trajectories(session_factory, 1)
    with _client(settings, crowd_tasks_per_session=3) as client:
        before = _api_session(client, worker_id="w-1")
        assert client.post("/api/v1/crowd/finish", headers=before).status_code == 409  # none done
        task = _task(client, before)
        assert client.post("/api/v1/labels", json=_labels(task), headers=before).status_code == 201
        assert _task_or_none(client, before) is None  # the only video is labelled
        finished = client.post("/api/v1/crowd/finish", headers=before)
        assert finished.status_code == 200, finished.text
        assert finished.json()["completed"]
        assert finished.json()["completion_code"]
        # And on the page: the waiting page's Finish now gives the code.
        _page_session(client)
        assert client.post("/api/v1/crowd/finish", json={}).status_code == 409  # none done yet


def _task_or_none(client: TestClient, auth: dict[str, str]) -> Body | None:
    task: Body | None = client.get("/api/v1/crowd/progress", headers=auth).json()["task"]
    return task


def test_a_completed_session_takes_no_more_labels(
    client: TestClient, session_factory: SessionFactory
) -> None:
    auth = _api_session(client, worker_id="w-2")
    task = _task(client, auth)
    with transaction(session_factory) as session:  # e.g. finished early on another tab
        labeling = session.scalars(select(LabelingSession)).one()
        annotators.complete_session(session, labeling, utcnow())
    refused = client.post("/api/v1/labels", json=_labels(task), headers=auth)
    assert refused.status_code == 409, refused.text
    assert "this labeling session is complete" in refused.json()["detail"]
    assert _count(session_factory, LabelSubmission) == 0


def test_the_retry_of_the_last_label_is_still_answered(
    settings: Settings, session_factory: SessionFactory
) -> None:
    seed_trajectories(session_factory, 2)
    with _client(settings, crowd_tasks_per_session=1) as client:
        auth = _api_session(client, worker_id="w-3")
        body = _labels(_task(client, auth))
        first = client.post("/api/v1/labels", json=body, headers=auth)
        again = client.post("/api/v1/labels", json=body, headers=auth)
    assert (first.status_code, again.status_code) == (201, 201)
    assert again.headers["Idempotent-Replayed"] == "true"


# ---- 3. the annotator cookie -------------------------------------------------------------


def test_the_annotator_cookie_is_signed_and_a_tampered_one_ignored(
    client: TestClient, settings: Settings, session_factory: SessionFactory
) -> None:
    client.cookies.set(ANNOTATOR_COOKIE, "anon-000000000000000000000000.forged")
    token = _csrf(client)
    response = client.post("/crowd/start", data={"consent": "yes", "csrf_token": token})
    assert response.status_code == 303
    assert "forged" not in response.text
    assert "anon-000000000000000000000000" not in str(response.headers)
    (cookie,) = (
        c.split(";", 1)[0].partition("=")[2]
        for c in response.headers.get_list("set-cookie")
        if c.startswith(f"{ANNOTATOR_COOKIE}=")
    )
    secret = settings.resolved_secret_key()
    anonymous_id = annotators.anonymous_id_from_cookie(secret, cookie)
    assert anonymous_id is not None
    assert anonymous_id != "anon-000000000000000000000000"
    with session_factory() as session:
        assert session.scalars(select(Annotator.external_id)).all() == [anonymous_id]
    # The id is never written into a page.
    for path in ("/crowd", "/crowd/task"):
        assert anonymous_id not in client.get(path).text
    # A cookie with a changed id but the old MAC is refused too.
    value, _, mac = cookie.rpartition(".")
    changed = value[:-1] + ("1" if value[-1] == "0" else "0")
    assert annotators.anonymous_id_from_cookie(secret, f"{changed}.{mac}") is None
    assert annotators.anonymous_id_from_cookie("another-secret", cookie) is None


# ---- 4. CSRF --------------------------------------------------------------------------------


def test_cross_site_form_posts_are_refused(
    client: TestClient, session_factory: SessionFactory
) -> None:
    form = {"consent": "yes", "PROLIFIC_PID": "attacker-pid"}
    no_token = client.post("/crowd/start", data=form)
    assert no_token.status_code == 403
    assert "attacker-pid" not in no_token.text  # not carried into our form either
    token = _csrf(client)
    cross = client.post("/crowd/start", data=form | {"csrf_token": token}, headers={"Origin": EVIL})
    assert cross.status_code == 403
    via_referer = client.post(
        "/crowd/start", data=form | {"csrf_token": token}, headers={"Referer": f"{EVIL}/x"}
    )
    assert via_referer.status_code == 403
    wrong_token = client.post("/crowd/start", data=form | {"csrf_token": "0" * 64})
    assert wrong_token.status_code == 403
    assert _count(session_factory, LabelingSession) == 0
    same_site = client.post(
        "/crowd/start",
        data=form | {"csrf_token": token},
        headers={"Origin": str(client.base_url)},
    )
    assert same_site.status_code == 303, same_site.text
    # Finish now is a form too.
    assert client.post("/crowd/finish", data={}).status_code == 403


def test_cookie_authorised_json_posts_cannot_come_from_another_site(
    client: TestClient, session_factory: SessionFactory
) -> None:
    _page_session(client)
    task = _task(client, {})
    body = json.dumps(_labels(task))
    # What a cross-site form or a no-cors fetch can send: no JSON content type.
    for headers in ({"Content-Type": "text/plain"}, {}):
        response = client.post("/api/v1/labels", content=body, headers=headers)
        assert response.status_code == 415, response.text
    cross = client.post(
        "/api/v1/labels", content=body, headers={"Content-Type": "application/json", "Origin": EVIL}
    )
    assert cross.status_code == 403
    assert client.post("/api/v1/crowd/sessions", content=b'{"consent": true}').status_code == 415
    assert _count(session_factory, LabelSubmission) == 0
    assert _count(session_factory, LabelingSession) == 1
    # The labeling page's own post (cookie, JSON, this origin) and a script's Bearer post work.
    ok = client.post(
        "/api/v1/labels",
        content=body,
        headers={"Content-Type": "application/json", "Origin": str(client.base_url)},
    )
    assert ok.status_code == 201, ok.text


# ---- 5. control characters in ids ---------------------------------------------------------


@pytest.mark.parametrize("bad", ["p\x00id", "p\nid", "p\x7fid", "\x1b[31mred"])
def test_control_characters_in_ids_are_refused(
    client: TestClient, session_factory: SessionFactory, bad: str
) -> None:
    companion = {"STUDY_ID": "PROLIFIC_PID", "SESSION_ID": "PROLIFIC_PID"}
    companion["assignment_id"] = "worker_id"
    for name in ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID", "worker_id", "assignment_id"):
        ids = {name: bad} | ({companion[name]: "ok-id"} if name in companion else {})
        api = client.post("/api/v1/crowd/sessions", json={"consent": True, **ids})
        assert api.status_code == 422, (name, api.text)
        assert "control characters" in api.json()["detail"]
        page = client.post(
            "/crowd/start", data={"consent": "yes", "csrf_token": _csrf(client), **ids}
        )
        assert page.status_code == 422, (name, page.text)
        assert "must not contain control characters" in page.text
        arrival = client.get(f"/crowd?{name}={quote(bad)}")
        assert arrival.status_code == 422
        assert f'name="{name}"' not in arrival.text
    assert _count(session_factory, Annotator) == 0
    assert _count(session_factory, LabelingSession) == 0


def test_a_platform_id_over_its_length_says_characters(client: TestClient) -> None:
    api = client.post("/api/v1/crowd/sessions", json={"consent": True, "worker_id": "w" * 201})
    assert api.status_code == 422, api.text
    assert api.json()["detail"] == "worker_id: String should have at most 200 characters"


def test_control_characters_in_label_ids_are_refused(
    client: TestClient, session_factory: SessionFactory
) -> None:
    auth = _api_session(client, worker_id="w-4")
    task = _task(client, auth)
    for body in (
        _labels(task, trajectory_id=task["trajectory_id"] + "\x00"),
        _labels(task, client_submission_id="abcdefgh\x00"),
    ):
        response = client.post("/api/v1/labels", json=body, headers=auth)
        assert response.status_code == 422, response.text
    assert _count(session_factory, LabelSubmission) == 0


# ---- 6. integers past the database's ------------------------------------------------------


@pytest.mark.parametrize("value", [2**63, 2**64 + 1, 2**31, -1, 0])
def test_out_of_range_ids_are_a_422(client: TestClient, value: int) -> None:
    auth = _api_session(client, worker_id="w-5")
    task = _task(client, auth)
    labels = client.post("/api/v1/labels", json=_labels(task, assignment_id=value), headers=auth)
    assert labels.status_code == 422, labels.text
    assert "assignment_id" in labels.json()["detail"]
    for path in (f"/api/v1/models/{value}", f"/api/v1/heatmaps?model_version={value}"):
        response = client.get(path)
        assert response.status_code == 422, (path, response.text)


# ---- 7. platform ids kept out of the access log -------------------------------------------


def test_the_access_log_holds_no_platform_id(
    settings: Settings, session_factory: SessionFactory
) -> None:
    assert {p.lower() for p in annotators.PLATFORM_PARAMS} == REDACTED_PARAMS
    port = free_port()
    process = start_server(settings, port)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_http(f"{base}/healthz", timeout_s=30, process=process)
        query = "PROLIFIC_PID=pid-secret-41&STUDY_ID=study-secret-42&SESSION_ID=sess-secret-43&x=1"
        assert httpx.get(f"{base}/crowd?{query}").status_code == 200
        assert httpx.get(f"{base}/crowd?workerId=worker-secret-44").status_code == 200
    finally:
        process.send_signal(signal.SIGTERM)
        output, _ = process.communicate(timeout=30)
    lines = [line for line in output.splitlines() if "GET /crowd?" in line]
    assert len(lines) == 2, output
    assert f"PROLIFIC_PID={REDACTED}&STUDY_ID={REDACTED}&SESSION_ID={REDACTED}&x=1" in lines[0]
    assert "secret" not in output


# ---- 8. injected scripts stay text (Chromium) -----------------------------------------------

SCRIPT = "<script>window.__pwned=1;alert(1)</script>"
IMAGE = '"><img src=x onerror="window.__pwned=2;alert(2)">'


@pytest.mark.slow
@pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed")
def test_injected_platform_ids_are_inert_in_chromium(
    browser: Browser, settings: Settings, session_factory: SessionFactory
) -> None:
    seed_trajectories(session_factory, 2)
    dialogs: list[str] = []
    with serving(settings) as base:
        page = browser.new_page()

        def on_dialog(dialog: Dialog) -> None:
            dialogs.append(dialog.message)
            dialog.dismiss()

        page.on("dialog", on_dialog)
        page.goto(f"{base}/crowd?PROLIFIC_PID={quote(SCRIPT)}&STUDY_ID={quote(IMAGE)}")
        assert page.input_value("input[name=PROLIFIC_PID]") == SCRIPT
        assert page.input_value("input[name=STUDY_ID]") == IMAGE
        assert page.locator("img[src=x]").count() == 0
        page.check("input[name=consent]")
        with page.expect_navigation():
            page.click("#start")
        assert page.url == f"{base}/crowd/task"
        page.wait_for_timeout(300)
        assert page.evaluate("window.__pwned === undefined")
        page.close()
    assert not dialogs
    with session_factory() as session:
        stored = session.scalars(select(Annotator.external_id)).one()
        labeling = session.scalars(select(LabelingSession)).one()
    assert (stored, labeling.study_id) == (SCRIPT, IMAGE)
