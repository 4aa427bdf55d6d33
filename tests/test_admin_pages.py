"""The admin overview and jobs pages over HTTP, on the real app and a real database.

The ``client`` fixture logs in through the real ``/admin/login`` as the
environment's admin, and ``csrf`` is that session's token, read off a page.
"""

from __future__ import annotations

import datetime as dt
import itertools
import re
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    AnnotatorSource,
    Job,
    JobStatus,
    LabelSource,
    LabelSubmission,
    Trajectory,
    utcnow,
)
from app.pages import admin as admin_pages
from app.pages.admin import FLASH_COOKIE
from app.services import jobs
from app.settings import Settings
from tests.admin_fixtures import assert_guarded, logged_in, page_csrf
from tests.crowd_fixtures import seed_trajectories
from tests.research_fixtures import presence_params, store_heatmaps, store_model


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    """The app with the environment's admin logged in through the login form."""
    with logged_in(settings) as test_client:
        yield test_client


@pytest.fixture
def csrf(client: TestClient) -> str:
    """The logged-in session's CSRF token, as the pages' forms carry it."""
    return page_csrf(client, "/admin/jobs")


def _add_labels(
    factory: SessionFactory,
    trajectory_id: str,
    counts: dict[LabelSource, int],
    *,
    hours_ago: int = 0,
) -> None:
    created = utcnow() - dt.timedelta(hours=hours_ago)
    with transaction(factory) as session:
        for source, n in counts.items():
            annotator = Annotator(
                source=AnnotatorSource.simulated
                if source is LabelSource.simulated
                else AnnotatorSource.generic,
                external_id=f"{source.value}-{hours_ago}",
            )
            session.add(annotator)
            session.flush()
            session.add_all(
                LabelSubmission(
                    client_submission_id=f"{source.value}-{hours_ago}-{i}",
                    annotator_id=annotator.id,
                    trajectory_id=trajectory_id,
                    source=source,
                    created_at=created,
                )
                for i in range(n)
            )


def _fail(factory: SessionFactory, job_id: int, error: str) -> None:
    """Mark a job failed for good, as a worker's last attempt does."""
    with transaction(factory) as session:
        job = session.get_one(Job, job_id)
        job.status = JobStatus.failed
        job.attempts = job.max_attempts
        job.last_error = error
        job.finished_at = utcnow()


def _enqueue(factory: SessionFactory, kind: str, payload: dict[str, object]) -> int:
    with transaction(factory) as session:
        job_id = jobs.enqueue(session, kind, payload)
    assert job_id is not None
    return job_id


def _job(factory: SessionFactory, job_id: int) -> Job:
    with factory() as session:
        return session.get_one(Job, job_id)


@pytest.fixture
def world(session_factory: SessionFactory) -> dict[str, int]:
    """One room, 4 trajectories of which 3 have videos; labels, annotators; jobs of each status.

    Returns the ids of the seeded jobs by role.
    """
    ids = seed_trajectories(session_factory, 3)
    no_video = ids[0].replace("t00", "t99")
    with transaction(session_factory) as session:
        session.add(
            Trajectory(
                id=no_video,
                environment_id="test-room",
                waypoints=[[1.0, 3.2, 0.0, 0.0], [1.5, 3.2, 0.0, 1.0]],
                duration_s=1.0,
                length_m=0.5,
                speed_mps=0.5,
            )
        )
    _add_labels(
        session_factory, ids[0], {LabelSource.crowd: 3, LabelSource.simulated: 5}, hours_ago=2
    )
    _add_labels(session_factory, ids[1], {LabelSource.crowd: 1}, hours_ago=100)
    seeded = {
        "render_queued": _enqueue(session_factory, "render_video", {"trajectory_id": ids[0]}),
        "render_failed": _enqueue(session_factory, "render_video", {"trajectory_id": no_video}),
        "ping_queued": _enqueue(session_factory, "ping", {}),
        "ping_done": _enqueue(session_factory, "ping", {"note": "1"}),
        "running": _enqueue(session_factory, "ping", {"note": "2"}),
        "stale": _enqueue(session_factory, "ping", {"note": "3"}),
        # ids[2] has its video: this old failure was made good and is no failed render.
        "render_failed_then_done": _enqueue(
            session_factory, "render_video", {"trajectory_id": ids[2]}
        ),
    }
    _fail(session_factory, seeded["render_failed"], "Traceback (most recent call last):\n  boom")
    _fail(session_factory, seeded["render_failed_then_done"], "flaky")
    with transaction(session_factory) as session:
        for role, owner, lease_s, status in (
            ("ping_done", "worker-a", 60.0, JobStatus.done),
            ("running", "worker-a", 60.0, JobStatus.running),
            ("stale", "worker-dead", -60.0, JobStatus.running),
        ):
            job = session.get_one(Job, seeded[role])
            job.status = status
            job.attempts = 1
            job.lease_owner = None if status is JobStatus.done else owner
            job.lease_expires_at = (
                None if status is JobStatus.done else utcnow() + dt.timedelta(seconds=lease_s)
            )
    version = store_model(session_factory, presence_params())
    store_heatmaps(session_factory, version, ["walking", "watching"])
    return seeded


