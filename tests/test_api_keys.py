"""API keys: hashed storage, the CLI, 401s, 429s, open or closed reads, CORS.

The HTTP tests run the real app (lifespan, migrations, middleware) in process
with two probe routes that depend on ``ReadAccess`` and ``KeyRequired``, plus
the real keyed export routes.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import time
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import select, text

from app.api.auth import ApiCaller, KeyRequired, ReadAccess
from app.db import SessionFactory, transaction
from app.main import create_app
from app.models import ApiKey
from app.ratelimit import RateLimiter
from app.services import api_keys
from app.services.errors import Conflict, Invalid, NotFound
from app.settings import Settings
from tests.helpers import run_planit

KEYED = "/api/v1/export/environments.jsonl"


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def _new_key(factory: SessionFactory, name: str, rate_limit: int | None = None) -> str:
    with transaction(factory) as session:
        return api_keys.create(session, name, rate_limit_per_minute=rate_limit).plaintext


def _app(settings: Settings, clock: FakeClock | None = None) -> FastAPI:
    app = create_app(settings)

    @app.get("/probe/read")
    def probe_read(caller: ReadAccess) -> dict[str, str | None]:
        return {"caller": caller.name if caller else None}

    @app.get("/probe/keyed")
    def probe_keyed(caller: KeyRequired) -> dict[str, str]:
        return {"caller": caller.name}

    if clock is not None:
        app.state.rate_limiter = RateLimiter(clock=clock)
    return app


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def client(
    settings: Settings, session_factory: SessionFactory, clock: FakeClock
) -> Iterator[TestClient]:
    with TestClient(_app(settings, clock)) as test_client:
        yield test_client


def _bearer(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


# --- the service ---------------------------------------------------------------------------


def test_only_the_hash_is_stored(session_factory: SessionFactory) -> None:
    with transaction(session_factory) as session:
        created = api_keys.create(session, "lab-a", rate_limit_per_minute=30)
    assert created.plaintext.startswith("planit_")
    assert len(created.plaintext) >= 40
    assert created.prefix == created.plaintext[: len(created.prefix)]
    with transaction(session_factory) as session:
        row = session.scalars(select(ApiKey)).one()
        assert row.key_hash == hashlib.sha256(created.plaintext.encode()).hexdigest()
        assert row.rate_limit_per_minute == 30
        # The plaintext is in no column of the row.
        values = session.execute(text("SELECT * FROM api_keys")).one()
        assert all(created.plaintext not in str(v) for v in values)
        assert created.plaintext[len(created.prefix) :] not in str(values)


def test_create_list_revoke_authenticate(session_factory: SessionFactory) -> None:
    first = _new_key(session_factory, "lab-a")
    second = _new_key(session_factory, "lab-b")
    assert first != second
    with transaction(session_factory) as session:
        assert [k.name for k in api_keys.list_keys(session)] == ["lab-a", "lab-b"]
        key = api_keys.authenticate(session, first)
        assert key is not None
        assert key.name == "lab-a"
        assert key.last_used_at is not None
        assert (
            api_keys.authenticate(session, first[:-1] + ("A" if first[-1] != "A" else "B")) is None
        )
        assert api_keys.authenticate(session, "not-a-key") is None
        revoked = api_keys.revoke(session, "lab-a")
        assert revoked.revoked_at is not None
        assert api_keys.authenticate(session, first) is None
        by_id = api_keys.revoke(session, str(api_keys.find(session, "lab-b").id))
        assert by_id.name == "lab-b"
        assert api_keys.authenticate(session, second) is None


def test_last_used_is_stamped_at_most_once_a_minute(session_factory: SessionFactory) -> None:
    plaintext = _new_key(session_factory, "lab-a")
    t0 = dt.datetime(2026, 12, 15, 9, 0, tzinfo=dt.UTC)
    with transaction(session_factory) as session:
        api_keys.authenticate(session, plaintext, now=t0)
        api_keys.authenticate(session, plaintext, now=t0 + dt.timedelta(seconds=30))
        assert api_keys.find(session, "lab-a").last_used_at == t0
        api_keys.authenticate(session, plaintext, now=t0 + dt.timedelta(seconds=61))
        assert api_keys.find(session, "lab-a").last_used_at == t0 + dt.timedelta(seconds=61)


def test_names_are_checked(session_factory: SessionFactory) -> None:
    _new_key(session_factory, "lab-a")
    with transaction(session_factory) as session:
        with pytest.raises(Conflict, match="already exists"):
            api_keys.create(session, "lab-a")
        with pytest.raises(Invalid, match="must not be a number"):
            api_keys.create(session, "42")
        with pytest.raises(Invalid, match="1 to 100 printable characters"):
            api_keys.create(session, " ")
        with pytest.raises(Invalid, match="at least 1 request"):
            api_keys.create(session, "lab-b", rate_limit_per_minute=0)
        with pytest.raises(NotFound, match="planit keys list"):
            api_keys.revoke(session, "nobody")


@pytest.mark.slow  # three real `planit` processes, ~2 s each
def test_the_cli_shows_a_key_once_lists_without_secrets_and_revokes(
    settings: Settings, session_factory: SessionFactory
) -> None:
    created = run_planit(settings, "keys", "create", "lab-cli", "--rate-limit", "5")
    assert created.returncode == 0, created.stderr
    (plaintext,) = [w for w in created.stdout.split() if w.startswith("planit_")]
    assert "cannot be shown again" in created.stderr
    with transaction(session_factory) as session:
        assert api_keys.authenticate(session, plaintext) is not None

    listed = run_planit(settings, "keys", "list")
    assert listed.returncode == 0, listed.stderr
    assert "lab-cli" in listed.stdout
    assert "5/min" in listed.stdout
    assert "active" in listed.stdout
    assert plaintext not in listed.stdout
    assert plaintext[15:] not in listed.stdout

    revoked = run_planit(settings, "keys", "revoke", "lab-cli")
    assert revoked.returncode == 0, revoked.stderr
    assert "revoked API key" in revoked.stdout
    with transaction(session_factory) as session:
        assert api_keys.authenticate(session, plaintext) is None


def test_the_cli_in_process(
    settings: Settings, session_factory: SessionFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The same commands' other paths, without a process each (the settings are the test's)."""
    from click.testing import CliRunner

    from app import cli_keys, cli_support

    for module in (cli_keys, cli_support):
        monkeypatch.setattr(module, "get_settings", lambda: settings)
    runner = CliRunner()
    assert "no API keys yet" in runner.invoke(cli_keys.keys_group, ["list"]).output
    created = runner.invoke(cli_keys.keys_group, ["create", "lab-a"])
    assert created.exit_code == 0, created.output
    assert "the default (600)" in created.output
    duplicate = runner.invoke(cli_keys.keys_group, ["create", "lab-a"])
    assert duplicate.exit_code != 0
    assert "already exists" in duplicate.output
    assert runner.invoke(cli_keys.keys_group, ["create", "x", "--rate-limit", "0"]).exit_code == 2
    assert runner.invoke(cli_keys.keys_group, ["revoke", "1"]).exit_code == 0
    listed = runner.invoke(cli_keys.keys_group, ["list"]).output
    assert "600/min*" in listed
    assert "revoked 20" in listed
    assert "follows PLANIT_API_KEY_RATE_LIMIT" in listed
    missing = runner.invoke(cli_keys.keys_group, ["revoke", "nobody"])
    assert missing.exit_code == 1
    assert "no API key with id or name 'nobody'" in missing.output


