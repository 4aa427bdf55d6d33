"""The worker under faults: lease-safe effects, database errors while finishing, truthful
logs, the relearn watermark, waking on NOTIFY, and ``planit render`` through the queue."""

from __future__ import annotations

import dataclasses
import datetime as dt
import logging
import sqlite3
import subprocess
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sqlalchemy import select, text, update
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session

from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.models import (
    Job,
    JobStatus,
    LabelSegment,
    LabelSubmission,
    ModelVersion,
    SegmentLabel,
    Video,
    utcnow,
)
from app.services import jobs, learning, simulation, world
from app.settings import Settings
from planit.dataset import EnvironmentRecord, TrajectoryRecord
from planit.render import video as render_video_module
from planit.render.video import VideoInfo, temporary_path
from planit.world.describe import describe
from planit.world.spec import EnvironmentSpec
from tests.crowd_fixtures import add_annotator, seed_sampled_rooms
from tests.helpers import REPO_ROOT, planit_command, settings_env
from tests.world_fixtures import base_spec
from worker.handlers import FOLLOW_UPS, HANDLERS
from worker.runner import JobContext, Worker

TRAJECTORY = "test-room-t00"


def _is_postgresql(factory: SessionFactory) -> bool:
    with factory() as session:
        return session.get_bind().dialect.name == "postgresql"


def _take_over(factory: SessionFactory, job_id: int, owner: str = "B") -> None:
    """Let the job's lease run out and another worker claim it, in one transaction."""
    with transaction(factory) as session:
        session.execute(
            update(Job)
            .where(Job.id == job_id)
            .values(lease_expires_at=utcnow() - dt.timedelta(seconds=1))
        )
        claimed = jobs.claim_next(session, owner=owner, lease_s=60.0, job_ids=[job_id])
    assert claimed is not None
    assert claimed.id == job_id


def _expire(factory: SessionFactory, job_id: int) -> None:
    """The job's worker stalled past its lease: any worker may reclaim it now."""
    with transaction(factory) as session:
        session.execute(
            update(Job)
            .where(Job.id == job_id)
            .values(lease_expires_at=utcnow() - dt.timedelta(seconds=1))
        )


def _job(factory: SessionFactory, job_id: int) -> Job:
    with factory() as session:
        return session.get_one(Job, job_id)


def _current_id(factory: SessionFactory) -> int | None:
    with factory() as session:
        return session.scalar(select(ModelVersion.id).where(ModelVersion.is_current))


@pytest.fixture
def long_lease(settings: Settings) -> Settings:
    """A lease no heartbeat renews during a test, so the test decides when it is lost."""
    return settings.model_copy(
        update={
            "job_lease_s": 600.0,
            "learn_delay_s": 0.0,
            "learn_restarts": 1,
            "video_width": 160,
            "video_height": 120,
        }
    )


# --- 1. Effects commit with the completion, under the lease --------------------------------


