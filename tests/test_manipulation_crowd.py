"""A manipulation video through the render job and the crowd page, end to end.

The knife scene of :func:`tests.manipulation_fixtures.reachable_scene` is
stored, its carry rendered by the worker's ``render_video`` job (the PR2 arm
moved by inverse kinematics), and labelled in real Chromium on the labeling
page, whose task text says what the robot carries.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import cv2
import numpy as np
import pytest
from sqlalchemy import select
from sqlalchemy.orm import selectinload

from app.db import SessionFactory, transaction
from app.models import Job, JobStatus, LabelingSession, LabelSubmission, SessionStatus, Video
from app.services import manipulation, videos
from app.settings import Settings
from tests.helpers import CHROMIUM, serving
from tests.manipulation_fixtures import reachable_carry, reachable_scene
from worker.handlers import HANDLERS
from worker.runner import Worker

if TYPE_CHECKING:
    from playwright.sync_api import Browser

pytestmark = pytest.mark.slow
#: The time stamp's corner of a 240 x 180 frame (planit.render.video.draw_overlay).
STAMP_ROWS, STAMP_COLUMNS = 30, 70


@pytest.fixture
def small_settings(settings: Settings) -> Settings:
    return settings.model_copy(
        update={
            "video_width": 240,
            "video_height": 180,
            "crowd_tasks_per_session": 1,
            "crowd_gold_rate": 0.0,
            "crowd_reservation_s": 600.0,
        }
    )


@pytest.fixture
def rendered(session_factory: SessionFactory, small_settings: Settings) -> str:
    """The knife scene with one 3 s carry, rendered by the worker's render job."""
    scene = reachable_scene("knife")
    with transaction(session_factory) as session:
        manipulation.add_scene(session, scene, seed=None)
        (trajectory_id,) = manipulation.add_paths(
            session, scene.id, [reachable_carry(3.0)], seed=None
        )
        assert videos.enqueue_missing(session) == 1
    worker = Worker(settings=small_settings, session_factory=session_factory, handlers=HANDLERS)
    worker.run(exit_when_idle=True)
    return trajectory_id


def _frames(path: str) -> list[np.ndarray]:
    capture = cv2.VideoCapture(path)
    frames = []
    ok, frame = capture.read()
    while ok:
        frames.append(frame)
        ok, frame = capture.read()
    capture.release()
    return frames


def test_the_render_job_renders_a_carry_into_a_video_row(
    session_factory: SessionFactory, small_settings: Settings, rendered: str
) -> None:
    with session_factory() as session:
        job = session.scalars(select(Job)).one()
        video = session.scalars(select(Video).where(Video.trajectory_id == rendered)).one()
    assert job.status is JobStatus.done, job.last_error
    assert (video.fps, video.n_frames, video.width, video.height) == (10.0, 31, 240, 180)
    assert video.duration_s == pytest.approx(3.1)
    frames = _frames(str(small_settings.media_root / video.path))
    assert len(frames) == 31
    assert (small_settings.media_root / (video.poster_path or "")).is_file()
    # The arm carries the knife 0.6 m: the last frame is not the first (the time stamp's
    # corner, which changes anyway, left out).
    moved = np.abs(frames[-1].astype(int) - frames[0].astype(int)).max(axis=2) > 40
    moved[:STAMP_ROWS, :STAMP_COLUMNS] = False
    assert moved.sum() > 200


@pytest.fixture
def base_url(small_settings: Settings, rendered: str) -> Iterator[str]:
    with serving(small_settings) as base:
        yield base


@pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed")
def test_an_annotator_labels_a_manipulation_video(
    browser: Browser, base_url: str, session_factory: SessionFactory, rendered: str
) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 860})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{base_url}/crowd?PROLIFIC_PID=pid-knife&STUDY_ID=study-m&SESSION_ID=sess-m")
    page.check("input[name=consent]")
    with page.expect_navigation():
        page.click("#start")
    assert page.url == f"{base_url}/crowd/task"
    page.wait_for_function(
        "() => { const v = document.getElementById('video');"
        " return v.readyState >= 2 && v.videoWidth > 0; }",
        timeout=20_000,
    )
    text = page.inner_text(".description")
    assert "The robot is carrying a knife (sharp) over a table." in text
    assert "a laptop (electronic, fragile)" in text

    page.locator("#timeline").scroll_into_view_if_needed()
    box = page.locator("#timeline").bounding_box()
    assert box is not None
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + 0.2 * box["width"], y)
    page.mouse.down()
    page.mouse.move(box["x"] + 0.7 * box["width"], y, steps=8)
    page.mouse.up()
    page.keyboard.press("b")
    with page.expect_navigation():
        page.click("#submit")
    assert page.url == f"{base_url}/crowd/done"

    with session_factory() as session:
        stored = session.scalars(
            select(LabelSubmission).options(selectinload(LabelSubmission.segments))
        ).one()
        labeling = session.scalars(select(LabelingSession)).one()
        segments = [(s.start_s, s.end_s, s.label.value) for s in stored.segments]
    assert stored.trajectory_id == rendered
    assert labeling.status is SessionStatus.completed
    ((start, end, label),) = segments
    assert label == "bad"
    # 20 % to 70 % of the 3.1 s video, to a frame.
    assert start == pytest.approx(0.2 * 3.1, abs=0.15)
    assert end == pytest.approx(0.7 * 3.1, abs=0.15)
    assert not errors, errors
    context.close()
