"""``planit serve --workers N``: uvicorn's supervisor, with one fix to its health check.

uvicorn's supervisor pings every server process twice a second and waits up to
``timeout_worker_healthcheck`` seconds for the answer (``planit serve`` gives
:data:`app.cli.WORKER_STARTUP_S`, 120, so that a process still importing the
app on a busy machine is not killed). The supervisor holds both ends of the
pipe, so a process that dies after the ping and before its answer never closes
it: the supervisor then sits out the whole timeout, replacing nothing and
handling no signal, while one process fewer serves. The SQLite ``api-kill``
drill (``benchmarks/drills.py``) ran into it in 2 of 20 runs: no replacement
within 60 s, and the survivor left running after the drill had stopped the
server. :func:`install` makes the wait end as soon as the process is gone.
"""

from __future__ import annotations

import logging
import pickle
import time

from uvicorn.supervisors import multiprocess

log = logging.getLogger(__name__)

#: Seconds between checks that the pinged process is still alive while its answer is awaited.
HEALTHCHECK_SLICE_S = 0.1


def healthcheck_until_dead(self: multiprocess.Process, timeout: float) -> bool | None:
    """uvicorn's ``Process._healthcheck``, but the wait also ends when the process dies.

    Returns the process's "server started" flag, or None if it did not answer
    within ``timeout`` seconds or is dead (uvicorn then kills and replaces it).
    """
    try:
        self.parent_conn.send(b"ping")
        deadline = time.monotonic() + timeout
        while not self.parent_conn.poll(HEALTHCHECK_SLICE_S):
            if not self.process.is_alive() or time.monotonic() >= deadline:
                return None
        started: bool = self.parent_conn.recv()
        return started
    except (OSError, EOFError, pickle.UnpicklingError):
        return None


def install() -> bool:
    """Put :func:`healthcheck_until_dead` in place of uvicorn's health check.

    False (and a warning) if this uvicorn has no ``Process._healthcheck`` to
    replace: the supervisor still works, with the long wait.
    ``tests/test_supervision.py`` fails in that case, so an upgrade is noticed.
    """
    if not callable(getattr(multiprocess.Process, "_healthcheck", None)):
        log.warning(
            "uvicorn's supervisor has no Process._healthcheck: a server process that "
            "dies while its health check is answered is replaced only after the timeout"
        )
        return False
    multiprocess.Process._healthcheck = healthcheck_until_dead  # type: ignore[method-assign]
    return True
