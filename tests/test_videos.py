"""The render_video job: media files, a videos row, idempotent re-runs, errors recorded."""

from __future__ import annotations

from collections.abc import Iterator

import cv2
import httpx
import numpy as np
import pytest
from sqlalchemy import select

from app.db import SessionFactory, transaction
from app.models import Job, JobStatus, Video
from app.services import jobs, videos, world
from app.settings import Settings
from planit.dataset import EnvironmentRecord, TrajectoryRecord
from planit.world.describe import describe
from planit.world.spec import EnvironmentSpec
from tests.helpers import CHROMIUM, CHROMIUM_FLAGS, serving
from tests.world_fixtures import base_spec
from worker.handlers import HANDLERS
from worker.runner import Worker


@pytest.fixture
def small_settings(settings: Settings) -> Settings:
    return settings.model_copy(update={"video_width": 160, "video_height": 120})


@pytest.fixture
def stored_trajectory(session_factory: SessionFactory) -> str:
    spec = EnvironmentSpec.model_validate(base_spec())
    t = np.linspace(0.0, 1.5, 16)
    waypoints = [(1.0 + 0.8 * s, 3.2, 0.0, float(s)) for s in t]
    with transaction(session_factory) as session:
        world.add_environments(
            session, [EnvironmentRecord(id=spec.id, description=describe(spec), spec=spec)]
        )
        world.add_trajectories(
            session,
            [
                TrajectoryRecord(
                    id="test-room-t00",
                    environment_id=spec.id,
                    speed_mps=0.8,
                    length_m=1.2,
                    duration_s=1.5,
                    waypoints=waypoints,
                )
            ],
        )
    return "test-room-t00"


def _video(factory: SessionFactory, trajectory_id: str) -> Video | None:
    with factory() as session:
        return session.scalar(select(Video).where(Video.trajectory_id == trajectory_id))


def test_render_is_recorded_and_idempotent(
    session_factory: SessionFactory, small_settings: Settings, stored_trajectory: str
) -> None:
    first = videos.render_trajectory(session_factory, small_settings, stored_trajectory)
    assert first.rendered
    row = _video(session_factory, stored_trajectory)
    assert row is not None
    assert (row.fps, row.n_frames, row.width, row.height, row.codec) == (10.0, 16, 160, 120, "vp8")
    assert row.duration_s == pytest.approx(1.6)
    path = small_settings.media_root / row.path
    assert path.exists()
    assert (small_settings.media_root / (row.poster_path or "")).exists()
    assert not list(path.parent.glob(".*"))  # no temporary files left
    mtime = path.stat().st_mtime_ns

    again = videos.render_trajectory(session_factory, small_settings, stored_trajectory)
    assert not again.rendered
    assert path.stat().st_mtime_ns == mtime

    path.write_bytes(b"truncated")  # a damaged file is rendered again
    assert videos.render_trajectory(session_factory, small_settings, stored_trajectory).rendered
    assert cv2.VideoCapture(str(path)).isOpened()


def test_worker_runs_render_jobs_and_records_failures(
    session_factory: SessionFactory, small_settings: Settings, stored_trajectory: str
) -> None:
    with transaction(session_factory) as session:
        assert videos.enqueue_missing(session) == 1
        assert videos.enqueue_missing(session) == 0  # one render per trajectory at a time
        bad = jobs.enqueue(session, "render_video", {"trajectory_id": "no-such-trajectory"})
    worker = Worker(settings=small_settings, session_factory=session_factory, handlers=HANDLERS)
    worker.run(exit_when_idle=True)
    assert _video(session_factory, stored_trajectory) is not None
    with session_factory() as session:
        failed = session.get_one(Job, bad)
        done = session.scalars(select(Job).where(Job.id != bad)).one()
    assert done.status is JobStatus.done
    assert done.result is not None
    assert done.result["rendered"] is True
    assert failed.status is JobStatus.failed
    assert failed.attempts == failed.max_attempts == 3
    assert "no trajectory 'no-such-trajectory'" in (failed.last_error or "")


@pytest.fixture
def served(small_settings: Settings, engine: object) -> Iterator[str]:
    with serving(small_settings) as base:
        yield base


@pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed")
def test_chromium_plays_the_video(
    session_factory: SessionFactory, small_settings: Settings, stored_trajectory: str, served: str
) -> None:
    from playwright.sync_api import sync_playwright

    videos.render_trajectory(session_factory, small_settings, stored_trajectory)
    row = _video(session_factory, stored_trajectory)
    assert row is not None
    url = f"{served}/media/{row.path}"
    partial = httpx.get(url, headers={"Range": "bytes=0-99"})
    assert partial.status_code == 206
    assert len(partial.content) == 100

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page()
            page.goto(f"{served}/healthz")
            duration = page.evaluate(
                """(src) => new Promise((resolve, reject) => {
                    const video = document.createElement("video");
                    video.preload = "metadata";
                    video.muted = true;
                    video.onloadedmetadata = () => resolve(video.duration);
                    video.onerror = () => reject(new Error("video error " + video.error?.code));
                    video.src = src;
                    document.body.appendChild(video);
                })""",
                url,
            )
        finally:
            browser.close()
    assert abs(duration - row.duration_s) <= 1 / row.fps
