"""Security headers on every kind of response (issue 14, "Missing hygiene").

Every response carries a Content-Security-Policy without outside origins,
``X-Frame-Options: DENY``, ``X-Content-Type-Options: nosniff`` and
``Referrer-Policy: same-origin``; HSTS only on HTTPS. The templates keep to what
the strict policy allows (tests/test_csp_browser.py checks the pages in Chromium).
"""

from __future__ import annotations

import base64
import hashlib
import re
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.db import SessionFactory
from app.main import create_app
from app.middleware import ADMIN_POLICY, STRICT_POLICY
from app.settings import Settings
from tests.crowd_fixtures import seed_trajectories

TEMPLATES = Path(__file__).resolve().parent.parent / "templates"

#: One path of each kind of response: pages, redirects, JSON, errors, static files, media.
PATHS = [
    "/",
    "/crowd",
    "/crowd/task",
    "/crowd/done",
    "/explore",
    "/models",
    "/admin",
    "/admin/login",
    "/docs",
    "/redoc",
    "/openapi.json",
    "/healthz",
    "/api/v1/environments",
    "/api/v1/crowd/progress",
    "/static/crowd.css",
    "/static/labeler.js",
    "/media/videos/missing.webm",
    "/no-such-page",
]


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    if not settings.is_sqlite:
        pytest.skip("the headers do not depend on the database; SQLite is enough")
    seed_trajectories(session_factory, 2)
    settings.media_root.mkdir(parents=True, exist_ok=True)
    with TestClient(create_app(settings), follow_redirects=False) as test_client:
        yield test_client


def _assert_hygiene(headers: Mapping[str, str]) -> str:
    assert headers.get("x-frame-options") == "DENY"
    assert headers.get("x-content-type-options") == "nosniff"
    assert headers.get("referrer-policy") == "same-origin"
    policy = headers.get("content-security-policy", "")
    assert policy, "no Content-Security-Policy"
    assert "frame-ancestors 'none'" in policy
    assert "object-src 'none'" in policy
    for outside in ("http:", "https:", "*"):
        assert outside not in policy
    return policy


@pytest.mark.parametrize("path", PATHS)
def test_every_response_carries_the_headers(client: TestClient, path: str) -> None:
    response = client.get(path)
    assert response.status_code < 500
    policy = _assert_hygiene(response.headers)
    assert "strict-transport-security" not in response.headers  # plain HTTP
    if path.startswith("/admin"):
        assert policy == ADMIN_POLICY
    elif path not in ("/docs", "/redoc"):
        assert policy == STRICT_POLICY
        assert "'unsafe-inline'" not in policy


def test_errors_carry_them_too(client: TestClient, settings: Settings) -> None:
    too_big = client.post(
        "/api/v1/labels",
        content=b"x" * (settings.max_request_bytes + 1),
        headers={"content-type": "application/json"},
    )
    assert too_big.status_code == 413
    _assert_hygiene(too_big.headers)
    invalid = client.post("/api/v1/crowd/sessions", json={"consent": "maybe"})
    assert invalid.status_code == 422
    _assert_hygiene(invalid.headers)


def test_hsts_only_under_https(settings: Settings, session_factory: SessionFactory) -> None:
    if not settings.is_sqlite:
        pytest.skip("the headers do not depend on the database; SQLite is enough")
    with TestClient(create_app(settings), base_url="https://testserver") as client:
        response = client.get("/healthz")
    assert response.headers["strict-transport-security"] == "max-age=31536000"
    _assert_hygiene(response.headers)


def test_the_docs_allow_exactly_their_inline_script(client: TestClient) -> None:
    page = client.get("/docs")
    scripts = re.findall(r"<script>(.*?)</script>", page.text, re.DOTALL)
    assert len(scripts) == 1  # Swagger UI's start-up
    digest = base64.b64encode(hashlib.sha256(scripts[0].encode()).digest()).decode()
    policy = page.headers["content-security-policy"]
    script_src = next(d for d in policy.split("; ") if d.startswith("script-src "))
    assert script_src == f"script-src 'self' 'sha256-{digest}'"
    redoc = client.get("/redoc").headers["content-security-policy"]
    assert "script-src 'self'; " in redoc  # no inline script at all


def test_templates_keep_to_the_strict_policy() -> None:
    """No inline script (JSON data blocks are not scripts), no event-handler attributes,
    and ``style`` attributes only in the admin's templates (their policy allows them)."""
    for path in sorted(TEMPLATES.rglob("*.html")):
        text = path.read_text()
        for tag in re.findall(r"<script\b[^>]*>", text):
            assert "src=" in tag or 'type="application/json"' in tag, f"{path}: {tag}"
        assert not re.search(r"\son[a-z]+\s*=", text), f"{path}: an inline event handler"
        if "admin" not in path.relative_to(TEMPLATES).parts:
            assert "style=" not in text, f"{path}: a style attribute"
