"""The admin's environments and data pages, on the real app, a real database and a real login.

The data page's forms queue jobs; here the worker's real handlers then run them
in process (one room, two trajectories; rendering is only queued, it is slow),
and their progress is read back from the jobs table.
"""

from __future__ import annotations

import os
import re
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import SecretStr
from sqlalchemy import func, select, update

from app.db import SessionFactory, transaction
from app.models import Environment, Job, JobStatus, Trajectory, Video
from app.services import jobs
from app.services.world import environment_spec
from app.settings import Settings
from planit.dataset import Dataset, generate_rooms, write_dataset
from planit.world.draw import draw_environment
from tests.admin_fixtures import ADMIN_PASSWORD, logged_in, page_csrf
from tests.research_fixtures import presence_params, seed_rooms, store_heatmaps, store_model
from worker import runner
from worker.handlers import HANDLERS
from worker.runner import JobContext, Worker

DATA_KINDS = ["generate_rooms", "sample_trajectories", "import_dataset", "export_dataset"]


@pytest.fixture
def data_settings(settings: Settings, tmp_path: Path) -> Settings:
    """The test settings with the admin's password and a datasets folder of the test's own."""
    root = tmp_path / "datasets"
    root.mkdir()
    return settings.model_copy(
        update={"admin_password": SecretStr(ADMIN_PASSWORD), "datasets_dir": root}
    )


