"""Engines and sessions for the embedded SQLite default and for PostgreSQL.

One engine per process, built at start-up (the server's lifespan, the worker's
start) and named, so ``pg_stat_activity`` tells the server's connections from the
worker's. Sessions never commit by themselves: the request or job that opened
one commits it at its edge (:func:`transaction`).
"""

from __future__ import annotations

import hashlib
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from app.settings import Settings

SessionFactory = sessionmaker[Session]

#: PostgreSQL: seconds to wait for a new connection before giving up.
CONNECT_TIMEOUT_S = 5
#: Seconds a request waits for a pooled connection before giving up (SQLAlchemy's default is 30).
POOL_TIMEOUT_S = 10

#: The SQL name of :func:`trajectory_rank` on SQLite (PostgreSQL computes it in SQL).
RANK_FUNCTION = "planit_rank"

#: Execution option for a SQLite session's connection (``session.connection(
#: execution_options={NO_WAIT: True})``): begin only if the write lock is free now,
#: in this process and in every other, and raise :class:`WriterBusy` instead of waiting.
NO_WAIT = "planit_sqlite_no_wait"


def missing_sqlite_file(database_url: str) -> Path | None:
    """The file of a SQLite ``database_url`` if it does not exist yet, else None (another
    database, an in-memory one, a URI-style one, or a file that is there).

    Opening a SQLite file creates it, and :func:`build_engine` creates its folder too:
    what only reads or checks the database looks here first, so that a mistyped
    ``PLANIT_DATABASE_URL`` is refused instead of leaving an empty file behind.
    """
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite" or url.query.get("uri"):
        return None
    if not url.database or url.database == ":memory:" or url.database.startswith("file:"):
        return None
    path = Path(url.database)
    return None if path.exists() else path


class WriterBusy(Exception):
    """A no-wait SQLite transaction found the write lock held (:data:`NO_WAIT`)."""


def trajectory_rank(trajectory_id: str) -> int:
    """The trajectory's place in the fixed pseudo-random tie order of task hand-out.

    The first 60 bits of the sha256 of its id, so the value fits a signed 64-bit
    integer on both databases. Migration 0007 computes the same number in SQL on
    PostgreSQL; SQLite connections get it as the function ``planit_rank``.
    """
    return int.from_bytes(hashlib.sha256(trajectory_id.encode()).digest()[:8], "big") >> 4


def build_engine(
    settings: Settings, *, name: str = "planit", statement_timeout_s: float | None = None
) -> Engine:
    """Create the engine for ``settings.database_url``.

    SQLite gets WAL journaling (readers never wait for the writer), foreign keys
    and a busy timeout, the function ``planit_rank`` (:func:`trajectory_rank`, which
    the trajectory_loads triggers call), and every transaction starts with
    ``BEGIN IMMEDIATE``:
    a transaction that reads before it writes would otherwise fail at once with
    ``SQLITE_BUSY`` when another process wrote in between, instead of waiting.
    Ahead of ``BEGIN IMMEDIATE`` each transaction takes the engine's writer lock
    (:class:`_WriterLockedConnection`), so the process's threads queue for SQLite's
    one writer in turn instead of sleeping and polling in the busy handler.

    PostgreSQL connections are checked before use (``pool_pre_ping``), give up
    after :data:`CONNECT_TIMEOUT_S` when the server does not answer, notice a dead
    peer through TCP keepalives, and, with ``statement_timeout_s`` (the API's), cancel
    a statement that runs longer. A request waits at most :data:`POOL_TIMEOUT_S`
    for a pooled connection. So while the database is down every call fails fast
    (the API answers 503, ``app.api.errors``) and the pool reconnects by itself.
    """
    url = make_url(settings.database_url)
    if url.get_backend_name() == "sqlite":
        return _build_sqlite_engine(settings, url.database)
    connect_args: dict[str, Any] = {
        "application_name": name,
        "connect_timeout": CONNECT_TIMEOUT_S,
        "keepalives": 1,
        "keepalives_idle": 10,
        "keepalives_interval": 5,
        "keepalives_count": 3,
    }
    if statement_timeout_s is not None:
        # Kept beside any ``options`` the URL carries (the tests' search_path).
        options = url.query.get("options", "")
        options = options if isinstance(options, str) else " ".join(options)
        timeout = f"-c statement_timeout={int(statement_timeout_s * 1000)}"
        connect_args["options"] = f"{options} {timeout}".strip()
    return create_engine(
        url,
        pool_size=settings.db_pool_size,
        max_overflow=settings.db_max_overflow,
        pool_timeout=POOL_TIMEOUT_S,
        pool_pre_ping=True,
        pool_recycle=1800,
        connect_args=connect_args,
    )


