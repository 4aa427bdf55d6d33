"""The admin's round in real Chromium against a real server and a real worker, outside
requests blocked (issue 13's "Done when"):

log in and read the counts; open a trajectory's stacked timeline; make it gold from the
timeline and see the annotators' reliabilities change; ban an annotator, learn again
from the data page and see the new model version leave them out; look at a room; retry
a failed job; issue an API key and revoke it; log out.

Screenshots go to ``$PLANIT_SCREENSHOT_DIR`` when it is set (``docs/img/admin-*.png``).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from pydantic import SecretStr
from sqlalchemy import func, select

from app.db import SessionFactory, transaction
from app.models import Job, JobStatus, LabelSubmission, ModelVersion, Trajectory, Video, utcnow
from app.services import jobs, videos, world
from app.services.simulation import CrowdSpec, simulate_crowd
from app.settings import Settings
from planit.dataset import generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig
from tests.browser_fence import Fence
from tests.helpers import CHROMIUM, run_planit, serving

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed"),
]

PASSWORD = "correct horse battery staple"


@dataclass(frozen=True)
class Deployment:
    base_url: str
    settings: Settings
    #: The one trajectory with a real rendered video.
    rendered: str


def _run_worker(settings: Settings) -> None:
    done = run_planit(settings, "worker", "--exit-when-idle", timeout_s=600)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.fixture
def deployment(settings: Settings, session_factory: SessionFactory) -> Iterator[Deployment]:
    if not settings.is_sqlite:
        pytest.skip("the pages do not depend on the database backend; SQLite is enough")
    admin = settings.model_copy(
        update={
            "admin_password": SecretStr(PASSWORD),
            "learn_delay_s": 0.0,
            "learn_restarts": 1,
            "video_width": 320,
            "video_height": 240,
        }
    )
    rooms = generate_rooms(1, 1, seed=0)
    with transaction(session_factory) as session:
        world.add_environments(session, rooms)
        for room in rooms:
            world.add_trajectories(
                session, sample_room(room.spec, 0, SamplerConfig(n_trajectories=3))
            )
    with session_factory() as session:
        rendered = session.scalars(select(Trajectory.id).order_by(Trajectory.id)).first()
    assert rendered is not None
    videos.render_trajectory(session_factory, admin, rendered)
    # Six simulated annotators, three on each trajectory; the worker learns version 1.
    simulate_crowd(session_factory, admin, CrowdSpec(n_annotators=6, labels_per_trajectory=3))
    _run_worker(admin)
    with transaction(session_factory) as session:
        assert session.scalar(select(func.count()).select_from(ModelVersion)) == 1
        assert session.scalar(select(func.count()).select_from(Video)) == 1
        failed = jobs.enqueue(session, "ping", {"note": "from the admin test"})
        session.flush()
        job = session.get_one(Job, failed)
        job.status = JobStatus.failed
        job.attempts = job.max_attempts
        job.last_error = "RuntimeError: the renderer ran out of memory"
        job.finished_at = utcnow()
    with serving(admin) as base:
        yield Deployment(base, admin, rendered)


def _reliabilities(page: Page, base_url: str) -> dict[str, str]:
    page.goto(f"{base_url}/admin/annotators")
    rows = page.locator("#annotators tr[data-annotator-id]")
    return {
        rows.nth(i).get_attribute("data-annotator-id") or "": (
            rows.nth(i).locator("td[data-gold]").get_attribute("data-gold") or ""
        )
        for i in range(rows.count())
    }


def test_the_admins_round(
    browser: Browser, deployment: Deployment, session_factory: SessionFactory, shots: Path
) -> None:
    base_url = deployment.base_url
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    fence = Fence(page, base_url)

    # Log in, and see the counts.
    page.goto(f"{base_url}/admin")
    assert "/admin/login" in page.url  # sent to log in first
    page.fill("#name", "admin")
    page.fill("#password", PASSWORD)
    page.click("#login-form button[type=submit]")
    page.wait_for_url(f"{base_url}/admin")
    assert page.locator('[data-count="rooms"]').inner_text() == "2"
    assert page.locator('[data-count="trajectories"]').inner_text() == "6"
    assert page.locator('[data-count="labels.simulated"]').inner_text() == "18"
    assert page.locator('[data-count="model_versions"]').inner_text() == "1"
    page.screenshot(path=str(shots / "admin-overview.png"), full_page=True)

    # Open a trajectory's stacked timeline: its three annotators' rows under the video.
    before = _reliabilities(page, base_url)
    assert set(before.values()) == {""}  # nobody has been scored against gold yet
    page.goto(f"{base_url}/admin/trajectories?rendered=yes")
    page.click(f"a[href='/admin/trajectories/{deployment.rendered}']")
    page.wait_for_url(f"**/admin/trajectories/{deployment.rendered}")
    lanes = page.locator("#timeline [data-submission-id]")
    assert lanes.count() == 3
    assert page.locator("#ground-truth-score").get_attribute("data-score") != ""
    page.wait_for_function("document.querySelector('#video').readyState >= 1")
    labelled = [lanes.nth(i).get_attribute("data-annotator-id") for i in range(3)]

    # Make it gold from the timeline: drag a bad stretch over the middle of the video.
    track = page.locator("#editor-track")
    assert track.is_visible()
    track.scroll_into_view_if_needed()
    box = track.bounding_box()
    assert box is not None
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + 0.3 * box["width"], y)
    page.mouse.down()
    page.mouse.move(box["x"] + 0.5 * box["width"], y, steps=5)
    page.mouse.move(box["x"] + 0.7 * box["width"], y, steps=5)
    page.mouse.up()
    assert page.locator("#draft-list li").count() == 1
    page.click("#save-gold")
    page.wait_for_load_state()
    assert page.locator("#timeline [data-gold]").count() == 1
    assert page.locator("#timeline [data-gold-agreement]").count() == 3
    page.screenshot(path=str(shots / "admin-timeline.png"), full_page=True)

    # ... and see the reliabilities change: exactly its three annotators now have one.
    after = _reliabilities(page, base_url)
    changed = {a for a in after if after[a] != before[a]}
    assert changed == set(labelled)
    assert all(0.0 <= float(after[a]) <= 1.0 for a in changed)

    # Ban an annotator, and see their labels excluded from the next model version.
    banned = labelled[0]
    assert banned is not None
    row = page.locator(f"#annotator-{banned}")
    row.get_by_role("button", name="Ban").click()
    page.wait_for_load_state()
    assert page.locator(f"#annotator-{banned}").get_attribute("data-status") == "banned"
    page.screenshot(path=str(shots / "admin-annotators.png"), full_page=True)
    page.goto(f"{base_url}/admin/data")
    page.get_by_role("button", name="Learn", exact=True).click()
    page.wait_for_load_state()
    _run_worker(deployment.settings)
    with session_factory() as session:
        newest = session.scalars(select(ModelVersion).order_by(ModelVersion.id.desc())).first()
        assert newest is not None
        assert newest.id == 2
        assert newest.is_current
        theirs = session.scalar(
            select(func.count())
            .select_from(LabelSubmission)
            .where(LabelSubmission.annotator_id == int(banned))
        )
    page.goto(f"{base_url}/admin/models/{newest.id}")
    used = page.locator("#annotators-used [data-annotator-id]")
    used_ids = {used.nth(i).get_attribute("data-annotator-id") for i in range(used.count())}
    assert banned not in used_ids
    assert len(used_ids) == 5
    assert newest.n_labels == 18 - (theirs or 0)
    page.screenshot(path=str(shots / "admin-model-version.png"), full_page=True)
    page.goto(f"{base_url}/admin/models/compare?a=1&b={newest.id}")
    assert page.locator(f"#annotators-only-a [data-annotator-id='{banned}']").count() == 1

    # The room: its drawing with the trajectories, and the current model's cost map.
    page.goto(f"{base_url}/admin/environments/bedroom-s0-000")
    for image in ("#env-drawing", "#cost-map img"):
        assert page.locator(image).evaluate("i => i.complete && i.naturalWidth > 0")
    assert page.locator("[id^='trajectory-bedroom-s0-000-t']").count() == 3
    page.screenshot(path=str(shots / "admin-environment.png"), full_page=True)

    # Retry a failed job.
    page.goto(f"{base_url}/admin/jobs?status=failed")
    assert "the renderer ran out of memory" in page.content()
    page.click("text=Retry")
    page.wait_for_load_state()
    assert "queued again by admin" in page.content()
    page.screenshot(path=str(shots / "admin-jobs.png"), full_page=True)

    # Issue an API key (shown once) and revoke it.
    page.click("text=API keys")
    page.fill("#new-key-form input[name=name]", "lab-from-the-browser")
    page.click("#new-key-form button[type=submit]")
    key = page.locator("#new-key").inner_text()
    assert key.startswith("planit_")
    page.click("#key-1 button[type=submit]")  # Revoke
    page.wait_for_load_state()
    assert page.locator("#key-1").get_attribute("data-status") == "revoked"
    assert key not in page.content()

    page.click("text=Log out")
    page.wait_for_load_state()
    assert "/admin/login" in page.url
    page.goto(f"{base_url}/admin")
    assert "/admin/login" in page.url  # the session is over
    assert fence.blocked == []
    assert fence.errors == []
