"""The admin dashboard's login: argon2 admins, signed sessions, the guard, CSRF, the delay.

The HTTP tests run the real app (lifespan, migrations) in process, with two
probe routes under ``/admin`` that use the guard the way pages do. The route
walk uses the plain app, so it covers whatever pages are registered.
"""

from __future__ import annotations

import re
import subprocess
import time
from collections.abc import Iterator
from typing import Any

import pytest
from click.testing import CliRunner
from fastapi import Depends, FastAPI, Request
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient
from pydantic import SecretStr
from sqlalchemy import select

from app.api.admin_auth import AdminDep, check_csrf, csrf_token, safe_next
from app.cli_admins import admins_group
from app.db import SessionFactory, transaction
from app.main import create_app
from app.models import Admin
from app.services import admins
from app.services.admin_sessions import (
    LOGIN_COOKIE,
    SESSION_COOKIE,
    SESSION_TTL_S,
    issue_session,
    verify_session,
)
from app.services.errors import Conflict, Invalid, NotFound
from app.services.login_delay import FIRST_DELAY_S, MAX_DELAY_S, LoginDelay
from app.settings import Settings, get_settings
from tests.helpers import planit_command, settings_env

ENV_PASSWORD = "correct horse battery staple"
HTML = {"Accept": "text/html,application/xhtml+xml"}
JSON = {"Accept": "application/json"}


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def admin_settings(settings: Settings) -> Settings:
    return settings.model_copy(update={"admin_password": SecretStr(ENV_PASSWORD)})


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


def _probe_app(settings: Settings, clock: FakeClock) -> FastAPI:
    app = create_app(settings)

    @app.get("/admin/probe")
    def probe(request: Request, admin: AdminDep) -> dict[str, str]:
        return {"name": admin.name, "csrf": csrf_token(request)}

    @app.post("/admin/probe", dependencies=[Depends(check_csrf)])
    def probe_post(admin: AdminDep) -> dict[str, str]:
        return {"posted": admin.name}

    app.state.admin_login_delay = LoginDelay(clock=clock)
    return app


@pytest.fixture
def client(
    admin_settings: Settings, session_factory: SessionFactory, clock: FakeClock
) -> Iterator[TestClient]:
    with TestClient(_probe_app(admin_settings, clock), follow_redirects=False) as test_client:
        yield test_client


def _login_token(client: TestClient, next_path: str = "") -> str:
    page = client.get("/admin/login", params={"next": next_path} if next_path else None)
    assert page.status_code == 200
    match = re.search(r'name="csrf_token" value="([0-9a-f]+)"', page.text)
    assert match, page.text
    return match.group(1)


def _login(client: TestClient, name: str, password: str, next_path: str = "") -> Any:
    token = _login_token(client)
    return client.post(
        "/admin/login",
        data={"name": name, "password": password, "next": next_path, "csrf_token": token},
    )


# --- the service and the signing -----------------------------------------------------------


def test_admins_are_stored_as_argon2_hashes(session_factory: SessionFactory) -> None:
    with transaction(session_factory) as session:
        admins.create(session, "ada", "a long enough password")
    with transaction(session_factory) as session:
        row = session.scalar(select(Admin).where(Admin.name == "ada"))
        assert row is not None
        assert row.password_hash.startswith("$argon2id$")
        assert "a long enough password" not in row.password_hash
        assert admins.verify(session, "ada", "a long enough password") is row
        assert admins.verify(session, "ada", "a long enough passworD") is None
        assert admins.verify(session, "nobody", "a long enough password") is None


def test_admin_names_and_passwords_are_checked(session_factory: SessionFactory) -> None:
    with transaction(session_factory) as session:
        with pytest.raises(Invalid, match="PLANIT_ADMIN_PASSWORD"):
            admins.create(session, "admin", "a long enough password")
        with pytest.raises(Invalid, match="password"):
            admins.create(session, "bob", "short")
        with pytest.raises(Invalid, match="name"):
            admins.create(session, " ", "a long enough password")
        admins.create(session, "bob", "a long enough password")
        with pytest.raises(Conflict):
            admins.create(session, "bob", "another long password")
        admins.remove(session, "bob")
        with pytest.raises(NotFound):
            admins.remove(session, "bob")


def test_session_tokens_are_signed_and_expire() -> None:
    now = time.time()
    token = issue_session("k" * 32, "ada.lovelace ✓", now)
    session = verify_session("k" * 32, token, now + 10)
    assert session is not None
    assert session.name == "ada.lovelace ✓"
    assert verify_session("other key", token, now) is None
    assert verify_session("k" * 32, token, now + SESSION_TTL_S + 1) is None
    parts = token.split(".")
    parts[1] = "YWRtaW4"  # "admin", under the old MAC
    assert verify_session("k" * 32, ".".join(parts), now) is None
    assert verify_session("k" * 32, token + "²", now) is None
    assert verify_session("k" * 32, None, now) is None


