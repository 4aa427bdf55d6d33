"""The worker loop: claim a job, run its handler under a renewed lease, record the outcome.

Each step that touches the database is its own short transaction (claim,
renew, finish); the handler runs outside them and opens its own sessions. A
handler whose work has effects in the database returns a
:class:`app.services.jobs.Outcome`: its effects are written in the transaction
that completes the job, only while this worker still holds the lease. A
database error while finishing a job (completion, follow-up, failure record)
is retried with backoff and never ends the loop.

When idle, the worker waits :attr:`Settings.job_poll_s` between claims; on
PostgreSQL it listens on :data:`app.services.jobs.NOTIFY_CHANNEL` meanwhile
and claims as soon as an enqueue commits.

SIGTERM or SIGINT asks the loop to stop after the current job. A handler that
reports progress is stopped sooner: its next :meth:`JobContext.progress` raises
:class:`JobCancelled`, and the job goes back to the queue (the attempt does not
count), so a long data job does not hold a stopping worker for minutes. A second
signal gives the current job back at once, whatever it is doing.

A payload that does not fit its kind (:class:`app.services.job_payloads.InvalidPayload`,
raised by the handler before it starts) fails the job for good: another attempt
would fail the same way.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import FrameType
from typing import Any, TypeVar

from sqlalchemy import Connection, Engine, select
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from app.db import SessionFactory, transaction
from app.models import Job, JobStatus
from app.services import jobs
from app.services.job_payloads import InvalidPayload
from app.services.jobs import ClaimedJob, Outcome
from app.settings import Settings

log = logging.getLogger("planit.worker")

#: Longest stack trace stored on a failed job.
MAX_ERROR_CHARS = 8000


#: First wait before retrying a database write that failed while finishing a job; doubles.
FINISH_RETRY_BASE_S = 0.1
#: Longest wait between two of those retries.
FINISH_RETRY_MAX_S = 5.0
#: Longest a LISTEN wait blocks before checking whether the worker was asked to stop.
LISTEN_SLICE_S = 0.5

T = TypeVar("T")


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
    #: Set when the worker was asked to stop: the next ``progress`` raises :class:`JobCancelled`.
    stop_requested: threading.Event = field(default_factory=threading.Event, repr=False)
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
        Raises :class:`JobCancelled` once the worker was asked to stop, except at the
        last step: the work is done by then, so the job is left to complete.
        """
        final = total is not None and done >= total
        if self.stop_requested.is_set() and not final:
            raise JobCancelled(f"job {self.job.id} cancelled: the worker is stopping")
        if self.lease_lost.is_set():
            return False
        now = self.progress_clock()
        last = self._throttle.last_write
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


#: A handler returns a plain result, or an :class:`Outcome` with effects to commit with it.
Handler = Callable[[JobContext], Mapping[str, Any] | Outcome | None]
#: Run in the transaction that marks a job of its kind done.
FollowUp = Callable[[Session, Settings], object]


class ShutdownNow(BaseException):
    """Raised in the main thread by a second stop signal: drop the job and leave."""