class _WriterLockedConnection(sqlite3.Connection):
    """A SQLite connection that holds its engine's writer lock for each transaction.

    SQLite has one writer at a time. Threads of one process that all start with
    ``BEGIN IMMEDIATE`` would otherwise wait in SQLite's busy handler, which sleeps
    and polls (up to 100 ms a sleep) and so leaves the write lock idle while they
    sleep. :meth:`take_writer_lock` runs just before ``BEGIN IMMEDIATE``; the lock
    is let go after the transaction's ``COMMIT`` or ``ROLLBACK`` (or on close), so the
    next thread begins as soon as the database is free. Other processes (the
    worker) still meet at SQLite's own lock and its busy timeout. A thread that
    cannot take the lock within the busy timeout (say, one that opened a second
    connection while its first holds a transaction) goes on without it, to the
    busy handler and its ``database is locked`` error, as before the lock.
    """

    writer_lock: threading.Lock
    lock_timeout_s: float
    holds_writer_lock: bool = False

    def take_writer_lock(self) -> None:
        """Wait for this engine's writer lock (at most the busy timeout)."""
        if not self.holds_writer_lock:
            self.holds_writer_lock = self.writer_lock.acquire(timeout=self.lock_timeout_s)

    def begin_without_waiting(self, busy_ms: int) -> None:
        """``BEGIN IMMEDIATE`` if this process's writer lock and SQLite's write lock are
        both free now; :class:`WriterBusy` (holding neither) otherwise.

        SQLite's busy handler is off for the ``BEGIN`` alone (``busy_ms`` is put back):
        another process's writer makes it fail at once rather than wait.
        """
        if not self.writer_lock.acquire(blocking=False):
            raise WriterBusy("another transaction of this process is writing")
        self.holds_writer_lock = True
        try:
            self.execute("PRAGMA busy_timeout=0")
            try:
                self.execute("BEGIN IMMEDIATE")
            finally:
                self.execute(f"PRAGMA busy_timeout={busy_ms}")
        except sqlite3.OperationalError as exc:
            self._let_go()
            if exc.sqlite_errorcode == sqlite3.SQLITE_BUSY:
                raise WriterBusy("another process is writing") from None
            raise
        except BaseException:
            self._let_go()
            raise

    def _let_go(self) -> None:
        if self.holds_writer_lock:
            self.holds_writer_lock = False
            self.writer_lock.release()

    def commit(self) -> None:
        try:
            super().commit()
        finally:
            if not self.in_transaction:
                self._let_go()

    def rollback(self) -> None:
        try:
            super().rollback()
        finally:
            if not self.in_transaction:
                self._let_go()

    def close(self) -> None:
        try:
            super().close()
        finally:
            self._let_go()


def _build_sqlite_engine(settings: Settings, database: str | None) -> Engine:
    if database and database != ":memory:":
        Path(database).parent.mkdir(parents=True, exist_ok=True)
    # One lock per engine, that is per process (an engine is built once per process).
    connection_class = type(
        "WriterLockedConnection",
        (_WriterLockedConnection,),
        {"writer_lock": threading.Lock(), "lock_timeout_s": settings.sqlite_busy_timeout_s},
    )
    engine = create_engine(
        settings.database_url,
        connect_args={
            "timeout": settings.sqlite_busy_timeout_s,
            "check_same_thread": False,
            "factory": connection_class,
        },
        pool_size=settings.db_pool_size,
        max_overflow=settings.db_max_overflow,
        pool_timeout=POOL_TIMEOUT_S,
    )
    busy_ms = int(settings.sqlite_busy_timeout_s * 1000)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # Hand transaction control to SQLAlchemy's "begin" event below.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA busy_timeout={busy_ms}")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.close()
        dbapi_connection.create_function(RANK_FUNCTION, 1, trajectory_rank, deterministic=True)

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        dbapi_connection = connection.connection.dbapi_connection
        if connection.get_execution_options().get(NO_WAIT) and isinstance(
            dbapi_connection, _WriterLockedConnection
        ):
            dbapi_connection.begin_without_waiting(busy_ms)
            return
        if isinstance(dbapi_connection, _WriterLockedConnection):
            dbapi_connection.take_writer_lock()
        try:
            connection.exec_driver_sql("BEGIN IMMEDIATE")
        except BaseException:
            if isinstance(dbapi_connection, _WriterLockedConnection):
                dbapi_connection._let_go()
            raise

    return engine


def build_session_factory(engine: Engine) -> SessionFactory:
    """Sessions bound to ``engine``; objects stay readable after commit."""
    return sessionmaker(bind=engine, expire_on_commit=False, autoflush=True)


@contextmanager
def transaction(factory: SessionFactory) -> Iterator[Session]:
    """One unit of work: commit if the block succeeds, roll back if it raises."""
    with factory() as session:
        try:
            yield session
            session.commit()
        except BaseException:
            session.rollback()
            raise
