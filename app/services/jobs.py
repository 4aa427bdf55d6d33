"""The job queue on the jobs table: enqueue, claim under a lease, renew, finish.

The database is the only coordination point. A claim is one statement
(``UPDATE … WHERE id = (SELECT … FOR UPDATE SKIP LOCKED) RETURNING …`` on
PostgreSQL; the same ``UPDATE`` on SQLite, where ``BEGIN IMMEDIATE`` already
serialises writers) and its transaction is committed at once by the caller; the
job then runs outside any transaction. A job whose lease expired (its worker
died or hung) is claimable again.

Time is the application's clock (UTC). Workers on several machines must keep
their clocks in sync (NTP); a skew shorter than the lease is harmless.

A job's effects (a new current model, a video row) are written by
:func:`complete` in the transaction that marks it done, and only while the
worker still holds its lease (:class:`Outcome`). On PostgreSQL, :func:`enqueue`
also sends ``NOTIFY`` on :data:`NOTIFY_CHANNEL` in its transaction, so idle
workers wake as soon as it commits.

Like every service, these functions flush but never commit.
"""

from __future__ import annotations

import datetime as dt
import functools
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import Select, and_, bindparam, func, insert, or_, select, text, update
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from app.models import Job, JobStatus, utcnow
from app.services import job_payloads
from app.services.errors import Conflict, NotFound
from app.services.job_payloads import (
    DatasetFolderPayload,
    EvaluateModelPayload,
    GenerateRoomsPayload,
    LearnPayload,
    Payload,
    PingPayload,
    RenderVideoPayload,
    SampleTrajectoriesPayload,
)

LockKey = Callable[[Mapping[str, Any]], str | None]
#: Writes a job's effects in the session of the transaction that completes it.
Effects = Callable[[Session], None]
#: PostgreSQL channel an enqueue notifies (payload: the job's kind) and workers listen on.
NOTIFY_CHANNEL = "planit_jobs"


@dataclass(frozen=True)
class Outcome:
    """What a handler returns when its work has effects to commit with the job.

    ``effects`` runs inside :func:`complete`'s transaction after the conditional
    update that proves the lease is still ours, and not at all when it is not:
    a worker that lost its lease never writes what the new owner writes. It may
    run more than once (a completion that failed on a database error is rolled
    back and retried), so it must write the same rows each time.
    """

    result: Mapping[str, Any]
    effects: Effects | None = None


@dataclass(frozen=True)
class JobSpec:
    """How jobs of one kind are queued.

    ``payload`` is the model its payloads must fit (:mod:`app.services.job_payloads`).
    ``lock_key`` maps a payload to a key; jobs that share a key are singletons:
    at most one of them is queued or running at any time (``learn`` uses one key
    for all; ``render_video`` one per trajectory). ``None`` means no limit.
    """

    kind: str
    payload: type[Payload]
    max_attempts: int = 5
    priority: int = 0
    lock_key: LockKey | None = None


def _ping_lock_key(payload: Mapping[str, Any]) -> str | None:
    exclusive = payload.get("exclusive")
    return None if exclusive is None else f"ping:{exclusive}"


def _per_trajectory(kind: str) -> LockKey:
    return lambda payload: f"{kind}:{payload['trajectory_id']}"


def _single(key: str) -> LockKey:
    return lambda _payload: key


#: Every kind the service may enqueue. Workers register a handler per kind.
JOB_SPECS: dict[str, JobSpec] = {
    # Diagnostic: proves the loop end to end. ``{"exclusive": K}`` makes it a singleton per K.
    "ping": JobSpec("ping", PingPayload, lock_key=_ping_lock_key),
    # Refit the model from every label; one at a time (a later one sees all labels anyway).
    # Before renders (priority 10): a model is quick, and what annotators and researchers wait for.
    "learn": JobSpec(
        "learn", LearnPayload, max_attempts=3, priority=10, lock_key=lambda _payload: "learn"
    ),
    # Render one trajectory's video: {"trajectory_id": ID}; never two at once for one trajectory.
    "render_video": JobSpec(
        "render_video", RenderVideoPayload, max_attempts=3, lock_key=_per_trajectory("render_video")
    ),
    # Score one model version on the labelled trajectories: {"model_version_id": ID}; one at a
    # time per version (a second click while one is queued asks for nothing new).
    "evaluate_model": JobSpec(
        "evaluate_model",
        EvaluateModelPayload,
        max_attempts=2,
        lock_key=lambda payload: f"evaluate_model:{payload['model_version_id']}",
    ),
    # The admin's data page (docs/admin-pages.md, "Data"). Generating or sampling twice at
    # once would race for the same ids, and two imports for the same rows: one at a time.
    # {"bedrooms": N, "living_rooms": M, "seed": S}
    "generate_rooms": JobSpec(
        "generate_rooms", GenerateRoomsPayload, max_attempts=2, lock_key=_single("generate_rooms")
    ),
    # {"per_env": N, "seed": S}: every room that has no trajectory yet.
    "sample_trajectories": JobSpec(
        "sample_trajectories",
        SampleTrajectoriesPayload,
        max_attempts=2,
        lock_key=_single("sample_trajectories"),
    ),
    # {"path": P}: P relative to PLANIT_DATASETS_DIR; all of it or nothing.
    "import_dataset": JobSpec(
        "import_dataset", DatasetFolderPayload, max_attempts=2, lock_key=_single("import_dataset")
    ),
    # {"path": P}: one export into one folder at a time.
    "export_dataset": JobSpec(
        "export_dataset",
        DatasetFolderPayload,
        max_attempts=2,
        lock_key=lambda p: f"export_dataset:{p['path']}",
    ),
}


