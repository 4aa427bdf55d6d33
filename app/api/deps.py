"""Dependencies of the HTTP layer, as ``Annotated`` aliases.

``SessionDep`` is one transaction per request, committed at the edge: after the
route returns and *before* the response is sent (``scope="function"``), so a
2xx is only ever sent for work that is durably in the database. A route that
raises rolls everything back.

Admission control keeps that true under load. A transaction holds SQLite's
write lock (or the assignment lock on PostgreSQL) from its first statement to
its commit, and between the two the request needs a worker thread again (to
serialise the response, to commit). If every worker thread were taken by
requests waiting for that lock or for a pooled connection, it would never get
one, and nothing would move until the lock timeouts fired. So a request
takes one of ``app.state.db_slots`` (as many as the pool has connections)
before it opens its session, waiting without a thread; the thread pool is
larger than that (see ``app.main``), so the request holding the lock always
finds a thread.
"""

from __future__ import annotations

import os
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Annotated, TypeVar

import anyio
from fastapi import Depends, Request
from sqlalchemy import Engine
from sqlalchemy.orm import Session

from app.db import NO_WAIT, SessionFactory, WriterBusy
from app.settings import Settings

T = TypeVar("T")

#: Cookie holding a browser's labeling-session token (see app.services.annotators).
SESSION_COOKIE = "planit_session"
#: Long-lived cookie naming an anonymous annotator across sessions.
ANNOTATOR_COOKIE = "planit_annotator"


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_engine(request: Request) -> Engine:
    engine: Engine = request.app.state.engine
    return engine


async def _shielded(step: Callable[[], None]) -> None:
    # A client that disconnects must not leave a transaction (or a connection) open.
    with anyio.CancelScope(shield=True):
        await anyio.to_thread.run_sync(step)


async def get_session(request: Request) -> AsyncIterator[Session]:
    factory: SessionFactory = request.app.state.session_factory
    slots: anyio.CapacityLimiter = request.app.state.db_slots
    async with slots:
        session = factory()  # no connection until the route's first statement
        try:
            yield session
        except BaseException:
            await _shielded(lambda: _end(session, commit=False))
            raise
        await _shielded(lambda: _end(session, commit=True))


def _end(session: Session, *, commit: bool) -> None:
    # Commit (or roll back) and close in one trip to a worker thread: a thread hop costs
    # about as much as a statement, and every request makes this one.
    try:
        if commit:
            session.commit()
        else:
            session.rollback()
    finally:
        session.close()


async def in_transaction(request: Request, work: Callable[[Session], T]) -> T:
    """Run ``work`` with a new session, committing if it returns: in one worker
    thread, or on SQLite mostly on the event loop (below).

    What ``SessionDep`` does, in one trip to the thread pool instead of three (the
    route, serialising its answer, the commit): the crowd's hot routes use it, and
    build their answer inside ``work`` (:func:`app.api.responses.model_response`).
    The commit still precedes the answer; an exception rolls everything back. A
    call that goes to a thread takes one of ``app.state.db_slots`` first, like
    ``SessionDep``.

    On SQLite, see :func:`_sqlite_turn`: these calls take turns, and each runs on
    the event loop's own thread when the write lock is free.
    """
    factory: SessionFactory = request.app.state.session_factory
    slots: anyio.CapacityLimiter = request.app.state.db_slots

    def transaction() -> T:
        with factory() as session:  # closing rolls back what was not committed
            result = work(session)
            session.commit()
            return result

    async def in_thread() -> T:
        async with slots:
            # A client that disconnects must not leave a transaction (or a connection) open.
            with anyio.CancelScope(shield=True):
                result = await anyio.to_thread.run_sync(transaction)
        return result

    if request.app.state.settings.is_sqlite:
        return await _sqlite_turn(request.app.state.sqlite_turn, factory, work, in_thread)
    return await in_thread()


async def _sqlite_turn(
    turn: anyio.Lock,
    factory: SessionFactory,
    work: Callable[[Session], T],
    in_thread: Callable[[], Awaitable[T]],
) -> T:
    """SQLite: ``work`` in its turn, on the event loop's thread if the write lock is free.

    SQLite has one writer at a time, so a worker thread buys these transactions
    nothing but the hand-offs of the interpreter lock between it and the loop,
    which cost more than the transaction (docs/load.md, "fourth pass"). So the
    calls take turns (``turn``, first come first served; uncontended it costs no
    trip round the loop), and in its turn a call begins without waiting
    (:data:`app.db.NO_WAIT`): when this process and every other leave the write
    lock free, the transaction runs right here and holds the loop for its own work
    only. When the lock is held (by another process, or by a ``SessionDep``
    request of this one) the call waits for it in a worker thread as every call
    did before, still holding the turn, so the calls behind it wait without a
    thread and then run on the loop again.
    """
    try:
        turn.acquire_nowait()
    except anyio.WouldBlock:
        await turn.acquire()
    try:
        with factory() as session:  # closing rolls back what was not committed
            try:
                session.connection(execution_options={NO_WAIT: True})
            except WriterBusy:
                pass
            else:
                result = work(session)
                session.commit()
                return result
        return await in_thread()
    finally:
        turn.release()


async def session_token(request: Request) -> str | None:
    """The labeling-session token from a ``Bearer`` header or the session cookie."""
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and credentials.strip():
        return credentials.strip()
    return request.cookies.get(SESSION_COOKIE) or None


#: CPU-bound computations (plans, cost maps) one server process runs at once, per kind:
#: the work is pure CPU, so more than the cores would only make each slower.
CPU_SLOTS = max(1, min(4, os.cpu_count() or 1))


def cpu_slots(name: str) -> Callable[[Request], Awaitable[anyio.CapacityLimiter]]:
    """A dependency giving the app's limiter ``name`` of :data:`CPU_SLOTS`, made on first
    use (the event loop runs it, so only once)."""

    async def limiter(request: Request) -> anyio.CapacityLimiter:
        slots = getattr(request.app.state, name, None)
        if not isinstance(slots, anyio.CapacityLimiter):
            slots = anyio.CapacityLimiter(CPU_SLOTS)
            setattr(request.app.state, name, slots)
        return slots

    return limiter


SettingsDep = Annotated[Settings, Depends(get_settings)]
EngineDep = Annotated[Engine, Depends(get_engine)]
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
#: The caller's session token, unchecked; ``annotators.authenticate`` checks it.
SessionTokenDep = Annotated[str | None, Depends(session_token)]
