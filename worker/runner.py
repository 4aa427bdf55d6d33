"""The worker loop: claim a job, run its handler under a renewed lease, record the outcome.

Each step that touches the database is its own short transaction (claim,
renew, finish); the handler runs outside them and opens its own sessions.
SIGTERM or SIGINT asks the loop to stop after the current job; a second one
gives the current job back to the queue and exits at once.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from app.db import SessionFactory, transaction
from app.models import JobStatus
from app.services import jobs
from app.services.jobs import ClaimedJob
from app.settings import Settings

log = logging.getLogger("planit.worker")

#: Longest stack trace stored on a failed job.
MAX_ERROR_CHARS = 8000


#: Shortest time between two progress writes of one job (the last step is always written).
PROGRESS_INTERVAL_S = 0.5


class _ProgressThrottle:
    """When a job's progress was last written, so that a tight loop writes twice a second."""

    def __init__(self) -> None:
        self.last_write: float | None = None


@dataclass(frozen=True)
class JobContext:
    """What a handler gets: the job's plain values and the means to open its own sessions."""

    job: ClaimedJob
    settings: Settings
    session_factory: SessionFactory
    worker_id: str
    lease_lost: threading.Event
    #: What ``progress`` measures its interval with (tests pass a fake clock).
    progress_clock: Callable[[], float] = field(default=time.monotonic, repr=False)
    _throttle: _ProgressThrottle = field(default_factory=_ProgressThrottle, repr=False)

    @property
    def payload(self) -> dict[str, Any]:
        return self.job.payload

    def progress(self, done: int, total: int | None = None) -> bool:
        """Report ``done`` of ``total`` steps on the job's row (the jobs and data pages show it).

        Written in its own short transaction, and only while this worker holds the
        lease; at most once per :data:`PROGRESS_INTERVAL_S`, except the first report
        and the last step (``done >= total``), which are always written. Returns
        ``False`` once the lease is known lost (``lease_lost`` is set then too).
        """
        if self.lease_lost.is_set():
            return False
        now = self.progress_clock()
        last = self._throttle.last_write
        final = total is not None and done >= total
        if not final and last is not None and now - last < PROGRESS_INTERVAL_S:
            return True
        self._throttle.last_write = now
        try:
            with transaction(self.session_factory) as session:
                ours = jobs.report_progress(session, self.job, done, total)
        except SQLAlchemyError:
            # Progress is for people watching; a busy database must not fail the work.
            log.warning("could not record the progress of job %d", self.job.id, exc_info=True)
            return True
        if not ours:
            self.lease_lost.set()
        return ours


Handler = Callable[[JobContext], Mapping[str, Any] | None]
#: Run in the transaction that marks a job of its kind done.
FollowUp = Callable[[Session, Settings], object]


class ShutdownNow(BaseException):
    """Raised in the main thread by a second stop signal: drop the job and leave."""


def default_worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