def _count(html: str, name: str) -> int:
    match = re.search(rf'data-count="{re.escape(name)}">(\d+)<', html)
    assert match, f"no count {name}"
    return int(match.group(1))


def test_overview_counts_what_was_seeded(
    client: TestClient, csrf: str, world: dict[str, int]
) -> None:
    response = client.get("/admin")
    assert response.status_code == 200, response.text
    html = response.text
    expected = {
        "rooms": 1,
        "trajectories": 4,
        "render.rendered": 3,
        "render.pending": 1,
        "render.failed": 1,
        "labels.crowd": 4,
        "labels.simulated": 5,
        "annotators": 3,
        "workers_alive": 1,  # worker-dead's lease has expired
        "jobs.queued": 2,
        "jobs.running": 2,
        "jobs.failed": 2,
        "model_versions": 1,
    }
    assert {name: _count(html, name) for name in expected} == expected
    assert 'src="/media/heatmaps/v1/activity_heatmap-walking.png"' in html
    assert 'src="/media/heatmaps/v1/activity_heatmap-watching.png"' in html
    assert 'data-active="true"' in html
    assert re.search(r'<script src="/static/admin\.js\?v=\w+" defer>', html)
    assert f'name="csrf_token" value="{csrf}"' in html  # the logout form
    assert 'action="/admin/logout"' in html


def test_overview_json_shape(client: TestClient, world: dict[str, int]) -> None:
    response = client.get("/admin/overview.json")
    assert response.status_code == 200, response.text
    data = response.json()
    assert data["rooms"] == 1
    assert data["trajectories"] == 4
    assert data["labels"] == {"crowd": 4, "simulated": 5, "imported": 0}
    assert data["annotators"] == {"generic": 2, "simulated": 1}
    assert data["jobs"] == {"queued": 2, "running": 2, "done": 1, "failed": 2}
    assert data["workers_alive"] == 1
    assert data["render"] == {
        "trajectories": 4,
        "rendered": 3,
        "queued": 1,
        "running": 0,
        "failed": 1,
    }
    assert data["active"] is True
    assert data["current_model_id"] == 1
    hours = data["labels_per_hour"]
    assert len(hours) == 48
    starts = [dt.datetime.fromisoformat(h["hour"]) for h in hours]
    assert all(b - a == dt.timedelta(hours=1) for a, b in itertools.pairwise(starts))
    assert starts[-1] <= utcnow() < starts[-1] + dt.timedelta(hours=1)
    # Two hours ago: 3 crowd and 5 simulated; the label 100 hours ago is outside the window.
    assert hours[-3] == {"hour": hours[-3]["hour"], "crowd": 3, "simulated": 5, "imported": 0}
    assert sum(h["crowd"] + h["simulated"] for h in hours) == 8