@pytest.fixture
def client(data_settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    """The app with the environment's admin logged in through the login form."""
    with logged_in(data_settings) as test_client:
        yield test_client


@pytest.fixture
def csrf(client: TestClient) -> str:
    """The logged-in session's CSRF token, read off the data page's forms."""
    return page_csrf(client, "/admin/data")


def _jobs(factory: SessionFactory) -> list[tuple[str, dict[str, Any]]]:
    with factory() as session:
        return [(j.kind, j.payload) for j in session.scalars(select(Job).order_by(Job.id))]


def _run_worker(settings: Settings, factory: SessionFactory, kinds: list[str]) -> None:
    Worker(
        settings=settings, session_factory=factory, handlers=HANDLERS, kinds=kinds, worker_id="t"
    ).run(exit_when_idle=True)


def _count(factory: SessionFactory, model: type[Any]) -> int:
    with factory() as session:
        return int(session.scalar(select(func.count()).select_from(model)) or 0)


# --- environments ---------------------------------------------------------------------------


@pytest.fixture
def rooms(session_factory: SessionFactory) -> None:
    """Five rooms, room-a with two trajectories of which the first has a video."""
    seed_rooms(session_factory)
    with transaction(session_factory) as session:
        session.add(
            Video(
                trajectory_id="room-a-t0",
                path="videos/room-a-t0.webm",
                fps=10.0,
                duration_s=1.0,
                n_frames=10,
                width=160,
                height=120,
                codec="vp8",
                size_bytes=1,
                sha256="0" * 64,
            )
        )


def test_environments_list(client: TestClient, rooms: None) -> None:
    html = client.get("/admin/environments").text
    assert "5 rooms, page 1 of 1." in html
    row = re.search(r'<tr id="env-room-a">(.*?)</tr>', html, re.S)
    assert row, html
    assert 'href="/admin/environments/room-a"' in row.group(1)
    cells = dict(re.findall(r'data-col="(\w+)">(\d+)<', row.group(1)))
    assert cells == {"activities": "4", "trajectories": "2", "videos": "1"}
    other = re.search(r'<tr id="env-room-b">(.*?)</tr>', html, re.S)
    assert other
    assert "bedroom" in other.group(1)
    assert dict(re.findall(r'data-col="(\w+)">(\d+)<', other.group(1)))["trajectories"] == "0"


def test_environment_page_with_drawing_and_cost_map(
    client: TestClient, session_factory: SessionFactory, rooms: None
) -> None:
    version = store_model(session_factory, presence_params())
    store_heatmaps(session_factory, version, ["room-a"], kind="cost_map")
    html = client.get("/admin/environments/room-a").text
    assert 'src="/admin/environments/room-a/drawing.png"' in html
    assert f'src="/media/heatmaps/v{version}/cost_map-room-a.png"' in html
    assert 'href="/admin/trajectories/room-a-t0"' in html
    assert 'href="/admin/trajectories/room-a-t1"' in html
    assert "rendered" in html
    assert "no video yet" in html
    # The hand-made room's activities: who does what with what (an object or a person).
    assert "<td>watching</td><td>watcher</td><td>sitting</td><td>tv tv-1</td>" in html
    assert "<td>interacting</td><td>talker-a</td><td>standing</td><td>person talker-b</td>" in html
    # A room the learn did not draw names the same place: its map is drawn on first request.
    other = client.get("/admin/environments/room-b").text
    assert f'src="/media/heatmaps/v{version}/cost_map-room-b.png"' in other


def test_drawing_is_the_rooms_top_down_picture(
    client: TestClient, session_factory: SessionFactory, rooms: None
) -> None:
    response = client.get("/admin/environments/room-a/drawing.png")
    assert response.status_code == 200
    assert response.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    with session_factory() as session:
        env = session.get_one(Environment, "room-a")
        spec = environment_spec(env)
        paths = [
            np.asarray(t.waypoints, dtype=float)
            for t in sorted(env.trajectories, key=lambda t: t.id)
        ]
    assert len(paths) == 2
    # The room with its two trajectories over it, exactly as `planit envs draw` makes it.
    assert np.array_equal(image, draw_environment(spec, paths))
    assert not np.array_equal(image, draw_environment(spec))


def test_environment_without_a_model(client: TestClient, rooms: None) -> None:
    html = client.get("/admin/environments/room-c").text
    assert "No model yet" in html
    assert "No trajectories yet" in html


@pytest.mark.parametrize(
    ("path", "code"),
    [
        ("/admin/environments/nope", 404),
        ("/admin/environments/nope/drawing.png", 404),
        ("/admin/environments/..%2Fx", 404),
        ("/admin/environments/" + "x" * 65, 422),
        ("/admin/environments?page=0", 422),
        ("/admin/environments?page=100001", 422),
    ],
)
def test_environment_routes_refuse_bad_input(
    client: TestClient, rooms: None, path: str, code: int
) -> None:
    assert client.get(path).status_code == code


# --- the data page's actions ----------------------------------------------------------------


def test_each_action_queues_its_job(
    client: TestClient, csrf: str, session_factory: SessionFactory, data_settings: Settings
) -> None:
    (data_settings.datasets_dir / "incoming").mkdir()
    posts = [
        ("generate", {"bedrooms": "1", "living_rooms": "2", "seed": "7"}),
        ("learn", {}),
        ("import", {"path": "incoming"}),
        ("export", {"path": "out/today"}),
    ]
    for action, form in posts:
        response = client.post(f"/admin/data/{action}", data={**form, "csrf_token": csrf})
        assert response.status_code == 303, (action, response.text)
        assert response.headers["location"] == "/admin/data"
    assert _jobs(session_factory) == [
        ("generate_rooms", {"bedrooms": 1, "living_rooms": 2, "seed": 7}),
        ("learn", {}),
        ("import_dataset", {"path": "incoming"}),
        ("export_dataset", {"path": "out/today"}),
    ]
    page = client.get("/admin/data").text
    assert "Job 4 exports the dataset to out/today." in page  # the flash, once
    assert "Job 4 exports" not in client.get("/admin/data").text
    assert 'data-active="true"' in page
    assert 'id="data-job-1"' in page


def test_sample_and_render_queue_for_what_is_missing(
    client: TestClient, csrf: str, session_factory: SessionFactory, rooms: None
) -> None:
    response = client.post(
        "/admin/data/sample", data={"per_env": "2", "seed": "3", "csrf_token": csrf}
    )
    assert response.status_code == 303, response.text
    response = client.post("/admin/data/render", data={"csrf_token": csrf})
    assert response.status_code == 303
    assert _jobs(session_factory) == [
        ("sample_trajectories", {"per_env": 2, "seed": 3}),
        ("render_video", {"trajectory_id": "room-a-t1"}),  # room-a-t0 has its video
    ]
    assert "Queued 1 render_video jobs (0 of the 1" in client.get("/admin/data").text
    again = client.post("/admin/data/render", data={"csrf_token": csrf})
    assert again.status_code == 303
    assert "Queued 0 render_video jobs (1 of the 1" in client.get("/admin/data").text
    assert len(_jobs(session_factory)) == 2


@pytest.mark.parametrize(
    ("action", "form", "code", "message"),
    [
        ("generate", {"bedrooms": "0", "living_rooms": "0", "seed": "0"}, 409, "nothing to"),
        ("generate", {"bedrooms": "101", "living_rooms": "0", "seed": "0"}, 422, None),
        ("generate", {"bedrooms": "-1", "living_rooms": "1", "seed": "0"}, 422, None),
        ("generate", {"bedrooms": "1", "living_rooms": "0", "seed": str(2**31)}, 422, None),
        ("generate", {"bedrooms": "x", "living_rooms": "0", "seed": "0"}, 422, None),
        ("sample", {"per_env": "0", "seed": "0"}, 422, None),
        ("sample", {"per_env": "201", "seed": "0"}, 422, None),
        ("sample", {"per_env": "2", "seed": "0"}, 409, "every room already has"),
        ("import", {"path": "../escape"}, 422, "&#39;..&#39; is not allowed"),
        ("import", {"path": "a/../../escape"}, 422, "&#39;..&#39; is not allowed"),
        ("import", {"path": "/etc"}, 422, "outside the datasets folder"),
        ("import", {"path": "missing"}, 422, "no folder missing"),
        ("import", {"path": "  "}, 422, "name a folder"),
        ("import", {"path": "a\\b"}, 422, "no backslashes"),
        ("import", {"path": "x" * 256}, 422, None),
        ("import", {"path": "."}, 422, "not the folder itself"),
        ("import", {"path": "out-link"}, 422, "leads outside the datasets folder"),
        ("export", {"path": "out-link/sub"}, 422, "leads outside the datasets folder"),
        ("export", {"path": "../../tmp/x"}, 422, "&#39;..&#39; is not allowed"),
        ("export", {"path": "/tmp/elsewhere"}, 422, "outside the datasets folder"),
        ("export", {"path": "a-file"}, 422, "is a file, not a folder"),
    ],
)
def test_refusals_queue_nothing(
    client: TestClient,
    csrf: str,
    session_factory: SessionFactory,
    data_settings: Settings,
    tmp_path: Path,
    rooms: None,
    action: str,
    form: dict[str, str],
    code: int,
    message: str | None,
) -> None:
    with transaction(session_factory) as session:  # every room has trajectories now
        session.add_all(
            Trajectory(
                id=f"{room}-t0",
                environment_id=room,
                waypoints=[[0.5, 0.5, 0.0, 0.0], [1.0, 0.5, 0.0, 1.0]],
                duration_s=1.0,
                length_m=0.5,
                speed_mps=0.5,
            )
            for room in ("room-b", "room-c", "room-d", "room-e")
        )
    outside = tmp_path / "outside"
    outside.mkdir()
    os.symlink(outside, data_settings.datasets_dir / "out-link")
    (data_settings.datasets_dir / "a-file").write_text("")
    before = _jobs(session_factory)
    response = client.post(f"/admin/data/{action}", data={**form, "csrf_token": csrf})
    assert response.status_code == code, response.text
    if message is not None:
        assert message in response.text
        assert 'role="alert"' in response.text  # the data page again, with the reason
    assert _jobs(session_factory) == before
    assert list(outside.iterdir()) == []


def test_absolute_path_inside_the_root_is_accepted(
    client: TestClient, csrf: str, session_factory: SessionFactory, data_settings: Settings
) -> None:
    inside = data_settings.datasets_dir.resolve() / "abs"
    response = client.post("/admin/data/export", data={"path": str(inside), "csrf_token": csrf})
    assert response.status_code == 303, response.text
    assert _jobs(session_factory) == [("export_dataset", {"path": "abs"})]


def test_generating_rooms_already_stored_or_twice_at_once_conflicts(
    client: TestClient, csrf: str, session_factory: SessionFactory
) -> None:
    form = {"bedrooms": "1", "living_rooms": "0", "seed": "5", "csrf_token": csrf}
    assert client.post("/admin/data/generate", data=form).status_code == 303
    other_seed = {**form, "seed": "6"}
    twice = client.post("/admin/data/generate", data=other_seed)
    assert twice.status_code == 409
    assert "a generate_rooms job is already queued or running (job 1)" in twice.text
    with transaction(session_factory) as session:
        session.add(
            Environment(id="bedroom-s6-000", category="bedroom", name="b", spec={"activities": []})
        )
        session.execute(update(Job).values(status=JobStatus.done))
    clash = client.post("/admin/data/generate", data=other_seed)
    assert clash.status_code == 409
    assert "1 of these rooms are already stored (bedroom-s6-000" in clash.text
    assert client.post("/admin/data/learn", data={"csrf_token": csrf}).status_code == 303
    learn_again = client.post("/admin/data/learn", data={"csrf_token": csrf})
    assert learn_again.status_code == 409
    assert "a learn job is already queued or running" in learn_again.text


@pytest.mark.parametrize(
    ("action", "form"),
    [
        ("generate", {"bedrooms": "1", "living_rooms": "0", "seed": "0"}),
        ("sample", {"per_env": "2", "seed": "0"}),
        ("render", {}),
        ("learn", {}),
        ("import", {"path": "x"}),
        ("export", {"path": "x"}),
    ],
)
@pytest.mark.parametrize("token", [None, "f" * 64])
def test_posts_without_the_csrf_token_are_refused(
    client: TestClient,
    session_factory: SessionFactory,
    rooms: None,
    action: str,
    form: dict[str, str],
    token: str | None,
) -> None:
    data = form if token is None else {**form, "csrf_token": token}
    response = client.post(f"/admin/data/{action}", data=data)
    assert response.status_code == 403
    assert _jobs(session_factory) == []


# --- the handlers, run for real ---------------------------------------------------------------


def _job(factory: SessionFactory, kind: str) -> Job:
    """The newest job of ``kind``."""
    with factory() as session:
        job = session.scalars(select(Job).where(Job.kind == kind).order_by(Job.id.desc())).first()
    assert job is not None, f"no {kind} job"
    return job


def test_generate_sample_export_import_run_with_progress(
    client: TestClient, csrf: str, session_factory: SessionFactory, data_settings: Settings
) -> None:
    root = data_settings.datasets_dir
    client.post(
        "/admin/data/generate",
        data={"bedrooms": "1", "living_rooms": "0", "seed": "7", "csrf_token": csrf},
    )
    _run_worker(data_settings, session_factory, DATA_KINDS)
    generated = _job(session_factory, "generate_rooms")
    assert generated.status is JobStatus.done, generated.last_error
    assert (generated.progress_done, generated.progress_total) == (1, 1)
    assert generated.result == {"stored": 1, "already_there": 0}
    assert _count(session_factory, Environment) == 1

    client.post("/admin/data/sample", data={"per_env": "2", "seed": "1", "csrf_token": csrf})
    _run_worker(data_settings, session_factory, DATA_KINDS)
    sampled = _job(session_factory, "sample_trajectories")
    assert sampled.status is JobStatus.done, sampled.last_error
    assert (sampled.progress_done, sampled.progress_total) == (1, 1)
    assert sampled.result is not None
    assert sampled.result["trajectories"] == 2
    assert _count(session_factory, Trajectory) == 2

    client.post("/admin/data/export", data={"path": "snap", "csrf_token": csrf})
    incoming = generate_rooms(0, 1, seed=99)
    write_dataset(Dataset(incoming, [], []), root / "incoming")
    client.post("/admin/data/import", data={"path": "incoming", "csrf_token": csrf})
    _run_worker(data_settings, session_factory, DATA_KINDS)
    exported = _job(session_factory, "export_dataset")
    assert exported.status is JobStatus.done, exported.last_error
    assert (exported.progress_done, exported.progress_total) == (1, 1)
    assert exported.result == {"environments": 1, "trajectories": 2, "labels": 0}
    assert (root / "snap" / "trajectories.jsonl").read_text().count("\n") == 2
    imported = _job(session_factory, "import_dataset")
    assert imported.status is JobStatus.done, imported.last_error
    assert (imported.progress_done, imported.progress_total) == (1, 1)
    assert _count(session_factory, Environment) == 2

    # The same folder again: everything in it is stored already, so nothing is added.
    client.post("/admin/data/import", data={"path": "incoming", "csrf_token": csrf})
    _run_worker(data_settings, session_factory, DATA_KINDS)
    again = _job(session_factory, "import_dataset")
    assert again.status is JobStatus.done, again.last_error
    assert again.result is not None
    assert again.result["already_present"] is True
    assert _count(session_factory, Environment) == 2

    data = client.get("/admin/data/progress.json").json()
    assert data["active"] is False
    assert data["rooms"] == 2
    assert data["rooms_without_trajectories"] == 1
    assert data["trajectories"] == 2
    assert data["without_video"] == 2
    assert data["render"]["rendered"] == 0
    assert [(j["kind"], j["status"]) for j in data["jobs"]][:2] == [
        ("import_dataset", "done"),
        ("import_dataset", "done"),
    ]
    page = client.get("/admin/data").text
    assert '<progress max="1" value="1">1 of 1</progress>' in page
    jobs_page = client.get("/admin/jobs").text
    assert '<progress max="1" value="1">1 of 1</progress>' in jobs_page


def test_a_rerun_generation_stores_nothing_twice(
    session_factory: SessionFactory, data_settings: Settings
) -> None:
    with transaction(session_factory) as session:
        jobs.enqueue(session, "generate_rooms", {"bedrooms": 1, "living_rooms": 0, "seed": 3})
        jobs.enqueue(session, "ping", {})  # not a data kind: left alone
    _run_worker(data_settings, session_factory, ["generate_rooms"])
    with transaction(session_factory) as session:
        first = session.scalars(select(Job).where(Job.kind == "generate_rooms")).one()
        first.status = JobStatus.queued  # as if its worker died after storing the rooms
    _run_worker(data_settings, session_factory, ["generate_rooms"])
    rerun = _job(session_factory, "generate_rooms")
    assert rerun.status is JobStatus.done, rerun.last_error
    assert rerun.result == {"stored": 0, "already_there": 1}
    assert _count(session_factory, Environment) == 1


def test_an_import_that_fails_shows_its_error(
    client: TestClient, csrf: str, session_factory: SessionFactory, data_settings: Settings
) -> None:
    bad = data_settings.datasets_dir / "bad"
    bad.mkdir()
    (bad / "environments.jsonl").write_text("{not json\n")
    client.post("/admin/data/import", data={"path": "bad", "csrf_token": csrf})
    for _ in range(2):  # max_attempts: 2, no backoff in tests
        _run_worker(data_settings, session_factory, ["import_dataset"])
    failed = _job(session_factory, "import_dataset")
    assert failed.status is JobStatus.failed
    job = client.get("/admin/data/progress.json").json()["jobs"][0]
    assert job["status"] == "failed"
    assert job["last_error"]
    assert _count(session_factory, Environment) == 0


# --- progress reports -----------------------------------------------------------------------


def _context(
    settings: Settings, factory: SessionFactory, clock: list[float] | None = None
) -> JobContext:
    """A claimed ping's context; ``clock[0]`` is the time its progress reports see."""
    with transaction(factory) as session:
        jobs.enqueue(session, "ping", {})
    with transaction(factory) as session:
        claimed = jobs.claim_next(session, owner="me", lease_s=60)
    assert claimed is not None
    now = clock if clock is not None else [0.0]
    return JobContext(
        claimed, settings, factory, "me", threading.Event(), progress_clock=lambda: now[0]
    )


def _progress(factory: SessionFactory, job_id: int) -> tuple[int | None, int | None]:
    with factory() as session:
        job = session.get_one(Job, job_id)
        return job.progress_done, job.progress_total


def test_progress_is_written_at_most_twice_a_second_but_always_at_the_end(
    settings: Settings, session_factory: SessionFactory
) -> None:
    clock = [100.0]
    ctx = _context(settings, session_factory, clock)
    assert ctx.progress(1, 10)  # the first report is written
    assert _progress(session_factory, ctx.job.id) == (1, 10)
    clock[0] += 0.1
    assert ctx.progress(2, 10)
    assert _progress(session_factory, ctx.job.id) == (1, 10)  # too soon: skipped
    clock[0] += runner.PROGRESS_INTERVAL_S
    assert ctx.progress(3, 10)
    assert _progress(session_factory, ctx.job.id) == (3, 10)
    clock[0] += 0.01
    assert ctx.progress(10, 10)  # the last step, however soon
    assert _progress(session_factory, ctx.job.id) == (10, 10)


def test_progress_is_written_only_while_the_lease_is_ours(
    settings: Settings, session_factory: SessionFactory
) -> None:
    ctx = _context(settings, session_factory)
    with transaction(session_factory) as session:
        session.get_one(Job, ctx.job.id).lease_owner = "someone-else"  # reclaimed
    assert ctx.progress(1, 2) is False
    assert ctx.lease_lost.is_set()
    assert _progress(session_factory, ctx.job.id) == (None, None)
    assert ctx.progress(2, 2) is False  # and it stops asking


def test_a_new_attempt_starts_its_progress_afresh(
    settings: Settings, session_factory: SessionFactory
) -> None:
    ctx = _context(settings, session_factory)
    ctx.progress(1, 4)
    with transaction(session_factory) as session:
        jobs.release(session, ctx.job)
        again = jobs.claim_next(session, owner="other", lease_s=60)
    assert again is not None
    assert again.id == ctx.job.id
    assert _progress(session_factory, ctx.job.id) == (None, None)


# --- downloads ------------------------------------------------------------------------------


def test_the_exports_download_for_the_admin(client: TestClient, rooms: None) -> None:
    page = client.get("/admin/data").text
    assert 'href="/admin/data/download/environments.jsonl"' in page
    response = client.get("/admin/data/download/environments.jsonl")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("application/x-ndjson")
    assert response.text.count("\n") == 5
    assert client.get("/admin/data/download/secrets.txt").status_code == 422