def test_a_learn_whose_lease_was_taken_over_never_replaces_a_newer_model(
    session_factory: SessionFactory,
    long_lease: Settings,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    seed_sampled_rooms(session_factory, per_category=1, per_room=3)
    simulation.simulate_crowd(
        session_factory, long_lease, simulation.CrowdSpec(n_annotators=3, seed=1)
    )
    with session_factory() as session:
        first_job = session.scalars(select(Job.id).where(Job.kind == "learn")).one()

    def worker(name: str) -> Worker:
        return Worker(
            settings=long_lease,
            session_factory=session_factory,
            handlers=HANDLERS,
            follow_ups=FOLLOW_UPS,
            kinds=["learn"],
            worker_id=name,
        )

    real_publish = learning.publish_heatmaps
    newer: list[int] = []

    def publish_after_a_takeover(*args: Any, **kwargs: Any) -> Any:
        if not newer:
            newer.append(0)  # once: worker A, between its fit and its switch, stalls...
            _expire(session_factory, first_job)
            # ...B reruns the job and publishes; new labels; B learns a newer model.
            assert worker("B2").run(max_jobs=1) == 1
            simulation.simulate_crowd(
                session_factory, long_lease, simulation.CrowdSpec(n_annotators=3, seed=2)
            )
            assert worker("B3").run(max_jobs=1) == 1
            current = _current_id(session_factory)
            assert current is not None
            newer[0] = current
        return real_publish(*args, **kwargs)

    monkeypatch.setattr(learning, "publish_heatmaps", publish_after_a_takeover)
    caplog.set_level(logging.INFO, logger="planit.worker")
    assert worker("A").run(max_jobs=1) == 1

    with session_factory() as session:
        versions = session.scalars(select(ModelVersion).order_by(ModelVersion.id)).all()
    first = _job(session_factory, first_job)
    assert len(versions) == 2
    assert _current_id(session_factory) == newer[0] == versions[-1].id  # the newest fit
    assert first.status is JobStatus.done
    assert first.result is not None
    assert first.result["model_version"] == versions[0].id
    assert "lease was taken over" in caplog.text


@pytest.fixture
def stored_trajectory(session_factory: SessionFactory) -> str:
    spec = EnvironmentSpec.model_validate(base_spec())
    waypoints = [(1.0 + 0.8 * s, 3.2, 0.0, float(s)) for s in np.linspace(0.0, 1.5, 16)]
    with transaction(session_factory) as session:
        world.add_environments(
            session, [EnvironmentRecord(id=spec.id, description=describe(spec), spec=spec)]
        )
        world.add_trajectories(
            session,
            [
                TrajectoryRecord(
                    id=TRAJECTORY,
                    environment_id=spec.id,
                    speed_mps=0.8,
                    length_m=1.2,
                    duration_s=1.5,
                    waypoints=waypoints,
                )
            ],
        )
    return TRAJECTORY


def test_a_render_whose_lease_was_lost_does_not_rewrite_the_video_row(
    session_factory: SessionFactory,
    long_lease: Settings,
    stored_trajectory: str,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    with transaction(session_factory) as session:
        job_id = jobs.enqueue(session, "render_video", {"trajectory_id": stored_trajectory})
    assert job_id is not None
    real_render = render_video_module.render_video
    calls: list[str] = []

    def render_then_lose_the_lease(*args: Any, **kwargs: Any) -> VideoInfo:
        info = real_render(*args, **kwargs)
        calls.append("render")
        if len(calls) == 1:  # worker A: B takes the job over and records its own video
            _expire(session_factory, job_id)
            b = Worker(
                settings=long_lease,
                session_factory=session_factory,
                handlers=HANDLERS,
                worker_id="B",
            )
            assert b.run(max_jobs=1) == 1
            return info
        return dataclasses.replace(info, sha256="b" * 64)  # B's render, told apart

    monkeypatch.setattr(render_video_module, "render_video", render_then_lose_the_lease)
    a = Worker(settings=long_lease, session_factory=session_factory, handlers=HANDLERS)
    assert a.run(max_jobs=1) == 1
    with session_factory() as session:
        row = session.scalars(select(Video).where(Video.trajectory_id == stored_trajectory)).one()
    assert calls == ["render", "render"]
    assert row.sha256 == "b" * 64  # B's row stands; A's late result wrote nothing
    assert _job(session_factory, job_id).lease_owner is None


# --- 2. Database errors while finishing are retried, never fatal ---------------------------


def test_a_database_error_in_completion_and_follow_up_is_retried(
    session_factory: SessionFactory, settings: Settings, caplog: pytest.LogCaptureFixture
) -> None:
    s = settings.model_copy(update={"job_lease_s": 20.0, "sqlite_busy_timeout_s": 0.2})
    postgresql = _is_postgresql(session_factory)
    engine = build_engine(s, name="planit-test-worker")  # with the short busy timeout
    factory = build_session_factory(engine)
    follow_ups: list[str] = []

    def work_then_lock(ctx: JobContext) -> Mapping[str, Any]:
        if not postgresql:  # another connection holds SQLite's write lock for a second
            _hold_sqlite_write_lock(s.database_url, seconds=1.0)
        return {"ok": True}

    def follow_up(session: Session, _settings: Settings) -> None:
        follow_ups.append("called")
        if postgresql and len(follow_ups) == 1:  # the server drops this connection once
            session.execute(text("SELECT pg_terminate_backend(pg_backend_pid())"))

    with transaction(session_factory) as session:
        first = jobs.enqueue(session, "ping")
        second = jobs.enqueue(session, "ping")
    worker = Worker(
        settings=s,
        session_factory=factory,
        handlers={"ping": work_then_lock},
        follow_ups={"ping": follow_up},
    )
    caplog.set_level(logging.INFO, logger="planit.worker")
    try:
        assert worker.run(max_jobs=2) == 2  # run() survived and went on to the next job
    finally:
        engine.dispose()
    assert first is not None
    assert second is not None
    assert _job(session_factory, first).status is JobStatus.done
    assert _job(session_factory, second).status is JobStatus.done
    assert "database error" in caplog.text
    if postgresql:
        assert len(follow_ups) >= 3  # the first follow-up failed and was run again


def _hold_sqlite_write_lock(database_url: str, *, seconds: float) -> None:
    path = make_url(database_url).database
    assert path
    locked = threading.Event()

    def hold() -> None:
        connection = sqlite3.connect(path, isolation_level=None)
        connection.execute("BEGIN IMMEDIATE")
        locked.set()
        time.sleep(seconds)
        connection.execute("ROLLBACK")
        connection.close()

    threading.Thread(target=hold, daemon=True).start()
    assert locked.wait(5)


# --- 3. Log lines tell the truth ------------------------------------------------------------


def test_a_failure_after_the_lease_was_lost_says_so(
    session_factory: SessionFactory, long_lease: Settings, caplog: pytest.LogCaptureFixture
) -> None:
    with transaction(session_factory) as session:
        job_id = jobs.enqueue(session, "ping")
    assert job_id is not None

    def lose_then_fail(ctx: JobContext) -> Mapping[str, Any]:
        _take_over(session_factory, ctx.job.id)
        raise RuntimeError("boom after the takeover")

    caplog.set_level(logging.INFO, logger="planit.worker")
    worker = Worker(
        settings=long_lease, session_factory=session_factory, handlers={"ping": lose_then_fail}
    )
    assert worker.run(max_jobs=1) == 1
    assert "failed for good" not in caplog.text
    assert "lease was taken over" in caplog.text
    job = _job(session_factory, job_id)
    assert (job.status, job.lease_owner, job.last_error) == (JobStatus.running, "B", None)


# --- 4. The relearn watermark ---------------------------------------------------------------


def _add_bad_label(session: Session, annotator_id: int, trajectory_id: str, n: int) -> int:
    submission = LabelSubmission(
        client_submission_id=f"overlap-{n}",
        annotator_id=annotator_id,
        trajectory_id=trajectory_id,
        segments=[LabelSegment(start_s=0.0, end_s=1.0, label=SegmentLabel.bad)],
    )
    session.add(submission)
    session.flush()
    return submission.id


def test_learn_marks_exactly_what_its_snapshot_took(
    session_factory: SessionFactory, long_lease: Settings
) -> None:
    trajectories = seed_sampled_rooms(session_factory, per_category=1, per_room=3)
    simulation.simulate_crowd(
        session_factory, long_lease, simulation.CrowdSpec(n_annotators=3, seed=1)
    )
    with session_factory() as session:
        assert learning.new_labels_since_current(session) == 3 * len(trajectories)
    summary = learning.learn(session_factory, long_lease)
    with session_factory() as session:
        assert learning.new_labels_since_current(session) == 0
        marks = set(session.scalars(select(LabelSubmission.learned_in)))
    assert marks == {summary["model_version"]}
    annotator = add_annotator(session_factory, "late")
    with transaction(session_factory) as session:
        _add_bad_label(session, annotator, trajectories[0], 1)
    with session_factory() as session:
        assert learning.new_labels_since_current(session) == 1


def test_a_label_that_commits_after_the_snapshot_with_a_lower_id_is_still_new(
    session_factory: SessionFactory, long_lease: Settings
) -> None:
    if not _is_postgresql(session_factory):
        pytest.skip("SQLite writers never overlap (BEGIN IMMEDIATE): ids follow commit order")
    trajectories = seed_sampled_rooms(session_factory, per_category=1, per_room=3)
    simulation.simulate_crowd(
        session_factory, long_lease, simulation.CrowdSpec(n_annotators=3, seed=1)
    )
    learning.learn(session_factory, long_lease)
    annotator = add_annotator(session_factory, "overlap")
    slow = session_factory()  # transaction 1: takes its id first, commits last
    try:
        low = _add_bad_label(slow, annotator, trajectories[0], 1)
        with transaction(session_factory) as fast:  # transaction 2: a higher id, committed
            high = _add_bad_label(fast, annotator, trajectories[1], 2)
        assert low < high
        summary = learning.learn(session_factory, long_lease)  # its snapshot sees `high` only
        slow.commit()
    finally:
        slow.close()
    with session_factory() as session:
        version = session.get_one(ModelVersion, summary["model_version"])
        assert version.last_submission_id == high > low
        assert learning.new_labels_since_current(session) == 1  # `low` is new
        assert session.get_one(LabelSubmission, low).learned_in is None
        assert session.get_one(LabelSubmission, high).learned_in == version.id


# --- 6. Workers wake on NOTIFY on PostgreSQL ------------------------------------------------


def test_an_idle_worker_wakes_on_notify_well_before_its_poll_interval(
    session_factory: SessionFactory, settings: Settings
) -> None:
    if not _is_postgresql(session_factory):
        pytest.skip("workers poll on SQLite")
    slow_poll = settings.model_copy(update={"job_poll_s": 30.0})
    worker = Worker(settings=slow_poll, session_factory=session_factory, handlers=HANDLERS)
    thread = threading.Thread(target=worker.run, kwargs={"max_jobs": 1}, daemon=True)
    thread.start()
    time.sleep(1.0)  # it found nothing and waits
    with transaction(session_factory) as session:
        job_id = jobs.enqueue(session, "ping")
    enqueued = time.monotonic()
    thread.join(timeout=10)
    woke_after = time.monotonic() - enqueued
    worker.request_stop()
    assert not thread.is_alive()
    assert woke_after < 5.0
    assert job_id is not None
    assert _job(session_factory, job_id).status is JobStatus.done


def test_a_worker_waiting_for_notify_stops_promptly(
    session_factory: SessionFactory, settings: Settings
) -> None:
    slow_poll = settings.model_copy(update={"job_poll_s": 30.0})
    worker = Worker(settings=slow_poll, session_factory=session_factory, handlers=HANDLERS)
    thread = threading.Thread(target=worker.run, daemon=True)
    thread.start()
    time.sleep(0.5)
    asked = time.monotonic()
    worker.request_stop()
    thread.join(timeout=10)
    assert not thread.is_alive()
    assert time.monotonic() - asked < 2.0


# --- 5. planit render goes through the queue ------------------------------------------------


def test_temporary_names_are_unique_and_beside_the_target(tmp_path: Path) -> None:
    target = tmp_path / "videos" / "t1.webm"
    names = {temporary_path(target) for _ in range(100)}
    assert len(names) == 100
    assert all(n.parent == target.parent and n.name.startswith(".t1.") for n in names)
    assert all(n.suffix == ".webm" and n != target for n in names)


def test_render_all_runs_render_jobs_and_prints_no_opencv_tag_line(
    session_factory: SessionFactory, long_lease: Settings, stored_trajectory: str
) -> None:
    small = long_lease.model_copy(update={"video_width": 96, "video_height": 72})
    done = subprocess.run(
        planit_command("render", "--all"),
        env=settings_env(small),
        cwd=REPO_ROOT,
        capture_output=True,
        timeout=300,
        check=False,
    )
    stderr = done.stderr.decode()
    assert done.returncode == 0, stderr
    assert "is not supported with codec id" not in stderr
    assert "rendered 1 videos" in done.stdout.decode()
    with session_factory() as session:
        job = session.scalars(select(Job).where(Job.kind == "render_video")).one()
        video = session.scalars(select(Video)).one()
    assert job.status is JobStatus.done
    assert job.result is not None
    assert job.result["rendered"] is True
    assert video.trajectory_id == stored_trajectory
    assert (small.media_root / video.path).stat().st_size == video.size_bytes
    leftovers = [p.name for p in (small.media_root / "videos").iterdir() if ".tmp" in p.name]
    assert leftovers == []


def test_render_refuses_an_unknown_trajectory(
    session_factory: SessionFactory, long_lease: Settings
) -> None:
    done = subprocess.run(
        planit_command("render", "--trajectory", "no-such"),
        env=settings_env(long_lease),
        cwd=REPO_ROOT,
        capture_output=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 2
    assert "no trajectory 'no-such'" in done.stderr.decode()
    with session_factory() as session:
        assert session.scalars(select(Job)).all() == []
