"""The labeling page in real Chromium against a real server and real rendered videos.

An annotator arrives from Prolific, consents, marks and edits segments with the
mouse and the keyboard, submits, labels the next video and gets the completion
code; what the database holds is what the timeline showed. A second annotator
on a 360 px touch screen marks a segment with a finger.

Screenshots go to ``$PLANIT_SCREENSHOT_DIR`` when it is set (that is how
``docs/img/crowd-*.png`` are made), else to the test's temporary directory.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
from sqlalchemy import select
from sqlalchemy.orm import selectinload

from app.db import SessionFactory, transaction
from app.models import Annotator, LabelingSession, LabelSubmission, SessionStatus
from app.services import videos, world
from app.settings import Settings
from planit.dataset import generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig
from tests.helpers import CHROMIUM, serving

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed"),
]


@pytest.fixture
def crowd_settings(settings: Settings) -> Settings:
    # SQLite only would do for the page; the fixture runs on both backends like the rest.
    return settings.model_copy(
        update={"crowd_tasks_per_session": 2, "crowd_gold_rate": 0.0, "crowd_reservation_s": 600.0}
    )


@pytest.fixture
def rendered(crowd_settings: Settings, session_factory: SessionFactory) -> list[str]:
    """A generated living room with two sampled trajectories, rendered to real videos."""
    (room,) = generate_rooms(0, 1, seed=3)
    trajectories = sample_room(room.spec, 3, SamplerConfig(n_trajectories=2))
    with transaction(session_factory) as session:
        world.add_environments(session, [room])
        world.add_trajectories(session, trajectories)
    for t in trajectories:
        videos.render_trajectory(session_factory, crowd_settings, t.id)
    return [t.id for t in trajectories]


@pytest.fixture
def base_url(crowd_settings: Settings, rendered: list[str]) -> Iterator[str]:
    with serving(crowd_settings) as base:
        yield base


def _in_frames(segments: list[tuple[float, float, str]], fps: float) -> list[tuple[int, int, str]]:
    """(start, end, label) with the times as whole frames at ``fps``."""
    return [(round(a * fps), round(b * fps), label) for a, b, label in segments]


def _segments(page: Page) -> list[tuple[float, float, str]]:
    """What the timeline shows: (start s, end s, label) per segment, in order."""
    rows: list[list[Any]] = page.eval_on_selector_all(
        ".timeline .segment",
        "els => els.map(e => [Number(e.dataset.start), Number(e.dataset.end), e.dataset.label])",
    )
    return [(float(a), float(b), str(c)) for a, b, c in rows]


class Timeline:
    """Mouse gestures on the timeline at fractions of its width."""

    def __init__(self, page: Page) -> None:
        self.page = page
        page.locator("#timeline").scroll_into_view_if_needed()
        box = page.locator("#timeline").bounding_box()
        assert box is not None
        self.box = box

    def x(self, fraction: float) -> float:
        return self.box["x"] + self.box["width"] * fraction

    @property
    def y(self) -> float:
        return self.box["y"] + self.box["height"] / 2

    def drag(self, x0: float, x1: float) -> None:
        mouse = self.page.mouse
        mouse.move(x0, self.y)
        mouse.down()
        mouse.move(x1, self.y, steps=8)
        mouse.up()

    def drag_fraction(self, a: float, b: float) -> None:
        self.drag(self.x(a), self.x(b))


def _task_id(page: Page) -> int:
    value: int = page.evaluate(
        "JSON.parse(document.getElementById('task-config').textContent).assignment_id"
    )
    return value


def _wait_for_video(page: Page) -> None:
    page.wait_for_function(
        "() => { const v = document.getElementById('video');"
        " return v.readyState >= 2 && v.videoWidth > 0; }",
        timeout=20_000,
    )


def test_an_annotator_labels_two_videos_and_gets_a_code(
    browser: Browser,
    base_url: str,
    session_factory: SessionFactory,
    shots: Path,
) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 860})
    page = context.new_page()
    requests: list[str] = []
    errors: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.on("pageerror", lambda e: errors.append(str(e)))

    page.goto(f"{base_url}/crowd?PROLIFIC_PID=pid-0042&STUDY_ID=study-7&SESSION_ID=sess-9")
    assert "bad" in page.inner_text(".label-key").lower()
    page.screenshot(path=shots / "crowd-entry-1280.png", full_page=True)
    page.click("#start")  # without consent the browser keeps us here
    assert page.url.startswith(f"{base_url}/crowd?")
    page.check("input[name=consent]")
    with page.expect_navigation():
        page.click("#start")
    assert page.url == f"{base_url}/crowd/task"
    _wait_for_video(page)
    first_task = _task_id(page)
    fps = float(
        page.evaluate("JSON.parse(document.getElementById('task-config').textContent).video.fps")
    )

    timeline = Timeline(page)
    # A segment by dragging, labelled with the key; another labelled with the button.
    timeline.drag_fraction(0.10, 0.30)
    page.keyboard.press("b")
    timeline.drag_fraction(0.50, 0.80)
    page.click("button.label.good")
    assert [label for *_, label in _segments(page)] == ["bad", "good"]
    # The time under the cursor is shown.
    page.mouse.move(timeline.x(0.4), timeline.y)
    assert page.inner_text("#hover").endswith(" s")

    # Resize the bad one by dragging its end edge to 40 %.
    before = _segments(page)[0]
    handle = page.locator(".segment.bad .handle.end").bounding_box()
    assert handle is not None
    timeline.drag(handle["x"] + handle["width"] / 2, timeline.x(0.40))
    resized = _segments(page)[0]
    assert resized[0] == before[0]
    assert resized[1] > before[1] + 5 / fps

    # Move the good one right by dragging its middle.
    good_before = _segments(page)[1]
    middle = page.locator(".segment.good").bounding_box()
    assert middle is not None
    x_mid = middle["x"] + middle["width"] / 2
    timeline.drag(x_mid, x_mid + timeline.box["width"] * 0.05)
    good_after = _segments(page)[1]
    assert good_after[0] > good_before[0]
    assert good_after[1] - good_after[0] == pytest.approx(good_before[1] - good_before[0])

    # Delete the good one, then undo the deletion.
    page.locator(".segment.good").click()
    page.keyboard.press("Delete")
    assert [label for *_, label in _segments(page)] == ["bad"]
    page.click("#undo")
    shown = _segments(page)
    assert [label for *_, label in shown] == ["bad", "good"]

    # Playback controls: speed, frame step, play and pause.
    page.click("button.speed[data-rate='2']")
    assert page.evaluate("document.getElementById('video').playbackRate") == 2
    page.keyboard.press("Escape")
    page.keyboard.press("ArrowRight")
    page.wait_for_function(f"document.getElementById('video').currentTime >= {0.9 / fps}")
    page.screenshot(path=shots / "crowd-labeling-1280.png", full_page=True)

    with page.expect_navigation():
        page.click("#submit")
    _wait_for_video(page)
    assert _task_id(page) != first_task  # the next video appeared

    with session_factory() as session:
        stored = session.scalars(
            select(LabelSubmission).options(selectinload(LabelSubmission.segments))
        ).one()
        got = [(s.start_s, s.end_s, s.label.value) for s in stored.segments]
    assert len(got) == len(shown)
    for (s0, e0, l0), (s1, e1, l1) in zip(got, shown, strict=True):
        assert l0 == l1
        assert abs(s0 - s1) <= 1 / fps
        assert abs(e0 - e1) <= 1 / fps

    # The last video: one neutral segment, then the completion code.
    timeline = Timeline(page)
    timeline.drag_fraction(0.2, 0.6)
    page.keyboard.press("n")
    with page.expect_navigation():
        page.click("#submit")
    assert page.url == f"{base_url}/crowd/done"
    code = page.inner_text("#completion-code").strip()

    with session_factory() as session:
        labeling = session.scalars(select(LabelingSession)).one()
        annotator = session.get_one(Annotator, labeling.annotator_id)
        assert (labeling.status, labeling.completion_code) == (SessionStatus.completed, code)
        assert (annotator.source.value, annotator.external_id) == ("prolific", "pid-0042")
        assert (labeling.study_id, labeling.platform_session_id) == ("study-7", "sess-9")
    assert not errors, errors
    outside = [url for url in requests if not url.startswith(base_url)]
    assert not outside, f"requests left the origin: {outside}"
    context.close()


def test_a_phone_marks_a_segment_by_touch(
    browser: Browser, base_url: str, session_factory: SessionFactory, shots: Path
) -> None:
    context = browser.new_context(
        viewport={"width": 360, "height": 740}, has_touch=True, is_mobile=True
    )
    page = context.new_page()
    page.goto(f"{base_url}/crowd")
    page.tap("input[name=consent]")
    with page.expect_navigation():
        page.tap("#start")
    _wait_for_video(page)
    timeline = Timeline(page)
    cdp = context.new_cdp_session(page)
    y = timeline.y

    def touch(kind: str, x: float) -> None:
        points = [] if kind == "touchEnd" else [{"x": x, "y": y}]
        cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": points})

    touch("touchStart", timeline.x(0.25))
    for i in range(1, 9):
        touch("touchMove", timeline.x(0.25 + 0.05 * i))
    touch("touchEnd", timeline.x(0.65))
    # A finger lifts and lands again; a tap straight after a drag reads as part of it.
    page.wait_for_timeout(500)
    page.tap("button.label.bad")
    (segment,) = _segments(page)
    assert segment[2] == "bad"
    assert segment[1] > segment[0]
    page.screenshot(path=shots / "crowd-labeling-360.png", full_page=True)
    context.close()


def _start_labeling(page: Page, base_url: str) -> None:
    page.goto(f"{base_url}/crowd")
    page.check("input[name=consent]")
    with page.expect_navigation():
        page.click("#start")


def _fps(page: Page) -> float:
    value: float = page.evaluate(
        "JSON.parse(document.getElementById('task-config').textContent).video.fps"
    )
    return value


def test_a_keyboard_alone_marks_a_stretch_to_the_frame(
    browser: Browser, base_url: str, session_factory: SessionFactory, shots: Path
) -> None:
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{base_url}/crowd")
    page.focus("input[name=consent]")
    page.keyboard.press("Space")
    page.keyboard.press("Tab")
    with page.expect_navigation():
        page.keyboard.press("Enter")
    _wait_for_video(page)
    fps = _fps(page)

    # Step to frame 3, start a stretch there (I), step to frame 8, end it there (O).
    for _ in range(3):
        page.keyboard.press("ArrowRight")
    page.keyboard.press("i")
    for _ in range(5):
        page.keyboard.press("ArrowRight")
    page.keyboard.press("o")
    page.keyboard.press("b")
    assert _in_frames(_segments(page), fps) == [(3, 9, "bad")]
    assert "bad" in page.inner_text("#message")  # the status region says what happened
    # The edges move to the frame on screen too: back to frame 6, end there.
    for _ in range(2):
        page.keyboard.press("ArrowLeft")
    page.keyboard.press("o")
    assert _in_frames(_segments(page), fps) == [(3, 7, "bad")]
    # The buttons do the same: clear the selection, start a second stretch at frame 10.
    page.keyboard.press("Escape")
    for _ in range(4):
        page.keyboard.press("ArrowRight")
    page.click("#mark-start")
    page.keyboard.press("ArrowRight")
    page.click("#mark-end")
    page.keyboard.press("g")
    assert _in_frames(_segments(page), fps) == [(3, 7, "bad"), (10, 12, "good")]
    page.screenshot(path=shots / "crowd-keyboard-1366.png")

    page.focus("#submit")
    with page.expect_navigation():
        page.keyboard.press("Enter")
    with session_factory() as session:
        stored = session.scalars(
            select(LabelSubmission).options(selectinload(LabelSubmission.segments))
        ).one()
        got = [(s.start_s, s.end_s, s.label.value) for s in stored.segments]
    assert _in_frames(got, fps) == [(3, 7, "bad"), (10, 12, "good")]
    times = [t for s in got for t in s[:2]]
    for t, frame in zip(times, (3, 7, 10, 12), strict=True):  # on the frame grid
        assert t == pytest.approx(frame / fps)
    assert not errors, errors
    context.close()


def test_a_reload_keeps_the_marks(browser: Browser, base_url: str) -> None:
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    page = context.new_page()
    page.on("dialog", lambda dialog: dialog.accept())  # "leave the page?" on reload
    _start_labeling(page, base_url)
    _wait_for_video(page)
    timeline = Timeline(page)
    timeline.drag_fraction(0.10, 0.30)
    page.keyboard.press("b")
    timeline.drag_fraction(0.50, 0.60)  # not labelled yet
    marked = _segments(page)
    task = _task_id(page)
    page.reload()
    _wait_for_video(page)
    assert _task_id(page) == task
    assert _segments(page) == marked
    assert page.locator("#segment-list li").count() == 2
    context.close()


def test_a_video_that_does_not_load_is_said_and_playing_it_raises_nothing(
    browser: Browser, base_url: str
) -> None:
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.route("**/media/**", lambda route: route.fulfill(status=404, body="gone"))
    _start_labeling(page, base_url)
    page.wait_for_function(
        "() => document.getElementById('message').textContent.includes('could not be loaded')",
        timeout=10_000,
    )
    assert page.locator("#message.error").count() == 1
    page.click("#play")
    page.keyboard.press("Space")
    page.wait_for_timeout(300)
    assert not errors, errors
    context.close()


def _contrast(page: Page, selector: str) -> float:
    """WCAG contrast ratio of the element's text colour on its background colour."""
    ratio: float = page.eval_on_selector(
        selector,
        """el => {
          const rgb = (c) => c.match(/[\\d.]+/g).slice(0, 3).map(Number);
          const lum = (c) => {
            const [r, g, b] = rgb(c).map((v) => {
              v /= 255;
              return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4;
            });
            return 0.2126 * r + 0.7152 * g + 0.0722 * b;
          };
          const style = getComputedStyle(el);
          const [a, b] = [lum(style.color), lum(style.backgroundColor)].sort((x, y) => y - x);
          return (a + 0.05) / (b + 0.05);
        }""",
    )
    return ratio


