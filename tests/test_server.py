"""A real uvicorn: health probes, and refusal to serve a database at the wrong revision."""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Iterator

import pytest
from sqlalchemy import Engine, text

from app import migrate
from app.settings import Settings
from tests.helpers import REPO_ROOT, free_port, planit_command, settings_env, wait_for_http


def _serve(settings: Settings, port: int) -> subprocess.Popen[str]:
    return subprocess.Popen(
        planit_command("serve", "--port", str(port)),
        env=settings_env(settings),
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


@pytest.fixture
def server(settings: Settings, engine: Engine) -> Iterator[str]:
    port = free_port()
    process = _serve(settings, port)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_http(f"{base}/healthz", timeout_s=30, process=process)
        yield base
    finally:
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=30)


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
    process = _serve(settings, free_port())
    out, _ = process.communicate(timeout=60)
    assert process.returncode != 0
    assert "run `planit db upgrade`" in out


def test_refuses_a_database_newer_than_the_code(settings: Settings, engine: Engine) -> None:
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = 'from_the_future'"))
    process = _serve(settings, free_port())
    out, _ = process.communicate(timeout=60)
    assert process.returncode != 0
    assert "newer than this code" in out
