"""One transaction per request, committed before the response is sent."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.api.deps import SessionDep
from app.db import SessionFactory, transaction
from app.main import create_app
from app.models import Job, utcnow
from app.services import jobs
from app.settings import Settings


def _app_with_probe_routes(settings: Settings) -> FastAPI:
    app = create_app(settings)

    @app.post("/probe/ok")
    def ok(session: SessionDep) -> dict[str, int | None]:
        return {"job": jobs.enqueue(session, "ping")}

    @app.post("/probe/fails-at-commit")
    def fails_at_commit(session: SessionDep) -> dict[str, bool]:
        # Not flushed here: the duplicate lock key only fails at the edge's commit.
        session.add(
            Job(kind="ping", payload={}, max_attempts=1, lock_key="ping:x", run_after=utcnow())
        )
        return {"accepted": True}

    return app


def _count(factory: SessionFactory) -> int:
    with factory() as session:
        return session.scalar(select(func.count()).select_from(Job)) or 0


def test_commit_failure_is_never_acknowledged(
    settings: Settings, session_factory: SessionFactory
) -> None:
    with transaction(session_factory) as session:
        jobs.enqueue(session, "ping", {"exclusive": "x"})
    app = _app_with_probe_routes(settings)
    with TestClient(app, raise_server_exceptions=False) as client:
        assert client.post("/probe/ok").status_code == 200
        assert _count(session_factory) == 2  # committed by the time we got the 200
        response = client.post("/probe/fails-at-commit")
    assert response.status_code == 500
    assert _count(session_factory) == 2


@pytest.mark.parametrize("path", ["/healthz", "/readyz"])
def test_probes_in_process(settings: Settings, session_factory: SessionFactory, path: str) -> None:
    with TestClient(create_app(settings)) as client:
        assert client.get(path).status_code == 200