def test_overview_of_an_empty_database(client: TestClient) -> None:
    html = client.get("/admin").text
    assert _count(html, "rooms") == 0
    assert _count(html, "workers_alive") == 0
    assert 'data-active="false"' in html
    assert "No model yet" in html
    data = client.get("/admin/overview.json").json()
    assert data["active"] is False
    assert data["current_model_id"] is None
    assert data["annotators"] == {}


def _listed(html: str) -> list[int]:
    return [int(i) for i in re.findall(r'id="job-(\d+)"', html)]


def test_jobs_filters(client: TestClient, world: dict[str, int]) -> None:
    everything = client.get("/admin/jobs")
    assert everything.status_code == 200
    assert _listed(everything.text) == sorted(world.values(), reverse=True)
    failed = client.get("/admin/jobs", params={"status": "failed"}).text
    assert _listed(failed) == [world["render_failed_then_done"], world["render_failed"]]
    assert "Traceback (most recent call last):\n  boom" in failed  # the error in full
    assert f'action="/admin/jobs/{world["render_failed"]}/retry?back=' in failed
    renders = client.get("/admin/jobs", params={"kind": "render_video"}).text
    assert _listed(renders) == sorted(
        [world["render_queued"], world["render_failed"], world["render_failed_then_done"]],
        reverse=True,
    )
    queued_pings = client.get("/admin/jobs", params={"status": "queued", "kind": "ping"}).text
    assert _listed(queued_pings) == [world["ping_queued"]]
    assert f'action="/admin/jobs/{world["ping_queued"]}/cancel?back=' in queued_pings
    running = client.get("/admin/jobs", params={"status": "running"}).text
    assert "worker-a" in running
    assert "worker-dead" in running
    # The form's "any" sends empty values: no filter.
    blank = client.get("/admin/jobs", params={"status": "", "kind": ""})
    assert _listed(blank.text) == _listed(everything.text)


@pytest.mark.parametrize(
    "params",
    [
        {"status": "bogus"},
        {"kind": "x" * 65},
        {"kind": "Drop Table"},
        {"page": "0"},
        {"page": "1000001"},
    ],
)
def test_jobs_filters_are_bounded(client: TestClient, params: dict[str, str]) -> None:
    response = client.get("/admin/jobs", params=params)
    assert response.status_code == 422, response.text


def test_jobs_pagination(client: TestClient, session_factory: SessionFactory) -> None:
    with transaction(session_factory) as session:
        ids = [jobs.enqueue(session, "ping", {"note": str(i)}) for i in range(55)]
    first = client.get("/admin/jobs").text
    second = client.get("/admin/jobs", params={"page": 2}).text
    beyond = client.get("/admin/jobs", params={"page": 3}).text
    assert len(_listed(first)) == 50
    assert len(_listed(second)) == 5
    assert sorted(_listed(first) + _listed(second)) == sorted(i for i in ids if i is not None)
    assert 'href="/admin/jobs?page=2" rel="next"' in first
    assert 'href="/admin/jobs?page=1" rel="prev"' in second
    assert _listed(beyond) == []
    assert "No jobs match." in beyond


def test_retry_a_failed_job_queues_it_for_a_worker(
    client: TestClient, csrf: str, session_factory: SessionFactory, world: dict[str, int]
) -> None:
    job_id = world["render_failed"]
    back = "/admin/jobs?status=failed"
    response = client.post(
        f"/admin/jobs/{job_id}/retry", params={"back": back}, data={"csrf_token": csrf}
    )
    assert response.status_code == 303, response.text
    assert response.headers["location"] == back
    job = _job(session_factory, job_id)
    assert job.status is JobStatus.queued
    assert job.attempts == 0
    assert job.finished_at is None
    assert job.run_after <= utcnow()
    listing = client.get(back)
    assert f"Job {job_id} (render_video) queued again by admin." in listing.text
    assert FLASH_COOKIE not in client.cookies  # shown once
    # The other queued render is older, so it goes first; the retried one is next.
    claimed = []
    for _ in range(3):
        with transaction(session_factory) as session:
            claimed.append(jobs.claim_next(session, owner="w", lease_s=10, kinds=["render_video"]))
    assert [(c.id, c.attempts) for c in claimed if c is not None] == [
        (world["render_queued"], 1),
        (job_id, 1),
    ]
    assert claimed[-1] is None


