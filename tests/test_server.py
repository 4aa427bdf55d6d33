"""A real uvicorn: health probes, and refusal to serve a database at the wrong revision."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from sqlalchemy import Engine, text

from app import migrate
from app.settings import Settings
from tests.helpers import free_port, serving, start_server


@pytest.fixture
def server(settings: Settings, engine: Engine) -> Iterator[str]:
    with serving(settings) as base:
        yield base


def test_health_and_readiness(server: str, engine: Engine) -> None:
    import httpx

    health = httpx.get(f"{server}/healthz")
    assert health.status_code == 200
    assert health.json() == {"status": "ok"}
    ready = httpx.get(f"{server}/readyz")
    assert ready.status_code == 200
    body = ready.json()
    assert body["status"] == "ready"
    assert body["revision"] == migrate.head_revision()
    assert body["database"] == engine.dialect.name

    # The database falls behind the code while the server runs: not ready any more.
    with engine.begin() as conn:
        conn.execute(text("DELETE FROM alembic_version"))
    stale = httpx.get(f"{server}/readyz")
    assert stale.status_code == 503
    assert "planit db upgrade" in stale.json()["detail"]


def test_refuses_an_unmigrated_database(settings: Settings, bare_engine: Engine) -> None:
    process = start_server(settings, free_port())
    out, _ = process.communicate(timeout=60)
    assert process.returncode != 0
    assert "run `planit db upgrade`" in out


def test_refuses_a_database_newer_than_the_code(settings: Settings, engine: Engine) -> None:
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = 'from_the_future'"))
    process = start_server(settings, free_port())
    out, _ = process.communicate(timeout=60)
    assert process.returncode != 0
    assert "newer than this code" in out
