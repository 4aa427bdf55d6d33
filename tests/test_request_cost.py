"""The per-request cost under load: SQLite's in-process writer lock, and a cheap relearn check.

``app.db`` makes a process's threads queue for SQLite's one writer on a lock
instead of sleeping and polling in SQLite's busy handler; ``request_relearn``,
which runs with every label, is one indexed look-up while a learn is queued.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import Engine, event, text
from sqlalchemy.exc import OperationalError

from app import migrate
from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.services import jobs, learning
from app.settings import Settings


@pytest.fixture
def sqlite_engine(tmp_path: Path) -> Engine:
    """A migrated SQLite engine as the server builds it."""
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'planit.db'}",
        var_dir=tmp_path / "var",
        media_root=tmp_path / "var" / "media",
        environment="test",
    )
    engine = build_engine(settings, name="planit-test")
    migrate.upgrade(engine)
    return engine


def test_a_waiting_writer_starts_as_soon_as_the_one_before_commits(
    sqlite_engine: Engine,
) -> None:
    """Without the lock, the waiting thread sleeps in SQLite's busy handler (in steps of
    up to 100 ms) and so starts tens of milliseconds after the database is free."""
    factory = build_session_factory(sqlite_engine)
    holding = threading.Event()
    committed_at: list[float] = []
    began_at: list[float] = []

    def first() -> None:
        with transaction(factory) as session:
            session.execute(text("SELECT 1"))
            holding.set()
            time.sleep(0.35)
        committed_at.append(time.perf_counter())

    def second() -> None:
        holding.wait()
        with transaction(factory) as session:
            session.execute(text("SELECT 1"))  # BEGIN IMMEDIATE: waits for the first
            began_at.append(time.perf_counter())

    try:
        threads = [threading.Thread(target=first), threading.Thread(target=second)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=10)
        assert committed_at
        assert began_at
        assert began_at[0] >= committed_at[0] - 0.01  # it did wait for the first
        assert began_at[0] - committed_at[0] < 0.05  # and went on at once
    finally:
        sqlite_engine.dispose()


def test_the_writer_lock_is_let_go_after_commit_rollback_and_a_failed_statement(
    sqlite_engine: Engine,
) -> None:
    factory = build_session_factory(sqlite_engine)
    try:
        with transaction(factory) as session:
            session.execute(text("SELECT 1"))

        def rolled_back() -> None:
            with transaction(factory) as session:
                session.execute(text("SELECT 1"))
                raise RuntimeError("rolled back")

        def failed() -> None:
            with transaction(factory) as session:
                session.execute(text("SELECT * FROM no_such_table"))

        with pytest.raises(RuntimeError):
            rolled_back()
        with pytest.raises(OperationalError, match="no such table"):
            failed()
        # Each of the three let the lock go: one more transaction from another thread
        # begins at once instead of waiting out the busy timeout.
        done = threading.Event()

        def again() -> None:
            with transaction(factory) as session:
                session.execute(text("SELECT 1"))
            done.set()

        started = time.perf_counter()
        threading.Thread(target=again).start()
        assert done.wait(timeout=10)
        assert time.perf_counter() - started < 1.0
    finally:
        sqlite_engine.dispose()


def inner_transaction(factory: SessionFactory) -> None:
    """A transaction on a second connection (the caller's thread holds one open)."""
    with transaction(factory) as inner:
        inner.execute(text("SELECT 1"))


def test_a_second_connection_of_the_same_thread_still_fails_with_database_locked(
    tmp_path: Path,
) -> None:
    """The lock waits at most the busy timeout, then SQLite answers as before: no hang."""
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'planit.db'}",
        var_dir=tmp_path / "var",
        media_root=tmp_path / "var" / "media",
        environment="test",
        sqlite_busy_timeout_s=0.2,
    )
    engine = build_engine(settings, name="planit-test")
    try:
        migrate.upgrade(engine)
        factory = build_session_factory(engine)
        with transaction(factory) as outer:
            outer.execute(text("SELECT 1"))
            started = time.perf_counter()
            with pytest.raises(OperationalError, match="database is locked"):
                inner_transaction(factory)
            assert time.perf_counter() - started < 5
    finally:
        engine.dispose()


def test_request_relearn_is_one_statement_while_a_learn_is_queued(
    session_factory: SessionFactory, settings: Settings, engine: Engine
) -> None:
    with transaction(session_factory) as session:
        assert jobs.enqueue(session, "learn", {}) is not None
    statements: list[str] = []

    def record(_conn: object, _cursor: object, statement: str, *_args: object) -> None:
        statements.append(statement)

    with transaction(session_factory) as session:
        session.execute(text("SELECT 1"))  # the transaction's BEGIN, before recording
        event.listen(engine, "before_cursor_execute", record)
        try:
            assert learning.request_relearn(session, settings) is None
        finally:
            event.remove(engine, "before_cursor_execute", record)
    assert len(statements) == 1, statements
    assert "count" not in statements[0].lower()
