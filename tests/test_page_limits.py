"""Rate limits on the routes that had none: the crowd's finish and pages, the public model
pages, the admin's login and a logged-in admin (app/api/limits.py says which bucket each
takes). Each over its limit answers 429 with ``Retry-After``: JSON under ``/api/``, a
page elsewhere that leads back to where the visitor was."""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.dependencies.models import Dependant
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient
from pydantic import SecretStr

from app.api import admin_auth, auth, crowd_calls, limits
from app.db import SessionFactory
from app.main import create_app
from app.settings import Settings
from tests.admin_fixtures import ADMIN_PASSWORD
from tests.crowd_fixtures import seed_trajectories

ADDRESS = "198.51.100.7"
OTHER = "203.0.113.70"


def _client(settings: Settings, *, address: str = ADDRESS, **update: object) -> TestClient:
    app = create_app(settings.model_copy(update=update))
    return TestClient(app, client=(address, 50000), follow_redirects=False)


def _assert_429_page(response: Any, again: str) -> None:
    assert response.status_code == 429, response.text
    assert int(response.headers["Retry-After"]) >= 1
    assert response.headers["content-type"].startswith("text/html")
    assert f'href="{again}"' in response.text


def _login_form(client: TestClient, name: str, password: str) -> dict[str, str]:
    """The login form's fields, with the token the login page hands out (one request)."""
    token = re.search(r'name="csrf_token" value="([0-9a-f]+)"', client.get("/admin/login").text)
    assert token
    return {"name": name, "password": password, "csrf_token": token.group(1)}


def test_finishing_takes_the_handout_limits(
    settings: Settings, session_factory: SessionFactory
) -> None:
    seed_trajectories(session_factory, 2)
    with _client(settings, crowd_handouts_per_minute=2) as client:
        token = client.post("/api/v1/crowd/sessions", json={"consent": True}).json()["token"]
        auth = {"Authorization": f"Bearer {token}"}
        # Before the first label a finish is refused (409), and it still costs a token.
        assert [client.post("/api/v1/crowd/finish", headers=auth).status_code for _ in "ab"] == [
            409,
            409,
        ]
        refused = client.post("/api/v1/crowd/finish", headers=auth)
        assert refused.status_code == 429
        assert "task requests of one session" in refused.json()["detail"]
        assert int(refused.headers["Retry-After"]) >= 1
        # The page's form takes the same bucket, before its forgery check.
        page = client.post("/crowd/finish", data={"csrf_token": "x"})
        _assert_429_page(page, "/crowd")


def test_the_crowd_pages_take_the_address_bucket(
    settings: Settings, session_factory: SessionFactory
) -> None:
    with _client(settings, crowd_address_requests_per_minute=3) as client:
        codes = [client.get("/crowd").status_code for _ in range(3)]
        assert codes == [200, 200, 200]
        # Back to the page asked for, a worker's platform id and all.
        _assert_429_page(client.get("/crowd?PROLIFIC_PID=p-1"), "/crowd?PROLIFIC_PID=p-1")
        _assert_429_page(client.get("/crowd/done"), "/crowd/done")
        assert "paused new tasks" in client.get("/crowd").text  # the crowd's wording


def test_the_model_pages_share_the_anonymous_reads_bucket(
    settings: Settings, session_factory: SessionFactory
) -> None:
    with _client(settings, api_anonymous_rate_limit=3) as client:
        assert client.get("/models").status_code == 200
        assert client.get("/api/v1/environments").status_code == 200
        assert client.get("/models/heatcloud").status_code == 200
        page = client.get("/models")
        _assert_429_page(page, "/models")
        assert "paused new tasks" not in page.text  # not a crowd page
        assert client.get("/api/v1/environments").status_code == 429
    with _client(settings, address=OTHER, api_anonymous_rate_limit=3) as other:
        assert other.get("/models").status_code == 200  # another address, another bucket