def test_the_labeling_page_tells_assistive_technology_its_state(
    browser: Browser, base_url: str
) -> None:
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    page = context.new_page()
    _start_labeling(page, base_url)
    _wait_for_video(page)
    # One top-level heading: which video of how many; the progress bar has a name.
    assert page.locator("h1").count() == 1
    assert "Video 1 of 2" in page.inner_text("h1")
    assert page.get_by_role("progressbar", name="Video 1 of 2").count() == 1
    # The speed buttons say which one is on.
    pressed = "els => els.map(e => e.getAttribute('aria-pressed'))"
    assert page.eval_on_selector_all("button.speed", pressed) == ["false", "true", "false"]
    page.click("button.speed[data-rate='0.5']")
    assert page.eval_on_selector_all("button.speed", pressed) == ["true", "false", "false"]
    # The selected stretch is marked as such in the list, and a selection is announced.
    timeline = Timeline(page)
    timeline.drag_fraction(0.10, 0.30)
    page.keyboard.press("n")
    timeline.drag_fraction(0.50, 0.60)
    page.keyboard.press("g")
    page.keyboard.press("[")
    current = page.locator("#segment-list li[aria-current='true']")
    assert current.count() == 1
    assert "neutral" in current.inner_text()
    assert "neutral" in page.inner_text("#message")
    # Text on the label buttons and error messages is readable (WCAG AA, 4.5:1).
    for selector in ("button.label.bad", "button.label.neutral", "button.label.good"):
        assert _contrast(page, selector) >= 4.5, selector
    context.close()