@pytest.mark.parametrize(
    ("target", "expected"),
    [
        ("/admin/jobs?state=failed", "/admin/jobs?state=failed"),
        ("/admin", "/admin"),
        ("//evil.example/admin", "/admin"),
        ("/\\evil.example/admin", "/admin"),
        ("https://evil.example/admin", "/admin"),
        ("/administrator", "/admin"),
        ("/explore", "/admin"),
        ("/admin/\r\nSet-Cookie: x", "/admin"),
        ("", "/admin"),
    ],
)
def test_next_is_only_a_local_admin_path(target: str, expected: str) -> None:
    assert safe_next(target) == expected


def test_the_delay_doubles_is_capped_and_bounded() -> None:
    clock = FakeClock()
    delay = LoginDelay(clock=clock, max_keys=3)
    keys = ("address:1.2.3.4", "name:ada")
    for _ in range(4):
        delay.failed(keys)
    assert delay.retry_after(keys) == 0
    waits = []
    for _ in range(8):
        delay.failed(keys)
        waits.append(delay.retry_after(keys))
        clock.now += waits[-1]
    assert waits[:4] == [FIRST_DELAY_S, 2 * FIRST_DELAY_S, 4 * FIRST_DELAY_S, 8 * FIRST_DELAY_S]
    assert max(waits) == MAX_DELAY_S
    # Another address trying the same name is held back too.
    delay.failed(keys)
    assert delay.retry_after(("address:5.6.7.8", "name:ada")) > 0
    delay.succeeded(keys)
    assert delay.retry_after(keys) == 0
    for i in range(10):
        delay.failed((f"address:{i}",))
    assert len(delay) == 3


# --- logging in ----------------------------------------------------------------------------


def test_the_env_admin_logs_in_with_an_httponly_lax_cookie(client: TestClient) -> None:
    response = _login(client, "admin", ENV_PASSWORD, "/admin/probe")
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/probe"
    cookie = next(
        c for c in response.headers.get_list("set-cookie") if c.startswith(SESSION_COOKIE + "=")
    )
    flags = {part.strip().lower() for part in cookie.split(";")}
    assert "httponly" in flags
    assert "samesite=lax" in flags
    assert "path=/admin" in flags
    assert "secure" not in flags  # http://127.0.0.1:8000
    assert f"max-age={SESSION_TTL_S}" in flags
    probe = client.get("/admin/probe", headers=JSON)
    assert probe.status_code == 200
    assert probe.json()["name"] == "admin"


def test_the_cookie_is_secure_behind_https(
    admin_settings: Settings, session_factory: SessionFactory, clock: FakeClock
) -> None:
    settings = admin_settings.model_copy(update={"public_base_url": "https://planit.example"})
    app = _probe_app(settings, clock)
    # A secure pre-session cookie is only sent back over https.
    with TestClient(app, base_url="https://testserver", follow_redirects=False) as client:
        response = _login(client, "admin", ENV_PASSWORD)
    assert response.status_code == 303
    cookie = next(
        c for c in response.headers.get_list("set-cookie") if c.startswith(SESSION_COOKIE + "=")
    )
    assert "secure" in {part.strip().lower() for part in cookie.split(";")}


def test_the_flash_cookie_is_secure_behind_https(
    admin_settings: Settings, session_factory: SessionFactory, clock: FakeClock
) -> None:
    """The one-shot message after a form (it names admins and annotators) is a cookie like
    the session's: ``Secure`` when the site is https."""
    from app.pages.admin import FLASH_COOKIE
    from app.services import jobs

    with transaction(session_factory) as session:
        job_id = jobs.enqueue(session, "learn", {})
    settings = admin_settings.model_copy(update={"public_base_url": "https://planit.example"})
    with TestClient(
        _probe_app(settings, clock), base_url="https://testserver", follow_redirects=False
    ) as client:
        assert _login(client, "admin", ENV_PASSWORD).status_code == 303
        csrf = client.get("/admin/probe", headers=JSON).json()["csrf"]
        for path in ("/admin/data/render", f"/admin/jobs/{job_id}/cancel"):
            response = client.post(path, data={"csrf_token": csrf})
            assert response.status_code == 303, (path, response.text)
            cookie = next(
                c
                for c in response.headers.get_list("set-cookie")
                if c.startswith(FLASH_COOKIE + "=")
            )
            flags = {part.strip().lower() for part in cookie.split(";")}
            assert {"secure", "httponly", "samesite=strict", "path=/admin"} <= flags, path


