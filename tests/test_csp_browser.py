"""Our pages under their Content-Security-Policy in real Chromium: zero violations.

Each page is loaded (and its script left to draw) with a listener for
``securitypolicyviolation`` installed before any of its scripts run, and the
console watched for the browser's "Content Security Policy" reports. The
policies themselves are in :mod:`app.middleware`; tests/test_security_headers.py
checks every response carries them.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest
from pydantic import SecretStr

from app.db import SessionFactory, transaction
from app.services import world
from app.settings import Settings
from planit.dataset import EnvironmentRecord
from planit.world.describe import describe
from tests.browser_fence import Fence
from tests.crowd_fixtures import seed_trajectories
from tests.helpers import CHROMIUM, serving
from tests.planning_fixtures import learned, watching_room
from tests.research_fixtures import store_model

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed"),
]

PASSWORD = "a csp test password"

#: Installed before every page's own scripts: violations are collected in ``window``.
LISTEN = """
window.__cspViolations = [];
document.addEventListener("securitypolicyviolation", (e) => {
  window.__cspViolations.push(`${e.violatedDirective} blocked ${e.blockedURI || "inline"}`);
});
"""


class Watch:
    """A page's CSP violations: from the event listener and from the console."""

    def __init__(self, page: Page, base_url: str) -> None:
        self.page = page
        self.fence = Fence(page, base_url)
        self.console: list[str] = []
        page.add_init_script(LISTEN)
        page.on(
            "console",
            lambda m: self.console.append(m.text) if "Content Security Policy" in m.text else None,
        )

    def violations(self) -> list[str]:
        seen: list[str] = self.page.evaluate("window.__cspViolations || []")
        return seen + self.console


@pytest.fixture
def base_url(settings: Settings, session_factory: SessionFactory) -> Iterator[str]:
    if not settings.is_sqlite:
        pytest.skip("the pages do not depend on the database backend; SQLite is enough")
    seed_trajectories(session_factory, 3)
    spec = watching_room()
    with transaction(session_factory) as session:
        world.add_environments(
            session,
            [EnvironmentRecord(id=spec.id, description=describe(spec), seed=None, spec=spec)],
        )
    store_model(session_factory, learned())
    admin = settings.model_copy(
        update={"admin_password": SecretStr(PASSWORD), "crowd_tasks_per_session": 1}
    )
    with serving(admin) as base:
        yield base


def _clean(watch: Watch) -> None:
    watch.page.wait_for_timeout(300)  # late reports (workers, lazy styles) arrive too
    assert watch.violations() == []
    assert watch.fence.blocked == []


def test_crowd_pages_have_no_csp_violations(browser: Browser, base_url: str) -> None:
    page = browser.new_page()
    watch = Watch(page, base_url)
    page.goto(f"{base_url}/crowd")
    page.wait_for_selector("form.consent")
    _clean(watch)
    page.check("input[name=consent]")
    page.click("form.consent button[type=submit]")
    page.wait_for_url(f"{base_url}/crowd/task")
    page.wait_for_selector("#task-config", state="attached")
    page.wait_for_load_state("load")
    _clean(watch)  # the labeling page and static/labeler.js
    page.close()


def test_explore_has_no_csp_violations(browser: Browser, base_url: str) -> None:
    page = browser.new_page()
    watch = Watch(page, base_url)
    page.goto(f"{base_url}/explore")
    page.wait_for_selector("#map[data-ready=true]", timeout=20_000)
    box = page.locator("#map").bounding_box()
    assert box is not None
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    _clean(watch)
    page.close()


def test_api_docs_have_no_csp_violations(browser: Browser, base_url: str) -> None:
    page = browser.new_page()
    watch = Watch(page, base_url)
    page.goto(f"{base_url}/docs")
    page.wait_for_selector(".opblock", timeout=20_000)
    page.locator(".opblock").first.click()  # expand one: its styles and icons load
    _clean(watch)
    page.goto(f"{base_url}/redoc")
    page.wait_for_selector("h1", timeout=20_000)
    _clean(watch)
    page.close()


def test_admin_pages_have_no_csp_violations(browser: Browser, base_url: str) -> None:
    page = browser.new_page()
    watch = Watch(page, base_url)
    page.goto(f"{base_url}/admin/login")
    page.wait_for_selector("#login-form")
    _clean(watch)
    page.fill("input[name=name]", "admin")
    page.fill("input[name=password]", PASSWORD)
    page.click("#login-form button[type=submit]")
    page.wait_for_url(f"{base_url}/admin")
    page.wait_for_load_state("load")
    _clean(watch)  # the overview's charts (static/admin.js)
    page.goto(f"{base_url}/admin/trajectories/test-room-t00")
    page.wait_for_load_state("load")
    _clean(watch)  # the timeline's style attributes and static/admin-timeline.js
    page.close()
