"""The jobs table: the only queue PlanIt runs."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import CheckConstraint, Index, String, Text, text
from sqlalchemy.orm import Mapped, mapped_column

from app.models.base import Base, CreatedAt, JSONDoc, utcnow
from app.models.enums import JobStatus, enum_column


class Job(CreatedAt, Base):
    """A unit of background work, claimed by a worker under a lease.

    ``lock_key`` is set for singleton kinds; the partial unique index allows at
    most one queued or running job per key, enforced by the database.
    """

    __tablename__ = "jobs"
    __table_args__ = (
        CheckConstraint("attempts >= 0", name="attempts_nonnegative"),
        # Claiming: the oldest ready job of the highest priority.
        Index(
            "ix_jobs_ready",
            "priority",
            "run_after",
            "id",
            postgresql_where=text("status = 'queued'"),
            sqlite_where=text("status = 'queued'"),
        ),
        # Reclaiming: running jobs whose worker stopped renewing.
        Index(
            "ix_jobs_leases",
            "lease_expires_at",
            postgresql_where=text("status = 'running'"),
            sqlite_where=text("status = 'running'"),
        ),
        Index(
            "uq_jobs_lock_key_active",
            "lock_key",
            unique=True,
            postgresql_where=text("status IN ('queued', 'running')"),
            sqlite_where=text("status IN ('queued', 'running')"),
        ),
        Index("ix_jobs_kind_status", "kind", "status"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(64))
    payload: Mapped[dict[str, Any]] = mapped_column(JSONDoc, default=dict)
    status: Mapped[JobStatus] = mapped_column(
        enum_column(JobStatus, "job_status"), default=JobStatus.queued
    )
    priority: Mapped[int] = mapped_column(default=0, doc="Higher runs first.")
    attempts: Mapped[int] = mapped_column(default=0, doc="Claims so far, this one included.")
    max_attempts: Mapped[int]
    lock_key: Mapped[str | None] = mapped_column(String(128))
    run_after: Mapped[dt.datetime] = mapped_column(default=utcnow)
    lease_owner: Mapped[str | None] = mapped_column(String(128))
    lease_expires_at: Mapped[dt.datetime | None]
    last_error: Mapped[str | None] = mapped_column(Text)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSONDoc)
    progress_done: Mapped[int | None] = mapped_column(doc="Steps done, as the handler reports.")
    progress_total: Mapped[int | None] = mapped_column(doc="Steps in all, when known.")
    started_at: Mapped[dt.datetime | None]
    finished_at: Mapped[dt.datetime | None]
    updated_at: Mapped[dt.datetime] = mapped_column(default=utcnow, onupdate=utcnow)
