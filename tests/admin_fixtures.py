"""Logging in to the admin dashboard as a person does, for the pages' tests."""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager

from fastapi import APIRouter
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient
from pydantic import SecretStr

from app.api.admin_auth import check_csrf, require_admin
from app.main import create_app
from app.settings import Settings

ADMIN_PASSWORD = "correct horse battery staple"


@contextmanager
def logged_in(settings: Settings) -> Iterator[TestClient]:
    """The app of ``settings`` with ``ADMIN_PASSWORD`` as the environment admin's
    password, and a client logged in as ``admin`` through the real login form."""
    app = create_app(settings.model_copy(update={"admin_password": SecretStr(ADMIN_PASSWORD)}))
    with TestClient(app, follow_redirects=False) as client:
        form = client.get("/admin/login")
        token = re.search(r'name="csrf_token" value="([0-9a-f]+)"', form.text)
        assert token, form.text
        login = client.post(
            "/admin/login",
            data={"name": "admin", "password": ADMIN_PASSWORD, "csrf_token": token.group(1)},
        )
        assert login.status_code == 303, login.text
        yield client


def page_csrf(client: TestClient, path: str) -> str:
    """The logged-in session's CSRF token, read off the forms of the page at ``path``."""
    page = client.get(path)
    assert page.status_code == 200, page.text
    token = re.search(r'name="csrf_token" value="([^"]+)"', page.text)
    assert token, page.text
    return token.group(1)


def assert_guarded(router: APIRouter, paths: set[str]) -> None:
    """``router`` has exactly ``paths``; each route needs the admin, each POST the CSRF token
    (the wiring itself: tests/test_admin_auth.py walks the whole app over HTTP)."""
    routes = [r for r in router.routes if isinstance(r, APIRoute)]
    assert {r.path for r in routes} == paths
    for route in routes:
        calls = {d.call for d in route.dependant.dependencies}
        assert require_admin in calls, route.path
        if "POST" in (route.methods or set()):
            assert check_csrf in calls, route.path