def test_cancel_a_queued_job_then_retry_it(
    client: TestClient, csrf: str, session_factory: SessionFactory, world: dict[str, int]
) -> None:
    job_id = world["ping_queued"]
    response = client.post(f"/admin/jobs/{job_id}/cancel", data={"csrf_token": csrf})
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/jobs"
    job = _job(session_factory, job_id)
    assert job.status is JobStatus.failed
    assert job.last_error == "cancelled by admin"
    page = client.get("/admin/jobs", params={"status": "failed", "kind": "ping"}).text
    assert f"Job {job_id} (ping) cancelled." in page
    assert '<span class="job-status">cancelled</span>' in page
    # Only the stale running ping (its lease expired) is left for a worker.
    with transaction(session_factory) as session:
        claimed = jobs.claim_next(session, owner="w", lease_s=10, kinds=["ping"])
        assert claimed is not None
        assert claimed.id == world["stale"]
        assert jobs.claim_next(session, owner="w", lease_s=10, kinds=["ping"]) is None
    again = client.post(f"/admin/jobs/{job_id}/cancel", data={"csrf_token": csrf})
    assert again.status_code == 409
    assert "only a queued job" in again.json()["detail"]
    retried = client.post(f"/admin/jobs/{job_id}/retry", data={"csrf_token": csrf})
    assert retried.status_code == 303
    assert _job(session_factory, job_id).status is JobStatus.queued


@pytest.mark.parametrize(
    ("role", "action", "fragment"),
    [
        ("ping_done", "retry", "job {id} is done: only a failed or cancelled job"),
        ("ping_queued", "retry", "job {id} is queued: only a failed"),
        ("running", "cancel", "job {id} is running: only a queued job"),
        ("ping_done", "cancel", "job {id} is done: only a queued job"),
    ],
)
def test_actions_on_a_job_in_the_wrong_state_conflict(
    client: TestClient,
    csrf: str,
    session_factory: SessionFactory,
    world: dict[str, int],
    role: str,
    action: str,
    fragment: str,
) -> None:
    job_id = world[role]
    before = _job(session_factory, job_id).status
    response = client.post(f"/admin/jobs/{job_id}/{action}", data={"csrf_token": csrf})
    assert response.status_code == 409, response.text
    assert fragment.format(id=job_id) in response.json()["detail"]
    assert _job(session_factory, job_id).status is before


def test_retry_refused_while_its_singleton_is_active(
    client: TestClient, csrf: str, session_factory: SessionFactory, world: dict[str, int]
) -> None:
    failed = world["render_failed"]
    trajectory = _job(session_factory, failed).payload["trajectory_id"]
    holder = _enqueue(session_factory, "render_video", {"trajectory_id": trajectory})
    response = client.post(f"/admin/jobs/{failed}/retry", data={"csrf_token": csrf})
    assert response.status_code == 409
    assert (
        f"job {holder} (render_video:{trajectory}) is already queued" in response.json()["detail"]
    )
    assert _job(session_factory, failed).status is JobStatus.failed


@pytest.mark.parametrize("action", ["retry", "cancel"])
def test_unknown_job_is_404(client: TestClient, csrf: str, action: str) -> None:
    response = client.post(f"/admin/jobs/999/{action}", data={"csrf_token": csrf})
    assert response.status_code == 404
    assert response.json()["detail"] == "no job 999"
    zero = client.post(f"/admin/jobs/0/{action}", data={"csrf_token": csrf})
    assert zero.status_code == 422