# --- over HTTP -----------------------------------------------------------------------------


def test_a_keyed_endpoint_needs_a_key(client: TestClient, session_factory: SessionFactory) -> None:
    for path in (KEYED, "/probe/keyed"):
        response = client.get(path)
        assert response.status_code == 401, path
        assert response.headers["www-authenticate"] == "Bearer"
        assert "planit keys create" in response.json()["detail"]
    key = _new_key(session_factory, "lab-a")
    assert client.get("/probe/keyed", headers=_bearer(key)).json() == {"caller": "lab-a"}
    assert client.get(KEYED, headers=_bearer(key)).status_code == 200


def test_a_revoked_or_wrong_key_is_refused(
    client: TestClient, session_factory: SessionFactory
) -> None:
    key = _new_key(session_factory, "lab-a")
    assert client.get(KEYED, headers=_bearer(key)).status_code == 200
    with transaction(session_factory) as session:
        api_keys.revoke(session, "lab-a")
    for path in (KEYED, "/probe/keyed", "/probe/read"):
        response = client.get(path, headers=_bearer(key))
        assert response.status_code == 401, path
        assert response.json() == {"detail": "this API key is not valid (unknown or revoked)"}
        assert response.headers["www-authenticate"] == "Bearer"
    # Reads are open, but a key that is sent must be right, and the header well-formed.
    assert client.get("/probe/read", headers=_bearer("planit_wrong")).status_code == 401
    basic = client.get("/probe/read", headers={"Authorization": "Basic dTpw"})
    assert basic.status_code == 401
    assert "Bearer KEY" in basic.json()["detail"]