class UnknownJobKind(ValueError):
    pass


def enqueue(
    session: Session,
    kind: str,
    payload: Mapping[str, Any] | None = None,
    *,
    run_after: dt.datetime | None = None,
) -> int | None:
    """Queue a job in the caller's transaction; it exists only if that transaction commits.

    Returns the new job's id, or ``None`` when ``kind`` is a singleton and a job
    with the same lock key is already queued or running. The check is the
    database's partial unique index, so it holds across processes and machines.
    A payload that does not fit the kind's model raises
    :class:`app.services.job_payloads.InvalidPayload` (an ``Invalid``) naming the field;
    the stored payload holds the keys given, with their checked values.
    """
    spec = JOB_SPECS.get(kind)
    if spec is None:
        raise UnknownJobKind(f"unknown job kind {kind!r}; known: {', '.join(sorted(JOB_SPECS))}")
    checked = job_payloads.parse(kind, spec.payload, payload or {})
    body = checked.model_dump(mode="json", exclude_unset=True)
    now = utcnow()
    values: dict[str, Any] = {
        "kind": kind,
        "payload": body,
        "status": JobStatus.queued,
        "priority": spec.priority,
        "attempts": 0,
        "max_attempts": spec.max_attempts,
        "lock_key": spec.lock_key(body) if spec.lock_key else None,
        "run_after": run_after or now,
        "created_at": now,
        "updated_at": now,
    }
    dialect = session.get_bind().dialect.name
    if values["lock_key"] is None:
        job_id: int | None = session.execute(
            insert(Job).values(**values).returning(Job.id)
        ).scalar_one()
    else:
        # Only a uniqueness conflict is swallowed (unlike SQLite's OR IGNORE), and
        # the only unique index a new job can hit is the active lock key.
        dialect_insert = _DIALECT_INSERT[dialect]
        stmt = dialect_insert(Job).values(**values).on_conflict_do_nothing().returning(Job.id)
        job_id = session.execute(stmt).scalar_one_or_none()
    if job_id is not None and dialect == "postgresql":
        # Delivered when (and only if) this transaction commits.
        session.execute(
            text("SELECT pg_notify(:channel, :kind)"), {"channel": NOTIFY_CHANNEL, "kind": kind}
        )
    return job_id


def active_job_id(session: Session, kind: str, payload: Mapping[str, Any]) -> int | None:
    """The queued or running job holding ``kind``'s lock key for ``payload``, if any."""
    spec = JOB_SPECS[kind]
    if spec.lock_key is None:
        return None
    return session.scalar(_active_job_query(), {"lock_key": spec.lock_key(payload)})


@functools.cache
def _active_job_query() -> Select[int]:
    # Built once: it runs with every label (app.services.learning.request_relearn).
    return select(Job.id).where(
        Job.lock_key == bindparam("lock_key", type_=Job.lock_key.type),
        Job.status.in_([JobStatus.queued, JobStatus.running]),
    )


_DIALECT_INSERT: dict[str, Any] = {"postgresql": postgresql_insert, "sqlite": sqlite_insert}


@dataclass(frozen=True)
class ClaimedJob:
    """What a worker needs to run a job: plain values, never an ORM object."""

    id: int
    kind: str
    payload: dict[str, Any] = field(default_factory=dict)
    attempts: int = 1
    max_attempts: int = 1
    owner: str = ""

    @property
    def is_last_attempt(self) -> bool:
        return self.attempts >= self.max_attempts


