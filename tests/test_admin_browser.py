"""The admin's round so far in real Chromium against a real server, outside requests blocked:
log in, read the counts, see a failed job's error, retry it, issue an API key and revoke
it, log out.

Screenshots go to ``$PLANIT_SCREENSHOT_DIR`` when it is set (``docs/img/admin-*.png``).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from pydantic import SecretStr

from app.db import SessionFactory, transaction
from app.models import Job, JobStatus, utcnow
from app.services import jobs, world
from app.settings import Settings
from planit.dataset import generate_rooms
from tests.browser_fence import Fence
from tests.helpers import CHROMIUM, serving
from tests.research_fixtures import store_model

if TYPE_CHECKING:
    from playwright.sync_api import Browser

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed"),
]

PASSWORD = "correct horse battery staple"


@pytest.fixture
def base_url(settings: Settings, session_factory: SessionFactory) -> Iterator[str]:
    if not settings.is_sqlite:
        pytest.skip("the pages do not depend on the database backend; SQLite is enough")
    from planit.affordance.params import REFERENCE_PARAMS

    with transaction(session_factory) as session:
        world.add_environments(session, generate_rooms(1, 1, seed=0))
        failed = jobs.enqueue(session, "ping", {"note": "from the admin test"})
        session.flush()
        job = session.get_one(Job, failed)
        job.status = JobStatus.failed
        job.attempts = job.max_attempts
        job.last_error = "RuntimeError: the renderer ran out of memory"
        job.finished_at = utcnow()
    store_model(session_factory, REFERENCE_PARAMS)
    admin = settings.model_copy(update={"admin_password": SecretStr(PASSWORD)})
    with serving(admin) as base:
        yield base


def test_the_admin_logs_in_reads_the_counts_and_retries_a_job(
    browser: Browser, base_url: str, shots: Path
) -> None:
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    fence = Fence(page, base_url)
    page.goto(f"{base_url}/admin")
    assert "/admin/login" in page.url  # sent to log in first
    page.fill("#name", "admin")
    page.fill("#password", PASSWORD)
    page.click("#login-form button[type=submit]")
    page.wait_for_url(f"{base_url}/admin")
    assert page.locator('[data-count="rooms"]').inner_text() == "2"
    page.screenshot(path=str(shots / "admin-overview.png"), full_page=True)
    page.goto(f"{base_url}/admin/jobs?status=failed")
    assert "the renderer ran out of memory" in page.content()
    page.click("text=Retry")
    page.wait_for_load_state()
    assert "queued again by admin" in page.content()
    page.screenshot(path=str(shots / "admin-jobs.png"), full_page=True)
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
