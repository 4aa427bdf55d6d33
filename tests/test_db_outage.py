"""A database outage: the API answers 503 with ``Retry-After`` fast, and recovers alone.

PostgreSQL only. The app reaches the database through a TCP relay that the test
can close (its port refuses connections and every relayed connection drops, as
when the server goes down) and open again on the same port; separately the
app's own backends are killed with ``pg_terminate_backend``.
"""

from __future__ import annotations

import contextlib
import os
import socket
import threading
import time
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, event, text
from sqlalchemy.engine import make_url

from app.main import create_app
from app.settings import Settings
from tests.conftest import PG_ENV

#: A request while the database is down must be answered within this many seconds.
FAST_S = 3.0


class Relay:
    """A TCP relay on 127.0.0.1 to ``target`` that can be closed and reopened on one port."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self.port = 0
        self._server: socket.socket | None = None
        self._pairs: list[socket.socket] = []
        self._lock = threading.Lock()

    def open(self) -> None:
        """Listen (on the same port as before, if it was open once) and relay."""
        server = socket.socket()
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", self.port))
        server.listen(64)
        self.port = server.getsockname()[1]
        self._server = server
        threading.Thread(target=self._accept, args=(server,), daemon=True).start()

    def close(self) -> None:
        """Stop listening and drop every relayed connection."""
        if self._server is not None:
            with contextlib.suppress(OSError):
                self._server.shutdown(socket.SHUT_RDWR)  # wakes the blocked accept()
            self._server.close()
            self._server = None
        with self._lock:
            for sock in self._pairs:
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)
                sock.close()
            self._pairs.clear()

    def _accept(self, server: socket.socket) -> None:
        while True:
            try:
                client, _ = server.accept()
            except OSError:
                return
            upstream = socket.create_connection(self.target)
            with self._lock:
                self._pairs += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    @staticmethod
    def _pipe(source: socket.socket, sink: socket.socket) -> None:
        try:
            while data := source.recv(65536):
                sink.sendall(data)
        except OSError:
            pass
        finally:
            for sock in (source, sink):
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)


@pytest.fixture
def pg_settings(settings: Settings) -> Settings:
    """The test's settings, PostgreSQL only, migrated."""
    if not settings.database_url.startswith("postgresql"):
        pytest.skip("an outage of a database server: PostgreSQL only")
    from app import migrate
    from app.db import build_engine

    engine = build_engine(settings)
    migrate.upgrade(engine)
    engine.dispose()
    return settings


@pytest.fixture
def relay(pg_settings: Settings) -> Iterator[Relay]:
    """A relay to the test database's server, open."""
    url = make_url(pg_settings.database_url)
    relay = Relay((url.host or "127.0.0.1", url.port or 5432))
    relay.open()
    yield relay
    relay.close()


def _answers(client: TestClient) -> dict[str, tuple[int, str | None, float]]:
    """Status, ``Retry-After`` and seconds of one API call, one page and ``/readyz``."""
    found = {}
    for path in ("/api/v1/models", "/models", "/readyz"):
        began = time.monotonic()
        response = client.get(path)
        found[path] = (
            response.status_code,
            response.headers.get("retry-after"),
            time.monotonic() - began,
        )
        if path == "/api/v1/models" and response.status_code == 503:
            assert "database is unavailable" in response.json()["detail"]
        if path == "/models" and response.status_code == 503:
            assert "Back in a moment" in response.text
    return found


def _assert_down(client: TestClient) -> None:
    for path, (code, retry_after, seconds) in _answers(client).items():
        assert code == 503, path
        assert seconds < FAST_S, f"{path} took {seconds:.1f}s"
        if path != "/readyz":
            assert retry_after == "5", path


def _assert_up(client: TestClient) -> None:
    for path, (code, _retry, _seconds) in _answers(client).items():
        assert code == 200, path


def test_closed_database_port_answers_503_and_recovers(pg_settings: Settings, relay: Relay) -> None:
    url = make_url(pg_settings.database_url).set(host="127.0.0.1", port=relay.port)
    settings = pg_settings.model_copy(
        update={"database_url": url.render_as_string(hide_password=False)}
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        _assert_up(client)  # the pool now holds live connections through the relay
        relay.close()
        _assert_down(client)
        _assert_down(client)  # still down: no connection was left hanging
        relay.open()
        _assert_up(client)


def test_terminated_connections_recover(pg_settings: Settings) -> None:
    """Killed backends are replaced: the next requests answer, never a 500."""
    base = os.environ[PG_ENV]
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    app = create_app(pg_settings)
    pids: set[int] = set()
    try:
        with TestClient(app, raise_server_exceptions=False) as client:

            @event.listens_for(app.state.engine, "checkout")
            def _record(dbapi_connection: object, _record: object, _proxy: object) -> None:
                pids.add(dbapi_connection.info.backend_pid)  # type: ignore[attr-defined]

            _assert_up(client)
            assert pids
            with admin.connect() as conn:
                killed = conn.scalar(
                    text(
                        "SELECT count(*) FROM (SELECT pg_terminate_backend(p) FROM unnest(:p) p) t"
                    ),
                    {"p": sorted(pids)},
                )
            assert killed == len(pids)
            # pg_terminate_backend only signals: until a backend has exited, a pre-ping can
            # pass on it and the query after it fail (a 503, rightly, for a request that
            # raced the kill). Recovery is about the requests after the backends are gone.
            deadline = time.monotonic() + 10.0
            with admin.connect() as conn:
                while conn.scalar(
                    text("SELECT count(*) FROM pg_stat_activity WHERE pid = ANY(:p)"),
                    {"p": sorted(pids)},
                ):
                    assert time.monotonic() < deadline, "the backends did not exit"
                    time.sleep(0.05)
            for _ in range(3):
                _assert_up(client)
    finally:
        admin.dispose()