class Worker:
    """One worker process's loop over the jobs table."""

    def __init__(
        self,
        *,
        settings: Settings,
        session_factory: SessionFactory,
        handlers: Mapping[str, Handler],
        worker_id: str | None = None,
        kinds: list[str] | None = None,
        follow_ups: Mapping[str, FollowUp] | None = None,
    ) -> None:
        unknown = set(kinds or ()) - set(handlers)
        if unknown:
            raise ValueError(f"no handler for job kinds: {', '.join(sorted(unknown))}")
        self.settings = settings
        self.session_factory = session_factory
        self.handlers = dict(handlers)
        self.follow_ups = dict(follow_ups or {})
        self.worker_id = worker_id or default_worker_id()
        self.kinds = list(kinds) if kinds else sorted(handlers)
        self._stop = threading.Event()
        self._signals = 0

    def request_stop(self) -> None:
        """Finish the current job (if any), then return from :meth:`run`."""
        self._stop.set()

    def install_signal_handlers(self) -> None:
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self._signals += 1
        if self._signals == 1:
            log.info("%s received, stopping after the current job", signal.Signals(signum).name)
            self.request_stop()
        else:
            raise ShutdownNow

    def run(self, *, max_jobs: int | None = None, exit_when_idle: bool = False) -> int:
        """Process jobs until stopped; returns how many this call ran."""
        log.info("worker %s started for kinds %s", self.worker_id, ", ".join(self.kinds))
        ran = 0
        while not self._stop.is_set() and (max_jobs is None or ran < max_jobs):
            try:
                job = self._claim()
            except SQLAlchemyError:
                log.exception("could not claim a job; retrying in %.1fs", self.settings.job_poll_s)
                self._stop.wait(self.settings.job_poll_s)
                continue
            if job is None:
                if exit_when_idle:
                    break
                self._stop.wait(self.settings.job_poll_s)
                continue
            self._run_job(job)
            ran += 1
        log.info("worker %s stopped after %d jobs", self.worker_id, ran)
        return ran

    def _claim(self) -> ClaimedJob | None:
        with transaction(self.session_factory) as session:
            return jobs.claim_next(
                session,
                owner=self.worker_id,
                lease_s=self.settings.job_lease_s,
                kinds=self.kinds,
            )

    def _run_job(self, job: ClaimedJob) -> None:
        log.info("job %d (%s) attempt %d/%d", job.id, job.kind, job.attempts, job.max_attempts)
        lease_lost = threading.Event()
        heartbeat = _Heartbeat(self.session_factory, job, self.settings.job_lease_s, lease_lost)
        heartbeat.start()
        started = time.monotonic()
        try:
            context = JobContext(
                job, self.settings, self.session_factory, self.worker_id, lease_lost
            )
            result = self.handlers[job.kind](context)
        except ShutdownNow:
            heartbeat.stop()
            with transaction(self.session_factory) as session:
                jobs.release(session, job)
            log.warning("job %d released unfinished: worker shutting down now", job.id)
            self._stop.set()
            return
        except Exception as exc:
            heartbeat.stop()
            self._record_failure(job, exc)
            return
        heartbeat.stop()
        with transaction(self.session_factory) as session:
            ours = jobs.complete(session, job, result)
            follow_up = self.follow_ups.get(job.kind)
            if ours and follow_up is not None:
                # Same transaction: the job is no longer active, so a singleton
                # kind may queue its successor (a learn for labels that came meanwhile).
                follow_up(session, self.settings)
        elapsed = time.monotonic() - started
        if ours:
            log.info("job %d (%s) done in %.2fs", job.id, job.kind, elapsed)
        else:
            log.warning("job %d finished after its lease was taken over; result dropped", job.id)

    def _record_failure(self, job: ClaimedJob, exc: Exception) -> None:
        error = "".join(traceback.format_exception(exc))[-MAX_ERROR_CHARS:]
        delay = jobs.retry_delay_s(
            job.attempts,
            base_s=self.settings.job_backoff_base_s,
            max_s=self.settings.job_backoff_max_s,
        )
        with transaction(self.session_factory) as session:
            status = jobs.fail(session, job, error, retry_delay_s=delay)
        if status is JobStatus.queued:
            log.warning("job %d (%s) failed: %s; retry in %.1fs", job.id, job.kind, exc, delay)
        else:
            log.error("job %d (%s) failed for good: %s", job.id, job.kind, exc)


class _Heartbeat:
    """Renews a job's lease every third of its length until stopped."""

    def __init__(
        self, factory: SessionFactory, job: ClaimedJob, lease_s: float, lost: threading.Event
    ) -> None:
        self._factory = factory
        self._job = job
        self._lease_s = lease_s
        self._lost = lost
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._beat, name=f"lease-{job.id}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._done.set()
        self._thread.join()

    def _beat(self) -> None:
        while not self._done.wait(self._lease_s / 3):
            try:
                with transaction(self._factory) as session:
                    ours = jobs.renew_lease(session, self._job, self._lease_s)
            except SQLAlchemyError:
                log.exception("could not renew the lease of job %d", self._job.id)
                continue
            if not ours:
                log.warning("lost the lease of job %d to another worker", self._job.id)
                self._lost.set()
                return