def test_reads_are_open_by_default(client: TestClient, session_factory: SessionFactory) -> None:
    assert client.get("/probe/read").json() == {"caller": None}
    key = _new_key(session_factory, "lab-a")
    assert client.get("/probe/read", headers=_bearer(key)).json() == {"caller": "lab-a"}


def test_closed_reads_need_a_key(settings: Settings, session_factory: SessionFactory) -> None:
    closed = settings.model_copy(update={"api_reads_open": False})
    key = _new_key(session_factory, "lab-a")
    with TestClient(_app(closed)) as client:
        response = client.get("/probe/read")
        assert response.status_code == 401
        assert "needs a key for reads too" in response.json()["detail"]
        assert response.headers["www-authenticate"] == "Bearer"
        assert client.get("/probe/read", headers=_bearer(key)).json() == {"caller": "lab-a"}
        # Routes outside the research API are not affected.
        assert client.get("/healthz").status_code == 200


def test_going_over_a_keys_rate_limit_gets_429_with_retry_after(
    client: TestClient, session_factory: SessionFactory, clock: FakeClock
) -> None:
    key = _new_key(session_factory, "lab-a", rate_limit=3)
    other = _new_key(session_factory, "lab-b", rate_limit=3)
    for _ in range(3):
        assert client.get("/probe/keyed", headers=_bearer(key)).status_code == 200
    refused = client.get(KEYED, headers=_bearer(key))
    assert refused.status_code == 429
    # 3 per minute: one token every 20 s.
    assert refused.headers["retry-after"] == "20"
    assert "3 requests per minute" in refused.json()["detail"]
    # Limits are per key, and reads count against the key too.
    assert client.get("/probe/read", headers=_bearer(other)).status_code == 200
    assert client.get("/probe/read", headers=_bearer(key)).status_code == 429
    clock.now += 19.0
    assert client.get("/probe/keyed", headers=_bearer(key)).headers["retry-after"] == "1"
    clock.now += 1.0
    assert client.get("/probe/keyed", headers=_bearer(key)).status_code == 200


def test_keys_without_their_own_limit_follow_the_setting(
    settings: Settings, session_factory: SessionFactory, clock: FakeClock
) -> None:
    limited = settings.model_copy(update={"api_key_rate_limit": 2})
    key = _new_key(session_factory, "lab-a")
    with TestClient(_app(limited, clock)) as client:
        codes = [client.get("/probe/keyed", headers=_bearer(key)).status_code for _ in range(3)]
    assert codes == [200, 200, 429]


def test_anonymous_reads_are_limited_per_client_address(
    settings: Settings, session_factory: SessionFactory, clock: FakeClock
) -> None:
    limited = settings.model_copy(update={"api_anonymous_rate_limit": 2})
    with TestClient(_app(limited, clock)) as client:
        codes = [client.get("/probe/read").status_code for _ in range(3)]
        assert codes == [200, 200, 429]
        assert client.get("/probe/read").headers["retry-after"] == "30"
        # A key holder is counted on the key, not on the address.
        key = _new_key(session_factory, "lab-a")
        assert client.get("/probe/read", headers=_bearer(key)).status_code == 200


def test_wrong_keys_count_against_the_address(
    settings: Settings, session_factory: SessionFactory, clock: FakeClock
) -> None:
    limited = settings.model_copy(update={"api_anonymous_rate_limit": 2})
    wrong = _bearer("planit_" + "x" * 43)
    with TestClient(_app(limited, clock)) as client:
        codes = [client.get("/probe/keyed", headers=wrong).status_code for _ in range(3)]
        assert codes == [401, 401, 429]
        assert client.get("/probe/read").status_code == 429
        # A valid key is still served.
        key = _new_key(session_factory, "lab-a")
        assert client.get("/probe/keyed", headers=_bearer(key)).status_code == 200


def test_cors_headers_only_for_a_configured_origin(
    settings: Settings, session_factory: SessionFactory
) -> None:
    allowed = "https://lab.example.org"
    with TestClient(_app(settings.model_copy(update={"cors_origins": [allowed]}))) as client:
        response = client.get("/probe/read", headers={"Origin": allowed})
        assert response.headers["access-control-allow-origin"] == allowed
        other = client.get("/probe/read", headers={"Origin": "https://elsewhere.example"})
        assert "access-control-allow-origin" not in other.headers
        preflight = client.options(
            KEYED,
            headers={
                "Origin": allowed,
                "Access-Control-Request-Method": "GET",
                "Access-Control-Request-Headers": "authorization",
            },
        )
        assert preflight.status_code == 200
        assert preflight.headers["access-control-allow-origin"] == allowed
        assert "authorization" in preflight.headers["access-control-allow-headers"].lower()
        # A 401 still carries the header, so a browser client can read why.
        refused = client.get(KEYED, headers={"Origin": allowed})
        assert refused.status_code == 401
        assert refused.headers["access-control-allow-origin"] == allowed
    with TestClient(_app(settings)) as client:
        response = client.get("/probe/read", headers={"Origin": allowed})
        assert response.status_code == 200
        assert "access-control-allow-origin" not in response.headers