def test_a_task_closed_elsewhere_leads_on_to_the_current_one(
    browser: Browser, base_url: str
) -> None:
    # The same task open in two tabs: the first submits it, the second is answered 409.
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    first = context.new_page()
    _start_labeling(first, base_url)
    _wait_for_video(first)
    second = context.new_page()
    second.goto(f"{base_url}/crowd/task")
    _wait_for_video(second)
    task = _task_id(second)
    for page in (first, second):
        page.bring_to_front()
        Timeline(page).drag_fraction(0.2, 0.4)
        page.keyboard.press("g")
    with first.expect_navigation():
        first.click("#submit")
    second.bring_to_front()
    second.click("#submit")
    second.wait_for_function("() => document.getElementById('submit').textContent === 'Go on'")
    assert "already submitted" in second.inner_text("#message")
    with second.expect_navigation():
        second.click("#submit")
    _wait_for_video(second)
    assert _task_id(second) != task
    context.close()


def test_a_task_of_a_replaced_session_leads_on_too(browser: Browser, base_url: str) -> None:
    # A second tab starts a new session (Back to /crowd, then Start): the first tab's task
    # is no longer this browser's session's, a 404; no retry can store it either.
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    first = context.new_page()
    _start_labeling(first, base_url)
    _wait_for_video(first)
    Timeline(first).drag_fraction(0.2, 0.4)
    first.keyboard.press("g")
    second = context.new_page()
    _start_labeling(second, base_url)
    first.bring_to_front()
    first.click("#submit")
    first.wait_for_function("() => document.getElementById('submit').textContent === 'Go on'")
    assert "is not a task of this labeling session" in first.inner_text("#message")
    with first.expect_navigation():
        first.click("#submit")
    _wait_for_video(first)
    context.close()