def claim_next(
    session: Session,
    *,
    owner: str,
    lease_s: float,
    kinds: Collection[str] | None = None,
    job_ids: Collection[int] | None = None,
    now: dt.datetime | None = None,
) -> ClaimedJob | None:
    """Take the next ready job under a lease of ``lease_s`` seconds, or ``None``.

    ``kinds`` and ``job_ids`` restrict the candidates (``planit render`` runs
    exactly the jobs it queued).

    Ready means queued with ``run_after`` passed, or running with an expired
    lease. The highest priority goes first, then the oldest. A reclaimed job
    that had used its last attempt is failed here instead of being run again.
    The caller commits right after, so the claim is visible to other workers.
    """
    while True:
        now = now or utcnow()
        ready = or_(
            and_(Job.status == JobStatus.queued, Job.run_after <= now),
            and_(Job.status == JobStatus.running, Job.lease_expires_at < now),
        )
        candidate = select(Job.id).where(ready)
        if kinds is not None:
            candidate = candidate.where(Job.kind.in_(list(kinds)))
        if job_ids is not None:
            candidate = candidate.where(Job.id.in_(list(job_ids)))
        candidate = candidate.order_by(Job.priority.desc(), Job.run_after, Job.id).limit(1)
        if session.get_bind().dialect.name == "postgresql":
            candidate = candidate.with_for_update(skip_locked=True)
        stmt = (
            update(Job)
            .where(Job.id == candidate.scalar_subquery())
            .values(
                status=JobStatus.running,
                attempts=Job.attempts + 1,
                lease_owner=owner,
                lease_expires_at=now + dt.timedelta(seconds=lease_s),
                started_at=now,
                updated_at=now,
                # A new attempt starts from nothing; the handler reports afresh.
                progress_done=None,
                progress_total=None,
            )
            .returning(Job.id, Job.kind, Job.payload, Job.attempts, Job.max_attempts)
            .execution_options(synchronize_session=False)
        )
        row = session.execute(stmt).one_or_none()
        if row is None:
            return None
        job = ClaimedJob(
            id=row.id,
            kind=row.kind,
            payload=dict(row.payload or {}),
            attempts=row.attempts,
            max_attempts=row.max_attempts,
            owner=owner,
        )
        if job.attempts <= job.max_attempts:
            return job
        _finish(
            session,
            job,
            JobStatus.failed,
            now=now,
            last_error=f"lease expired during attempt {job.max_attempts} of "
            f"{job.max_attempts}: the worker running it stopped",
        )


def renew_lease(session: Session, job: ClaimedJob, lease_s: float) -> bool:
    """Extend our lease; ``False`` if the job is no longer ours (another worker reclaimed it)."""
    now = utcnow()
    result = session.execute(
        update(Job)
        .where(*_owned(job))
        .values(lease_expires_at=now + dt.timedelta(seconds=lease_s), updated_at=now)
        .execution_options(synchronize_session=False)
    )
    return bool(result.rowcount)  # type: ignore[attr-defined]


def report_progress(session: Session, job: ClaimedJob, done: int, total: int | None) -> bool:
    """Record how far the handler is (``done`` of ``total`` steps); ``False`` if the job is
    no longer ours, in which case nothing is written."""
    result = session.execute(
        update(Job)
        .where(*_owned(job))
        .values(progress_done=done, progress_total=total, updated_at=utcnow())
        .execution_options(synchronize_session=False)
    )
    return bool(result.rowcount)  # type: ignore[attr-defined]


def complete(
    session: Session,
    job: ClaimedJob,
    result: Mapping[str, Any] | None = None,
    *,
    effects: Effects | None = None,
) -> bool:
    """Mark the job done with its result and write its ``effects``; ``False`` if we had
    lost the lease, in which case neither is written.

    The conditional update on the job comes first: on PostgreSQL it locks the
    job's row, so no other worker can reclaim the job until this transaction
    ends, and the effects are written under the lease or not at all.
    """
    ours = _finish(session, job, JobStatus.done, result=dict(result or {}))
    if ours and effects is not None:
        effects(session)
        session.flush()
    return ours


def fail(
    session: Session,
    job: ClaimedJob,
    error: str,
    *,
    retry_delay_s: float,
    final: bool = False,
) -> JobStatus | None:
    """Record a failed attempt: requeue after ``retry_delay_s``, or fail for good after the
    last one, or at once when ``final`` (another attempt would fail the same way).

    Returns the job's new status, or ``None`` if we had lost the lease.
    """
    now = utcnow()
    if final or job.is_last_attempt:
        done = _finish(session, job, JobStatus.failed, last_error=error, now=now)
        return JobStatus.failed if done else None
    result = session.execute(
        update(Job)
        .where(*_owned(job))
        .values(
            status=JobStatus.queued,
            run_after=now + dt.timedelta(seconds=retry_delay_s),
            lease_owner=None,
            lease_expires_at=None,
            last_error=error,
            updated_at=now,
        )
        .execution_options(synchronize_session=False)
    )
    return JobStatus.queued if result.rowcount else None  # type: ignore[attr-defined]