def test_the_login_is_limited_per_address(
    settings: Settings, session_factory: SessionFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(limits, "ADMIN_LOGIN_REQUESTS_PER_MINUTE", 3)
    admin: dict[str, Any] = {"admin_password": SecretStr(ADMIN_PASSWORD)}
    with _client(settings, **admin) as client:
        form = _login_form(client, "nobody", "wrong password")
        assert client.post("/admin/login", data=form).status_code == 401
        assert client.post("/admin/login", data={**form, "csrf_token": "stale"}).status_code == 403
        # A stale form counted as much as a wrong password: the fourth request is refused.
        _assert_429_page(client.post("/admin/login", data=form), "/admin/login")
        _assert_429_page(client.get("/admin/login"), "/admin/login")


def test_a_logged_in_admin_is_limited(
    settings: Settings, session_factory: SessionFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(limits, "ADMIN_REQUESTS_PER_MINUTE", 3)
    admin: dict[str, Any] = {"admin_password": SecretStr(ADMIN_PASSWORD)}
    with _client(settings, **admin) as client:
        form = _login_form(client, "admin", ADMIN_PASSWORD)
        assert client.post("/admin/login", data=form).status_code == 303
        pages = [client.get("/admin/jobs") for _ in range(3)]
        assert [p.status_code for p in pages] == [200, 200, 200]
        csrf = re.search(r'name="csrf_token" value="([^"]+)"', pages[0].text)
        assert csrf
        # The page links back to what was asked, query and all; a refused form to /admin.
        _assert_429_page(client.get("/admin/jobs?status=failed"), "/admin/jobs?status=failed")
        refused = client.post("/admin/keys", data={"name": "k", "csrf_token": csrf.group(1)})
        _assert_429_page(refused, "/admin")


def test_others_at_the_address_cannot_keep_an_admin_from_logging_out(
    settings: Settings, session_factory: SessionFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(limits, "ADMIN_LOGIN_REQUESTS_PER_MINUTE", 3)
    admin: dict[str, Any] = {"admin_password": SecretStr(ADMIN_PASSWORD)}
    app = create_app(settings.model_copy(update=admin))
    with TestClient(app, client=(ADDRESS, 50000), follow_redirects=False) as client:
        form = _login_form(client, "admin", ADMIN_PASSWORD)
        assert client.post("/admin/login", data=form).status_code == 303
        csrf = re.search(r'name="csrf_token" value="([^"]+)"', client.get("/admin/jobs").text)
        assert csrf
        # Someone else at the same address (no admin cookie) uses up the login bucket.
        other = TestClient(app, client=(ADDRESS, 50001), follow_redirects=False)
        assert other.get("/admin/login").status_code == 200
        assert other.get("/admin/login").status_code == 429
        out = client.post("/admin/logout", data={"csrf_token": csrf.group(1)})
        assert out.status_code == 303
        assert out.headers["location"] == "/admin/login"


def test_rate_limits_off_lifts_the_new_limits(
    settings: Settings, session_factory: SessionFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(limits, "ADMIN_LOGIN_REQUESTS_PER_MINUTE", 1)
    update: dict[str, Any] = {
        "rate_limits": False,
        "api_anonymous_rate_limit": 1,
        "crowd_address_requests_per_minute": 1,
    }
    with _client(settings, **update) as client:
        for path in ("/crowd", "/models", "/admin/login"):
            assert {client.get(path).status_code for _ in range(3)} == {200}, path


#: Routes without a rate limit, each with why (app/api/limits.py's docstring says the same).
UNLIMITED = {
    "/healthz": "no database; an orchestrator polls it",
    "/readyz": "one SELECT 1; an orchestrator polls it",
    "/docs": "a static page",
    "/redoc": "a static page",
    "/": "a redirect to /crowd",
    "/explore": "no database; the plans it grants are limited per address",
    "/media/heatmaps/v{version_id}/cost_map-{environment_id}.png": "a file, or a drawing the "
    "handler limits itself (app.api.heatmaps.room_cost_map)",
}


def _routes(routes: Any) -> Iterator[Any]:
    """Every route the app serves, those of included routers too, of whatever type."""
    for route in routes:
        if hasattr(route, "original_router"):  # an included router
            yield from _routes(route.original_router.routes)
        else:
            yield route


def _calls(dependant: Dependant) -> set[Any]:
    found: set[Any] = set()
    for sub in dependant.dependencies:
        found |= {sub.call} | _calls(sub)
    return found


#: What the app serves outside FastAPI's routes: neither has a dependency to limit it.
UNLIMITED_MOUNTS = {
    "/openapi.json": "the API's description, built once",
    "/static": "files",
    "/media": "files (a room's undrawn cost map is a limited route before this mount)",
}


def test_every_route_takes_a_rate_limit_or_says_why_not(settings: Settings) -> None:
    """A route added without a limit fails here until it takes one or joins UNLIMITED (a
    mount or a plain Starlette route: UNLIMITED_MOUNTS)."""
    limiting = {
        auth.read_access,
        auth.key_required,
        auth.plan_access,
        admin_auth.require_admin,
        crowd_calls.handout_call,
        crowd_calls.submission_call,
        crowd_calls.start_call,
        limits.limit_starts,
        limits.limit_handouts,
        limits.limit_submissions,
        limits.limit_crowd_pages,
        limits.limit_public_pages,
        limits.limit_admin_login,
    }
    routes = list(_routes(create_app(settings).routes))
    unlimited = sorted(
        route.path
        for route in routes
        if isinstance(route, APIRoute) and not _calls(route.dependant) & limiting
    )
    assert unlimited == sorted(UNLIMITED)
    # Mounts, WebSocket and plain Starlette routes have no dependencies to limit them.
    others = sorted(getattr(r, "path", repr(r)) for r in routes if not isinstance(r, APIRoute))
    assert others == sorted(UNLIMITED_MOUNTS)
