"""SQLite: the crowd's transactions on the event loop when the write lock is free, in a
worker thread (waiting, never failing) when another connection holds it."""

from __future__ import annotations

import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, text

from app.db import NO_WAIT, SessionFactory, WriterBusy
from app.main import create_app
from app.settings import Settings


@pytest.fixture
def sqlite_path(settings: Settings) -> str:
    if not settings.is_sqlite:
        pytest.skip("the no-wait begin is SQLite's; PostgreSQL transactions run in threads")
    return settings.database_url.removeprefix("sqlite:///")


@contextmanager
def write_lock_held_elsewhere(path: str) -> Iterator[sqlite3.Connection]:
    """SQLite's write lock, held by a connection of no engine (as another process's)."""
    holder = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
    holder.execute("BEGIN IMMEDIATE")
    try:
        yield holder
    finally:
        if holder.in_transaction:
            holder.rollback()
        holder.close()


def test_no_wait_begin_refuses_another_connections_lock_at_once(
    settings: Settings, engine: Engine, session_factory: SessionFactory, sqlite_path: str
) -> None:
    with write_lock_held_elsewhere(sqlite_path), session_factory() as session:
        started = time.monotonic()
        with pytest.raises(WriterBusy):
            session.connection(execution_options={NO_WAIT: True})
        assert time.monotonic() - started < 1.0  # the busy timeout is 30 s
    # It let go of the engine's writer lock and put SQLite's busy timeout back.
    with session_factory() as session:
        session.connection(execution_options={NO_WAIT: True})
        busy_ms = session.execute(text("PRAGMA busy_timeout")).scalar_one()
        session.rollback()
    assert busy_ms == int(settings.sqlite_busy_timeout_s * 1000)


def test_no_wait_begin_refuses_this_process_writer(
    engine: Engine, session_factory: SessionFactory, sqlite_path: str
) -> None:
    with session_factory() as writer:
        writer.connection()  # BEGIN IMMEDIATE, holding the engine's writer lock
        with session_factory() as session, pytest.raises(WriterBusy):
            session.connection(execution_options={NO_WAIT: True})
        writer.rollback()
    with session_factory() as session:
        session.connection(execution_options={NO_WAIT: True})
        session.rollback()


def test_a_crowd_call_waits_for_a_held_lock_without_holding_the_loop(
    settings: Settings, engine: Engine, sqlite_path: str
) -> None:
    with TestClient(create_app(settings)) as client:
        answers: list[tuple[int, float]] = []

        def start_session() -> None:
            started = time.monotonic()
            response = client.post(
                "/api/v1/crowd/sessions", json={"consent": True, "worker_id": "turn-1"}
            )
            answers.append((response.status_code, time.monotonic() - started))

        with write_lock_held_elsewhere(sqlite_path) as holder:
            caller = threading.Thread(target=start_session)
            caller.start()
            time.sleep(0.3)
            assert caller.is_alive()  # waiting for the lock, in a worker thread
            probe_started = time.monotonic()
            assert client.get("/healthz").status_code == 200
            assert time.monotonic() - probe_started < 0.25  # the loop is free meanwhile
            holder.rollback()
            caller.join(timeout=10)
        assert answers
        assert answers[0][0] == 201
        assert answers[0][1] >= 0.3
        # The next call finds the lock free again.
        second = client.post("/api/v1/crowd/sessions", json={"consent": True, "worker_id": "t2"})
        assert second.status_code == 201