def test_space_presses_the_focused_button(browser: Browser, base_url: str) -> None:
    # A keyboard user tabs to a button and presses Space, as on any page: it presses
    # that button. Space means play / pause everywhere else (the timeline, the page).
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    page = context.new_page()
    _start_labeling(page, base_url)
    _wait_for_video(page)
    fps = _fps(page)
    page.focus("#frame-forward")
    page.keyboard.press("Space")
    page.wait_for_function(f"() => document.getElementById('video').currentTime >= {0.9 / fps}")
    assert page.evaluate("document.getElementById('video').paused")
    page.focus("#timeline")
    page.keyboard.press("Space")
    page.wait_for_function("() => !document.getElementById('video').paused")
    page.keyboard.press("Space")
    assert page.evaluate("document.getElementById('video').paused")
    context.close()


def test_the_timeline_slider_moves_by_seconds_and_to_its_ends(
    browser: Browser, base_url: str
) -> None:
    # Frame by frame alone, a keyboard takes a hundred presses to cross a video.
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    page = context.new_page()
    _start_labeling(page, base_url)
    _wait_for_video(page)
    fps = _fps(page)
    n_frames = page.evaluate(
        "JSON.parse(document.getElementById('task-config').textContent).video.n_frames"
    )
    time = "() => document.getElementById('video').currentTime"
    page.focus("#timeline")
    page.keyboard.press("Shift+ArrowRight")
    assert page.evaluate(time) == pytest.approx(round(fps) / fps, abs=0.5 / fps)
    page.keyboard.press("End")
    assert page.evaluate(time) == pytest.approx((n_frames - 1) / fps, abs=0.5 / fps)
    page.keyboard.press("Shift+ArrowLeft")
    assert page.evaluate(time) == pytest.approx((n_frames - 1 - round(fps)) / fps, abs=0.5 / fps)
    page.keyboard.press("Home")
    assert page.evaluate(time) == pytest.approx(0, abs=0.5 / fps)
    # A screen reader reads the position in words, not a bare number.
    page.wait_for_function(
        "() => (document.getElementById('timeline').getAttribute('aria-valuetext') || '')"
        ".endsWith(' seconds')"
    )
    context.close()