def test_back_never_leaves_the_jobs_list(
    client: TestClient, csrf: str, world: dict[str, int]
) -> None:
    for back in ("https://evil.example/", "//evil.example/admin/jobs", "/crowd"):
        job_id = _enqueue_ping(client)
        response = client.post(
            f"/admin/jobs/{job_id}/cancel", params={"back": back}, data={"csrf_token": csrf}
        )
        assert response.headers["location"] == "/admin/jobs", back


def _enqueue_ping(client: TestClient) -> int:
    factory: SessionFactory = client.app.state.session_factory  # type: ignore[attr-defined]
    return _enqueue(factory, "ping", {})


def test_every_route_needs_an_admin_and_posts_check_csrf() -> None:
    """What the overrides stand in for is really wired (the lead's login tests check the rest)."""
    assert_guarded(
        admin_pages.router,
        {
            "/admin",
            "/admin/overview.json",
            "/admin/jobs",
            "/admin/jobs/{job_id}/retry",
            "/admin/jobs/{job_id}/cancel",
        },
    )


# --- API keys ------------------------------------------------------------------------------


def test_an_admin_makes_a_key_shown_once_and_revokes_it(client: TestClient, csrf: str) -> None:
    made = client.post("/admin/keys", data={"csrf_token": csrf, "name": "lab-a"})
    assert made.status_code == 201, made.text
    plaintext = re.search(r'<code class="plaintext" id="new-key">(planit_[^<]+)</code>', made.text)
    assert plaintext
    key = plaintext.group(1)
    # The one answer that holds the secret is kept by no cache (nor the browser's history).
    assert made.headers["cache-control"] == "no-store"
    auth = {"Authorization": f"Bearer {key}"}
    assert client.get("/api/v1/export/environments.jsonl", headers=auth).status_code == 200
    listing = client.get("/admin/keys")
    assert "lab-a" in listing.text
    assert key not in listing.text  # shown once, never again
    key_id = re.search(r'<tr id="key-(\d+)" data-status="active">', listing.text)
    assert key_id
    revoked = client.post(f"/admin/keys/{key_id.group(1)}/revoke", data={"csrf_token": csrf})
    assert revoked.status_code == 303
    assert revoked.headers["location"] == f"/admin/keys?revoked={key_id.group(1)}"
    assert client.get("/api/v1/export/environments.jsonl", headers=auth).status_code == 401
    after = client.get(revoked.headers["location"])
    assert f'<tr id="key-{key_id.group(1)}" data-status="revoked">' in after.text


def test_a_key_form_says_what_is_wrong(client: TestClient, csrf: str) -> None:
    assert client.post("/admin/keys", data={"csrf_token": csrf, "name": "lab-b"}).status_code == 201
    taken = client.post("/admin/keys", data={"csrf_token": csrf, "name": "lab-b"})
    assert taken.status_code == 409
    assert "already exists" in taken.text
    for limit in ("0", "ten", "99999999"):
        bad = client.post(
            "/admin/keys", data={"csrf_token": csrf, "name": "x", "rate_limit": limit}
        )
        assert bad.status_code == 422, limit
        assert "rate limit" in bad.text
    forged = client.post("/admin/keys", data={"csrf_token": "nope", "name": "lab-c"})
    assert forged.status_code == 403


def test_overview_counts_rooms_and_manipulation_scenes_apart(
    client: TestClient, session_factory: SessionFactory
) -> None:
    from app.services import manipulation
    from tests.manipulation_fixtures import reachable_scene

    seed_trajectories(session_factory, 1)
    with transaction(session_factory) as session:
        manipulation.add_scene(session, reachable_scene("knife", scene_id="knife-0"), seed=None)
    data = client.get("/admin/overview.json").json()
    assert (data["rooms"], data["scenes"]) == (1, 1)
    html = client.get("/admin").text
    assert (_count(html, "rooms"), _count(html, "scenes")) == (1, 1)