def test_a_wrong_password_or_name_is_refused(client: TestClient) -> None:
    for name, password in [("admin", "wrong"), ("nobody", ENV_PASSWORD), ("", ENV_PASSWORD)]:
        response = _login(client, name, password)
        assert response.status_code == 401, (name, response.text)
        assert "Wrong name or password" in response.text
        assert SESSION_COOKIE not in response.cookies
    assert client.get("/admin/probe", headers=JSON).status_code == 401


def test_no_env_admin_without_the_setting(
    settings: Settings, session_factory: SessionFactory, clock: FakeClock
) -> None:
    with TestClient(_probe_app(settings, clock), follow_redirects=False) as client:
        assert _login(client, "admin", ENV_PASSWORD).status_code == 401


def test_every_refused_login_runs_one_argon2_verification(
    settings: Settings,
    session_factory: SessionFactory,
    clock: FakeClock,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """An unknown name, a wrong password and ``admin`` without ``PLANIT_ADMIN_PASSWORD``
    cost the same hash, so the time a refusal takes says nothing about who exists."""
    calls: list[str] = []
    matches = admins.password_matches

    def counted(password_hash: str, password: str) -> bool:
        calls.append(password)
        return matches(password_hash, password)

    monkeypatch.setattr(admins, "password_matches", counted)
    with transaction(session_factory) as session:
        admins.create(session, "ada", "a long enough password")
    with TestClient(_probe_app(settings, clock), follow_redirects=False) as client:
        for name in ("admin", "nobody", "ada"):
            calls.clear()
            assert _login(client, name, "not the password").status_code == 401
            assert len(calls) == 1, name


def test_a_named_admin_logs_in_until_removed(
    client: TestClient, session_factory: SessionFactory
) -> None:
    with transaction(session_factory) as session:
        admins.create(session, "ada", "a long enough password")
    assert _login(client, "ada", "a long enough password").status_code == 303
    assert client.get("/admin/probe", headers=JSON).json()["name"] == "ada"
    with transaction(session_factory) as session:
        admins.remove(session, "ada")
    assert client.get("/admin/probe", headers=JSON).status_code == 401


def test_next_never_leaves_the_site(client: TestClient) -> None:
    for target in ("//evil.example/admin", "https://evil.example/", "/explore"):
        response = _login(client, "admin", ENV_PASSWORD, target)
        assert response.status_code == 303
        assert response.headers["location"] == "/admin"


def test_the_login_form_needs_its_csrf_token(client: TestClient) -> None:
    token = _login_token(client)
    form = {"name": "admin", "password": ENV_PASSWORD, "next": ""}
    assert client.post("/admin/login", data={**form, "csrf_token": "0" * 64}).status_code == 403
    assert client.post("/admin/login", data=form).status_code == 403
    # The token is bound to this browser's pre-session cookie.
    client.cookies.delete(LOGIN_COOKIE, path="/admin/login")
    other = client.post("/admin/login", data={**form, "csrf_token": token})
    assert other.status_code == 403
    assert SESSION_COOKIE not in other.cookies
    assert _login(client, "admin", ENV_PASSWORD).status_code == 303


# --- the guard -----------------------------------------------------------------------------


def test_forged_or_expired_cookies_are_refused(
    client: TestClient, admin_settings: Settings
) -> None:
    secret = admin_settings.resolved_secret_key()
    forged = issue_session("not the key", "admin", time.time())
    expired = issue_session(secret, "admin", time.time() - SESSION_TTL_S - 5)
    good = issue_session(secret, "admin", time.time())
    # One hex digit of the MAC changed (to another digit: a fixed "00" was the MAC itself
    # once in 256 tokens).
    tampered = good[:-1] + ("1" if good[-1] == "0" else "0")
    for token in (forged, expired, tampered, "garbage"):
        client.cookies.set(SESSION_COOKIE, token, path="/admin")
        assert client.get("/admin/probe", headers=JSON).status_code == 401
        client.cookies.clear()
    client.cookies.set(SESSION_COOKIE, good, path="/admin")
    assert client.get("/admin/probe", headers=JSON).status_code == 200


def test_a_browser_is_sent_to_the_login_page_and_back(client: TestClient) -> None:
    response = client.get("/admin/probe?x=1", headers=HTML)
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/login?next=%2Fadmin%2Fprobe%3Fx%3D1"
    page = client.get(response.headers["location"])
    assert 'name="next" value="/admin/probe?x=1"' in page.text
    login = _login(client, "admin", ENV_PASSWORD, "/admin/probe?x=1")
    assert login.headers["location"] == "/admin/probe?x=1"


def _routes(routes: list[Any]) -> Iterator[APIRoute]:
    for route in routes:
        if isinstance(route, APIRoute):
            yield route
        elif hasattr(route, "original_router"):  # an included router
            yield from _routes(route.original_router.routes)


def test_every_admin_route_refuses_an_anonymous_request(
    admin_settings: Settings, session_factory: SessionFactory
) -> None:
    app = create_app(admin_settings)
    walked = []
    with TestClient(app, follow_redirects=False) as client:
        for route in _routes(app.routes):
            if not route.path.startswith("/admin") or route.path == "/admin/login":
                continue
            path = re.sub(r"\{[^}]+\}", "1", route.path)
            for method in sorted((route.methods or set()) - {"HEAD"}):
                walked.append(f"{method} {route.path}")
                html = client.request(method, path, headers=HTML)
                assert html.status_code == 303, f"{method} {route.path}: {html.status_code}"
                assert html.headers["location"].startswith("/admin/login?next="), route.path
                api = client.request(method, path, headers=JSON)
                assert api.status_code == 401, f"{method} {route.path}: {api.status_code}"
                assert "log in" in api.json()["detail"]
    assert "POST /admin/logout" in walked


# --- CSRF ----------------------------------------------------------------------------------


def test_every_admin_post_refuses_a_logged_in_request_without_the_csrf_token(
    admin_settings: Settings, session_factory: SessionFactory
) -> None:
    app = create_app(admin_settings)
    posts = []
    with TestClient(app, follow_redirects=False) as client:
        assert _login(client, "admin", ENV_PASSWORD).status_code == 303
        for route in _routes(app.routes):
            if not route.path.startswith("/admin") or "POST" not in (route.methods or set()):
                continue
            posts.append(route.path)
            path = re.sub(r"\{[^}]+\}", "1", route.path)
            for data in ({}, {"csrf_token": "0" * 64}):
                answer = client.post(path, data=data, headers=HTML)
                assert answer.status_code == 403, f"POST {route.path}: {answer.status_code}"
        # Still logged in: the refusals changed nothing.
        assert client.get("/admin", headers=HTML).status_code == 200
    assert len(posts) >= 16, posts


def test_a_post_needs_the_sessions_csrf_token(client: TestClient) -> None:
    assert _login(client, "admin", ENV_PASSWORD).status_code == 303
    token = client.get("/admin/probe", headers=JSON).json()["csrf"]
    assert client.post("/admin/probe", data={}).status_code == 403
    assert client.post("/admin/probe", data={"csrf_token": "f" * 64}).status_code == 403
    assert client.post("/admin/probe", data={"csrf_token": "é"}).status_code == 403
    assert client.post("/admin/probe", data={"csrf_token": token}).json() == {"posted": "admin"}
    assert client.post("/admin/probe", headers={"X-CSRF-Token": token}).status_code == 200
    # Another session of the same admin has another token.
    other = TestClient(client.app, follow_redirects=False)
    with other:
        assert _login(other, "admin", ENV_PASSWORD).status_code == 303
        assert other.post("/admin/probe", data={"csrf_token": token}).status_code == 403


def test_logout_is_csrf_checked_and_ends_the_session(client: TestClient) -> None:
    assert _login(client, "admin", ENV_PASSWORD).status_code == 303
    token = client.get("/admin/probe", headers=JSON).json()["csrf"]
    assert client.post("/admin/logout", data={"csrf_token": "nope"}).status_code == 403
    assert client.get("/admin/probe", headers=JSON).status_code == 200
    response = client.post("/admin/logout", data={"csrf_token": token})
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/login"
    assert client.get("/admin/probe", headers=JSON).status_code == 401


# --- the delay -----------------------------------------------------------------------------


def test_five_wrong_passwords_bring_a_growing_delay(client: TestClient, clock: FakeClock) -> None:
    for _ in range(5):
        assert _login(client, "admin", "wrong").status_code == 401
    held = _login(client, "admin", ENV_PASSWORD)
    assert held.status_code == 429
    assert held.headers["retry-after"] == str(int(FIRST_DELAY_S))
    assert SESSION_COOKIE not in held.cookies
    clock.now += FIRST_DELAY_S + 1
    assert _login(client, "admin", "wrong").status_code == 401
    longer = _login(client, "admin", ENV_PASSWORD)
    assert longer.status_code == 429
    assert longer.headers["retry-after"] == str(int(2 * FIRST_DELAY_S))
    clock.now += 2 * FIRST_DELAY_S + 1
    assert _login(client, "admin", ENV_PASSWORD).status_code == 303
    # A success resets: one wrong password is just a wrong password again.
    assert _login(client, "admin", "wrong").status_code == 401
    assert _login(client, "admin", ENV_PASSWORD).status_code == 303


def test_a_login_counts_as_failed_while_its_password_is_checked(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The check and the count are one step: guesses sent at once (each waits for its
    Argon2 hash) cannot all slip past the delay before the first of them is counted."""
    delay: LoginDelay = client.app.state.admin_login_delay  # type: ignore[attr-defined]
    keys = ("address:testclient", "name:admin")
    seen: list[float] = []
    matches = admins.password_matches

    def in_flight(password_hash: str, password: str) -> bool:
        seen.append(delay.retry_after(keys))  # what a guess sent now would be told
        return matches(password_hash, password)

    monkeypatch.setattr(admins, "password_matches", in_flight)
    for _ in range(4):
        assert _login(client, "admin", "wrong").status_code == 401
    assert seen == [0.0] * 4
    assert _login(client, "admin", "wrong").status_code == 401
    assert seen[-1] == FIRST_DELAY_S  # the fifth guess locked the name while it ran
    assert _login(client, "admin", ENV_PASSWORD).status_code == 429


def test_a_login_hashes_without_holding_a_database_slot(
    client: TestClient, session_factory: SessionFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Argon2 (64 MiB, ~0.1 s) runs outside the request's database slots, so a flood of
    logins from many addresses cannot keep the crowd's and the API's requests waiting
    for one; the hashes take a few CPU slots of their own."""
    with transaction(session_factory) as session:
        admins.create(session, "ada", "a long enough password")
    state = client.app.state  # type: ignore[attr-defined]
    held: list[int] = []
    matches = admins.password_matches

    def in_flight(password_hash: str, password: str) -> bool:
        held.append(state.db_slots.borrowed_tokens)
        slots = getattr(state, "password_slots", None)
        held.append(-slots.borrowed_tokens if slots is not None else 0)
        return matches(password_hash, password)

    monkeypatch.setattr(admins, "password_matches", in_flight)
    for name, password, code in [
        ("ada", "a long enough password", 303),
        ("ada", "wrong", 401),
        ("nobody", "wrong", 401),
        ("admin", ENV_PASSWORD, 303),
    ]:
        held.clear()
        assert _login(client, name, password).status_code == code, name
        assert held == [0, -1], name


# --- the CLI -------------------------------------------------------------------------------


@pytest.fixture
def cli_settings(settings: Settings, monkeypatch: pytest.MonkeyPatch) -> Iterator[Settings]:
    """``settings`` as the in-process CLI's environment (``get_settings`` re-read)."""
    for key, value in settings_env(settings).items():
        monkeypatch.setenv(key, value)
    get_settings.cache_clear()
    yield settings
    get_settings.cache_clear()


def test_the_cli_creates_lists_and_removes_admins(
    cli_settings: Settings, session_factory: SessionFactory
) -> None:
    # The real entry point once (a script piping the password in), the rest in process.
    created = subprocess.run(
        planit_command("admins", "create", "ada", "--password-stdin"),
        input="a long enough password\n",
        env=settings_env(cli_settings),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert created.returncode == 0, created.stderr
    assert "created admin" in created.stdout
    with transaction(session_factory) as session:
        assert admins.verify(session, "ada", "a long enough password") is not None
    runner = CliRunner()
    listed = runner.invoke(admins_group, ["list"])
    assert listed.exit_code == 0, listed.output
    assert "ada" in listed.output
    assert "$argon2" not in listed.output
    removed = runner.invoke(admins_group, ["remove", "ada"])
    assert removed.exit_code == 0, removed.output
    assert "no named admins" in runner.invoke(admins_group, ["list"]).output
    missing = runner.invoke(admins_group, ["remove", "ada"])
    assert missing.exit_code != 0
    assert "no admin named" in missing.output


def test_the_cli_prompts_twice_for_a_hidden_password(
    cli_settings: Settings, session_factory: SessionFactory
) -> None:
    runner = CliRunner()
    mismatch = runner.invoke(
        admins_group, ["create", "bob"], input="a long enough password\nanother one\n" * 3
    )
    assert mismatch.exit_code != 0
    result = runner.invoke(admins_group, ["create", "bob"], input="a long enough password\n" * 2)
    assert result.exit_code == 0, result.output
    assert "a long enough password" not in result.output
    with transaction(session_factory) as session:
        assert admins.verify(session, "bob", "a long enough password") is not None