class JobCancelled(ShutdownNow):
    """Raised by a handler's progress report after a stop signal: give the job back and leave.

    A ``BaseException``, like :class:`ShutdownNow`, so a handler's ``except Exception``
    cannot record it as the job's failure.
    """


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
        """Return from :meth:`run` after the current job (if any): a job that reports
        progress is given back to the queue at its next report instead of finished."""
        self._stop.set()

    def install_signal_handlers(self) -> None:
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self._signals += 1
        if self._signals == 1:
            log.info(
                "%s received, stopping after the current job (one that reports progress "
                "is given back at its next report)",
                signal.Signals(signum).name,
            )
            self.request_stop()
        else:
            raise ShutdownNow

    def run(self, *, max_jobs: int | None = None, exit_when_idle: bool = False) -> int:
        """Process jobs until stopped; returns how many this call ran."""
        log.info("worker %s started for kinds %s", self.worker_id, ", ".join(self.kinds))
        ran = 0
        waker = _Waker(self.session_factory, self._stop)
        try:
            while not self._stop.is_set() and (max_jobs is None or ran < max_jobs):
                try:
                    job = self._claim()
                except SQLAlchemyError:
                    log.exception(
                        "could not claim a job; retrying in %.1fs", self.settings.job_poll_s
                    )
                    self._stop.wait(self.settings.job_poll_s)
                    continue
                if job is None:
                    if exit_when_idle:
                        break
                    waker.wait(self.settings.job_poll_s)
                    continue
                self._run_job(job)
                ran += 1
        finally:
            waker.close()
        log.info("worker %s stopped after %d jobs", self.worker_id, ran)
        return ran

    def run_jobs(
        self,
        job_ids: Sequence[int],
        *,
        on_finished: Callable[[int, JobStatus], None] | None = None,
    ) -> dict[int, JobStatus]:
        """Run exactly the jobs ``job_ids``, in order, until each is done or failed.

        A job another worker holds (or one waiting for its retry) is waited for,
        polling every ``job_poll_s``. ``on_finished(job_id, status)`` is called once
        per job as it ends, whoever ran it. Returns the final statuses; jobs still
        pending when the worker is asked to stop are left out.
        """
        pending = list(dict.fromkeys(job_ids))
        finished: dict[int, JobStatus] = {}
        while pending and not self._stop.is_set():
            ran_one = False
            for job_id in pending:
                if self._stop.is_set():
                    break
                try:
                    job = self._claim(job_ids=[job_id])
                except SQLAlchemyError:
                    log.exception("could not claim job %d", job_id)
                    continue
                if job is not None:
                    self._run_job(job)
                    ran_one = True
            try:
                statuses = self._statuses(pending)
            except SQLAlchemyError:
                log.exception("could not read the status of the jobs")
                statuses = {}
            for job_id in list(pending):
                status = statuses.get(job_id)
                if status in (JobStatus.done, JobStatus.failed):
                    assert status is not None
                    finished[job_id] = status
                    pending.remove(job_id)
                    if on_finished is not None:
                        on_finished(job_id, status)
            if pending and not ran_one:
                self._stop.wait(self.settings.job_poll_s)
        return finished

    def _statuses(self, job_ids: Sequence[int]) -> dict[int, JobStatus]:
        out: dict[int, JobStatus] = {}
        with self.session_factory() as session:
            for start in range(0, len(job_ids), 500):
                chunk = list(job_ids[start : start + 500])
                out.update(
                    (row.id, row.status)
                    for row in session.execute(select(Job.id, Job.status).where(Job.id.in_(chunk)))
                )
        return out

    def _claim(self, *, job_ids: Sequence[int] | None = None) -> ClaimedJob | None:
        with transaction(self.session_factory) as session:
            return jobs.claim_next(
                session,
                owner=self.worker_id,
                lease_s=self.settings.job_lease_s,
                kinds=self.kinds,
                job_ids=job_ids,
            )

    def _run_job(self, job: ClaimedJob) -> None:
        log.info("job %d (%s) attempt %d/%d", job.id, job.kind, job.attempts, job.max_attempts)
        lease_lost = threading.Event()
        heartbeat = _Heartbeat(self.session_factory, job, self.settings.job_lease_s, lease_lost)
        heartbeat.start()
        started = time.monotonic()
        try:
            context = JobContext(
                job,
                self.settings,
                self.session_factory,
                self.worker_id,
                lease_lost,
                stop_requested=self._stop,
            )
            returned = self.handlers[job.kind](context)
        except ShutdownNow:
            heartbeat.stop()
            self._release(job)
            self._stop.set()
            return
        except KeyboardInterrupt:  # Ctrl-C in a foreground command (planit render)
            heartbeat.stop()
            self._release(job)
            raise
        except Exception as exc:
            heartbeat.stop()
            self._record_failure(job, exc)
            return
        heartbeat.stop()
        outcome = returned if isinstance(returned, Outcome) else Outcome(returned or {})
        try:
            ours = self._retrying(f"complete job {job.id}", lambda: self._complete(job, outcome))
        except _GaveUp:
            return
        except Exception as exc:  # the effects or the follow-up failed: the job failed
            self._record_failure(job, exc)
            return
        elapsed = time.monotonic() - started
        if ours:
            log.info("job %d (%s) done in %.2fs", job.id, job.kind, elapsed)
        else:
            log.warning(
                "job %d (%s) finished after its lease was taken over by another worker; "
                "its result and effects were dropped",
                job.id,
                job.kind,
            )

    def _complete(self, job: ClaimedJob, outcome: Outcome) -> bool:
        with transaction(self.session_factory) as session:
            ours = jobs.complete(session, job, outcome.result, effects=outcome.effects)
            follow_up = self.follow_ups.get(job.kind)
            if ours and follow_up is not None:
                # Same transaction: the job is no longer active, so a singleton
                # kind may queue its successor (a learn for labels that came meanwhile).
                follow_up(session, self.settings)
        return ours

    def _release(self, job: ClaimedJob) -> None:
        try:
            with transaction(self.session_factory) as session:
                released = jobs.release(session, job)
        except SQLAlchemyError:
            log.exception("could not release job %d; its lease will expire", job.id)
            return
        if released:
            log.warning("job %d released unfinished: worker shutting down now", job.id)
        else:
            log.warning("job %d not released: its lease had been taken over", job.id)

    def _retrying(self, what: str, step: Callable[[], T]) -> T:
        """Run ``step`` (one transaction), retrying database errors with backoff for up to
        one lease length; raises :class:`_GaveUp` after that. Other errors propagate."""
        deadline = time.monotonic() + self.settings.job_lease_s
        attempt = 0
        while True:
            try:
                return step()
            except SQLAlchemyError:
                attempt += 1
                delay = min(FINISH_RETRY_MAX_S, FINISH_RETRY_BASE_S * 2 ** (attempt - 1))
                if time.monotonic() + delay > deadline:
                    log.exception(
                        "could not %s after %d tries; giving up: its lease will expire "
                        "and another attempt will run it",
                        what,
                        attempt,
                    )
                    raise _GaveUp from None
                log.warning(
                    "could not %s (database error); retry %d in %.1fs",
                    what,
                    attempt,
                    delay,
                    exc_info=True,
                )
                time.sleep(delay)

    def _record_failure(self, job: ClaimedJob, exc: Exception) -> None:
        # A bad payload is the job's fault, not the code's: its message says all, once.
        final = isinstance(exc, InvalidPayload)
        error = str(exc) if final else "".join(traceback.format_exception(exc))[-MAX_ERROR_CHARS:]
        delay = jobs.retry_delay_s(
            job.attempts,
            base_s=self.settings.job_backoff_base_s,
            max_s=self.settings.job_backoff_max_s,
        )

        def record() -> JobStatus | None:
            with transaction(self.session_factory) as session:
                return jobs.fail(session, job, error, retry_delay_s=delay, final=final)

        try:
            status = self._retrying(f"record the failure of job {job.id}", record)
        except _GaveUp:
            return
        if status is JobStatus.queued:
            log.warning("job %d (%s) failed: %s; retry in %.1fs", job.id, job.kind, exc, delay)
        elif status is JobStatus.failed:
            log.error("job %d (%s) failed for good: %s", job.id, job.kind, exc)
        else:
            log.warning(
                "job %d (%s) failed after its lease was taken over by another worker: %s; "
                "nothing recorded, the new owner's outcome stands",
                job.id,
                job.kind,
                exc,
            )