def release(session: Session, job: ClaimedJob) -> bool:
    """Give a job back unfinished (worker shutting down); the attempt does not count."""
    now = utcnow()
    result = session.execute(
        update(Job)
        .where(*_owned(job))
        .values(
            status=JobStatus.queued,
            attempts=Job.attempts - 1,
            run_after=now,
            lease_owner=None,
            lease_expires_at=None,
            updated_at=now,
        )
        .execution_options(synchronize_session=False)
    )
    return bool(result.rowcount)  # type: ignore[attr-defined]


def retry_delay_s(attempts: int, *, base_s: float, max_s: float) -> float:
    """Exponential backoff: ``base_s`` after the first failure, doubling, capped at ``max_s``."""
    return float(min(max_s, base_s * 2 ** max(0, attempts - 1)))


def count_by_status(session: Session) -> dict[JobStatus, int]:
    """How many jobs are in each status (every status present, zeros included)."""
    rows = session.execute(select(Job.status, func.count()).group_by(Job.status)).all()
    counts = dict.fromkeys(JobStatus, 0)
    counts.update(dict(rows))
    return counts


def _owned(job: ClaimedJob) -> tuple[Any, ...]:
    return (Job.id == job.id, Job.lease_owner == job.owner, Job.status == JobStatus.running)


def _finish(
    session: Session,
    job: ClaimedJob,
    status: JobStatus,
    *,
    result: dict[str, Any] | None = None,
    last_error: str | None = None,
    now: dt.datetime | None = None,
) -> bool:
    now = now or utcnow()
    values: dict[str, Any] = {
        "status": status,
        "lease_owner": None,
        "lease_expires_at": None,
        "finished_at": now,
        "updated_at": now,
    }
    if result is not None:
        values["result"] = result
    if last_error is not None:
        values["last_error"] = last_error
    outcome = session.execute(
        update(Job)
        .where(*_owned(job))
        .values(**values)
        .execution_options(synchronize_session=False)
    )
    return bool(outcome.rowcount)  # type: ignore[attr-defined]


# The admin dashboard's two actions (docs/admin-pages.md). There is no "cancelled"
# status: adding one would change the jobs table's CHECK constraint (a migration) and
# every reader of JobStatus, so a cancelled job is a failed one whose error says so.
CANCELLED_PREFIX = "cancelled by "


def retry(session: Session, job_id: int, *, now: dt.datetime | None = None) -> Job:
    """Put a failed (or cancelled) job back in the queue, ready now, with its attempts reset.

    Raises ``NotFound`` for an unknown id and ``Conflict`` for a job that is not
    failed, or whose singleton lock key is already held by a queued or running
    job (retrying it would be a second one). ``last_error`` is kept, so the jobs
    page still shows why it had failed until the next attempt replaces it.
    """
    job = _get(session, job_id)
    if job.status is not JobStatus.failed:
        raise Conflict(
            f"job {job_id} is {job.status.value}: only a failed or cancelled job can be retried"
        )
    if job.lock_key is not None:
        holder = session.scalar(
            select(Job.id).where(
                Job.lock_key == job.lock_key,
                Job.status.in_([JobStatus.queued, JobStatus.running]),
                Job.id != job_id,
            )
        )
        if holder is not None:
            raise Conflict(
                f"job {job_id} cannot be retried: job {holder} ({job.lock_key}) "
                "is already queued or running"
            )
    now = now or utcnow()
    job.status = JobStatus.queued
    job.attempts = 0
    job.run_after = now
    job.lease_owner = None
    job.lease_expires_at = None
    job.finished_at = None
    job.updated_at = now
    session.flush()
    return job


def cancel(session: Session, job_id: int, *, by: str, now: dt.datetime | None = None) -> Job:
    """Cancel a queued job: it becomes failed with the error ``cancelled by BY``.

    Raises ``NotFound`` for an unknown id and ``Conflict`` for a job that is not
    queued (a running one is a worker's until its lease ends). The update is
    conditional on the job still being queued, so a worker claiming it at the
    same moment wins cleanly and the admin is told.
    """
    job = _get(session, job_id)
    now = now or utcnow()
    outcome = session.execute(
        update(Job)
        .where(Job.id == job_id, Job.status == JobStatus.queued)
        .values(
            status=JobStatus.failed,
            last_error=f"{CANCELLED_PREFIX}{by}",
            lease_owner=None,
            lease_expires_at=None,
            finished_at=now,
            updated_at=now,
        )
        .execution_options(synchronize_session=False)
    )
    session.refresh(job)
    if not outcome.rowcount:  # type: ignore[attr-defined]
        raise Conflict(f"job {job_id} is {job.status.value}: only a queued job can be cancelled")
    return job


def _get(session: Session, job_id: int) -> Job:
    job = session.get(Job, job_id)
    if job is None:
        raise NotFound(f"no job {job_id}")
    return job
