"""uvicorn's supervisor health check with app.supervision's fix, on real server processes.

A server process that dies while its health check waits for the answer is
noticed at once, not after the whole timeout (docs/load.md, the drills).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import uvicorn
from uvicorn.supervisors import multiprocess

from app import supervision

#: uvicorn's own health check, kept before any test installs the fix.
STOCK_HEALTHCHECK = multiprocess.Process._healthcheck


async def stub_app(scope: dict[str, Any], receive: Any, send: Any) -> None:
    """The smallest ASGI app, for the server process under test (it serves nothing)."""


@pytest.fixture
def server_process() -> Iterator[multiprocess.Process]:
    """A real uvicorn server process (spawned, as ``planit serve --workers N`` makes them)
    that has answered one health check."""
    config = uvicorn.Config(
        "tests.test_supervision:stub_app", host="127.0.0.1", port=0, log_level="warning"
    )
    sock = config.bind_socket()
    process = multiprocess.Process(config, [sock])
    process.start()
    try:
        assert STOCK_HEALTHCHECK(process, 60.0) is not None, "the process never answered"
        yield process
    finally:
        process.kill()
        process.join()
        sock.close()


def _killed_while_pinged(
    process: multiprocess.Process, healthcheck: Any, timeout: float, kill_after: float
) -> tuple[bool | None, float]:
    """Stop the process (it cannot answer), ping it, SIGKILL it ``kill_after`` s into the
    wait: the health check's answer and how long it took."""
    assert process.pid is not None
    os.kill(process.pid, signal.SIGSTOP)
    killer = threading.Timer(kill_after, os.kill, (process.pid, signal.SIGKILL))
    killer.start()
    began = time.monotonic()
    try:
        answer = healthcheck(process, timeout)
    finally:
        killer.join()
    return answer, time.monotonic() - began


def test_a_process_dead_during_its_health_check_is_noticed_at_once(
    server_process: multiprocess.Process,
) -> None:
    answer, seconds = _killed_while_pinged(
        server_process, supervision.healthcheck_until_dead, timeout=30.0, kill_after=0.5
    )
    assert answer is None
    assert seconds < 3.0, f"took {seconds:.1f} s of a 30 s timeout"


def test_uvicorns_own_health_check_waits_out_its_timeout(
    server_process: multiprocess.Process,
) -> None:
    """What the fix is for: the stock check does not see the death (the pipe stays open)."""
    assert STOCK_HEALTHCHECK is not supervision.healthcheck_until_dead
    answer, seconds = _killed_while_pinged(
        server_process, STOCK_HEALTHCHECK, timeout=3.0, kill_after=0.5
    )
    assert answer is None
    assert seconds >= 2.9


def test_a_live_process_still_answers(server_process: multiprocess.Process) -> None:
    answer = supervision.healthcheck_until_dead(server_process, 30.0)
    assert answer is not None


def test_install_replaces_uvicorns_check(monkeypatch: pytest.MonkeyPatch) -> None:
    # Restored after the test: recorded by setting it to what it is.
    monkeypatch.setattr(multiprocess.Process, "_healthcheck", STOCK_HEALTHCHECK)
    assert supervision.install()
    assert multiprocess.Process._healthcheck is supervision.healthcheck_until_dead