class _GaveUp(Exception):
    """A database write kept failing for a whole lease length."""


class _Waker:
    """Waits for the next job: on PostgreSQL until a NOTIFY on the jobs channel (or the
    timeout); elsewhere, or while the listening connection is broken, just the timeout.

    The connection LISTENs from the first wait on, so a job enqueued while the worker
    runs another one wakes the next wait at once. Waits are cut in slices of
    :data:`LISTEN_SLICE_S`, so a stop request is seen within one.
    """

    def __init__(self, factory: SessionFactory, stop: threading.Event) -> None:
        self._stop = stop
        bind = factory.kw.get("bind")
        self._engine: Engine | None = (
            bind if isinstance(bind, Engine) and bind.dialect.name == "postgresql" else None
        )
        self._connection: Connection | None = None

    def wait(self, timeout_s: float) -> None:
        """Return after ``timeout_s``, on a notification, or when asked to stop."""
        if self._engine is None:
            self._stop.wait(timeout_s)
            return
        deadline = time.monotonic() + timeout_s
        try:
            driver = self._listening()
            while not self._stop.is_set():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return
                woken = list(driver.notifies(timeout=min(LISTEN_SLICE_S, remaining), stop_after=1))
                if woken:
                    return
        except Exception:  # a broken connection: poll until the next wait reconnects
            log.warning("listening for new jobs failed; polling instead", exc_info=True)
            self.close()
            self._stop.wait(max(0.0, deadline - time.monotonic()))

    def _listening(self) -> Any:
        if self._connection is None:
            assert self._engine is not None
            connection = self._engine.connect().execution_options(isolation_level="AUTOCOMMIT")
            connection.exec_driver_sql(f"LISTEN {jobs.NOTIFY_CHANNEL}")
            self._connection = connection
        return self._connection.connection.driver_connection

    def close(self) -> None:
        """Stop listening and give the connection back."""
        if self._connection is not None:
            with _quietly():
                self._connection.exec_driver_sql("UNLISTEN *")
            with _quietly():
                self._connection.close()
            self._connection = None


@contextmanager
def _quietly() -> Iterator[None]:
    try:
        yield
    except Exception:
        log.debug("ignored while closing the listening connection", exc_info=True)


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
