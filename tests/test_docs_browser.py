"""``/docs`` and ``/redoc`` in real Chromium with every request off the server blocked.

On a machine without internet FastAPI's default ``/docs`` is blank (its
scripts come from a CDN). Ours must list every operation and send no request
anywhere but the server it came from.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import httpx
import pytest
from sqlalchemy import Engine

from app.settings import Settings
from tests.browser_fence import Fence
from tests.helpers import CHROMIUM, serving

if TYPE_CHECKING:
    from playwright.sync_api import Browser

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed"),
]


@pytest.fixture
def base_url(settings: Settings, engine: Engine) -> Iterator[str]:
    if not settings.is_sqlite:
        pytest.skip("the pages do not depend on the database; SQLite is enough")
    with serving(settings) as base:
        yield base


def _operations(base_url: str) -> set[tuple[str, str]]:
    spec = httpx.get(f"{base_url}/openapi.json", timeout=10).json()
    return {
        (method.upper(), path)
        for path, item in spec["paths"].items()
        for method in item
        if method in {"get", "post", "put", "patch", "delete"}
    }


def test_swagger_ui_lists_every_operation_offline(browser: Browser, base_url: str) -> None:
    operations = _operations(base_url)
    assert ("GET", "/api/v1/models/latest") in operations
    page = browser.new_page()
    fence = Fence(page, base_url)
    page.goto(f"{base_url}/docs")
    page.wait_for_selector(".opblock", timeout=20_000)
    shown = {
        (
            block.locator(".opblock-summary-method").inner_text().strip().upper(),
            block.locator(".opblock-summary-path").get_attribute("data-path") or "",
        )
        for block in page.locator(".opblock").all()
    }
    assert shown == operations
    assert page.locator(".opblock-summary-path[data-path='/api/v1/models']").count() == 1
    # The key scheme is there to authorise with.
    assert page.locator(".btn.authorize").count() == 1
    assert fence.errors == []
    assert fence.blocked == [], f"requests left the server: {fence.blocked}"
    page.close()


def test_redoc_renders_offline(browser: Browser, base_url: str) -> None:
    page = browser.new_page()
    fence = Fence(page, base_url)
    page.goto(f"{base_url}/redoc")
    page.wait_for_selector("h1", timeout=20_000)
    assert page.locator("h1").first.inner_text().startswith("PlanIt")
    content = page.locator(".api-content").inner_text()
    for summary in ("Latest Model", "List Models", "Every environment, as JSON Lines"):
        assert summary in content
    assert fence.errors == []
    assert fence.blocked == [], f"requests left the server: {fence.blocked}"
    page.close()


def test_fastapis_cdn_pages_are_gone(base_url: str) -> None:
    for path in ("/docs", "/redoc"):
        html = httpx.get(f"{base_url}{path}", timeout=10).text
        assert "cdn.jsdelivr.net" not in html
        assert "fonts.googleapis.com" not in html
        assert "/static/vendor/" in html
    css = httpx.get(f"{base_url}/static/vendor/swagger-ui.css", timeout=10)
    assert css.status_code == 200
    assert css.headers["content-type"].startswith("text/css")