def test_cors_origins_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PLANIT_CORS_ORIGINS", "https://a.example/, https://b.example")
    assert Settings(_env_file=None).cors_origins == ["https://a.example", "https://b.example"]
    monkeypatch.setenv("PLANIT_CORS_ORIGINS", '["https://a.example"]')
    assert Settings(_env_file=None).cors_origins == ["https://a.example"]
    monkeypatch.setenv("PLANIT_CORS_ORIGINS", "")
    assert Settings(_env_file=None).cors_origins == []


def test_the_openapi_document_declares_the_bearer_scheme(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    assert spec["components"]["securitySchemes"]["ApiKey"] == {
        "type": "http",
        "scheme": "bearer",
        "description": "An API key from `planit keys create NAME`: `Authorization: Bearer KEY`.",
    }
    keyed = spec["paths"][KEYED]["get"]
    assert {"200", "401", "429"} <= set(keyed["responses"])
    assert "application/x-ndjson" in keyed["responses"]["200"]["content"]


def test_api_caller_keeps_its_interface() -> None:
    caller = ApiCaller(key_id=1, name="lab-a")
    assert (caller.key_id, caller.name, caller.rate_limit_per_minute) == (1, "lab-a", None)


def _calls(dependant: Any) -> list[Any]:
    """Every dependency callable of a route, depth first, in the order FastAPI solves them."""
    out: list[Any] = []
    for sub in dependant.dependencies:
        out += _calls(sub)
        out.append(sub.call)
    return out


def test_every_research_route_checks_its_caller_before_the_database(settings: Settings) -> None:
    from fastapi.routing import APIRoute

    from app.api.auth import key_required, plan_access, read_access
    from app.api.deps import get_session

    def api_routes(routes: list[Any]) -> Iterator[APIRoute]:
        for route in routes:
            if isinstance(route, APIRoute):
                yield route
            elif hasattr(route, "original_router"):  # an included router
                yield from api_routes(route.original_router.routes)

    checked = {read_access, key_required, plan_access}
    routes = [
        r
        for r in api_routes(create_app(settings).routes)
        if r.path.startswith("/api/v1/")
        and not r.path.startswith(("/api/v1/crowd", "/api/v1/labels"))  # session tokens
    ]
    assert len(routes) >= 14
    for route in routes:
        calls = _calls(route.dependant)
        guards = [i for i, call in enumerate(calls) if call in checked]
        assert guards, f"{route.path} checks no key"
        if get_session in calls:
            assert guards[0] < calls.index(get_session), f"{route.path} opens a session first"


def test_closed_reads_give_no_plan_grant(
    settings: Settings, session_factory: SessionFactory
) -> None:
    """With ``PLANIT_API_READS_OPEN=false`` the ``/explore`` grant is no way around the key:
    the page sets none, and a grant from before (or from an open server with the same
    secret key) plans nothing."""
    from app.services import world
    from app.services.page_grants import GRANT_COOKIE, issue_grant
    from planit.dataset import EnvironmentRecord
    from tests.planning_fixtures import GOAL, START, watching_room

    spec = watching_room()
    with transaction(session_factory) as session:
        world.add_environments(
            session, [EnvironmentRecord(id=spec.id, description="", seed=None, spec=spec)]
        )
    quick = {"environment_id": spec.id, "start": list(START), "goal": list(GOAL)}
    quick["planner"] = "shortest"
    key = _new_key(session_factory, "lab-a")
    closed = settings.model_copy(update={"api_reads_open": False})
    with TestClient(_app(closed)) as client:
        page = client.get("/explore")
        assert page.status_code == 200
        assert GRANT_COOKIE not in page.cookies
        client.cookies.set(GRANT_COOKIE, issue_grant(closed.resolved_secret_key(), time.time()))
        refused = client.post("/api/v1/plan", json=quick)
        assert refused.status_code == 401, refused.text
        assert "needs a key" in refused.json()["detail"]
        assert refused.headers["www-authenticate"] == "Bearer"
        client.cookies.clear()
        assert client.post("/api/v1/plan", json=quick, headers=_bearer(key)).status_code == 200
    with TestClient(_app(settings)) as client:  # open reads: the page's grant plans
        assert GRANT_COOKIE in client.get("/explore").cookies
        assert client.post("/api/v1/plan", json=quick).status_code == 200
